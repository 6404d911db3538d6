"""Campaign statistics: ``summary.json``.

Detection probability against fault size per actuator and kind, ROC curves (detection
against false-alarm rate as the threshold is scaled), delays, the isolation confusion
matrix and the estimation error; the headline figures with 95 % intervals (Wilson for
rates, a percentile bootstrap for medians) and, per group of runs, the notes that say why a
figure is empty or low (:mod:`smofdi.campaigns.explain`). The report page is
:mod:`smofdi.campaigns.report`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..datafiles import json_text
from ..detection.scheme import LAYER_GAIN
from ..reporting.statistics import bootstrap_median, wilson
from .explain import group_notes
from .store import flag

__all__ = ["summarise_campaign", "write_summary", "roc_curve", "headline"]


def _rate(series) -> float | None:
    series = series.dropna()
    return float(series.astype(float).mean()) if len(series) else None


def roc_curve(frame: pd.DataFrame, scales=None) -> pd.DataFrame:
    """Detection probability and false-alarm rate when the threshold is multiplied by each
    scale (``peak_before``/``peak_after`` are residual peaks in units of the threshold)."""
    scales = np.logspace(-1, 1.5, 60) if scales is None else np.asarray(scales)
    ok = frame[frame.status == "completed"]
    faulty = ok[ok.kind != "none"]
    rows = []
    for s in scales:
        false_alarm = float((ok.peak_before > s).mean()) if len(ok) else np.nan
        detection = float(((faulty.peak_after > s) & (faulty.peak_before <= s)).mean()) \
            if len(faulty) else np.nan
        rows.append({"scale": float(s), "false_alarm_rate": false_alarm,
                     "detection_probability": detection})
    return pd.DataFrame(rows)


def survival_summary(frame: pd.DataFrame) -> dict | None:
    """Survival (a run that completes with its attitude error under 0.01 rad over its last
    5 s, :func:`smofdi.ftc.survived`) of the faulty runs, without fault-tolerant control and,
    in a campaign with ``ftc = true``, with it: over all of them and over those whose true
    fault the attainable-moment check calls feasible; with the engagement's delay after
    the alarm and the runs that survive without FTC but not with it; and the isolation
    accuracy of both runs over the detected runs that both complete (the reconfigured run's
    diagnosis looks for a second fault on a loop that no longer winds the first surface
    up)."""
    if "survived" not in frame or not frame.survived.notna().any():
        return None
    flown = frame[(frame.status != "failed") & (frame.kind != "none")]
    out: dict = {"faulty_runs": int(len(flown)), "survival_rate": _rate(flag(flown.survived))}
    if "survived_ftc" not in frame or not frame.survived_ftc.notna().any() or not len(flown):
        return out  # a campaign without fault-tolerant control
    feasible = flown[flag(flown.feasible_true)]
    engaged = flown[flag(flown.ftc_engaged)]
    isolated = {}
    if "correct_isolation_ftc" in flown:  # both runs' isolation, over the same detected runs
        both = flown[flag(flown.detected) & (flown.status == "completed")
                     & (flown.status_ftc == "completed")]
        isolated = {"isolation_accuracy": _rate(flag(both.correct_isolation)),
                    "isolation_accuracy_ftc": _rate(flag(both.correct_isolation_ftc)),
                    "isolation_runs": int(len(both))}
    after = engaged.ftc_after_detection.dropna()
    groups = []
    for (kind, actuator), group in flown.groupby(["kind", "actuator"]):
        ok = group[flag(group.feasible_true)]
        groups.append({"kind": kind, "actuator": int(actuator), "runs": int(len(group)),
                       "feasible_runs": int(len(ok)),
                       "survival_rate": _rate(flag(group.survived)),
                       "survival_rate_ftc": _rate(flag(group.survived_ftc)),
                       "survival_rate_feasible_ftc": _rate(flag(ok.survived_ftc))})
    out.update({
        "survival_rate_ftc": _rate(flag(flown.survived_ftc)),
        "feasible_runs": int(len(feasible)),
        "survival_rate_feasible": _rate(flag(feasible.survived)),
        "survival_rate_feasible_ftc": _rate(flag(feasible.survived_ftc)),
        "engaged_rate": _rate(flag(flown.ftc_engaged)),
        "refused_infeasible": int((flown.ftc_reason == "infeasible").sum()),
        "engaged_after_detection": {"median": float(after.median()) if len(after) else None,
                                    "max": float(after.max()) if len(after) else None},
        "worse_with_ftc": int((flag(flown.survived) & ~flag(flown.survived_ftc)).sum()),
        **isolated,
        "by_kind_actuator": groups,
    })
    return out


def _second_estimates(rows: pd.DataFrame, suffix: str) -> dict:
    """The second fault's estimate over ``rows`` (runs with both faults isolated): the
    rate of the right kind, of a value within 10 %, and the median relative error."""
    kind = rows.get(f"kind_correct2{suffix}")
    error = rows.get(f"estimate_relative_error2{suffix}")
    if kind is None or error is None:
        return {}
    error = error.dropna()
    return {f"second_kind_rate{suffix}": _rate(flag(kind)),
            f"second_within_10pct_rate{suffix}": _rate(error <= 0.1),
            f"second_relative_error_median{suffix}": float(error.median()) if len(error)
            else None}


def _count(series) -> tuple[int, int]:
    """(true, total) of a boolean column, missing values counted as false."""
    return int(flag(series).sum()), int(len(series))


def headline(frame: pd.DataFrame, seed: int = 0) -> dict:
    """The figures a reader came for, each with its 95 % interval (``Estimate.to_dict``).

    * ``detection_probability``: completed faulty runs alarmed at or after the onset;
    * ``false_alarm_rate_fault_free``: fault-free runs with any alarm;
    * ``false_alarm_rate``: completed runs alarmed before their fault's onset (or at all);
    * ``delay_median`` [s]: over the detected runs (bootstrap drawn from ``seed``);
    * ``isolation_accuracy``: detected runs isolated to exactly the faulty actuator(s), a
      detected run without isolation counted as not isolated;
    * ``ambiguous_isolation_rate``: detected runs isolated to a set holding the faulty
      actuator and others;
    * ``kind_accuracy``: detected runs whose estimated kind is the fault's;
    * ``alarmed_before_diverging``: faulty runs that diverged (left out of the others)
      with an alarm at or after the onset before they did;
    * ``estimate_error_median``: per fault kind, the median estimation error of the
      detected runs (|lambda_hat - lambda| for PLOE, rad for stuck and bias, rad/s for
      drift).
    """
    rng = np.random.default_rng(seed)
    ok = frame[frame.status == "completed"]
    faulty, clean = ok[ok.kind != "none"], ok[ok.kind == "none"]
    hit = flag(faulty.detected) & ~flag(faulty.false_alarm)
    detected = faulty[hit]
    errors = {str(kind): bootstrap_median(group.estimate_error, rng).to_dict()
              for kind, group in detected.groupby("kind")}
    lost = frame[(frame.status == "diverged") & (frame.kind != "none")]
    return {
        "alarmed_before_diverging": wilson(
            int((flag(lost.detected) & ~flag(lost.false_alarm)).sum()), len(lost)).to_dict(),
        "detection_probability": wilson(int(hit.sum()), len(faulty)).to_dict(),
        "false_alarm_rate_fault_free": wilson(*_count(clean.false_alarm)).to_dict(),
        "false_alarm_rate": wilson(*_count(ok.false_alarm)).to_dict(),
        "delay_median": bootstrap_median(detected.delay, rng).to_dict(),
        "isolation_accuracy": wilson(*_count(detected.correct_isolation)).to_dict(),
        "ambiguous_isolation_rate": wilson(*_count(detected.ambiguous_isolation)).to_dict(),
        "kind_accuracy": wilson(*_count(detected.kind_correct)).to_dict(),
        "estimate_error_median": errors,
    }


def _by_size(frame: pd.DataFrame, maneuver: str) -> list[dict]:
    """One row per (kind, actuator, size) of the faulty runs, every status included (the
    rates over the completed ones), with its notes."""
    faulty = frame[frame.kind != "none"]
    out = []
    for (kind, actuator, size), group in faulty.groupby(["kind", "actuator", "size"]):
        ok = group[group.status == "completed"]
        hit = flag(ok.detected) & ~flag(ok.false_alarm)
        detected = ok[hit]
        p = wilson(int(hit.sum()), len(ok))
        iso = wilson(*_count(detected.correct_isolation))
        out.append({"kind": kind, "actuator": int(actuator), "size": float(size),
                    "runs": int(len(group)), "completed": int(len(ok)),
                    "detected": int(hit.sum()),
                    "detection_probability": p.value,
                    "detection_probability_low": p.low, "detection_probability_high": p.high,
                    "delay_median": float(detected.delay.median())
                    if detected.delay.notna().any() else None,
                    "isolation_accuracy": iso.value,
                    "ambiguous_isolation_rate": wilson(
                        *_count(detected.ambiguous_isolation)).value,
                    "kind_accuracy": wilson(*_count(detected.kind_correct)).value,
                    "estimate_error_median": float(detected.estimate_error.median())
                    if detected.estimate_error.notna().any() else None,
                    "estimate_relative_error_max": float(
                        detected.estimate_relative_error.max())
                    if detected.estimate_relative_error.notna().any() else None,
                    "fault_signal_median": float(ok.fault_signal_peak.median())
                    if "fault_signal_peak" in ok and ok.fault_signal_peak.notna().any()
                    else None,
                    "notes": group_notes(group, frame, maneuver)})
    return out


def summarise_campaign(frame: pd.DataFrame, maneuver: str = "none", seed: int = 0) -> dict:
    """Statistics of a campaign's rows (one per run); ``maneuver`` the campaign's (the
    notes read it), ``seed`` that of the bootstrap intervals."""
    ok = frame[frame.status == "completed"]
    faulty = ok[ok.kind != "none"]
    clean = ok[ok.kind == "none"]
    confusion = {}
    detected = faulty[flag(faulty.detected) & ~flag(faulty.false_alarm)]
    for actuator, group in detected.groupby("actuator"):
        counts = group.isolated_actuator.fillna(0).astype(int).value_counts().to_dict()
        confusion[str(int(actuator))] = {str(k): int(v) for k, v in counts.items()}
    kinds = {}  # true kind -> estimated kind -> runs
    for kind, group in detected.groupby("kind"):
        counts = group.estimate_kind.fillna("none").astype(str).value_counts().to_dict()
        kinds[str(kind)] = {str(k): int(v) for k, v in counts.items()}
    delays = detected.delay.dropna()
    two = faulty[faulty.kind2.notna() & (faulty.kind2 != "none")] if "kind2" in faulty \
        else faulty.iloc[:0]
    two_faults = None
    if len(two):
        both = two.correct_isolation.fillna(False).astype(bool)
        found = two.isolated_actuators.fillna("").astype(str).str.count(",") >= 1
        two_faults = {"runs": int(len(two)), "both_isolated_rate": float(both.mean()),
                      "second_found_rate": float(found.mean()),
                      **_second_estimates(two[both], "")}
        if "correct_isolation_ftc" in two and two.correct_isolation_ftc.notna().any():
            tolerated = two[(two.status_ftc == "completed")
                            & flag(two.correct_isolation_ftc)]
            two_faults.update(both_isolated_rate_ftc=_rate(flag(two.correct_isolation_ftc)),
                              **_second_estimates(tolerated, "_ftc"))
    top = headline(frame, seed)
    return {
        "runs": int(len(frame)),
        "completed": int(len(ok)),
        "diverged": int((frame.status == "diverged").sum()),
        "failed": int((frame.status == "failed").sum()),
        "failures": frame[frame.status == "failed"][["run", "message"]].to_dict("records"),
        "fault_free_runs": int(len(clean)),
        "faulty_runs": int(len(faulty)),
        "false_alarm_rate": top["false_alarm_rate"]["value"],
        "false_alarm_rate_fault_free": top["false_alarm_rate_fault_free"]["value"],
        "detection_probability": top["detection_probability"]["value"],
        "delay": {"median": float(delays.median()) if len(delays) else None,
                  "p90": float(delays.quantile(0.9)) if len(delays) else None,
                  "max": float(delays.max()) if len(delays) else None},
        "isolation_accuracy": top["isolation_accuracy"]["value"],
        "ambiguous_isolation_rate": top["ambiguous_isolation_rate"]["value"],
        "kind_accuracy": top["kind_accuracy"]["value"],
        "headline": top,
        "by_size": _by_size(frame, maneuver),
        "isolation_confusion": confusion,
        "kind_confusion": kinds,
        "two_faults": two_faults,
        "survival": survival_summary(frame),
        "roc": roc_curve(frame).to_dict("records"),
    }


def _boundary_layer(config) -> str:
    """The SMOs' boundary layer of eq. (11) in words."""
    words = (f"sigma = {config.sigma:g} for every SMO" if config.sigma is not None
             else f"sigma = rho / {config.layer_gain or LAYER_GAIN:g} 1/s for each SMO")
    sensors = config.sensors
    if sensors is not None and sensors.discrete:
        words += f", or the chatter-free layer of the {sensors.frame_rate:g} Hz frame where wider"
    return words


