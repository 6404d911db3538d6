"""Running a campaign: locally on processes forked from this one where that is safe, else on
threads (a stepped plant such as a JSBSim aircraft on processes of its own), or on a
``dask.distributed`` cluster.

Runs are grouped in chunks; a finished chunk goes to the store at once (see
:mod:`smofdi.campaigns.store`), so a campaign interrupted anywhere (Ctrl-C, a killed process,
a lost worker) resumes with ``resume=True`` and ends with every run exactly once, whatever the
number of workers.
"""

from __future__ import annotations

import os
from collections import deque
from concurrent.futures import BrokenExecutor, ThreadPoolExecutor
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from ..detection.decision import Threshold
from ..errors import ConfigError
from ..processes import can_fork, forked_pool, inherited
from .config import CampaignConfig
from .context import context, prepare
from .draws import draw_run
from .execution import execute_chunk, run_one
from .store import CampaignStore, chunk_identity, chunk_ids

__all__ = ["run_campaign", "remote_chunk"]


def remote_chunk(config_dict: dict, threshold: dict, runs: list[int]):
    """A chunk's rows on a Dask worker (the configuration and threshold travel as plain
    data)."""
    config = CampaignConfig.from_dict(config_dict)
    return execute_chunk(config, Threshold(**threshold), runs, workers=1)


#: chunks in flight per worker: enough that no worker idles while a chunk is written, few
#: enough that memory is bounded by the chunk, not the campaign
IN_FLIGHT_PER_WORKER = 2
#: [s] how long a --scheduler address may take to answer
SCHEDULER_TIMEOUT = 10.0


def _run_local(config, threshold, todo, store, bar, workers, identity_of):
    """The chunks on ``workers`` forked processes where that is safe
    (:mod:`smofdi.processes`), else on threads. A run's Python (its set-up, the diagnosis)
    holds the interpreter's lock, which threads share: the ``realistic`` campaign's 2
    threads ran 1.5x one, 2 processes 1.9x."""
    workers = workers or os.cpu_count() or 1
    if workers > 1 and can_fork():
        todo = _run_forked(config, threshold, todo, store, bar, workers, identity_of)
    if todo:
        _run_threads(config, threshold, todo, store, bar, workers, identity_of)


def _in_order(todo, in_flight: int, submit, collect, store, bar, identity_of, written=None):
    """The chunks of ``todo`` submitted ``in_flight`` ahead (``submit(runs)`` a handle,
    ``collect(handle)`` its rows), each written to the store in order as it completes; the
    chunk ids written go to ``written``. One pool serves the whole campaign: the workers run
    ahead into the next chunks while a finished one is written, so none idles at chunk
    boundaries, and only the chunks in flight are drawn."""
    pending: deque = deque()
    chunks = iter(todo)
    while True:
        while len(pending) < in_flight:
            k, r = next(chunks, (None, None))
            if k is None:
                break
            pending.append((k, r, submit(r)))
        if not pending:
            return
        k, r, handle = pending.popleft()
        rows = collect(handle)
        store.write(k, rows, identity_of(k, r))
        if written is not None:
            written.add(k)
        bar.update(len(rows))


def _forked_rows(specs: list[dict]) -> list[dict]:
    config, threshold = inherited()
    return [run_one(config, threshold, spec) for spec in specs]


def _run_forked(config, threshold, todo, store, bar, workers, identity_of) -> list:
    """The chunks on forked processes that inherit the campaign's design and threshold; the
    runs drawn here; the chunks not written when a child died (killed, out of memory: the
    pool breaks, at a submission or a result), for the threads."""
    context(config, threshold)  # built once here, inherited by the children
    written: set = set()
    try:
        with forked_pool(workers, (config, threshold)) as pool:
            _in_order(todo, IN_FLIGHT_PER_WORKER * workers,
                      lambda r: pool.submit(_forked_rows, [draw_run(config, run) for run in r]),
                      lambda future: future.result(), store, bar, identity_of, written)
        return []
    except BrokenExecutor:
        return [(k, r) for k, r in todo if k not in written]


