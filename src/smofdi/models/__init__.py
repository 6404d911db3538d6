"""Plant models: the nonlinear HSV of eqs. (1)-(3), its coefficient sets, trim and
linearisation, and the paper's printed linear model."""

from .aero import AeroSet, PolynomialTable, load_aero
from .envelope import EnvelopeGrid, TrimTable
from .hsv import INPUT_NAMES, PAPER_C, PAPER_D, STATE_NAMES, FlightCondition, HSVModel
from .linearize import LinearModel, linearize
from .trajectory import Trajectory, parse_trajectory
from .trim import TrimPoint, TrimSpec, trim
from .vehicle import Vehicle, load_vehicle

__all__ = [
    "AeroSet", "PolynomialTable", "load_aero", "HSVModel", "FlightCondition", "STATE_NAMES",
    "INPUT_NAMES", "LinearModel", "linearize", "PAPER_C", "PAPER_D", "TrimPoint", "TrimSpec",
    "trim", "Vehicle", "load_vehicle", "Trajectory", "parse_trajectory", "EnvelopeGrid",
    "TrimTable",
]
