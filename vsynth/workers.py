"""An ordered map over worker processes, for independent host work (the bootstrap's
replicates): each replicate is a small NumPy/SciPy fit, Python-bound (SciPy's
least-squares calls back into Python every step), so threads would not run two at once.

The workers are forked, so the function — a closure over the data — is inherited, never
pickled; only the items and the results cross. Where ``fork`` is unavailable (Windows), in
a daemonic process (a multiprocessing worker may not have children) or with one worker,
it is a plain ``map``: the results are the same either way, in the order of the items.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal

from ._checks import check_integer

_TASK = None  # the function of the running map, inherited by its forked workers


def available() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def check_workers(workers, name: str = "workers") -> int:
    """``workers``: None (every available core) or an integer >= 1 → an integer >= 1."""
    return available() if workers is None else check_integer(workers, name, low=1)


@contextlib.contextmanager
def sigint_ignored():
    """SIGINT ignored meanwhile (main thread only; elsewhere nothing changes): a worker
    started meanwhile ignores Ctrl-C from its first instruction, and the parent, which
    handles it, terminates the workers."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _worker_init() -> None:
    """In a worker: Ctrl-C is the parent's to handle, and SIGTERM (the parent's terminate)
    ends it at once, whatever handler the parent had installed (the CLI's raises)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _call(item):
    return _TASK(item)


def ordered_map(fn, items, workers: int):
    """``map(fn, items)`` over up to ``workers`` forked processes, yielding in order."""
    global _TASK
    items = list(items)
    workers = min(int(workers), len(items))
    forkable = "fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon
    if workers <= 1 or not forkable or _TASK is not None:  # inside a map (a worker): in place
        yield from map(fn, items)
        return
    _TASK = fn
    try:
        with sigint_ignored():
            pool = multiprocessing.get_context("fork").Pool(workers, initializer=_worker_init)
        with pool:  # terminated on leaving, however the map ends
            yield from pool.imap(_call, items)
    finally:
        _TASK = None


__all__ = ["available", "check_workers", "ordered_map", "sigint_ignored"]
