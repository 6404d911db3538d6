"""Campaign statistics and figures: ``summary.json`` and ``report.html``.

Detection probability against fault size per actuator and kind, ROC curves (detection
against false-alarm rate as the threshold is scaled), delay distributions, the isolation
confusion matrix and the estimation error.
"""

from __future__ import annotations

import base64
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd

from ..datafiles import json_text

__all__ = ["summarise_campaign", "write_summary", "roc_curve"]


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


def _flag(series) -> pd.Series:
    return series.fillna(False).astype(bool)


def survival_summary(frame: pd.DataFrame) -> dict | None:
    """Survival (a run that completes with its attitude error under 0.01 rad over its last
    5 s, :func:`smofdi.ftc.survived`) of the faulty runs, without fault-tolerant control and,
    in a campaign with ``ftc = true``, with it: over all of them and over those whose true
    fault the attainable-moment check calls feasible; with the engagement's delay after
    the alarm and the runs that survive without FTC but not with it."""
    if "survived" not in frame:
        return None
    flown = frame[(frame.status != "failed") & (frame.kind != "none")]
    out: dict = {"faulty_runs": int(len(flown)), "survival_rate": _rate(_flag(flown.survived))}
    if "survived_ftc" not in frame or not len(flown):
        return out
    feasible = flown[_flag(flown.feasible_true)]
    engaged = flown[_flag(flown.ftc_engaged)]
    after = engaged.ftc_after_detection.dropna()
    groups = []
    for (kind, actuator), group in flown.groupby(["kind", "actuator"]):
        ok = group[_flag(group.feasible_true)]
        groups.append({"kind": kind, "actuator": int(actuator), "runs": int(len(group)),
                       "feasible_runs": int(len(ok)),
                       "survival_rate": _rate(_flag(group.survived)),
                       "survival_rate_ftc": _rate(_flag(group.survived_ftc)),
                       "survival_rate_feasible_ftc": _rate(_flag(ok.survived_ftc))})
    out.update({
        "survival_rate_ftc": _rate(_flag(flown.survived_ftc)),
        "feasible_runs": int(len(feasible)),
        "survival_rate_feasible": _rate(_flag(feasible.survived)),
        "survival_rate_feasible_ftc": _rate(_flag(feasible.survived_ftc)),
        "engaged_rate": _rate(_flag(flown.ftc_engaged)),
        "refused_infeasible": int((flown.ftc_reason == "infeasible").sum()),
        "engaged_after_detection": {"median": float(after.median()) if len(after) else None,
                                    "max": float(after.max()) if len(after) else None},
        "worse_with_ftc": int((_flag(flown.survived) & ~_flag(flown.survived_ftc)).sum()),
        "by_kind_actuator": groups,
    })
    return out


