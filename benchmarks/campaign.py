"""Benchmark: campaign throughput (runs/s) with 1 and 2 local workers, for the ``paper``
campaign (the paper's setting: continuous-time observers, ideal sensors) and the
``realistic`` one (sensors with noise sampled at 100 Hz, discrete-time observers), the
``paper`` one also on a 2-worker local Dask cluster started here, and the projected time of
a 10,000-run campaign of each on 2 local workers (``paper_10000_projected_s``,
``realistic_10000_projected_s``: the preparation, the campaign's fixed cost and 10,000 times
its cost per run, both from campaigns of ``--runs`` and ``4 --runs`` runs).

    python benchmarks/campaign.py [--runs 120] [--rounds 5] [--full]

``--full`` also runs the whole 10,000-run ``realistic`` campaign on 2 local workers, end to
end by the command line in a fresh process (``realistic_10000_measured_s``).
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


def cost_round(config, runs: int, workers: int) -> tuple[float, float, float]:
    """One round: ``(seconds, fixed, per_run)`` from campaigns of ``runs`` and ``4 runs``
    runs on ``workers`` local workers, ``t(N) = fixed + N per_run`` (``seconds`` the
    shorter campaign's)."""
    short = timed_campaign(config, runs, workers=workers)
    long = timed_campaign(config, 4 * runs, workers=workers)
    per_run = (long - short) / (3 * runs)
    return short, short - runs * per_run, per_run


def throughput(config, runs: int, rounds: int) -> dict:
    """Runs/s on 1 and 2 local workers: both warmed up, then alternating rounds (the VM's two
    cores are noisy); medians and each round's ratio. Each round also times a campaign of
    ``4 runs``: the two sizes give each campaign's fixed cost (starting the workers, the
    first and last chunks) and its cost per run, ``t(N) = fixed + N per_run``."""
    for workers in (1, 2):
        timed_campaign(config, config.chunk_size, workers=workers)
    measured = {1: [], 2: []}
    fits = {1: [], 2: []}
    for _ in range(rounds):
        for workers in (1, 2):
            short, fixed, per_run = cost_round(config, runs, workers)
            measured[workers].append(runs / short)
            fits[workers].append((fixed, per_run))
    out = {f"throughput_{w}_local": statistics.median(v) for w, v in measured.items()}
    out["scaling_1_to_2"] = out["throughput_2_local"] / out["throughput_1_local"]
    out["throughput_2_local_rounds"] = measured[2]
    for w, fit in fits.items():
        out[f"fixed_{w}_local_s"] = statistics.median(f[0] for f in fit)
        out[f"per_run_{w}_local_s"] = statistics.median(f[1] for f in fit)
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--runs", type=int, default=120)  # and 4x as many
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--full", action="store_true")
    args = parser.parse_args()
    # the user's environment, for --full: a dask LocalCluster sets MALLOC_TRIM_THRESHOLD_=65536
    # (and OMP_NUM_THREADS=1, ...) in this process's os.environ for its workers, and a
    # command started after it inherits them: the 10,000-run realistic campaign then took
    # 34.3 s instead of 31.3 s (glibc returning the runs' freed arrays to the system)
    environment = dict(os.environ)
    results = {"runs_measured": args.runs}
    for name in ("paper", "realistic"):
        config = replace(load_campaign(name), runs=10_000)
        start = time.perf_counter()
        prepare(config)  # observers designed, threshold calibrated: paid once per campaign
        prepare_s = time.perf_counter() - start
        context(config)
        measured = throughput(config, args.runs, args.rounds)
        results[name] = {"prepare_s": prepare_s, **measured}
        results[f"{name}_10000_projected_s"] = (prepare_s + measured["fixed_2_local_s"]
                                                + 10_000 * measured["per_run_2_local_s"])
    from distributed import Client, LocalCluster

    config = replace(load_campaign("paper"), runs=10_000)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.run(lambda: None)
        warm = timed_campaign(config, 2 * config.chunk_size, scheduler=cluster.scheduler_address)
        seconds = timed_campaign(config, args.runs, scheduler=cluster.scheduler_address)
        results["paper"]["throughput_2_dask"] = args.runs / seconds
        results["paper"]["dask_warmup_s"] = warm
    if args.full:  # the user's command, end to end in a fresh process (summary and report too)
        import subprocess
        import sys

        from smofdi.datafiles import shipped_path

        with tempfile.TemporaryDirectory() as out:
            source = shipped_path("campaigns", "realistic").read_text()
            path = os.path.join(out, "realistic_10000.toml")
            with open(path, "w") as handle:
                handle.write(source.replace("runs = 1000\n", "runs = 10000\n", 1))
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "smofdi", "campaign", path, "--workers", "2",
                            "--out", os.path.join(out, "run")], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment)
            results["realistic_10000_measured_s"] = time.perf_counter() - start
    for name in ("paper", "realistic"):
        results[f"{name}_10000_under_30_s"] = bool(results[f"{name}_10000_projected_s"] < 30)
    results["cpu_count"] = os.cpu_count()
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
