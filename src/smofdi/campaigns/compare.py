"""The SMO against baseline observers on the same flights: ``smofdi compare``.

Every run flies once with all observers in the loop (the SMO detector and its isolation
bank, a Luenberger observer, a steady-state Kalman filter and an unknown-input observer
decoupled from the uncertainty), so each detector sees exactly the same faults, initial
states, uncertainty and plant dispersion. Each detector's threshold is calibrated on the
same fault-free runs to the campaign's false-alarm target.
"""

from __future__ import annotations

import json
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm import tqdm

from ..closed_loop import closed_loop
from ..detection.scheme import build_detectors
from ..models.hsv import HSVModel
from .config import CampaignConfig
from .draws import calibration_flights, draw_run, scenario_for, simulator_for
from .execution import residual_peaks

__all__ = ["compare", "comparison_table"]


def _all_observers(detectors) -> list:
    out = []
    for detector in detectors.values():
        out += detector.observers()
    return out


def compare(config: CampaignConfig, out: str | Path | None = None, *, runs: int | None = None,
            workers: int | None = None, baselines: dict | None = None,
            progress: bool = False) -> pd.DataFrame:
    """Run the campaign's first ``runs`` draws through every detector; one row per
    (run, detector). Writes ``comparison.csv``, ``comparison.json`` and ``report.html`` when
    ``out`` is given. The observers are designed at the model's flight condition: a
    scheduled campaign (``[trajectory] scheduled = true``) is refused, and so is one with
    fault-tolerant control (``ftc = true``)."""
    if config.scheduled:
        raise ValueError("smofdi compare designs every observer at the model's flight "
                         "condition; for a scheduled campaign ([trajectory] scheduled = "
                         "true) run smofdi campaign, or set scheduled = false")
    if config.ftc:
        raise ValueError("smofdi compare compares the detectors; fault-tolerant control "
                         "([campaign] ftc = true) runs in smofdi campaign, or set ftc = false")
    if config.stepped:
        raise ValueError(f"smofdi compare flies the HSV; a [plant] ({config.plant}) runs in "
                         f"smofdi campaign")
    loop = closed_loop(HSVModel.build(config.vehicle, config.aero))
    detectors = build_detectors(loop.linear, config.sigma, baselines, sensors=config.sensors,
                                position_limit=loop.position_limit,
                                layer_gain=config.layer_gain)
    nominal = loop.simulator(observers=_all_observers(detectors))
    # every detector calibrated on the same fault-free flights, drawn like the campaign's
    # own (dispersions, sensors) with other noise seeds
    flights = calibration_flights(config, nominal, workers)
    pool_size = workers or os.cpu_count() or 1
    detectors = {name: detector.calibrate(flights, false_alarm_rate=config.false_alarm_rate,
                                          margin=config.margin)
                 for name, detector in detectors.items()}
    total = min(config.runs, runs) if runs else config.runs

    def one(run: int) -> list[dict]:
        spec = draw_run(config, run)
        scenario = scenario_for(config, spec, estimates=False)  # the rows read no estimate
        result = simulator_for(spec, nominal).run(scenario)
        rows = []
        for name, detector in detectors.items():
            diagnosis = detector.diagnose(result)
            m = diagnosis.metrics(scenario.faults)
            before, after = (residual_peaks(config, spec, result, diagnosis,
                                            detector.settings.arming_time)
                             if result.t.size else (np.nan, np.nan))
            rows.append({**spec, "observer": name, "status": result.status.value,
                         "detected": diagnosis.detected, "delay": m.delay,
                         "false_alarm": m.false_alarm, "missed": m.missed,
                         "correct_isolation": m.correct_isolation,
                         "ambiguous_isolation": m.ambiguous_isolation,
                         "kind_correct": m.kind_correct,
                         "estimate_error": m.estimate_error, "peak_before": before,
                         "peak_after": after})
        return rows

    with ThreadPoolExecutor(max_workers=pool_size) as pool, \
            tqdm(total=total, unit="run", disable=not progress, desc="compare",
                 dynamic_ncols=True) as bar:
        rows = []
        for run_rows in pool.map(one, range(total)):
            rows.extend(run_rows)
            bar.update(1)
        frame = pd.DataFrame(rows)
    if out is not None:
        _write(frame, Path(out), config)
    return frame


def equal_false_alarm(group: pd.DataFrame, rate: float) -> tuple[float, float]:
    """``(threshold scale, detection probability)`` of one detector with its threshold
    rescaled so that a fraction ``rate`` of the fault-free evidence (whole fault-free runs
    and the faulty runs before their onset) exceeds it: every detector compared at the same
    false-alarm rate, whatever its own calibration gave."""
    quiet = group.peak_before.dropna().to_numpy(float)
    faulty = group[group.kind != "none"].peak_after.dropna().to_numpy(float)
    if quiet.size == 0 or faulty.size == 0:
        return np.nan, np.nan
    scale = float(np.quantile(quiet, 1.0 - rate, method="higher"))
    return scale, float(np.mean(faulty > scale))


