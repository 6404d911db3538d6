"""Benchmark: what the boundary layer of eq. (11) costs and buys in the ``paper`` campaign
(continuous-time observers, ideal sensors). Each SMO's layer is ``sigma = rho / layer_gain``
(``[detector] layer_gain``, default 500 1/s); the layer's mode ``-layer_gain`` sets the
observers' RK4 step (2 / |mode|, :func:`smofdi.observers.step_limit`, at most the campaign's
``dt``), so a smaller gain runs the campaign faster and detects later, with a larger lag of
the reconstruction.

For each gain: the cost per run on 2 local workers from campaigns of ``--runs`` and
``4 --runs`` runs (alternating the gains round by round: the VM is noisy; medians), the
projected 10,000-run campaign as in ``benchmarks/campaign.py``, and the figures of one
campaign of ``--accuracy-runs`` runs: detection probability, false alarms, delay, isolation,
kind and estimate errors.

    python benchmarks/layer_gain.py [--gains 500,250,200] [--runs 120] [--rounds 3]
                                    [--accuracy-runs 1000]

Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from dataclasses import replace

from campaign import cost_round, timed_campaign  # benchmarks/campaign.py
from smofdi.campaigns import load_campaign, run_campaign, summarise_campaign
from smofdi.campaigns.context import context, prepare
from smofdi.detection.scheme import LAYER_GAIN


def figures(frame, maneuver: str) -> dict:
    summary = summarise_campaign(frame, maneuver)
    errors = summary["headline"]["estimate_error_median"]
    return {"runs": summary["runs"], "completed": summary["completed"],
            "detection_probability": summary["detection_probability"],
            "false_alarm_rate": summary["false_alarm_rate"],
            "delay_median_s": summary["delay"]["median"], "delay_p90_s": summary["delay"]["p90"],
            "isolation_accuracy": summary["isolation_accuracy"],
            "kind_accuracy": summary["kind_accuracy"],
            "estimate_error_median": {kind: e["value"] for kind, e in errors.items()}}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--gains", default=f"{LAYER_GAIN:g},250,200",
                        help="layer gains [1/s], comma-separated; the first is the reference")
    parser.add_argument("--runs", type=int, default=120)  # and 4x as many
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--accuracy-runs", type=int, default=1000)
    args = parser.parse_args()
    gains = [float(g) for g in args.gains.split(",")]
    base = load_campaign("paper")
    configs, results = {}, {}
    for gain in gains:  # the default gain as the shipped file has it (its own digest)
        config = replace(base, runs=10_000, layer_gain=None if gain == LAYER_GAIN else gain)
        start = time.perf_counter()
        prepare(config)  # observers designed, threshold calibrated: paid once per campaign
        prepare_s = time.perf_counter() - start
        shared = context(config)
        designs = shared.scheme.observers()
        configs[gain] = config
        results[gain] = {"prepare_s": prepare_s,  # the grid's step: at most dt
                         "observer_step_s": min(config.dt, shared.simulator.max_step),
                         "sigma_over_rho": [d.sigma / d.rho for d in designs],
                         "fits": []}
        timed_campaign(config, config.chunk_size, workers=2)  # warm: the workers' first runs
    for _ in range(args.rounds):
        for gain in gains:
            _, fixed, per_run = cost_round(configs[gain], args.runs, 2)
            results[gain]["fits"].append((fixed, per_run))
    reference = None
    out = {"campaign": "paper", "runs_measured": args.runs, "rounds": args.rounds,
           "cpu_count": os.cpu_count(), "gains": {}}
    for gain in gains:
        entry = results[gain]
        fits = entry.pop("fits")
        entry["fixed_2_local_s"] = statistics.median(f[0] for f in fits)
        entry["per_run_2_local_s"] = statistics.median(f[1] for f in fits)
        entry["paper_10000_projected_s"] = (entry["prepare_s"] + entry["fixed_2_local_s"]
                                            + 10_000 * entry["per_run_2_local_s"])
        reference = reference or entry["per_run_2_local_s"]
        entry["speedup_per_run"] = reference / entry["per_run_2_local_s"]
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            frame = run_campaign(configs[gain], folder, runs=args.accuracy_runs, workers=2,
                                 progress=False)
            entry["accuracy_campaign_s"] = time.perf_counter() - start
        entry.update(figures(frame, configs[gain].maneuver))
        out["gains"][f"{gain:g}"] = entry
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
