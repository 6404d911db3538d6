"""A campaign's report page, ``report.html``, and the page that sets two or more sets of
runs side by side (two campaigns, or the detectors of ``smofdi compare``).

The page opens with what a reader came for: the campaign in words (faults, sizes,
dispersions, sensors, runs, seed) and its headline figures with 95 % intervals, then the
figures by fault with a note wherever a cell is empty or low (:mod:`.explain`), the
isolation and kind confusion, and figures with captions that say what to see, ending with
the worst missed detection and the latest detection re-flown from their draws.
"""

from __future__ import annotations

import html
import math
from contextlib import contextmanager, nullcontext
from pathlib import Path

import numpy as np
import pandas as pd

from ..reporting.html import MISSING, figure, interval_text, number, page, png, rate_text, section, table
from ..reporting.statistics import Estimate, bootstrap_median, median_difference, rate_difference, wilson
from .store import flag

__all__ = ["describe", "write_report", "write_comparison", "arm_figures", "drilled_down",
           "report_threshold"]


def _list(values, unit: str = "") -> str:
    text = ", ".join(number(v) for v in values)
    return f"{text} {unit}".rstrip()


def _actuators(actuators) -> str:
    actuators = sorted(int(a) for a in actuators)
    if len(actuators) > 2 and actuators == list(range(actuators[0], actuators[-1] + 1)):
        return f"actuators {actuators[0]}–{actuators[-1]}"
    return ("actuator " if len(actuators) == 1 else "actuators ") + \
        ", ".join(map(str, actuators))


def actuator_names(config) -> dict[int, str]:
    """The input names of a campaign's plant by number (empty for the HSV, whose inputs are
    the paper's numbers 1-4)."""
    if config is None or not config.stepped:
        return {}
    try:
        if config.plant.startswith("jsbsim:"):
            from ..models.jsbsim_plant import load_aircraft

            names = load_aircraft(config.plant[len("jsbsim:"):]).input_names
        else:
            from ..models.plant import load_plant

            names = load_plant(config.plant, config.controller).input_names
    except Exception:  # the names are a courtesy: numbers still identify the inputs
        return {}
    return {i + 1: str(n) for i, n in enumerate(names)}


def _label(actuator, names: dict[int, str]) -> str:
    actuator = int(actuator)
    return f"{actuator} ({names[actuator]})" if actuator in names else str(actuator)


#: how each fault kind's size reads, and its unit
SIZE_WORDS = {"stuck": ("stuck at", "rad from trim"), "bias": ("offset by", "rad"),
              "ploe": ("remaining effectiveness λ =", ""),
              "hardover": ("hard-over towards", "(+1/−1: the upper/lower limit)"),
              "drift": ("drifting at", "rad/s")}


def _size_unit(kind: str) -> str:
    return {"ploe": "λ", "hardover": "direction", "drift": "rad/s"}.get(kind, "rad")


def describe(config, runs: int | None = None, threshold=None) -> list[str]:
    """The campaign in sentences: runs and seed, faults and sizes, dispersions, sensors,
    manoeuvre, plant, threshold."""
    values = {"stuck": config.stuck_values, "bias": config.bias_values,
              "ploe": config.ploe_effectiveness, "hardover": config.hardover_directions}
    runs = config.runs if runs is None else runs
    out = [f"{runs} runs{'' if runs == config.runs else f' (of {config.runs} in the file)'}"
           f", seed {config.seed}, {number(config.duration)} s each (integration step "
           f"{number(config.dt)} s)."]
    faults = []
    for kind in config.kinds:
        verb, unit = SIZE_WORDS.get(kind, (kind, ""))
        faults.append(f"{kind} ({verb} {_list(values.get(kind, ()), unit)})")
    onset = (f"onset drawn uniformly in {number(config.onset[0])}–{number(config.onset[1])} s"
             if config.onset_range else f"onset at {_list(config.onset, 's')}")
    second = (f" A second fault on another actuator starts {number(config.second_fault_gap)} s "
              f"after the first; both last to the end." if config.second_fault_gap is not None
              else f" Each acts for {number(config.fault_duration)} s.")
    out.append(f"Faults: {'; '.join(faults)}, on {_actuators(config.actuators)}; {onset}."
               f"{second} {100 * config.fault_free_fraction:.0f} % of the runs are fault-free.")
    out.append(f"Dispersions: initial deviation from trim with standard deviations "
               f"({_list(config.initial_state_std)}) "
               + ("(in each state's units); " if config.stepped else "(rad, rad/s); ")
               + ("" if config.stepped else
                  f"uncertainty amplitude η drawn in [{number(config.eta_amplitude[0])}, "
                  f"{number(config.eta_amplitude[1])}]; plant mass scaled by "
                  f"[{number(config.mass_scale[0])}, {number(config.mass_scale[1])}] (the "
                  f"controller and observers stay nominal).")
               + ("" if config.trajectory is None else
                  f" Trajectory shifted by Mach {number(config.mach_offset[0])} to "
                  f"{number(config.mach_offset[1])} and {number(config.altitude_offset[0])} to "
                  f"{number(config.altitude_offset[1])} m."))
    out.append("Conditions: " + "; ".join(_conditions(config)) + ".")
    calibration = (f"Threshold calibrated on {config.calibration_runs} fault-free runs drawn "
                   f"like these for a false-alarm rate of {100 * config.false_alarm_rate:g} % "
                   f"with margin {number(config.margin)}")
    if threshold is not None:
        calibration += (f": level {number(threshold.level)}, " +
                        ("fixed" if not threshold.adaptive else
                         f"adaptive with command reference {number(threshold.reference)} rad"))
    out.append(calibration + ".")
    return out


