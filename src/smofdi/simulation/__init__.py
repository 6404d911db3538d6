"""Closed-loop simulation: scenarios, the compiled engine, reference mode, results."""

from .engine import Simulator
from .linear import LinearLoop, LinearSimulation, simulate_linear
from .results import ObserverResult, SimulationResult, Status
from .scenario import MANEUVERS, Maneuver, ManeuverComponent, Scenario, Uncertainty, maneuver

__all__ = ["Simulator", "LinearLoop", "LinearSimulation", "simulate_linear", "SimulationResult",
           "ObserverResult", "Status", "Scenario", "Uncertainty", "Maneuver",
           "ManeuverComponent", "MANEUVERS", "maneuver"]
