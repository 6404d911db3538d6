"""Why a campaign figure is empty, zero or low: rules over the runs' own signals.

Each group of runs (one fault kind, actuator and size) gets notes computed from what its
runs stored: their status, the fault signal ``|u - u_c|`` and the command's deviation from
the operating point over the fault (:func:`smofdi.campaigns.execution.fault_signals`), the
residual's peak in units of the threshold, the isolation's candidate sets, the estimated
kind and the fraction of the fault window without sliding motion. Nothing is typed per
case: the same rules explain any campaign.
"""

from __future__ import annotations

import pandas as pd

from ..reporting.html import number
from .store import flag

__all__ = ["group_notes", "least_visible_detected"]


def least_visible_detected(frame: pd.DataFrame, actuator: int | None = None) -> float | None:
    """The smallest fault signal (rad) among the campaign's detected faulty runs (on
    ``actuator`` when given): the campaign's own evidence of what its detector sees."""
    if "fault_signal_peak" not in frame:
        return None
    frame = frame[["status", "kind", "actuator", "detected", "false_alarm", "fault_signal_peak"]]
    ok = frame[(frame.status == "completed") & (frame.kind != "none")]
    if actuator is not None:
        ok = ok[ok.actuator == actuator]
    seen = ok[flag(ok.detected) & ~flag(ok.false_alarm)].fault_signal_peak.dropna()
    seen = seen[seen > 0]
    return float(seen.min()) if len(seen) else None


def _counts(series: pd.Series) -> str:
    counts = series.value_counts()
    return ", ".join(f"{name} ({count})" for name, count in counts.items())


def _missed_note(kind: str, actuator: int, missed: pd.DataFrame, total: int,
                 frame: pd.DataFrame, maneuver: str) -> list[str]:
    head = f"{len(missed)} of {total} missed."
    signal = missed.fault_signal_peak.dropna() if "fault_signal_peak" in missed else None
    residual = missed.peak_after.dropna()
    peak = (f" The residual peaked at {number(residual.median(), 2)} of the threshold."
            if len(residual) else "")
    if signal is None or not len(signal):
        return [head + peak]
    s = float(signal.median())
    visible, where = least_visible_detected(frame, actuator), f"on actuator {actuator}"
    if visible is None:
        visible, where = least_visible_detected(frame), "on any actuator"
    small = visible is not None and s < visible
    if kind == "ploe":
        excursion = float(missed.command_excursion.dropna().median())
        text = (f" The command stayed within {number(excursion, 2)} rad of trim, so the "
                f"PLOE's fault signal |u − u_c| reached {number(s, 2)} rad (median)")
    else:
        text = f" The fault signal |u − u_c| reached {number(s, 2)} rad (median)"
    if visible is not None:
        text += (f", below the {number(visible, 2)} rad of the least visible fault detected "
                 f"{where}" if small else
                 f", as large as faults detected {where} (from {number(visible, 2)} rad)")
    notes = [head + text + "." + peak]
    if small and kind == "ploe" and maneuver == "none":
        notes.append("Without excitation a PLOE on a surface held near trim makes no fault "
                     "signal: fly a manoeuvre (maneuver = \"doublet\").")
    elif not small and visible is not None:
        notes.append(f"The fault signal is there but the residual stays low: the detector "
                     f"is weakly sensitive to actuator {actuator}'s direction.")
    return notes


def _diagnosis_notes(detected: pd.DataFrame, kind: str, actuator: int) -> list[str]:
    notes = []
    n = len(detected)
    candidates = detected.candidates.fillna("").astype(str)
    none = candidates == ""
    if none.any():
        notes.append(f"The bank singled out no actuator in {int(none.sum())} of {n} detected "
                     f"runs.")
    ambiguous = flag(detected.ambiguous_isolation)
    if ambiguous.any():
        notes.append(f"{int(ambiguous.sum())} of {n} isolated to a set holding actuator "
                     f"{actuator} and others: {_counts(candidates[ambiguous])}.")
    wrong = ~none & ~ambiguous & ~flag(detected.correct_isolation)
    if wrong.any():
        notes.append(f"{int(wrong.sum())} of {n} isolated to another actuator: "
                     f"{_counts(candidates[wrong])}.")
    estimated = detected.estimate_kind.fillna("none").astype(str)
    off = (estimated != kind) & ~((kind == "hardover") & (estimated == "stuck"))
    if off.any():
        notes.append(f"Kind estimated otherwise in {int(off.sum())} of {n}: "
                     f"{_counts(estimated[off])}.")
    no_estimate = detected.estimate_error.isna() & ~none
    if no_estimate.any():
        notes.append(f"No estimate of the fault's size in {int(no_estimate.sum())} of {n} "
                     f"isolated runs.")
    lost = detected.sliding_lost_fraction.dropna() if "sliding_lost_fraction" in detected \
        else pd.Series(dtype=float)
    if len(lost) and float(lost.median()) >= 0.1:
        notes.append(f"Sliding lost over {100 * float(lost.median()):.0f} % of the fault window "
                     f"(median): those samples are left out of the estimate.")
    return notes


def group_notes(group: pd.DataFrame, frame: pd.DataFrame, maneuver: str = "none"
                ) -> list[str]:
    """The notes of one group of faulty runs (one kind, actuator and size) of the campaign
    ``frame`` flown with ``maneuver``."""
    kind, actuator = str(group.kind.iloc[0]), int(group.actuator.iloc[0])
    notes = []
    for status in ("failed", "diverged"):
        bad = group[group.status == status]
        if len(bad):
            reason = str(bad.message.dropna().iloc[0]) if bad.message.notna().any() else ""
            alarmed = int((flag(bad.detected) & ~flag(bad.false_alarm)).sum())
            before = (f", {alarmed} of them alarmed before diverging" if status == "diverged" and alarmed
                      else "")
            notes.append(f"{len(bad)} of {len(group)} runs {status}"
                         + (f" ({reason[:160]})" if reason else "") + before
                         + "; left out of the rates.")
    ok = group[group.status == "completed"]
    if not len(ok):
        return notes or ["No completed run."]
    early = flag(ok.false_alarm)
    if early.any():
        notes.append(f"{int(early.sum())} of {len(ok)} alarmed before the onset (false "
                     f"alarms, not detections).")
    hit = flag(ok.detected) & ~early
    missed = ok[~hit & ~early]
    if len(missed):
        notes += _missed_note(kind, actuator, missed, len(ok), frame, maneuver)
    if hit.any():
        notes += _diagnosis_notes(ok[hit], kind, actuator)
    return notes