def _conditions(config) -> list[str]:
    sensors = config.sensors
    if sensors is None:
        sensing = "ideal continuous measurement (the paper's), noise-free"
    else:
        sensing = sensors.describe()
        if sensors.noise_std and not config.stepped:
            sensing += " (rad/s on the rates, rad on α)"
    plant = ("the HSV of eqs. (1)–(3)" if not config.stepped else
             f"{config.plant} ({config.controller} controller, turbulence severity "
             f"{config.turbulence})")
    where = ("at the model's flight condition" if config.trajectory is None else
             "along a trajectory " + ", ".join(f"{number(t)} s: Mach {number(m)}, "
                                               f"{number(h)} m" for t, m, h in
                                               config.trajectory_points))
    return [sensing, f"manoeuvre {config.maneuver}", f"{plant} {where}",
            "scheme scheduled over the envelope (TS-fuzzy SMO bank)" if config.scheduled
            else "scheme designed at the model's flight condition",
            "each faulty run also flown with fault-tolerant control" if config.ftc
            else "no fault-tolerant control"]


def _decimals(config) -> int:
    """Decimals of a delay: the resolution of the detection time (a frame, or the
    recorded step)."""
    if config is None:
        step = 0.01  # the campaigns' default recorded step
    else:
        step = config.dt if config.sensors is None else 1.0 / config.sensors.frame_rate
    return max(0, math.ceil(-math.log10(step) - 1e-9))


def _estimate(d: dict) -> Estimate:
    return Estimate(**d)


def _rate_row(name, d: dict, meaning: str) -> list[str]:
    e = _estimate(d)
    return [name, rate_text(e), interval_text(e, 100, decimals=0) + (" %" if e.low is not None
                                                                      else ""), meaning]


def _median_row(name, d: dict, unit: str, meaning: str, decimals=None, digits=2) -> list[str]:
    e = _estimate(d)
    value = number(e.value, digits, decimals)
    span = interval_text(e, 1.0, digits, decimals)
    return [name, f"{value} {unit}" if e.value is not None else f"{MISSING} (none detected)",
            f"{span} {unit}" if e.low is not None else MISSING,
            f"{meaning} ({e.total} runs)"]


def _headline_rows(summary: dict, decimals: int) -> list[list[str]]:
    top = summary["headline"]
    rows = [
        _rate_row("detection probability", top["detection_probability"],
                  "completed faulty runs alarmed at or after the fault's onset"),
        _rate_row("false-alarm rate, fault-free runs", top["false_alarm_rate_fault_free"],
                  "fault-free runs with any alarm"),
        _rate_row("false-alarm rate, all runs", top["false_alarm_rate"],
                  "completed runs alarmed before their fault's onset"),
        _median_row("median detection delay", top["delay_median"], "s",
                    "from the onset to the alarm, detected runs", decimals=decimals),
        _rate_row("isolated to the faulty actuator alone", top["isolation_accuracy"],
                  "detected runs; no isolation counts as not isolated"),
        _rate_row("isolated to a set holding it and others", top["ambiguous_isolation_rate"],
                  "detected runs"),
        _rate_row("fault kind recognised", top["kind_accuracy"], "detected runs"),
    ]
    if top["alarmed_before_diverging"]["total"]:
        rows.append(_rate_row("alarmed before diverging", top["alarmed_before_diverging"],
                              "faulty runs that diverged (left out of the rates above)"))
    for kind, d in sorted(top["estimate_error_median"].items()):
        unit = {"ploe": "", "drift": "rad/s"}.get(kind, "rad")
        what = "|λ̂ − λ|" if kind == "ploe" else "|f̂ − f|"
        rows.append(_median_row(f"median estimation error, {kind}", d, unit,
                                f"{what}, detected runs"))
    return rows


