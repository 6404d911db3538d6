"""Work on forked processes (smofdi.processes): where it forks, and that it gives the results
of the same work in turn."""

import os
import threading
from concurrent import futures

from smofdi.processes import fork_map


def test_fork_map_forks_only_where_it_is_safe(monkeypatch):
    """With another live thread that is not a daemon, or on one core, the jobs run in turn
    in this process (a forked child would inherit that thread's locks)."""
    class NoPool:
        def __init__(self, *args, **kwargs):
            raise AssertionError("forked")

    pid = os.getpid()
    monkeypatch.setattr(futures, "ProcessPoolExecutor", NoPool)
    assert fork_map(lambda job: (job, os.getpid()), [1, 2], processes=1) == [(1, pid), (2, pid)]
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        assert fork_map(lambda job: job * 2, [1, 2, 3], processes=2) == [2, 4, 6]
    finally:
        stop.set()
        worker.join()
    monkeypatch.undo()
    # and where it is safe (no other live thread but daemons) it does fork: each job in a
    # child of this process
    pids = fork_map(lambda job: os.getpid(), [1, 2, 3, 4], processes=2)
    safe = all(t.daemon for t in threading.enumerate() if t is not threading.current_thread())
    assert (pid not in pids) if safe else (set(pids) == {pid})
    # a child that dies leaves the jobs to this process
    assert fork_map(lambda job: os._exit(1) if os.getpid() != pid else job * 3, [1, 2],
                    processes=2) == [3, 6]
