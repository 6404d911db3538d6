"""Running a campaign: locally on threads (default) or on a ``dask.distributed`` cluster.

Runs are grouped in chunks; a finished chunk goes to the store at once (see
:mod:`smofdi.campaigns.store`), so a campaign interrupted anywhere (Ctrl-C, a killed process,
a lost worker) resumes with ``resume=True`` and ends with every run exactly once, whatever the
number of workers.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from ..detection.decision import Threshold
from ..errors import ConfigError
from .config import CampaignConfig
from .context import prepare
from .draws import draw_run
from .execution import execute_chunk, run_one
from .store import CampaignStore, chunk_ids

__all__ = ["run_campaign", "remote_chunk"]


def remote_chunk(config_dict: dict, threshold: dict, runs: list[int]):
    """A chunk's rows on a Dask worker (the configuration and threshold travel as plain
    data)."""
    config = CampaignConfig(**{k: tuple(v) if isinstance(v, list) else v
                               for k, v in config_dict.items()})
    return execute_chunk(config, Threshold(**threshold), runs, workers=1)


def _run_local(config, threshold, todo, store, bar, workers):
    # one pool for the whole campaign: workers run ahead into the next chunks while a
    # finished chunk is written, so no thread idles at chunk boundaries
    pool = ThreadPoolExecutor(max_workers=workers or os.cpu_count() or 1)
    try:
        pending = [(k, [pool.submit(run_one, config, threshold, draw_run(config, run))
                        for run in r]) for k, r in todo]
        for k, futures in pending:
            rows = [f.result() for f in futures]
            store.write(k, rows)
            bar.update(len(rows))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_dask(config, threshold, todo, store, bar, scheduler):
    from distributed import Client, as_completed

    with Client(scheduler) as client:
        payload = config.to_dict()
        futures = {client.submit(remote_chunk, payload, threshold.to_dict(),
                                 list(r), key=f"smofdi-{config.digest()}-{k}", retries=3): k
                   for k, r in todo}
        for future in as_completed(futures):
            rows = future.result()
            store.write(futures[future], rows)
            bar.update(len(rows))


def run_campaign(config: CampaignConfig, out: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False, runs: int | None = None,
                 progress: bool = True) -> pd.DataFrame:
    """Run (or resume) a campaign into ``out``; returns one row per run.

    ``workers`` threads locally (default all cores), or the ``dask.distributed`` cluster at
    ``scheduler``. ``runs`` caps the number of runs.
    """
    total = min(config.runs, runs) if runs else config.runs
    store = CampaignStore(out)
    store.folder.mkdir(parents=True, exist_ok=True)
    manifest = store.manifest()
    if manifest is not None and resume:
        threshold = Threshold(**manifest["threshold"])
        if manifest["digest"] != config.digest():
            raise ConfigError(f"{store.folder} holds a different campaign; use another --out")
    else:
        threshold = prepare(config)
    threshold = store.start(config, threshold, total, resume)
    chunks = chunk_ids(config, total)
    done = store.done()
    todo = [(k, r) for k, r in chunks if k not in done]
    with tqdm(total=total, initial=sum(len(r) for k, r in chunks if k in done), unit="run",
              disable=not progress, desc=config.name, dynamic_ncols=True) as bar:
        if scheduler:
            _run_dask(config, threshold, todo, store, bar, scheduler)
        else:
            _run_local(config, threshold, todo, store, bar, workers)
    return store.read()