def conditions(config) -> dict:
    """Under which conditions a campaign ran, for ``summary.json``."""
    sensors = config.sensors
    return {
        "campaign": config.name, "maneuver": config.maneuver, "duration": config.duration,
        "plant": config.plant,
        "sensors": sensors.to_dict() if sensors is not None
        else "ideal continuous measurement (the paper's)",
        "trajectory": ("the model's fixed flight condition" if config.trajectory is None
                       else {**config.trajectory.to_dict(),
                             "mach_offset": list(config.mach_offset),
                             "altitude_offset": list(config.altitude_offset)}),
        "scheme": "scheduled over the envelope grid (TS-fuzzy SMO bank)"
        if config.scheduled else "designed at the model's flight condition",
        "boundary_layer": _boundary_layer(config),
        "fault_tolerant_control": "every faulty run flown with and without it"
        if config.ftc else "none"}


def write_summary(frame: pd.DataFrame, folder: str | Path, config=None, threshold=None,
                  drill_down: bool = True) -> dict:
    """Write ``summary.json``, the PNG figures and ``report.html`` into ``folder``; with the
    campaign's ``config`` both say under which conditions (manoeuvre, sensors) it ran, and
    with its ``threshold`` (read from the folder's store when not given) the report re-flies
    the worst missed detection and the latest detection from their draws."""
    from .report import drilled_down, report_threshold, write_report

    folder = Path(folder)
    threshold = report_threshold(folder, config, threshold)
    # the drill-down runs re-fly and draw on forked processes while this one summarises
    with drilled_down(frame, config, threshold, drill_down) as flown:
        summary = summarise_campaign(frame, config.maneuver if config is not None else "none",
                                     config.seed if config is not None else 0)
        if config is not None:
            summary["conditions"] = conditions(config)
        (folder / "summary.json").write_text(json_text(summary))
        write_report(frame, summary, folder, config, threshold, drill_down=drill_down,
                     flown=flown)
    return summary
