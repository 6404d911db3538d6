"""Benchmark: campaign throughput (runs/s) with 1 and 2 local workers and on a 2-worker local
Dask cluster started here, and the projected time of the 10,000-run paper campaign.

    python benchmarks/campaign.py [--runs 120] [--rounds 5] [--full]

``--full`` also runs the whole 10,000-run paper campaign on 2 local workers, end to end by
the command line in a fresh process, instead of only projecting it.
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

from smofdi.campaigns import load_campaign, run_campaign
from smofdi.campaigns.context import context, prepare


def timed_campaign(config, runs, **kwargs) -> float:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        frame = run_campaign(config, out, runs=runs, progress=False, **kwargs)
        seconds = time.perf_counter() - start
    assert len(frame) == runs
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=120)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--full", action="store_true")
    args = parser.parse_args()
    config = replace(load_campaign("paper"), runs=10_000)
    start = time.perf_counter()
    prepare(config)  # observers designed, threshold calibrated: paid once per campaign
    prepare_s = time.perf_counter() - start
    context(config)
    results = {"campaign": "paper (stuck + PLOE on every actuator, dispersions)",
               "prepare_s": prepare_s, "runs_measured": args.runs}
    # the VM's two cores are noisy: warm up both pools, alternate 1 and 2 workers, take medians
    for workers in (1, 2):
        timed_campaign(config, config.chunk_size, workers=workers)
    rounds = {1: [], 2: []}
    for _ in range(args.rounds):
        for workers in (1, 2):
            rounds[workers].append(args.runs / timed_campaign(config, args.runs,
                                                              workers=workers))
    for workers, values in rounds.items():
        results[f"throughput_{workers}_local"] = statistics.median(values)
    results["scaling_1_to_2"] = results["throughput_2_local"] / results["throughput_1_local"]
    results["scaling_1_to_2_rounds"] = [b / a for a, b in zip(rounds[1], rounds[2],
                                                              strict=True)]
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.run(lambda: None)
        warm = timed_campaign(config, 2 * config.chunk_size, scheduler=cluster.scheduler_address)
        seconds = timed_campaign(config, args.runs, scheduler=cluster.scheduler_address)
        results["throughput_2_dask"] = args.runs / seconds
        results["dask_warmup_s"] = warm
    projected = prepare_s + 10_000 / results["throughput_2_local"]
    results["paper_10000_projected_s"] = projected
    if args.full:  # the user's command, end to end in a fresh process (summary and report too)
        import subprocess
        import sys

        from smofdi.datafiles import shipped_path

        with tempfile.TemporaryDirectory() as out:
            source = shipped_path("campaigns", "paper").read_text()
            path = os.path.join(out, "paper_10000.toml")
            with open(path, "w") as handle:
                handle.write(source.replace("runs = 1000\n", "runs = 10000\n", 1))
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "smofdi", "campaign", path, "--workers", "2",
                            "--out", os.path.join(out, "run")], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            results["paper_10000_measured_s"] = time.perf_counter() - start
    results["target_10000_under_300_s"] = bool(
        results.get("paper_10000_measured_s", projected) < 300)
    results["cpu_count"] = os.cpu_count()
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
