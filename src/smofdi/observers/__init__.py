"""The interface through which observers run inside the simulation loop: the generic
observer form, its step rule, and its discretisation at a flight computer's frame. The
designs themselves live in :mod:`smofdi.design`."""

from .discrete import DiscreteForm, boundary_layer, discretise, layer_radius
from .form import Observer, ObserverForm, step_limit

__all__ = ["Observer", "ObserverForm", "step_limit", "DiscreteForm", "discretise",
           "boundary_layer", "layer_radius"]