def _run_threads(config, threshold, todo, store, bar, workers, identity_of):
    pool = ThreadPoolExecutor(max_workers=workers)
    try:
        _in_order(todo, IN_FLIGHT_PER_WORKER * workers,
                  lambda r: [pool.submit(run_one, config, threshold, draw_run(config, run))
                             for run in r],
                  lambda futures: [f.result() for f in futures], store, bar, identity_of)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_processes(config, threshold, todo, store, bar, workers, identity_of):
    """A stepped plant (one simulator instance, its loop in Python): chunks on ``workers``
    processes, each with its own plant and design (:func:`remote_chunk`), a bounded number
    of chunks ahead."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    workers = workers or os.cpu_count() or 1
    payload, limits = config.to_dict(), threshold.to_dict()
    with ProcessPoolExecutor(max_workers=workers,
                             mp_context=multiprocessing.get_context("spawn")) as pool:
        _in_order(todo, IN_FLIGHT_PER_WORKER * workers,
                  lambda r: pool.submit(remote_chunk, payload, limits, list(r)),
                  lambda future: future.result(), store, bar, identity_of)


def _connect(scheduler: str):
    """A ``dask.distributed`` client of ``scheduler``, or an error naming the address."""
    from distributed import Client

    try:
        return Client(scheduler, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler!r} within "
                          f"{SCHEDULER_TIMEOUT:g} s ({type(exc).__name__}); check --scheduler "
                          f"or run locally with --workers") from None


def _run_dask(config, threshold, todo, store, bar, client, identity_of):
    from distributed import as_completed

    payload = config.to_dict()
    chunks = iter(todo)

    def submit(k, r):
        return client.submit(remote_chunk, payload, threshold.to_dict(), list(r),
                             key=f"smofdi-{config.digest()}-{k}", retries=3)

    futures = {}
    limit = IN_FLIGHT_PER_WORKER * max(len(client.scheduler_info().get("workers", {})), 1)
    for k, r in chunks:
        futures[submit(k, r)] = (k, r)
        if len(futures) >= limit:
            break
    queue = as_completed(list(futures))
    for future in queue:
        k, r = futures.pop(future)
        rows = future.result()
        store.write(k, rows, identity_of(k, r))
        bar.update(len(rows))
        following = next(chunks, None)
        if following is not None:
            nxt = submit(*following)
            futures[nxt] = following
            queue.add(nxt)


def run_campaign(config: CampaignConfig, out: str | Path, *, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False, runs: int | None = None,
                 progress: bool = True) -> pd.DataFrame:
    """Run (or resume) a campaign into ``out``; returns one row per run.

    ``workers`` threads locally (default all cores), or the ``dask.distributed`` cluster at
    ``scheduler``. ``runs`` caps the number of runs. On resume every stored chunk is verified
    (:meth:`CampaignStore.verify`); the ones that are damaged or not this campaign's are
    recomputed, and ``frame.attrs["recomputed"]`` says which and why.
    """
    total = min(config.runs, runs) if runs else config.runs
    store = CampaignStore(out)
    if not resume and (store.manifest_path.exists() or store.holds_chunks()):
        raise ConfigError(f"{store.folder} already holds a campaign; pass --resume to "
                          f"continue it or choose another --out")
    existing = None
    if resume:
        try:
            existing = store.manifest()
        except ConfigError:  # damaged: rebuilt from the campaign file, chunks verified
            existing = None
        if existing is not None and existing["digest"] != config.digest():
            raise ConfigError(f"{store.folder} holds a different campaign; use another --out")
    client = _connect(scheduler) if scheduler else None
    # the bar shows from the start: the calibration and the verification come first
    bar = tqdm(total=total, unit="run", disable=not progress, desc=config.name,
               dynamic_ncols=True)
    try:
        if existing is None:
            bar.set_postfix_str("calibrating the threshold")
        threshold = Threshold(**existing["threshold"]) if existing is not None \
            else prepare(config)
        store.folder.mkdir(parents=True, exist_ok=True)
        threshold = store.start(config, threshold, total, resume)

        def identity_of(k, r):
            return chunk_identity(config, threshold, k, r)

        chunks = chunk_ids(config, total)
        if resume:
            bar.set_postfix_str("verifying the stored chunks")
        done, problems = store.verify(chunks, identity_of)
        todo = [(k, r) for k, r in chunks if k not in done]
        bar.update(sum(len(r) for k, r in chunks if k in done))
        bar.set_postfix_str("")
        with bar:
            if client is not None:
                _run_dask(config, threshold, todo, store, bar, client, identity_of)
            elif config.stepped and (workers or os.cpu_count() or 1) > 1:
                _run_processes(config, threshold, todo, store, bar, workers, identity_of)
            else:
                _run_local(config, threshold, todo, store, bar,
                           1 if config.stepped else workers, identity_of)
    finally:
        bar.close()
        if client is not None:
            client.close()
    frame = store.read(chunks)
    frame.attrs["recomputed"] = {int(k): v for k, v in problems.items()}
    return frame
