"""Observers that run inside the simulation loop."""
from .base import Observer, ObserverForm

__all__ = ["Observer", "ObserverForm"]
