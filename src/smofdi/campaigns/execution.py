"""Executing campaign runs: one run to one row of results, a chunk of runs on threads.

A failing run is recorded (status ``failed`` and the reason), never fatal to the campaign.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..detection.decision import Threshold
from ..ftc import ATTITUDE_STATES, FaultTolerantLoop, attitude_error, survived
from .config import CampaignConfig
from .context import context
from .draws import draw_run, scenario_for, simulator_for

__all__ = ["run_one", "fly", "execute_chunk", "residual_peaks", "fault_signals", "ftc_columns"]


def residual_peaks(config: CampaignConfig, spec: dict, result, diagnosis, arming_time: float
                   ) -> tuple[float, float]:
    """The largest residual in units of the threshold after the arming time, before the
    fault's onset (the whole run when fault-free) and over the fault: the evidence for
    ROC curves and for comparing detectors at the same false-alarm rate."""
    normalised = diagnosis.residual / diagnosis.threshold
    armed = result.t >= arming_time
    onset = spec["onset"] if spec["kind"] != "none" else np.inf
    before = armed & (result.t < onset)
    after = armed & (result.t >= onset) & (result.t <= onset + config.fault_duration)
    return (float(np.max(normalised[before])) if np.any(before) else 0.0,
            float(np.max(normalised[after])) if np.any(after) else 0.0)


def fault_signals(result) -> tuple[float | None, float | None]:
    """What the first fault did to its surface while it acted: the largest fault signal
    ``|u - u_c|`` (applied minus commanded deflection, rad; eq. (5)'s f_a as the observers
    see it) and the largest command deviation ``|u_c - u_op|`` from the operating point
    (rad; what a PLOE scales). ``None`` for a fault-free run or a fault that never acted.
    These are the evidence a report gives for a missed detection."""
    if result.fault_active.size == 0 or not np.any(result.fault_active[:, 0]):
        return None, None
    scenario = result.scenario
    k = scenario.faults[0].actuator - 1
    active = result.fault_active[:, 0]
    u_op = result.u_op_track[:, k] if result.u_op_track is not None else result.u_trim[k]
    command = result.u_c[:, k] - u_op
    return (float(np.max(np.abs(result.u[active, k] - result.u_c[active, k]))),
            float(np.max(np.abs(np.broadcast_to(command, active.shape)[active]))))


def ftc_columns(tolerant: FaultTolerantLoop, outcome, faults) -> dict:
    """The fault-tolerant run's columns of a row (``_ftc``: with it; the row's other columns
    are the run without it, whose diagnosis is the same up to the engagement)."""
    rc = outcome.reconfiguration
    checked = rc if rc is not None else outcome.refused
    detected = outcome.nominal_diagnosis.detection_time
    truth = [tolerant.fault_feasibility(f, outcome.nominal.u_trim) for f in faults]
    tolerated = outcome.diagnosis.metrics(faults)
    return {
        "ftc_engaged": rc is not None,
        "ftc_engaged_at": rc.engage if rc is not None else None,
        "ftc_after_detection": rc.engage - detected if rc is not None else None,
        "ftc_mode": checked.mode if checked is not None else None,
        "ftc_actuators": ",".join(map(str, checked.actuators)) if checked is not None else "",
        "ftc_feasible": checked.feasible if checked is not None else None,
        "ftc_deficit": checked.check.deficit_norm if checked is not None else None,
        "ftc_reason": outcome.reason,
        "feasible_true": all(truth) if truth and None not in truth else None,
        "status_ftc": outcome.result.status.value, "t_end_ftc": outcome.result.t_end,
        "survived_ftc": survived(outcome.result),
        "attitude_error_max_ftc": float(np.max(attitude_error(outcome.result)[1])),
        # the diagnosis of the reconfigured run: the same first isolation, and a second
        # fault looked for on the loop that no longer winds the first surface up
        "isolated_actuators_ftc": ",".join(map(str, outcome.diagnosis.isolated_actuators)),
        "correct_isolation_ftc": tolerated.correct_isolation,
        "kind_correct2_ftc": tolerated.second_kind_correct,
        "estimate_relative_error2_ftc": tolerated.second_estimate_relative_error,
    }


def fly(config: CampaignConfig, threshold: Threshold, spec: dict, estimates: bool = True):
    """``(scenario, result, diagnosis, ftc)`` of one drawn run, flown as the campaign flies
    it; ``ftc`` the fault-tolerant run's columns (empty without ``ftc = true``). A report
    re-flies a stored run with it. ``estimates`` false: the observers' state estimates are
    not recorded (a row does not read them), unless fault-tolerant control needs them."""
    shared = context(config, threshold)
    scheme = shared.scheme
    scenario = scenario_for(config, spec, shared.simulator.packed.h,
                            estimates=estimates or config.ftc)
    simulator = simulator_for(spec, shared.simulator)
    if not config.ftc:
        result = simulator.run(scenario)
        return scenario, result, scheme.diagnose(result), {}
    tolerant = FaultTolerantLoop.of(scheme, simulator, shared.loop.linear, lqr=shared.loop.lqr)
    outcome = tolerant.run(scenario)
    return (scenario, outcome.nominal, outcome.nominal_diagnosis,
            ftc_columns(tolerant, outcome, scenario.faults))


def run_one(config: CampaignConfig, threshold: Threshold, spec: dict) -> dict:
    """The row of one drawn run: the draws, the run's status and the diagnosis."""
    shared = context(config, threshold)
    scheme = shared.scheme
    row = dict(spec)
    try:
        scenario, result, diagnosis, ftc = fly(config, threshold, spec, estimates=False)
        row.update(ftc)
        states = getattr(shared.loop.model, "attitude_states", ATTITUDE_STATES)
        if set(states) <= set(result.state_names):
            row.update(survived=survived(result, states=states),
                       attitude_error_max=float(np.max(attitude_error(result,
                                                                      states=states)[1])))
        else:  # a plant without those attitude states
            row.update(survived=None, attitude_error_max=None)
        metrics = diagnosis.metrics(scenario.faults)
        peak_before, peak_after = residual_peaks(config, spec, result, diagnosis,
                                                 scheme.settings.arming_time)
        iso, est = diagnosis.isolation, diagnosis.estimate
        signal, excursion = fault_signals(result)
        row.update(fault_signal_peak=signal, command_excursion=excursion,
            status=result.status.value, message=result.message, t_end=result.t_end,
            detected=diagnosis.detected, detection_time=diagnosis.detection_time,
            delay=metrics.delay, false_alarm=metrics.false_alarm, missed=metrics.missed,
            isolated_actuator=iso.actuator if iso else None,
            isolation_confidence=iso.confidence if iso else None,
            candidates=",".join(map(str, iso.candidates)) if iso else "",
            isolated_actuators=",".join(map(str, diagnosis.isolated_actuators)),
            correct_isolation=metrics.correct_isolation,
            ambiguous_isolation=metrics.ambiguous_isolation,
            estimate_kind=est.kind if est else None, kind_correct=metrics.kind_correct,
            lambda_hat=est.lam if est else None, offset_hat=est.offset if est else None,
            estimate_error=metrics.estimate_error,
            estimate_relative_error=metrics.estimate_relative_error,
            kind_correct2=metrics.second_kind_correct,
            estimate_relative_error2=metrics.second_estimate_relative_error,
            sliding_lost_fraction=diagnosis.sliding_lost_fraction,
            peak_before=peak_before, peak_after=peak_after)
    except Exception as exc:  # a failing run is recorded, the campaign goes on
        row.update(status="failed", message=f"{type(exc).__name__}: {exc}")
    return row


def execute_chunk(config: CampaignConfig, threshold: Threshold, runs, workers: int = 1
                  ) -> list[dict]:
    """Rows of the given runs (one per run), on ``workers`` threads."""
    specs = [draw_run(config, int(r)) for r in runs]
    if workers <= 1 or config.stepped:  # a stepped plant: one instance per process
        return [run_one(config, threshold, s) for s in specs]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda s: run_one(config, threshold, s), specs))