def _size_rows(summary: dict, decimals: int, names: dict[int, str]
               ) -> tuple[list[str], list[list[str]]]:
    header = ["fault", "actuator", "size", "runs", "detected", "95 % interval [%]",
              "median delay [s]", "isolated alone", "kind recognised",
              "median estimate error", "why (computed from the runs)"]
    rows = []
    for r in summary["by_size"]:
        p = Estimate(r["detection_probability"], r["detection_probability_low"],
                     r["detection_probability_high"], r["detected"], r["completed"])
        unit = _size_unit(r["kind"])
        error_unit = "" if r["kind"] == "ploe" else (" rad/s" if r["kind"] == "drift"
                                                     else " rad")
        error = r["estimate_error_median"]
        rows.append([
            r["kind"], _label(r["actuator"], names),
            f"λ = {number(r['size'])}" if unit == "λ" else f"{number(r['size'])} {unit}",
            str(r["runs"]), rate_text(p), interval_text(p, 100, decimals=0),
            number(r["delay_median"], decimals=decimals) if r["delay_median"] is not None
            else ("not detected" if r["detected"] == 0 and r["completed"] else MISSING),
            _percent(r["isolation_accuracy"]), _percent(r["kind_accuracy"]),
            f"{number(error, 2)}{error_unit}" if error is not None else MISSING,
            " ".join(r["notes"]) or "–"])
    return header, rows


def _confusion_table(summary: dict, names: dict[int, str]) -> str:
    confusion = summary["isolation_confusion"]
    if not confusion:
        return "<p class='note'>No detected faulty run: nothing to isolate.</p>"
    actuators = sorted({int(a) for a in confusion} | {int(k) for c in confusion.values()
                                                        for k in c if int(k) > 0})
    header = ["faulty actuator"] + [f"isolated {_label(a, names)}" for a in actuators] + [
        "not isolated",
                                                                             "alone"]
    rows = []
    for true in sorted(confusion, key=int):
        counts = confusion[true]
        total = sum(counts.values())
        right = counts.get(true, 0)
        rows.append([_label(true, names)] + [str(counts.get(str(a), 0)) for a in actuators]
                    + [str(counts.get("0", 0)), f"{right}/{total}"])
    return table(header, rows, caption="Detected runs by the actuator the bank isolated "
                 "(the diagonal is right; \"not isolated\": no single actuator).")


def _detection_curves(axis, by: pd.DataFrame, label: str, color=None, marker="o"):
    """P_D against size of one group of by-size rows, with its Wilson band."""
    by = by.sort_values("size")
    line, = axis.plot(by["size"], by.detection_probability, marker=marker, label=label,
                      color=color)
    axis.fill_between(by["size"], by.detection_probability_low.astype(float),
                      by.detection_probability_high.astype(float), alpha=0.15,
                      color=line.get_color(), linewidth=0)


def _setup():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plots import style

    style()
    return plt


def _lowest(by: pd.DataFrame, names: dict[int, str]) -> str:
    worst = by.sort_values(["detection_probability", "completed"],
                           ascending=[True, False]).iloc[0]
    if worst.detection_probability == 1.0:
        return "Every completed run of every size was detected."
    return (f"The lowest point: {worst.kind} on actuator {_label(worst.actuator, names)} at size "
            f"{number(worst['size'])}, {100 * worst.detection_probability:.0f} % of "
            f"{worst.completed} runs.")


