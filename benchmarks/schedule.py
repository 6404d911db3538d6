"""Benchmark: the scheduled scheme's campaign against the single-point scheme's, on the same
``trajectory`` campaign (Mach 14 -> 16 over 20 s, 100 Hz frames): the preparation (design
and calibration, paid once per campaign, each in a fresh process) and the runs (2 local
workers), in alternating rounds, with their ratios.

    python benchmarks/schedule.py [--runs 200] [--rounds 5]

Prints one JSON object: ``run_ratio`` (scheduled / single-point, seconds per run, median
over the rounds), ``campaign_ratio`` (the same for preparation + ``--runs`` runs) and each
scheme's figures.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace

from smofdi.campaigns import load_campaign, run_campaign
from smofdi.campaigns.context import context, prepare


def timed(config, runs: int) -> float:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        frame = run_campaign(config, out, runs=runs, progress=False, workers=2)
        seconds = time.perf_counter() - start
    assert len(frame) == runs
    return seconds


PREPARE = """
import sys, time
from dataclasses import replace
from smofdi.campaigns import load_campaign
from smofdi.campaigns.context import prepare
config = replace(load_campaign("trajectory"), runs={runs}, scheduled={scheduled})
start = time.perf_counter()
prepare(config)
print(time.perf_counter() - start)
"""


def fresh_prepare(scheduled: bool, runs: int) -> float:
    """Seconds of one campaign preparation (design and calibration) in a fresh process."""
    done = subprocess.run([sys.executable, "-c", PREPARE.format(runs=runs, scheduled=scheduled)],
                          capture_output=True, text=True, check=True)
    return float(done.stdout.split()[-1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    base = replace(load_campaign("trajectory"), runs=args.runs)
    configs = {"scheduled": base, "single-point": replace(base, scheduled=False)}
    results: dict = {"runs": args.runs, "rounds": args.rounds, "cpu_count": os.cpu_count()}
    # each preparation in a fresh process, alternating: the second in one process would
    # find the first's trims, solver imports and loaded kernels warm (0.33 s against 0.6 s
    # for the single point when it came second)
    prepared = {name: [] for name in configs}
    for k in range(args.rounds):
        for name in (list(configs) if k % 2 == 0 else list(configs)[::-1]):
            prepared[name].append(fresh_prepare(name == "scheduled", args.runs))
    for name, config in configs.items():
        results[name] = {"prepare_s": statistics.median(prepared[name]),
                         "prepare_s_rounds": prepared[name]}
        prepare(config)
        context(config)
        timed(config, config.chunk_size)  # warm: compiled loop, thread buffers
    per_run = {name: [] for name in configs}
    for _ in range(args.rounds):
        for name, config in configs.items():
            per_run[name].append(timed(config, args.runs) / args.runs)
    for name in configs:
        results[name]["run_s"] = statistics.median(per_run[name])
        results[name]["run_s_rounds"] = per_run[name]
        results[name]["campaign_s"] = results[name]["prepare_s"] + args.runs * \
            results[name]["run_s"]
    results["run_ratio"] = results["scheduled"]["run_s"] / results["single-point"]["run_s"]
    results["campaign_ratio"] = (results["scheduled"]["campaign_s"]
                                 / results["single-point"]["campaign_s"])
    results["within_2x"] = bool(results["campaign_ratio"] <= 2.0)
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
