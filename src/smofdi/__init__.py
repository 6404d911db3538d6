"""smofdi: sliding mode observer fault detection, isolation and estimation for flight vehicles.

The workflow, one subpackage a stage: ``models`` (plant, trim, linearisation) -> ``design``
(LQR, sliding mode observer) -> ``faults`` -> ``simulation`` -> ``detection``.
"""

from .design.lqr import LQRDesign, design_lqr
from .design.smo import SMODesign, design_smo
from .simulation.linear import LinearSimulation, simulate_linear

__version__ = "0.1.0"

__all__ = ["design_smo", "SMODesign", "simulate_linear", "LinearSimulation", "design_lqr",
           "LQRDesign", "__version__"]