def _figures(frame: pd.DataFrame, summary: dict, names: dict[int, str]
             ) -> list[tuple[str, bytes, str]]:
    plt = _setup()
    out = []
    by = pd.DataFrame(summary["by_size"])
    by = by[by.detection_probability.notna()] if len(by) else by
    if len(by):
        kinds = sorted(by.kind.unique())
        fig, axes = plt.subplots(1, len(kinds), figsize=(5.2 * len(kinds), 3.6), squeeze=False)
        for axis, kind in zip(axes[0], kinds, strict=True):
            for actuator, group in by[by.kind == kind].groupby("actuator"):
                _detection_curves(axis, group, f"actuator {_label(actuator, names)}")
            axis.set_xlabel("remaining effectiveness λ" if kind == "ploe"
                            else f"size [{_size_unit(kind)}]")
            axis.set_ylabel("detection probability")
            axis.set_ylim(-0.05, 1.05)
            axis.set_title(kind)
            axis.legend(fontsize=8)
        fig.tight_layout()
        out.append(("detection_probability.png", png(fig),
                    "Detection probability against fault size, one line per actuator, with "
                    "95 % Wilson bands: a wide band means few runs at that size. A curve "
                    "that stays low is a fault this detector cannot see under these "
                    f"conditions (the table above says why). {_lowest(by, names)}"))
    roc = pd.DataFrame(summary["roc"])
    if len(roc) and roc.detection_probability.notna().any():
        fig, axis = plt.subplots(figsize=(5, 4))
        axis.plot(roc.false_alarm_rate, roc.detection_probability, marker=".")
        own = roc.iloc[(roc.scale - 1.0).abs().argmin()]
        axis.plot([own.false_alarm_rate], [own.detection_probability], "o", color="tab:red",
                  label="the campaign's threshold")
        axis.set_xlabel("false-alarm rate")
        axis.set_ylabel("detection probability")
        axis.legend(loc="lower right")
        fig.tight_layout()
        out.append(("roc.png", png(fig),
                    "Receiver operating characteristic: the threshold scaled from 0.1x to "
                    "30x its calibrated value. The red point is the campaign's own threshold "
                    f"(detection {100 * own.detection_probability:.0f} %, false alarms "
                    f"{100 * own.false_alarm_rate:.0f} %); a curve that climbs at a false-alarm "
                    "rate near 0 leaves room to lower the threshold."))
    delays = frame.delay.dropna()
    if len(delays):
        fig, axis = plt.subplots(figsize=(6, 3.4))
        axis.hist(delays, bins=40)
        axis.set_xlabel("detection delay [s]")
        axis.set_ylabel("runs")
        fig.tight_layout()
        out.append(("delays.png", png(fig),
                    f"Detection delays of the {len(delays)} detected runs: median "
                    f"{number(delays.median(), 2)} s, 90 % within "
                    f"{number(delays.quantile(0.9), 2)} s, the latest {number(delays.max(), 2)} s "
                    "(re-flown below). A second mode far from the first is usually one fault "
                    "kind that needs the command to move before it shows."))
    true_kinds = sorted(summary["kind_confusion"])
    if true_kinds:
        found = ["stuck", "bias", "drift", "ploe", "unknown", "none"]
        fig, axis = plt.subplots(figsize=(5.5, 0.6 * len(true_kinds) + 2))
        matrix = np.zeros((len(true_kinds), len(found)))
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
        right = sum(summary["kind_confusion"][k].get(k, 0) for k in true_kinds)
        total = sum(sum(c.values()) for c in summary["kind_confusion"].values())
        out.append(("kind_confusion.png", png(fig),
                    f"True against estimated fault kind of the detected runs: {right} of "
                    f"{total} on the diagonal. \"unknown\": the estimate fits none of the "
                    "models well enough to name it."))
    return out


def _pick(frame: pd.DataFrame) -> list[tuple[str, pd.Series]]:
    """The runs worth a closer look: the missed detection with the largest fault signal
    (the most visible fault the detector did not see) and the latest detection."""
    ok = frame[(frame.status == "completed") & (frame.kind != "none")]
    picked = []
    missed = ok[~flag(ok.detected) & ~flag(ok.false_alarm)]
    if len(missed):
        key = missed.fault_signal_peak.fillna(-1.0) if "fault_signal_peak" in missed \
            else missed["size"]
        picked.append(("worst missed detection", missed.loc[key.idxmax()]))
    hit = ok[flag(ok.detected) & ~flag(ok.false_alarm)]
    if len(hit) and hit.delay.notna().any():
        picked.append(("latest detection", hit.loc[hit.delay.idxmax()]))
    return picked


