"""Benchmark: this checkout against another one of smofdi, in the same run of the machine.

    python benchmarks/revisions.py --base PATH_TO_OTHER_CHECKOUT [--rounds 8] [--runs 60]

Each round starts one fresh process per checkout, in alternating order; each process
measures, after a warm-up: one 20 s run of the simulation benchmark's scenario with DOP853
(step 0.18 s, 1001 samples by dense output) and with RK4 (step 0.02 s), one 20 s run of the
calibrated FDI scheme (five sliding mode observers in the loop), and the throughput of the
`paper` campaign on one worker. A process on this VM is now and then twice as slow as the
next one throughout its life, so the figures are medians over the rounds (and the fastest
round), never one process. Prints one JSON object with both checkouts' figures and the
ratios other / this (above 1: this checkout is faster).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, sys, tempfile, time
from dataclasses import replace
import numpy as np
try:
    from smofdi.closed_loop import closed_loop
    from smofdi.detection.calibration import calibrated_scheme
except ImportError:  # an older layout
    from smofdi.pipeline import closed_loop
    from smofdi.study import calibrated_scheme
from smofdi.campaigns import load_campaign, run_campaign
from smofdi.faults import Stuck
from smofdi.simulation import Scenario

runs = int(sys.argv[1])
loop = closed_loop()
plain = loop.simulator()
scheme, fdi = calibrated_scheme(loop, runs=2, rng=np.random.default_rng(0), duration=2.0)
x0 = (0.01, -0.01, 0.01, 0.01, 0.005, 0.005)
fault = (Stuck(3, 5.0, 10.0, value=0.006),)
cases = {
    "dop853_ms": (plain, Scenario(duration=20.0, dt=0.18, faults=fault, initial_state=x0,
                                   method="dop853", output_dt=0.02), 200),
    "rk4_ms": (plain, Scenario(duration=20.0, dt=0.02, faults=fault, initial_state=x0), 100),
    "fdi_ms": (fdi, Scenario(duration=20.0, dt=0.01, faults=fault, initial_state=x0), 10),
}
out = {}
for name, (sim, scenario, repeats) in cases.items():
    sim.run(scenario)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        sim.run(scenario)
        times.append(time.perf_counter() - start)
    out[name] = 1e3 * sorted(times)[len(times) // 2]
config = replace(load_campaign("paper"), runs=runs)
with tempfile.TemporaryDirectory() as folder:
    run_campaign(config, folder + "/warm", runs=config.chunk_size, workers=1, progress=False)
    start = time.perf_counter()
    run_campaign(config, folder + "/timed", runs=runs, workers=1, progress=False)
    out["campaign_runs_per_s"] = runs / (time.perf_counter() - start)
print(json.dumps(out))
"""


def measure(tree: Path, runs: int) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    done = subprocess.run([sys.executable, "-c", CHILD, str(runs)], env=env, capture_output=True,
                          text=True, check=True, cwd=tree)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--base", required=True, help="the other checkout (its root folder)")
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--runs", type=int, default=60, help="campaign runs per measurement")
    args = parser.parse_args()
    trees = {"this": Path(__file__).resolve().parents[1], "other": Path(args.base).resolve()}
    rounds: dict[str, list[dict]] = {name: [] for name in trees}
    for r in range(args.rounds):
        order = list(trees) if r % 2 == 0 else list(trees)[::-1]
        for name in order:
            rounds[name].append(measure(trees[name], args.runs))
    keys = list(rounds["this"][0])
    summary: dict = {"rounds": args.rounds, "trees": {k: str(v) for k, v in trees.items()}}
    for name in trees:
        summary[name] = {k: statistics.median(r[k] for r in rounds[name]) for k in keys}
        summary[name + "_best"] = {
            k: (min if k.endswith("_ms") else max)(r[k] for r in rounds[name]) for k in keys}
    summary["speedup_median"] = {  # other / this for times, this / other for throughput
        k: (summary["other"][k] / summary["this"][k] if k.endswith("_ms")
            else summary["this"][k] / summary["other"][k]) for k in keys}
    summary["speedup_best"] = {
        k: (summary["other_best"][k] / summary["this_best"][k] if k.endswith("_ms")
            else summary["this_best"][k] / summary["other_best"][k]) for k in keys}
    summary["rounds_detail"] = rounds
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