def summarise_campaign(frame: pd.DataFrame) -> dict:
    """Statistics of a campaign's rows (one per run)."""
    ok = frame[frame.status == "completed"]
    faulty = ok[ok.kind != "none"]
    clean = ok[ok.kind == "none"]
    by_size = []
    for (kind, actuator, size), group in faulty.groupby(["kind", "actuator", "size"]):
        by_size.append({"kind": kind, "actuator": int(actuator), "size": float(size),
                        "runs": int(len(group)),
                        "detection_probability": _rate(group.detected & ~group.false_alarm),
                        "delay_median": float(group.delay.median()) if group.delay.notna().any()
                        else None,
                        "isolation_accuracy": _rate(group.correct_isolation),
                        "ambiguous_isolation_rate": _rate(group.ambiguous_isolation),
                        "kind_accuracy": _rate(group.kind_correct),
                        "estimate_error_median": float(group.estimate_error.median())
                        if group.estimate_error.notna().any() else None,
                        "estimate_relative_error_max": float(
                            group.estimate_relative_error.max())
                        if group.estimate_relative_error.notna().any() else None})
    confusion = {}
    detected = faulty[faulty.detected & ~faulty.false_alarm]
    for actuator, group in detected.groupby("actuator"):
        counts = group.isolated_actuator.fillna(0).astype(int).value_counts().to_dict()
        confusion[str(int(actuator))] = {str(k): int(v) for k, v in counts.items()}
    kinds = {}  # true kind -> estimated kind -> runs
    for kind, group in detected.groupby("kind"):
        counts = group.estimate_kind.fillna("none").astype(str).value_counts().to_dict()
        kinds[str(kind)] = {str(k): int(v) for k, v in counts.items()}
    delays = faulty.delay.dropna()
    two = faulty[faulty.kind2.notna() & (faulty.kind2 != "none")] if "kind2" in faulty \
        else faulty.iloc[:0]
    two_faults = None
    if len(two):
        both = two.correct_isolation.fillna(False).astype(bool)
        found = two.isolated_actuators.fillna("").astype(str).str.count(",") >= 1
        two_faults = {"runs": int(len(two)), "both_isolated_rate": float(both.mean()),
                      "second_found_rate": float(found.mean())}
    return {
        "runs": int(len(frame)),
        "completed": int(len(ok)),
        "diverged": int((frame.status == "diverged").sum()),
        "failed": int((frame.status == "failed").sum()),
        "failures": frame[frame.status == "failed"][["run", "message"]].to_dict("records"),
        "fault_free_runs": int(len(clean)),
        "false_alarm_rate": _rate(ok.false_alarm),
        "false_alarm_rate_fault_free": _rate(clean.false_alarm),
        "detection_probability": _rate(faulty.detected & ~faulty.false_alarm),
        "delay": {"median": float(delays.median()) if len(delays) else None,
                  "p90": float(delays.quantile(0.9)) if len(delays) else None,
                  "max": float(delays.max()) if len(delays) else None},
        "isolation_accuracy": _rate(detected.correct_isolation),
        "ambiguous_isolation_rate": _rate(detected.ambiguous_isolation),
        "kind_accuracy": _rate(detected.kind_correct),
        "by_size": by_size,
        "isolation_confusion": confusion,
        "kind_confusion": kinds,
        "two_faults": two_faults,
        "survival": survival_summary(frame),
        "roc": roc_curve(frame).to_dict("records"),
    }


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def _figures(frame: pd.DataFrame, summary: dict) -> dict[str, bytes]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plots import style

    style()
    out = {}
    by = pd.DataFrame(summary["by_size"])
    kinds = sorted(by.kind.unique()) if len(by) else []
    fig, axes = plt.subplots(1, max(len(kinds), 1), figsize=(5 * max(len(kinds), 1), 3.6),
                             squeeze=False)
    for axis, kind in zip(axes[0], kinds, strict=False):
        for actuator, group in by[by.kind == kind].groupby("actuator"):
            axis.plot(group["size"], group.detection_probability, marker="o",
                      label=f"actuator {actuator}")
        axis.set_xlabel("remaining effectiveness lambda" if kind == "ploe" else "size [rad]")
        axis.set_ylabel("detection probability")
        axis.set_ylim(-0.05, 1.05)
        axis.set_title(kind)
        axis.legend()
    fig.tight_layout()
    out["detection_probability.png"] = _png(fig)
    roc = pd.DataFrame(summary["roc"])
    fig, axis = plt.subplots(figsize=(5, 4))
    axis.plot(roc.false_alarm_rate, roc.detection_probability, marker=".")
    axis.set_xlabel("false-alarm rate")
    axis.set_ylabel("detection probability")
    axis.set_title("ROC (threshold scaled 0.1x to 30x)")
    fig.tight_layout()
    out["roc.png"] = _png(fig)
    fig, axis = plt.subplots(figsize=(6, 3.6))
    delays = frame.delay.dropna()
    if len(delays):
        axis.hist(delays, bins=40)
    axis.set_xlabel("detection delay [s]")
    axis.set_ylabel("runs")
    fig.tight_layout()
    out["delays.png"] = _png(fig)
    fig, axis = plt.subplots(figsize=(4.5, 4))
    matrix = np.zeros((4, 5))
    for true, counts in summary["isolation_confusion"].items():
        for isolated, count in counts.items():
            matrix[int(true) - 1, int(isolated)] = count
    axis.imshow(matrix, cmap="Blues")
    for i in range(4):
        for j in range(5):
            axis.text(j, i, int(matrix[i, j]), ha="center", va="center")
    axis.set_xticks(range(5), ["none", "1", "2", "3", "4"])
    axis.set_yticks(range(4), ["1", "2", "3", "4"])
    axis.set_xlabel("isolated actuator")
    axis.set_ylabel("faulty actuator")
    fig.tight_layout()
    out["isolation_confusion.png"] = _png(fig)
    true_kinds = sorted(summary["kind_confusion"])
    found = ["stuck", "bias", "drift", "ploe", "unknown", "none"]
    fig, axis = plt.subplots(figsize=(5.5, 0.6 * max(len(true_kinds), 1) + 2))
    matrix = np.zeros((max(len(true_kinds), 1), len(found)))
    for i, true in enumerate(true_kinds):
        for kind, count in summary["kind_confusion"][true].items():
            matrix[i, found.index(kind) if kind in found else found.index("unknown")] += count
    axis.imshow(matrix, cmap="Blues", aspect="auto")
    for i in range(matrix.shape[0]):
        for j in range(len(found)):
            dark = matrix[i, j] > 0.5 * max(float(matrix.max()), 1.0)
            axis.text(j, i, int(matrix[i, j]), ha="center", va="center",
                      color="white" if dark else "black")
    axis.set_xticks(range(len(found)), found)
    axis.set_yticks(range(len(true_kinds)), true_kinds)
    axis.set_xlabel("estimated kind (none: not isolated)")
    axis.set_ylabel("true kind")
    fig.tight_layout()
    out["kind_confusion.png"] = _png(fig)
    return out