def _flown(config, threshold, decimals: int, names: dict[int, str], title: str,
           row: pd.Series) -> tuple[str, bytes, str]:
    """One picked run re-flown from its draws and drawn, as Fig. 4 of the paper draws a run:
    ``(file name, PNG, caption)``."""
    import tempfile

    from ..plots import figure_plant_run, figure_run
    from .context import context
    from .draws import draw_run
    from .execution import fly

    run = int(row.run)
    spec = draw_run(config, run)
    _, result, diagnosis, _ = fly(config, threshold, spec)
    stored = row.detection_time if pd.notna(row.detection_time) else None
    again = diagnosis.detection_time
    same = (stored is None and again is None) or (
        stored is not None and again is not None and abs(stored - again) < 1e-9)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "run.png"
        if config.stepped:
            plant = context(config, threshold).loop.model
            figure_plant_run(result, diagnosis, path, title=f"run {run}: {title}",
                             units=getattr(plant, "state_units", None))
        else:
            figure_run(result, diagnosis, path, title=f"run {run}: {title}")
        png = path.read_bytes()
    size = f"λ = {number(row['size'])}" if row.kind == "ploe" else \
        f"{number(row['size'])} {_size_unit(row.kind)}"
    what = (f"alarm at {number(again, decimals=decimals)} s, "
            f"{number(again - row.onset, decimals=decimals)} s after the onset"
            if again is not None else "no alarm")
    signal = (f" Its fault signal |u − u_c| peaked at {number(row.fault_signal_peak, 2)} rad "
              f"and the residual at {number(row.peak_after, 2)} of the threshold."
              if "fault_signal_peak" in row and pd.notna(row.fault_signal_peak) else "")
    check = ("re-flown from its draws with the same alarm as stored" if same else
             f"re-flown from its draws; the stored alarm was {number(stored)} s")
    return (f"run_{run}.png", png,
            f"The {title}: run {run}, {row.kind} on actuator {_label(row.actuator, names)}, "
            f"{size}, from {number(row.onset)} s ({check}); {what}.{signal} "
            "Top: the states (solid) and the detector's estimates (dashed); middle: the "
            "residual against its threshold, the fault window shaded; bottom: the "
            "commanded and applied deflections.")


def report_threshold(folder: str | Path, config=None, threshold=None):
    """The threshold the report re-flies its runs with: ``threshold``, else the one in the
    folder's store (``None``: neither)."""
    if threshold is None and config is not None and (Path(folder) / "campaign.json").exists():
        from ..detection.decision import Threshold
        from .store import CampaignStore

        manifest = CampaignStore(folder).manifest()
        threshold = Threshold(**manifest["threshold"]) if manifest else None
    return threshold


@contextmanager
def drilled_down(frame: pd.DataFrame, config, threshold, drill_down: bool = True):
    """The report's runs re-flown from the store (:func:`_pick`: the worst missed detection
    and the latest detection), as a function that returns their ``(file name, PNG,
    caption)``: none without ``drill_down``, the ``config`` or the ``threshold``.

    Each run is re-flown and drawn on a forked process of its own
    (:func:`smofdi.processes.fork_started`) from the moment the context opens, while the
    caller summarises the campaign and draws the other figures (a run's figure takes about
    0.9 s, most of it matplotlib's text layout and rendering); where forking is not
    possible or safe (:func:`smofdi.processes.can_fork`) or a child dies, when the function
    is called. The figures are the same either way."""
    from ..processes import fork_started

    if not (drill_down and config is not None and threshold is not None):
        yield list
        return
    decimals, names = _decimals(config), actuator_names(config)
    picked = _pick(frame)
    with fork_started(lambda pick: _flown(config, threshold, decimals, names, *pick), picked,
                      processes=len(picked)) as flown:
        yield flown


def _percent(value) -> str:
    return f"{100 * value:.0f} %" if value is not None else MISSING


def _second_estimate(two: dict, suffix: str) -> str:
    """The second fault's estimate of the ``two_faults`` summary (``suffix`` ``_ftc``: of
    the reconfigured runs)."""
    return (f"the second fault's kind is right in {_percent(two[f'second_kind_rate{suffix}'])}"
            f" and its value within 10 % in "
            f"{_percent(two[f'second_within_10pct_rate{suffix}'])} (median error "
            f"{_percent(two[f'second_relative_error_median{suffix}'])})")


