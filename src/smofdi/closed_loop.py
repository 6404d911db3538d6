"""The closed loop in one call: plant -> trim -> linearisation -> LQR.

``closed_loop()`` builds the objects every later stage needs for the paper's HSV (the
observers are added by :meth:`ClosedLoop.simulator`), so that scripts, the command line,
campaigns and the paper study assemble the same system the same way; ``plant_loop()`` and
``external_closed_loop()`` do the same for a plant that steps itself (a JSBSim aircraft, a
user's module: :mod:`smofdi.models.plant`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .design.lqr import LQRDesign, design_lqr
from .faults import ActuatorLimits
from .models.hsv import HSVModel
from .models.linearize import LinearModel
from .models.trim import TrimPoint
from .simulation.engine import Simulator
from .simulation.external import ExternalLoop

__all__ = ["ClosedLoop", "closed_loop", "ExternalClosedLoop", "external_closed_loop",
           "plant_loop", "bryson_weights"]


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


def bryson_weights(state_range, input_range) -> tuple[np.ndarray, np.ndarray]:
    """Bryson's rule: ``Q = diag(1 / x_max^2)``, ``R = diag(1 / u_max^2)``."""
    return (np.diag(1.0 / np.asarray(state_range, float) ** 2),
            np.diag(1.0 / np.asarray(input_range, float) ** 2))


@dataclass(frozen=True)
class ExternalClosedLoop:
    """A stepped plant at its trim, its linearisation and the LQR design (the counterpart of
    :class:`smofdi.closed_loop.ClosedLoop` for plants that step themselves)."""

    model: object
    trim: TrimPoint
    linear: LinearModel
    lqr: LQRDesign

    @property
    def position_limit(self) -> float:
        """The common limit of the surfaces [rad] (the smallest range: the loop clips every
        surface to one limit)."""
        return float(np.min(self.model.limits))

    def simulator(self, observers=(), limits: ActuatorLimits | None = None, K=None
                  ) -> ExternalLoop:
        limits = limits or ActuatorLimits(position=self.position_limit, rate=math.radians(60.0))
        if K is None:
            K = np.zeros_like(self.lqr.K) if self.model.controller == "fcs" else self.lqr.K
        bound = getattr(self.model, "bound", math.inf)
        return ExternalLoop(self.model, self.linear, np.asarray(K), observers=tuple(observers),
                            limits=limits, bound=bound)

    @property
    def spread(self) -> tuple[float, ...]:
        """The standard deviations of the random initial deviations of a calibration: the
        plant's ``spread``, or 0.01 in every state."""
        n = self.linear.A.shape[0]
        return tuple(getattr(self.model, "spread", (0.01,) * n))


def external_closed_loop(plant, Q=None, R=None) -> ExternalClosedLoop:
    """Trim ``plant`` by its own trim, linearise it and design the LQR: unless ``Q``, ``R``
    are given, Bryson's rule on the plant's ``state_range`` (identity without one) and half
    of each surface's range."""
    point = plant.trim()
    linear = plant.linearize(point)
    n = linear.A.shape[0]
    state_range = getattr(plant, "state_range", None)
    Q0 = np.eye(n) if state_range is None else bryson_weights(state_range, [1.0])[0]
    R0 = bryson_weights([1.0], 0.5 * np.asarray(plant.limits, float))[1]
    lqr = design_lqr(linear.A, linear.B, Q0 if Q is None else Q, R0 if R is None else R)
    return ExternalClosedLoop(plant, point, linear, lqr)


def plant_loop(spec: str, controller: str = "lqr", turbulence: int = 0) -> ExternalClosedLoop:
    """The closed loop (trim, linearisation, LQR) of the stepped plant ``spec``
    (:func:`smofdi.models.plant.load_plant`)."""
    from .models.plant import load_plant

    return external_closed_loop(load_plant(spec, controller, turbulence))