def _survival_html(survival: dict | None) -> str:
    """The report's survival section (faulty runs; with FTC where the campaign has it)."""
    if not survival:
        return ""
    head = {k: v for k, v in survival.items() if k != "by_kind_actuator"}
    table = (pd.DataFrame(survival["by_kind_actuator"]).to_html(index=False, float_format="%.3g")
             if survival.get("by_kind_actuator") else "")
    return ("<h2>Survival (completed, attitude error under 0.01 rad over the last 5 s)</h2>"
            f"<pre>{json_text(head)}</pre>{table}")


def write_summary(frame: pd.DataFrame, folder: str | Path, config=None) -> dict:
    """Write ``summary.json``, the PNG figures and ``report.html`` into ``folder``; with the
    campaign's ``config`` both say under which conditions (manoeuvre, sensors) it ran."""
    folder = Path(folder)
    summary = summarise_campaign(frame)
    if config is not None:
        sensors = config.sensors
        summary["conditions"] = {
            "campaign": config.name, "maneuver": config.maneuver, "duration": config.duration,
            "sensors": sensors.to_dict() if sensors is not None
            else "ideal continuous measurement (the paper's)",
            "trajectory": ("the model's fixed flight condition" if config.trajectory is None
                           else {**config.trajectory.to_dict(),
                                 "mach_offset": list(config.mach_offset),
                                 "altitude_offset": list(config.altitude_offset)}),
            "scheme": "scheduled over the envelope grid (TS-fuzzy SMO bank)"
            if config.scheduled else "designed at the model's flight condition",
            "fault_tolerant_control": "every faulty run flown with and without it"
            if config.ftc else "none"}
    (folder / "summary.json").write_text(json_text(summary))
    figures = _figures(frame, summary)
    for name, data in figures.items():
        (folder / name).write_bytes(data)
    images = "".join(f"<h3>{name[:-4].replace('_', ' ')}</h3><img src='data:image/png;base64,"
                     f"{base64.b64encode(data).decode()}'>" for name, data in figures.items())
    table = pd.DataFrame(summary["by_size"]).to_html(index=False, float_format="%.3g")
    head = {k: summary[k] for k in ("runs", "completed", "diverged", "failed",
                                    "false_alarm_rate", "detection_probability",
                                    "isolation_accuracy", "ambiguous_isolation_rate",
                                    "kind_accuracy")}
    html = ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>campaign</title>"
            "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
            "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}"
            "img{max-width:100%}</style></head><body><h1>Campaign summary</h1>"
            + (f"<pre>{json.dumps(summary['conditions'], indent=2)}</pre>"
               if "conditions" in summary else "")
            + f"<pre>{json_text(head)}</pre>"
            + _survival_html(summary["survival"])
            + f"<h2>By fault kind, actuator and size</h2>{table}{images}</body></html>")
    (folder / "report.html").write_text(html)
    return summary