def _survival(summary: dict) -> str:
    survival = summary.get("survival")
    if not survival or "survival_rate_ftc" not in survival:
        if survival and survival.get("survival_rate") is not None:
            return (f"<p>{100 * survival['survival_rate']:.0f} % of the {survival['faulty_runs']}"
                    f" faulty runs survive (completed, attitude error under 0.01 rad over the "
                    f"last 5 s) without fault-tolerant control.</p>")
        return ""
    rows = []
    for g in survival["by_kind_actuator"]:
        rows.append([g["kind"], str(g["actuator"]), str(g["runs"]), str(g["feasible_runs"]),
                     *(f"{100 * g[k]:.0f} %" if g[k] is not None else
                       "– (no feasible run)" for k in ("survival_rate", "survival_rate_ftc",
                                                       "survival_rate_feasible_ftc"))])
    after = survival["engaged_after_detection"]
    lead = (f"<p>Survival (completed, attitude error under 0.01 rad over the last 5 s) of "
            f"{survival['faulty_runs']} faulty runs: {100 * survival['survival_rate']:.0f} % "
            f"without fault-tolerant control, {100 * survival['survival_rate_ftc']:.0f} % with "
            f"it; of the {survival['feasible_runs']} whose fault the attainable-moment check "
            f"calls feasible, "
            + (f"{100 * survival['survival_rate_feasible_ftc']:.0f} %"
               if survival["survival_rate_feasible_ftc"] is not None else "–")
            + f" with it. Control engaged {number(after['median'], 2)} s after the alarm "
            f"(median); {survival['worse_with_ftc']} runs survive without it but not with it."
            + (f" Isolated to exactly the faulty actuator(s): "
               f"{_percent(survival['isolation_accuracy'])} without fault-tolerant control, "
               f"{_percent(survival['isolation_accuracy_ftc'])} with it (the reconfigured "
               f"run's diagnosis, over the {survival['isolation_runs']} detected runs both "
               f"complete)." if survival.get("isolation_accuracy_ftc") is not None else "")
            + "</p>")
    return lead + table(["fault", "actuator", "runs", "feasible", "survival",
                         "survival with FTC", "feasible, with FTC"], rows)


def _why_no_runs(frame, config, threshold, drill_down: bool) -> str:
    if not drill_down:
        return "Not re-flown: this report was written without its drill-down."
    if config is None or threshold is None:
        return ("Not re-flown: the campaign's file or its threshold (campaign.json) is not "
                "with these runs.")
    return "No run to re-fly: no faulty run was missed or detected."


def write_report(frame: pd.DataFrame, summary: dict, folder: str | Path, config=None,
                 threshold=None, drill_down: bool = True, flown=None) -> Path:
    """Write ``report.html`` and its PNG figures into ``folder``; ``threshold`` (or the
    one in the folder's store) lets the report re-fly its drill-down runs. ``flown``: the
    function of an open :func:`drilled_down` that gives them (default: one opened here)."""
    folder = Path(folder)
    threshold = report_threshold(folder, config, threshold)
    decimals = _decimals(config)
    names = actuator_names(config)
    with (nullcontext(flown) if flown is not None else
          drilled_down(frame, config, threshold, drill_down)) as flown:
        figures = _figures(frame, summary, names)
        runs = flown()
    for name, image, _ in figures + runs:
        (folder / name).write_bytes(image)
    words = describe(config, len(frame), threshold) if config is not None else [
        f"{len(frame)} runs (the campaign file was not given: conditions unknown)."]
    status = (f"{summary['completed']} completed, {summary['diverged']} diverged, "
              f"{summary['failed']} failed.")
    head = ("".join(f"<p>{html.escape(s)}</p>" for s in words) + f"<p>{status}</p>"
            + table(["figure", "value", "95 % interval", "what it counts"],
                    _headline_rows(summary, decimals), align="lrrl")
            + "<p class='note'>Intervals: Wilson score for rates, percentile bootstrap "
              "(2000 resamples) for medians. Links: <a href='#by-fault'>by fault</a>, "
              "<a href='#isolation'>isolation</a>, <a href='#figures'>figures</a>, "
              "<a href='#runs'>runs re-flown</a>.</p>")
    header, rows = _size_rows(summary, decimals, names)
    body = [section("headline", "The campaign and its headline figures", head),
            section("by-fault", "By fault kind, actuator and size",
                    table(header, rows, align="lrrrrrrrrrl",
                          caption="Rates over the completed runs of each group; \"–\" where "
                                  "no run counts (the last column says why).")),
            section("isolation", "Isolation", _confusion_table(summary, names))]
    if summary.get("two_faults"):
        two = summary["two_faults"]
        text = (f"{two['runs']} runs with a second fault: both isolated in "
                f"{_percent(two['both_isolated_rate'])}, the second found in "
                f"{_percent(two['second_found_rate'])}.")
        if two.get("second_kind_rate") is not None:
            text += f" Where both are isolated, {_second_estimate(two, '')}."
        if two.get("second_kind_rate_ftc") is not None:
            text += (f" With fault-tolerant control, both are isolated in "
                     f"{_percent(two['both_isolated_rate_ftc'])} and "
                     f"{_second_estimate(two, '_ftc')}.")
        body.append(section("two-faults", "Two faults at once", f"<p>{text}</p>"))
    survival = _survival(summary)
    if survival:
        body.append(section("survival", "Survival", survival))
    if summary["failures"]:
        body.append(section("failures", "Failed runs", table(
            ["run", "reason"], [[str(f["run"]), f["message"]] for f in summary["failures"]])))
    body.append(section("figures", "Figures", "".join(figure(png, caption)
                                                      for _, png, caption in figures)))
    body.append(section("runs", "Runs re-flown from the store",
                        "".join(figure(png, caption) for _, png, caption in runs) if runs else
                        f"<p class='note'>{_why_no_runs(frame, config, threshold, drill_down)}"
                        f"</p>"))
    name = config.name if config is not None else "campaign"
    path = folder / "report.html"
    path.write_text(page(f"Campaign {name!r}", "".join(body)))
    return path


