"""Threshold calibration on fault-free flights: the one place where the command line,
campaigns, the observer comparison and the paper study calibrate their detectors.

Every detector is calibrated on the same fault-free runs (random initial states, the given
uncertainty, manoeuvre and sensors, each run with its own noise seed), so that detectors
compared against each other see the same flights, and each run's draws come from the
caller's generator. Evaluate false alarms on runs with other noise seeds than these.
"""

from __future__ import annotations

import numpy as np

from ..simulation import Scenario, Uncertainty
from .scheme import build_scheme

__all__ = ["INITIAL_SPREAD", "random_initial_state", "calibration_scenarios", "calibrate",
           "calibrated_scheme", "threshold_reference", "REFERENCE"]

#: [rad] the command RMS at which the adaptive threshold doubles (the HSV's)
REFERENCE = 0.01


def threshold_reference(loop) -> float:
    """The adaptive threshold's reference of ``loop``'s plant: its ``threshold_reference``
    (``inf``: a fixed threshold, as for the JSBSim aircraft), or :data:`REFERENCE`."""
    model = getattr(loop, "model", None)
    return float(getattr(model, "threshold_reference", REFERENCE))

#: Standard deviation of the random initial deviations: rates 0.01 rad/s, angles 0.005 rad.
INITIAL_SPREAD = (0.01, 0.01, 0.01, 0.005, 0.005, 0.005)


def random_initial_state(rng: np.random.Generator, spread=INITIAL_SPREAD
                         ) -> tuple[float, ...]:
    """A random initial deviation from trim: normal with standard deviations ``spread``."""
    spread = np.asarray(spread, float)
    return tuple(rng.normal(0.0, 1.0, spread.size) * spread)


def calibration_scenarios(runs: int, rng: np.random.Generator, *, duration: float = 20.0,
                          dt: float = 0.01, maneuver="none",
                          uncertainty: Uncertainty | None = None, spread=INITIAL_SPREAD,
                          sensors=None, trajectory=None) -> list[Scenario]:
    """``runs`` fault-free scenarios with random initial states (and, with ``sensors``,
    noise seeds) drawn from ``rng``, flying ``trajectory`` (``None``: the fixed point).
    ``maneuver`` a list or tuple: the runs fly its manoeuvres in turn."""
    if runs < 1:
        raise ValueError(f"calibration needs at least one run, got {runs}")
    uncertainty = uncertainty or Uncertainty()
    maneuvers = list(maneuver) if isinstance(maneuver, (list, tuple)) else [maneuver]
    if not maneuvers:
        raise ValueError("calibration needs at least one manoeuvre, got an empty list")
    scenarios = []
    for k in range(runs):
        x0 = random_initial_state(rng, spread)
        seed = int(rng.integers(2**31)) if sensors is not None else 0
        scenarios.append(Scenario(duration=duration, dt=dt, initial_state=x0,
                                  uncertainty=uncertainty,
                                  maneuver=maneuvers[k % len(maneuvers)],
                                  sensors=sensors, seed=seed, trajectory=trajectory))
    return scenarios


def calibrate(detectors: dict, runner, scenarios, *, false_alarm_rate: float = 0.01,
              margin: float = 2.0, workers: int | None = None,
              reference: float = REFERENCE) -> dict:
    """Every detector of ``detectors`` (name -> detector) calibrated on the fault-free
    ``scenarios`` flown once by ``runner`` (which carries all their observers); the
    threshold adaptive with ``reference`` (``inf``: fixed)."""
    results = runner.run_batch(scenarios, workers=workers)
    return {name: detector.calibrate(results, false_alarm_rate=false_alarm_rate, margin=margin,
                                     reference=reference)
            for name, detector in detectors.items()}


def calibrated_scheme(loop, *, runs: int, rng: np.random.Generator, maneuver="none",
                      duration: float = 20.0, uncertainty: Uncertainty | None = None,
                      false_alarm_rate: float = 0.01, margin: float = 2.0, scheme=None,
                      dt: float = 0.01, spread=INITIAL_SPREAD, sensors=None,
                      multiple_faults: bool = False, trajectory=None,
                      known_nonlinearity: bool | None = None):
    """The FDI scheme of ``loop`` (a :class:`smofdi.closed_loop.ClosedLoop`), its threshold
    calibrated on ``runs`` fault-free flights with ``sensors`` (along ``trajectory``, when
    given), and the simulator that carries its observers. With sensors that run the
    observers by frames the scheme is designed for that frame rate; with
    ``multiple_faults`` the bank has pair observers (a second fault on another actuator,
    :meth:`FDIScheme.second_fault`) and, unless ``known_nonlinearity`` says otherwise, its
    observers take the plant's known nonlinearity. The threshold is adaptive with the
    plant's reference (:func:`threshold_reference`). A :class:`smofdi.schedule.ScheduledScheme` given as
    ``scheme`` flies with its own scheduled simulator (``loop`` may then be ``None``)."""
    scheme = scheme or build_scheme(loop.linear, sensors=sensors,
                                    position_limit=loop.position_limit,
                                    multiple_faults=multiple_faults,
                                    known_nonlinearity=known_nonlinearity)
    simulator = scheme.simulator_for(loop)
    scenarios = calibration_scenarios(runs, rng, duration=duration, dt=dt, maneuver=maneuver,
                                      uncertainty=uncertainty, spread=spread,
                                      sensors=sensors, trajectory=trajectory)
    calibrated = calibrate({"scheme": scheme}, simulator, scenarios,
                           false_alarm_rate=false_alarm_rate, margin=margin,
                           reference=threshold_reference(loop))
    return calibrated["scheme"], simulator
