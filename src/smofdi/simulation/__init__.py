"""Closed-loop simulation: scenarios, the compiled engine, reference mode, results."""

from .engine import Simulator
from .results import ObserverResult, SimulationResult, Status
from .scenario import MANEUVERS, Maneuver, ManeuverComponent, Scenario, Uncertainty, maneuver

__all__ = ["Simulator", "SimulationResult", "ObserverResult", "Status", "Scenario",
           "Uncertainty", "Maneuver", "ManeuverComponent", "MANEUVERS", "maneuver"]