# --------------------------------------------------------------------------- comparison


def _arm_figures(frame: pd.DataFrame, rng) -> dict:
    """The headline figures of one set of runs (any frame of run rows)."""
    ok = frame[frame.status == "completed"]
    faulty, clean = ok[ok.kind != "none"], ok[ok.kind == "none"]
    hit = flag(faulty.detected) & ~flag(faulty.false_alarm)
    detected = faulty[hit]

    def rate(rows, column):
        if column not in rows or (len(rows) and not rows[column].notna().any()):
            return None  # these runs do not give it (a detector that only detects)
        return wilson(int(flag(rows[column]).sum()), len(rows))

    return {"detection probability": wilson(int(hit.sum()), len(faulty)),
            "false-alarm rate, fault-free runs": rate(clean, "false_alarm"),
            "false-alarm rate, all runs": rate(ok, "false_alarm"),
            "median detection delay [s]": bootstrap_median(detected.delay, rng),
            "isolated to the faulty actuator alone": rate(detected, "correct_isolation"),
            "fault kind recognised": rate(detected, "kind_correct"),
            "_delays": detected.delay.to_numpy(float)}


def arm_figures(arms: dict[str, pd.DataFrame], seed: int = 0) -> dict[str, dict]:
    """The headline figures of each set of runs, by label."""
    rng = np.random.default_rng(seed)
    return {label: _arm_figures(frame, rng) for label, frame in arms.items()}


def _difference(d: Estimate) -> str:
    """A difference of two rates in percentage points with its interval."""
    if d.value is None:
        return f"{MISSING} (a side has no run)"
    return f"{_signed(100 * d.value)} points [{interval_text(d, 100, decimals=0)}]"


def _signed(value: float) -> str:
    text = f"{value:+.0f}"
    return "0" if text in ("+0", "-0") else text.replace("-", "−")


def _cell(e: Estimate | None, rate: bool, decimals: int) -> str:
    if e is None:
        return f"{MISSING} (not given by these runs)"
    if e.value is None:
        return f"{MISSING} (no run counts)"
    if rate:
        return f"{rate_text(e)} [{interval_text(e, 100, decimals=0)}]"
    return f"{number(e.value, decimals=decimals)} [{interval_text(e, 1, decimals=decimals)}]"


def _by_size_frame(frame: pd.DataFrame) -> pd.DataFrame:
    ok = frame[(frame.status == "completed") & (frame.kind != "none")]
    rows = []
    for (kind, actuator, size), g in ok.groupby(["kind", "actuator", "size"]):
        hit = flag(g.detected) & ~flag(g.false_alarm)
        p = wilson(int(hit.sum()), len(g))
        rows.append({"kind": kind, "actuator": int(actuator), "size": float(size),
                     "completed": len(g), "estimate": p, "detection_probability": p.value,
                     "detection_probability_low": p.low, "detection_probability_high": p.high})
    return pd.DataFrame(rows)


