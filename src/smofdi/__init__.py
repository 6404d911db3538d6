"""smofdi: sliding mode observer fault detection for flight vehicles."""
__version__ = "0.1.0"
