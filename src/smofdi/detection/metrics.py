"""Metrics of one run and of a batch: delay, false alarm, missed detection, isolation,
estimation error."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..faults import ActuatorLimits

__all__ = ["RunMetrics", "run_metrics", "summarise"]


@dataclass(frozen=True)
class RunMetrics:
    """Scores of one run against the scenario's true faults (the first fault is the target).

    ``false_alarm``: an alarm before the first fault's onset, or any alarm in a fault-free run.
    ``missed``: a faulty run with no alarm at or after the onset.
    ``correct_isolation``: the candidate set is exactly the faulty actuator(s);
    ``ambiguous_isolation``: it holds them and others (neither correct nor wrong).
    ``kind_correct``: the estimated kind is the fault's (a hard-over is a stuck surface).
    ``estimate_error``: ``|lambda_hat - lambda|`` for PLOE, ``|f_hat - f|`` [rad] for a stuck,
    hard-over or bias fault (the same difference whether both are taken as deviations from
    trim or as absolute positions), ``|r_hat - r|`` [rad/s] for a drift;
    ``estimate_relative_error`` the same over ``|f|`` (stuck, hard-over, bias, drift).
    ``second_kind_correct``, ``second_estimate_error``, ``second_estimate_relative_error``:
    the same for the second fault (in onset order), when the run has one and the diagnosis
    estimated its actuator.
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
    ambiguous_isolation: bool | None = None
    estimated_kind: str | None = None
    kind_correct: bool | None = None
    estimate_relative_error: float | None = None
    second_kind_correct: bool | None = None
    second_estimate_error: float | None = None
    second_estimate_relative_error: float | None = None

    def to_dict(self) -> dict:
        return asdict(self)


#: the kind of estimate each fault kind should give
EXPECTED_KIND = {"stuck": "stuck", "hardover": "stuck", "bias": "bias", "drift": "drift",
                 "ploe": "ploe"}


def _truth(fault, trim_deflection: float, position_limit: float) -> float | None:
    """The value the estimate is compared with: lambda, the drift rate, or the surface's
    deviation from trim of a stuck, hard-over or bias fault (from the fault's own model)."""
    if fault.kind == "ploe":
        return fault.effectiveness
    if fault.kind == "drift":
        return fault.rate
    if fault.kind in ("stuck", "hardover", "bias"):
        return fault.apply(1.0, 0.0, fault.start, trim_deflection, position_limit)[1]
    return None


def _estimated(fault, estimate) -> float:
    if fault.kind == "ploe":
        return estimate.lam
    if fault.kind == "drift":
        return estimate.rate
    return estimate.offset


def _scored(fault, estimate, trim_deflection, position_limit):
    """``(kind_correct, error, relative error)`` of ``estimate`` against ``fault``."""
    kind_correct = estimate.kind == EXPECTED_KIND.get(fault.kind)
    u_trim = 0.0 if trim_deflection is None else float(trim_deflection[fault.actuator - 1])
    truth = _truth(fault, u_trim, position_limit)
    error = relative = None
    if truth is not None:
        value = _estimated(fault, estimate)
        error = abs(value - truth) if math.isfinite(value) else math.inf
        if fault.kind != "ploe" and truth != 0:
            relative = error / abs(truth)
    return kind_correct, error, relative


def run_metrics(faults, alarm_time: float | None, isolated: int | None = None,
                candidates: tuple[int, ...] = (), estimate=None, trim_deflection=None,
                position_limit: float = ActuatorLimits().position, estimates=None
                ) -> RunMetrics:
    """Score one run. ``faults`` are the scenario's faults; ``candidates`` the isolation's
    candidate set (default the isolated actuator alone); ``trim_deflection`` (m,) the trim
    deflections [rad] and ``position_limit`` the travel that absolute stuck values and
    hard-overs are measured from; ``estimates`` the diagnosis' estimates by actuator (the
    second fault's is scored from them)."""
    faults = tuple(faults)
    if not faults:
        return RunMetrics(False, None, None, None, alarm_time is not None, alarm_time, None,
                          alarm_time is not None, False, isolated, None, None)
    fault = min(faults, key=lambda f: f.start)
    early = alarm_time is not None and alarm_time < fault.start
    detected = alarm_time is not None and not early
    delay = alarm_time - fault.start if detected else None
    correct = ambiguous = kind_correct = None
    error = relative = None
    candidates = tuple(candidates) or ((isolated,) if isolated is not None else ())
    if detected and candidates:  # empty: no isolation attempted
        truth_set = {f.actuator for f in faults}
        correct = set(candidates) == truth_set
        ambiguous = not correct and truth_set < set(candidates)
    if detected and estimate is not None:
        kind_correct, error, relative = _scored(fault, estimate, trim_deflection,
                                                position_limit)
    second = (None, None, None)
    later = sorted((f for f in faults if f is not fault), key=lambda f: f.start)
    if detected and later and estimates and later[0].actuator in estimates \
            and later[0].actuator != fault.actuator:
        second = _scored(later[0], estimates[later[0].actuator], trim_deflection,
                         position_limit)
    return RunMetrics(True, fault.kind, fault.actuator, fault.start, detected, alarm_time,
                      delay, early, not detected, isolated, correct, error, ambiguous,
                      estimate.kind if estimate is not None and detected else None,
                      kind_correct, relative, *second)


def summarise(metrics) -> dict:
    """Batch statistics: detection probability, false-alarm rate, delays, isolation accuracy,
    estimation error."""
    metrics = list(metrics)
    faulty = [m for m in metrics if m.faulty]
    clean = [m for m in metrics if not m.faulty]
    detected = [m for m in faulty if m.detected]
    delays = np.array([m.delay for m in detected], dtype=float)
    isolations = [m.correct_isolation for m in detected if m.correct_isolation is not None]
    ambiguous = [m.ambiguous_isolation for m in detected if m.ambiguous_isolation is not None]
    kinds = [m.kind_correct for m in detected if m.kind_correct is not None]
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
        "ambiguous_isolation_rate": sum(ambiguous) / len(ambiguous) if ambiguous else None,
        "kind_accuracy": sum(kinds) / len(kinds) if kinds else None,
        "estimate_error_mean": stat(errors, np.mean),
        "estimate_error_max": stat(errors, np.max),
    }