def write_comparison(arms: dict[str, pd.DataFrame], folder: str | Path, title: str,
                     lead: list[str], extra: str = "", decimals: int = 2, seed: int = 0
                     ) -> Path:
    """``report.html``: two or more sets of runs (two campaigns, or the detectors of
    one) side by side: their headline figures with intervals, each set's difference from
    the first (Newcombe's interval for rates, a bootstrap one for the median delay), the
    detection probability by fault with differences, and overlaid detection curves."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    labels = list(arms)
    if len(labels) < 2:
        raise ValueError(f"a comparison needs two or more sets of runs, got {labels}")
    rng = np.random.default_rng(seed)
    figures = arm_figures(arms, seed)
    reference, others = labels[0], labels[1:]
    header = ["figure"] + labels + [f"{label} − {reference}" for label in others]
    rows = []
    for name in [k for k in figures[reference] if not k.startswith("_")]:
        rate = not name.startswith("median")
        row = [name] + [_cell(figures[label][name], rate, decimals) for label in labels]
        for label in others:
            a, b = figures[reference][name], figures[label][name]
            if a is None or b is None:
                row.append(f"{MISSING} (a side does not give it)")
            elif rate:
                row.append(_difference(rate_difference(a, b)))
            else:
                d = median_difference(figures[reference]["_delays"],
                                      figures[label]["_delays"], rng)
                row.append(f"{MISSING} (a side detected nothing)" if d.value is None else
                           f"{number(d.value, decimals=decimals)} s "
                           f"[{interval_text(d, 1, decimals=decimals)}]")
        rows.append(row)
    by = {label: _by_size_frame(frame) for label, frame in arms.items()}
    keys = sorted({(r.kind, r.actuator, r.size) for b in by.values() if len(b)
                   for r in b.itertuples()})
    size_rows = []
    for kind, actuator, size in keys:
        estimates = {}
        for label in labels:
            b = by[label]
            match = b[(b.kind == kind) & (b.actuator == actuator) & (b["size"] == size)] \
                if len(b) else b
            estimates[label] = match.estimate.iloc[0] if len(match) else wilson(0, 0)
        cells = [rate_text(estimates[label]) for label in labels]
        cells += [_difference(rate_difference(estimates[reference], estimates[label]))
                  for label in others]
        size_rows.append([kind, str(actuator), number(size), *cells])
    plt = _setup()
    kinds = sorted({k for k, _, _ in keys})
    actuators = sorted({a for _, a, _ in keys})
    images = ""
    if kinds:
        fig, axes = plt.subplots(len(kinds), len(actuators), squeeze=False,
                                 figsize=(3.3 * len(actuators), 2.9 * len(kinds)))
        for i, kind in enumerate(kinds):
            for j, actuator in enumerate(actuators):
                axis = axes[i, j]
                for k, label in enumerate(labels):
                    b = by[label]
                    if len(b):
                        g = b[(b.kind == kind) & (b.actuator == actuator)]
                        if len(g):
                            _detection_curves(axis, g, label, color=f"C{k}",
                                              marker="os^vD"[k % 5])
                axis.set_ylim(-0.05, 1.05)
                axis.set_title(f"{kind}, actuator {actuator}", fontsize=9)
                if j == 0:
                    axis.set_ylabel("detection probability")
                if i == len(kinds) - 1:
                    axis.set_xlabel("λ" if kind == "ploe" else f"size [{_size_unit(kind)}]")
        handles, names = next(((h, n) for h, n in (a.get_legend_handles_labels()
                                                    for a in axes.ravel()) if h), ([], []))
        if handles:
            fig.legend(handles, names, loc="upper right", fontsize=8)
        fig.tight_layout()
        image = png(fig)
        (folder / "comparison_detection.png").write_bytes(image)
        images = figure(image, "Detection probability against fault size, one panel per kind "
                        "and actuator, one colour per set of runs, with 95 % Wilson bands. "
                        "Where the bands do not overlap the difference is more than chance.")
    body = [section("headline", "Side by side",
                    "".join(f"<p>{html.escape(s)}</p>" for s in lead)
                    + table(header, rows, align="l" + "r" * (len(header) - 1),
                            caption="Value [95 % interval]: Wilson for rates, a bootstrap "
                                    f"for the median delay; each difference against "
                                    f"{reference} with Newcombe's hybrid score interval for "
                                    "rates and a bootstrap interval for the median delay. "
                                    "Both treat the sets as independent samples: for "
                                    "detectors flown on the same runs they are "
                                    "conservative.")),
            section("by-fault", "Detection probability by fault",
                    table(["fault", "actuator", "size"] + header[1:], size_rows,
                          align="lrr" + "r" * (len(header) - 1))),
            section("figures", "Figures", images or "<p class='note'>No faulty runs.</p>")]
    if extra:
        body.append(extra)
    path = folder / "report.html"
    path.write_text(page(title, "".join(body)))
    return path
