"""The interface through which observers run inside the simulation loop: the generic
observer form and its step rule. The designs themselves live in :mod:`smofdi.design`."""

from .form import Observer, ObserverForm, step_limit

__all__ = ["Observer", "ObserverForm", "step_limit"]
