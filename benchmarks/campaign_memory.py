"""Benchmark: a campaign of millions of runs starts writing at once and its memory stays flat.

    python benchmarks/campaign_memory.py [--runs 2000000] [--seconds 60]

Runs the shipped ``paper`` campaign with ``runs`` set very large in a child process for
``seconds``, then stops it. Prints one JSON object: the time to the first chunk on disk, the
memory of the campaign's process and the workers it forks (the sum of their proportional
set sizes, PSS: pages they share counted once; the ``rss_*`` keys) sampled every 0.1 s (its
peak, and its value at 10 s and at the end), the workers left running once it is killed
(``orphans``) and the chunks written. Runs are drawn and submitted a bounded number of chunks ahead
(``smofdi.campaigns.runner.IN_FLIGHT_PER_WORKER``), so the RSS should not grow with time.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil


def tree_memory(process) -> int:
    """The PSS of ``process`` and its children [bytes] (RSS where PSS cannot be read)."""
    total = 0
    for p in [process, *process.children(recursive=True)]:
        try:
            info = p.memory_full_info()
            total += getattr(info, "pss", info.rss)
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=2_000_000)
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    from smofdi.datafiles import shipped_path

    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        text = shipped_path("campaigns", "paper").read_text()
        campaign = folder / "huge.toml"
        campaign.write_text("\n".join(
            f"runs = {args.runs}" if line.startswith("runs =") else line
            for line in text.splitlines()))
        out = folder / "out"
        start = time.perf_counter()
        child = subprocess.Popen([sys.executable, "-m", "smofdi.cli", "campaign",
                                  str(campaign), "--out", str(out), "--quiet"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        process = psutil.Process(child.pid)
        first, samples = None, []
        try:
            while time.perf_counter() - start < args.seconds and child.poll() is None:
                time.sleep(0.1)
                elapsed = time.perf_counter() - start
                samples.append((elapsed, tree_memory(process)))
                if first is None and any((out / "chunks").glob("chunk-*.parquet")):
                    first = elapsed
        finally:
            workers = process.children(recursive=True)
            child.kill()
            child.wait()
        orphans = psutil.wait_procs(workers, timeout=10)[1]
        for w in orphans:
            w.kill()
        chunks = len(list((out / "chunks").glob("chunk-*.parquet")))
    at_10 = next((rss for t, rss in samples if t >= 10.0), None)
    print(json.dumps({
        "runs": args.runs, "seconds": args.seconds,
        "first_chunk_s": first,
        "rss_peak_mb": max(rss for _, rss in samples) / 2**20 if samples else None,
        "rss_at_10_s_mb": at_10 / 2**20 if at_10 else None,
        "rss_at_end_mb": samples[-1][1] / 2**20 if samples else None,
        "chunks_written": chunks,
        "orphans": len(orphans),
        "first_chunk_within_10_s": first is not None and first <= 10.0,
        "under_1_gb": bool(samples) and max(rss for _, rss in samples) < 2**30,
    }, indent=2))


if __name__ == "__main__":
    main()
