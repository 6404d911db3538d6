"""Closed-loop simulation: scenarios, one compiled stepping loop for every plant (RK4 or
DOP853 as tableaus), the checked engine around it, reference mode, results."""

from .engine import ClosedLoopRunner, Exogenous, Simulator
from .linear import LinearLoop, LinearSimulation, simulate_linear
from .results import ObserverResult, SimulationResult, Status
from .scenario import MANEUVERS, Maneuver, ManeuverComponent, Scenario, Uncertainty, maneuver
from .sensors import Sensors
from .tableaus import DOP853, RK4, TABLEAUS, Tableau

__all__ = ["Simulator", "ClosedLoopRunner", "Exogenous", "LinearLoop", "LinearSimulation",
           "simulate_linear", "SimulationResult", "ObserverResult", "Status", "Scenario",
           "Uncertainty", "Sensors", "Maneuver", "ManeuverComponent", "MANEUVERS", "maneuver", "Tableau",
           "TABLEAUS", "RK4", "DOP853"]
