"""Metrics of one run and of a batch: delay, false alarm, missed detection, isolation,
estimation error."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["RunMetrics", "run_metrics", "summarise"]


@dataclass(frozen=True)
class RunMetrics:
    """Scores of one run against the scenario's true faults (the first fault is the target).

    ``false_alarm``: an alarm before the first fault's onset, or any alarm in a fault-free run.
    ``missed``: a faulty run with no alarm at or after the onset.
    ``estimate_error``: ``|lambda_hat - lambda|`` for PLOE, ``|f_hat - f|`` for stuck/bias.
    """

    faulty: bool
    fault_kind: str | None
    fault_actuator: int | None
    fault_start: float | None
    detected: bool
    detection_time: float | None
    delay: float | None
    false_alarm: bool
    missed: bool
    isolated_actuator: int | None
    correct_isolation: bool | None
    estimate_error: float | None

    def to_dict(self) -> dict:
        return asdict(self)


def _truth(fault) -> float | None:
    if fault.kind == "ploe":
        return fault.effectiveness
    if fault.kind in ("stuck", "bias"):
        return fault.value
    return None


def run_metrics(faults, alarm_time: float | None, isolated: int | None = None,
                candidates: tuple[int, ...] = (), estimate=None) -> RunMetrics:
    """Score one run. ``faults`` are the scenario's faults; ``candidates`` the isolation's
    ambiguity group (isolation counts as correct when the true actuator is the isolated one
    or, for indistinguishable surfaces, in the candidate set of a confident isolation)."""
    faults = tuple(faults)
    if not faults:
        return RunMetrics(False, None, None, None, alarm_time is not None, alarm_time, None,
                          alarm_time is not None, False, isolated, None, None)
    fault = min(faults, key=lambda f: f.start)
    early = alarm_time is not None and alarm_time < fault.start
    detected = alarm_time is not None and not early
    delay = alarm_time - fault.start if detected else None
    correct = None
    error = None
    if detected and (isolated is not None or candidates):  # None: no isolation attempted
        correct = isolated == fault.actuator or fault.actuator in candidates
    if detected:
        truth = _truth(fault)
        if estimate is not None and truth is not None:
            value = estimate.lam if fault.kind == "ploe" else estimate.offset
            error = abs(value - truth) if math.isfinite(value) else math.inf
    return RunMetrics(True, fault.kind, fault.actuator, fault.start, detected, alarm_time,
                      delay, early, not detected, isolated, correct, error)


def summarise(metrics) -> dict:
    """Batch statistics: detection probability, false-alarm rate, delays, isolation accuracy,
    estimation error."""
    metrics = list(metrics)
    faulty = [m for m in metrics if m.faulty]
    clean = [m for m in metrics if not m.faulty]
    detected = [m for m in faulty if m.detected]
    delays = np.array([m.delay for m in detected], dtype=float)
    isolations = [m.correct_isolation for m in detected if m.correct_isolation is not None]
    errors = np.array([m.estimate_error for m in detected if m.estimate_error is not None],
                      dtype=float)

    def stat(values, function):
        return float(function(values)) if values.size else None

    return {
        "runs": len(metrics),
        "faulty_runs": len(faulty),
        "fault_free_runs": len(clean),
        "detection_probability": len(detected) / len(faulty) if faulty else None,
        "missed_detection_rate": sum(m.missed for m in faulty) / len(faulty) if faulty else None,
        "false_alarm_rate": sum(m.false_alarm for m in metrics) / len(metrics) if metrics
        else None,
        "delay_mean": stat(delays, np.mean),
        "delay_median": stat(delays, np.median),
        "delay_max": stat(delays, np.max),
        "isolation_accuracy": sum(isolations) / len(isolations) if isolations else None,
        "estimate_error_mean": stat(errors, np.mean),
        "estimate_error_max": stat(errors, np.max),
    }
