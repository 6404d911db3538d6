"""Work on forked processes, where that is possible and safe.

The Python parts of a design (cvxpy compiling an LMI, scipy's trim) and of a campaign run
(the flight computer's set-up, the diagnosis) hold the interpreter's lock, so threads do not
overlap them; the compiled loop releases it. Processes forked from this one start with
everything it has built (the designs, the threshold, the loaded kernels) and cost a few
milliseconds to start, where a fresh interpreter would import and design again for seconds.

Forking is used on Linux only, from a process that is not itself a pool's daemon worker and
whose other threads, if any, are daemons (a progress monitor, a cluster client's loop): a
child inherits the locks other threads held, and the child here only designs or flies. The
children's garbage collector leaves the inherited objects alone (``gc.freeze``): a full
collection over them took 0.1 s of each child's first design. Everything done on forked
processes gives the same results as in turn (each job is deterministic).
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import sys
import threading
from collections.abc import Callable
from concurrent import futures
from contextlib import contextmanager

__all__ = ["cores", "can_fork", "forked_pool", "fork_map", "fork_started", "inherited"]


def cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether a child forked now is safe (see the module docstring)."""
    return (sys.platform.startswith("linux") and not multiprocessing.current_process().daemon
            and all(t.daemon for t in threading.enumerate()
                    if t is not threading.current_thread()))


#: what the children of the pool being opened inherit (:func:`inherited`), innermost last
_INHERITED: list = []


def inherited():
    """In a child of :func:`forked_pool`, the ``payload`` it was opened with."""
    return _INHERITED[-1]


def _die_with_parent() -> None:
    """A child's first act: ask the kernel to end it when its parent dies (a campaign killed
    by SIGKILL would otherwise leave its children waiting for work)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not glibc: the child ends with its work queue
        pass


@contextmanager
def forked_pool(processes: int, payload=None):
    """A process pool of ``processes`` forked children that inherit ``payload`` (read with
    :func:`inherited`; not pickled to them). On leaving, the jobs not started are cancelled
    and the running ones awaited."""
    _INHERITED.append(payload)
    gc.freeze()
    pool = futures.ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("fork"),
                                       initializer=_die_with_parent)
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        gc.unfreeze()
        _INHERITED.pop()


def _mapped(k: int):
    function, jobs = inherited()
    return function(jobs[k])


@contextmanager
def fork_started(function: Callable, jobs: list, processes: int | None = None):
    """``[function(job) for job in jobs]`` started on forked processes (default one per
    core, at most one per job) as the context opens, where that is possible and safe; yields
    a function that returns the results in order once they are done, so that this process
    works meanwhile. Where forking is not possible, or a child dies (killed, out of memory),
    the jobs run in turn here when that function is called."""
    processes = min(cores() if processes is None else processes, len(jobs))

    def in_turn() -> list:
        return [function(job) for job in jobs]

    if processes < 1 or not can_fork():
        yield in_turn
        return
    with forked_pool(processes, (function, jobs)) as pool:
        try:
            pending = [pool.submit(_mapped, k) for k in range(len(jobs))]
        except futures.BrokenExecutor:
            pending = None

        def results() -> list:
            if pending is not None:
                try:
                    return [job.result() for job in pending]
                except futures.BrokenExecutor:
                    pass
            return in_turn()

        yield results


def fork_map(function: Callable, jobs: list, processes: int | None = None) -> list:
    """``[function(job) for job in jobs]``, on forked processes (default one per core) where
    that is possible and safe, else in turn; a child that dies (killed, out of memory)
    leaves the jobs to this process."""
    if min(cores() if processes is None else processes, len(jobs)) < 2:
        return [function(job) for job in jobs]
    with fork_started(function, jobs, processes) as results:
        return results()
