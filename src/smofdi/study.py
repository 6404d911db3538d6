"""Assembling the paper's experiment: closed loop + FDI scheme + calibrated threshold."""

from __future__ import annotations

import numpy as np

from .detection.scheme import FDIScheme, build_scheme
from .pipeline import ClosedLoop
from .simulation import Scenario, Simulator, Uncertainty

__all__ = ["calibrated_scheme", "random_initial_state", "INITIAL_SPREAD"]

#: Standard deviation of the random initial deviations: rates 0.01 rad/s, angles 0.005 rad.
INITIAL_SPREAD = np.array([0.01, 0.01, 0.01, 0.005, 0.005, 0.005])


def random_initial_state(rng: np.random.Generator) -> tuple[float, ...]:
    """A random initial deviation from trim (normal, :data:`INITIAL_SPREAD`)."""
    return tuple(rng.normal(0.0, 1.0, 6) * INITIAL_SPREAD)


def calibrated_scheme(loop: ClosedLoop, *, runs: int, rng: np.random.Generator,
                      maneuver: str = "none", duration: float = 20.0,
                      uncertainty: Uncertainty | None = None, false_alarm_rate: float = 0.01,
                      margin: float = 2.0, scheme: FDIScheme | None = None,
                      dt: float = 0.01) -> tuple[FDIScheme, Simulator]:
    """Build the FDI scheme for ``loop`` and calibrate its threshold on ``runs`` fault-free
    flights with random initial states, the paper's uncertainty and ``maneuver``."""
    scheme = scheme or build_scheme(loop.linear)
    simulator = loop.simulator(observers=scheme.observers())
    uncertainty = uncertainty or Uncertainty()
    calibration = [Scenario(duration=duration, dt=dt, initial_state=random_initial_state(rng),
                            uncertainty=uncertainty, maneuver=maneuver) for _ in range(runs)]
    results = simulator.run_batch(calibration)
    return scheme.calibrate(results, false_alarm_rate=false_alarm_rate, margin=margin), simulator
