"""The closed loop of the paper in one call: plant -> trim -> linearisation -> LQR.

``closed_loop()`` builds the objects every later stage needs (the observers are added by
:meth:`ClosedLoop.simulator`), so that scripts, the command line, campaigns and the paper
study assemble the same system the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .design.lqr import LQRDesign, design_lqr
from .faults import ActuatorLimits
from .models.hsv import HSVModel
from .models.linearize import LinearModel
from .models.trim import TrimPoint
from .simulation.engine import Simulator

__all__ = ["ClosedLoop", "closed_loop"]


@dataclass(frozen=True)
class ClosedLoop:
    """The nonlinear plant at its trim point, its linearisation and the LQR design."""

    model: HSVModel
    trim: TrimPoint
    linear: LinearModel
    lqr: LQRDesign

    @property
    def position_limit(self) -> float:
        """The surfaces' travel [rad] (absolute deflection), from the vehicle file."""
        return self.model.vehicle.position_limit

    def simulator(self, observers=(), limits: ActuatorLimits | None = None, K=None
                  ) -> Simulator:
        """A :class:`Simulator` of this loop with the given observers."""
        limits = limits or ActuatorLimits(position=self.model.vehicle.position_limit,
                                          rate=self.model.vehicle.rate_limit)
        return Simulator(self.model, self.trim, self.lqr.K if K is None else np.asarray(K),
                         C=self.linear.C, D=self.linear.D, observers=tuple(observers),
                         limits=limits)


def closed_loop(model: HSVModel | None = None, Q=None, R=None, C=None, D=None) -> ClosedLoop:
    """Trim ``model`` (default :meth:`HSVModel.default`), linearise it and design the LQR."""
    model = HSVModel.default() if model is None else model
    point = model.trim()
    linear = model.linearize(point, C=C, D=D)
    return ClosedLoop(model, point, linear, design_lqr(linear.A, linear.B, Q, R))