def comparison_table(frame: pd.DataFrame, equal_rate: float = 0.01) -> pd.DataFrame:
    """Per observer: detection probability, false-alarm rate, delay, isolation, estimation,
    the false-alarm rate in the upper half of the uncertainty amplitude and of the mass
    dispersion (robustness), and the detection probability of every detector rescaled to
    the same false-alarm rate ``equal_rate`` (:func:`equal_false_alarm`)."""
    rows = []
    high_eta = frame.eta_amplitude >= frame.eta_amplitude.median()
    off_mass = (frame.mass_scale - 1.0).abs() >= (frame.mass_scale - 1.0).abs().median()
    for name, group in frame.groupby("observer", sort=False):
        faulty = group[group.kind != "none"]
        hit = faulty.detected & ~faulty.false_alarm

        def rate(series):
            series = series.dropna()
            return float(series.astype(float).mean()) if len(series) else np.nan

        rows.append({
            "observer": name, "runs": len(group),
            "detection_probability": rate(hit),
            "false_alarm_rate": rate(group.false_alarm),
            "false_alarm_rate_high_eta": rate(group.false_alarm[high_eta.loc[group.index]]),
            "false_alarm_rate_mass_dispersed": rate(group.false_alarm[off_mass.loc[group.index]]),
            "delay_median": float(faulty.delay.median()) if faulty.delay.notna().any() else np.nan,
            "isolation_accuracy": rate(faulty.correct_isolation),
            "estimate_error_median": float(faulty.estimate_error.median())
            if faulty.estimate_error.notna().any() else np.nan,
            "equal_false_alarm_rate": equal_rate,
            "detection_probability_at_equal_false_alarm": equal_false_alarm(group,
                                                                            equal_rate)[1],
        })
    return pd.DataFrame(rows)


def _table_html(table: pd.DataFrame) -> str:
    """The robustness table of :func:`comparison_table`, numbers as a person reads them."""
    from ..reporting.html import number, section
    from ..reporting.html import table as html_table

    names = {"observer": "observer", "runs": "runs",
             "detection_probability": "detection probability",
             "false_alarm_rate": "false-alarm rate",
             "false_alarm_rate_high_eta": "false alarms, upper half of η",
             "false_alarm_rate_mass_dispersed": "false alarms, mass further from nominal",
             "delay_median": "median delay [s]",
             "detection_probability_at_equal_false_alarm":
                 "detection at an equal false-alarm rate"}
    rows = []
    for r in table.itertuples():
        rows.append([r.observer, str(r.runs)] + [
            f"{100 * v:.0f} %" if np.isfinite(v) else "– (no run counts)"
            for v in (r.detection_probability, r.false_alarm_rate, r.false_alarm_rate_high_eta,
                      r.false_alarm_rate_mass_dispersed)]
            + [number(r.delay_median, 2) if np.isfinite(r.delay_median) else "– (none detected)",
               f"{100 * r.detection_probability_at_equal_false_alarm:.0f} %"
               if np.isfinite(r.detection_probability_at_equal_false_alarm) else
               "– (no fault-free evidence)"])
    rate = table.equal_false_alarm_rate.iloc[0] if len(table) else 0.01
    return section("robustness", "Robustness and equal false-alarm comparison", html_table(
        list(names.values()), rows, caption=f"The last column rescales each detector's "
        f"threshold so that {100 * rate:g} % of its fault-free evidence exceeds it: the "
        f"detectors compared at the same false-alarm rate, whatever their calibration gave."))


def _write(frame: pd.DataFrame, folder: Path, config: CampaignConfig) -> None:
    from .report import describe, write_comparison

    folder.mkdir(parents=True, exist_ok=True)
    frame.to_csv(folder / "runs.csv", index=False)
    table = comparison_table(frame)
    table.to_csv(folder / "comparison.csv", index=False)
    (folder / "comparison.json").write_text(json.dumps(table.to_dict("records"), indent=2,
                                                       default=float))
    arms = {name: group for name, group in frame.groupby("observer", sort=False)}
    lead = [f"Every run flown once with all {len(arms)} detectors in the loop, so each sees "
            f"the same faults, initial states, uncertainty and plant dispersion; each "
            f"threshold calibrated on the same fault-free runs. Only the SMO bank isolates "
            f"and estimates."] + describe(config, int(frame.run.nunique()))
    write_comparison(arms, folder, "SMO against baseline observers", lead,
                     extra=_table_html(table), seed=config.seed)
