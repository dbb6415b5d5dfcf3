"""Where a stage runs: local worker processes (default) or Ray. Stages never know which.

A stage is a plain top-level function of one picklable item; the executor maps it over
the items and returns results in input order, so outputs never depend on scheduling.

Worker lifetime, for every worker process a qagen program starts (``map_items``' pool and any
other ``multiprocessing`` child, such as the build's): the worker dies with its parent. The
kernel sends it SIGTERM when the parent dies, however (``kill -9``, the OOM killer), and SIGTERM
or SIGINT make it leave at once, running what :func:`on_worker_exit` registered (a simulator's
``close``): through ``SystemExit`` mid-item, directly between a pool worker's items. Ctrl-C in
the parent stops every worker of ``map_items``.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import multiprocessing as mp
import multiprocessing.util as mp_util
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from qagen.plumbing import progress as _progress

T = TypeVar("T")
R = TypeVar("R")
EXECUTORS = ("local", "ray")
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_STOP_GRACE_S = 1.0  # after SIGTERM, how long a stopped worker may take before SIGKILL
_STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


# -- worker lifetime --------------------------------------------------------------------------
_exit_hooks: list[Callable[[], Any]] = []
_exit_hooks_pid: int | None = None  # the process the hooks belong to (a forked child inherits the list)
_lifetime_pid: int | None = None
_stopping = False
_pool_worker = False  # this process is a worker of map_items' pool
_in_item = False  # ... and is running an item (inside _run_item), not the pool's own code


def on_worker_exit(fn: Callable[[], Any]) -> None:
    """Run ``fn()`` once when this process ends: normally, on SIGTERM/SIGINT, or when its
    parent dies. Pool workers leave through ``os._exit``, which skips ``atexit``; this does not."""
    global _exit_hooks_pid
    if _exit_hooks_pid != os.getpid():  # a forked child: the parent's hooks are not its own
        _exit_hooks.clear()
        _exit_hooks_pid = os.getpid()
        mp_util.Finalize(None, _run_exit_hooks, exitpriority=100)
    _exit_hooks.append(fn)


def _run_exit_hooks() -> None:
    while _exit_hooks:
        fn = _exit_hooks.pop()
        try:
            fn()
        except Exception as e:  # one failed close must not keep the others from running
            print(f"worker {os.getpid()}: on exit: {type(e).__name__}: {e}", file=sys.stderr)


def _on_signal(signum: int, frame: Any) -> None:
    global _stopping
    if _stopping:  # the first signal is already unwinding the worker
        return
    _stopping = True
    # Whatever unwinding does not finish within the grace period, the alarm ends.
    signal.signal(signal.SIGALRM, lambda *_: os._exit(128 + signum))
    signal.setitimer(signal.ITIMER_REAL, _STOP_GRACE_S)
    if _pool_worker and not _in_item:
        # Between items a pool worker runs concurrent.futures' own code, which swallows
        # SystemExit (it catches every BaseException while it sends a result back, retries the
        # send and goes on to wait for the next item): the worker would wait until the alarm
        # ended it with os._exit, its exit hooks never run (a Unity player then died by its
        # death signal instead of being stopped: tests/replay/test_thor_run.py, about one run in
        # eight). Nothing of ours is on the stack here to unwind, so the hooks run now.
        _run_exit_hooks()
        os._exit(128 + signum)
    raise SystemExit(128 + signum)


def worker_lifetime() -> None:
    """Make this process a worker that dies with its parent (idempotent per process)."""
    global _lifetime_pid, _stopping
    if _lifetime_pid == os.getpid():
        return
    _lifetime_pid, _stopping = os.getpid(), False
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        parent = mp.parent_process()
        if parent is not None and os.getppid() != parent.pid:  # it died before prctl took hold
            os._exit(128 + signal.SIGTERM)
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # map_items forks with them blocked


class _AfterFork:
    """Held for the module's lifetime: ``multiprocessing`` runs the hook of a live owner in
    every child it forks, before the child runs anything else."""


_AFTER_FORK = _AfterFork()
mp_util.register_after_fork(_AFTER_FORK, lambda _owner: worker_lifetime())


def _start_worker(initializer: Callable[..., Any] | None, initargs: tuple) -> None:
    global _pool_worker
    _pool_worker = True
    worker_lifetime()  # spawned (not forked) workers get it here
    if initializer is not None:
        initializer(*initargs)


def _run_item(fn: Callable[[T], R], x: T) -> R:
    global _in_item
    try:  # the flag is set and cleared inside the outer try, so a SystemExit raised while it
        _in_item = True  # is set is always caught here
        try:
            return fn(x)
        finally:
            _in_item = False
    except SystemExit as e:  # a stop signal mid-item: the pool would report it and go on
        _run_exit_hooks()
        os._exit(e.code if isinstance(e.code, int) else 1)


def _run_chunk(fn: Callable[[T], R], xs: Sequence[T]) -> list[R]:
    return [_run_item(fn, x) for x in xs]


def _stop(pool: ProcessPoolExecutor) -> None:
    """SIGTERM every worker of ``pool``, SIGKILL whoever is left after a grace period.

    Nothing is cancelled first: CPython 3.11's pool manager, finding its workers gone, sets an
    exception on every pending future and dies on a cancelled one (InvalidStateError) before
    it closes its queues, leaving its feeder thread blocked on a full pipe, which the exit then
    waited for (``pool.map`` cancels its futures when its iterator is dropped, so map_items
    submits chunks itself). The manager is given the grace period to finish its cleanup."""
    procs = list((getattr(pool, "_processes", None) or {}).values())  # no public handle to them
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False)
    for p in procs:
        with contextlib.suppress(OSError, ValueError):
            p.terminate()
    for p in procs:
        p.join(_STOP_GRACE_S)
        if p.is_alive():
            p.kill()
            p.join(_STOP_GRACE_S)
    if manager is not None:
        manager.join(_STOP_GRACE_S)


# -- the map ----------------------------------------------------------------------------------
def map_items(fn: Callable[[T], R], items: Sequence[T], **kwargs: Any) -> list[R]:
    """``[fn(x) for x in items]``, run as :func:`iter_items` runs it (the same arguments), the
    results gathered in input order. Any failure (an item's exception, Ctrl-C) stops every worker
    before it is raised."""
    return list(iter_items(fn, items, **kwargs))


def iter_items(
    fn: Callable[[T], R],
    items: Sequence[T],
    *,
    workers: int | None = None,
    executor: str = "local",
    desc: str = "",
    progress: bool = True,
    chunksize: int = 16,
    initializer: Callable[..., Any] | None = None,
    initargs: tuple = (),
    unit: str = "episodes",
    count: Callable[[T], int] = lambda _x: 1,
) -> Iterator[R]:
    """``fn(x)`` of each item, run by ``executor`` (``local`` processes or ``ray``) on ``workers``
    (None: one per core), counted by a progress bar in ``unit``: ``count(x)`` of them an item (an
    item that is a chunk of episodes counts its episodes). A generator: each result in input order
    as soon as it and those before it are done, so that the caller can write it while the workers
    go on (and hold no more of the results than it keeps). Leaving the loop early, an item's
    exception or Ctrl-C stops every worker."""
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; expected one of {', '.join(EXECUTORS)}")
    workers = workers or default_workers()
    with _progress.bar(sum(count(x) for x in items), desc, unit, enabled=progress) as bar:
        if executor == "ray":
            yield from _map_ray(fn, items, workers, bar, initializer, initargs, count)
            return
        if workers <= 1 or len(items) <= 1:
            if initializer is not None:
                initializer(*initargs)
            for x in items:
                r = fn(x)
                bar.update(count(x))
                yield r
            return
        pool = ProcessPoolExecutor(max_workers=workers, initializer=_start_worker,
                                   initargs=(initializer, initargs))
        try:
            size = max(1, min(chunksize, len(items) // (workers * 4) or 1))
            starts = range(0, len(items), size)
            # The first submit forks every worker. A Ctrl-C that reached a child before its
            # handlers were set hit Python's default handler inside a fork hook (random's
            # reseed) and printed a traceback; forked with the stop signals blocked, the child
            # takes them once worker_lifetime has set its handlers and unblocked them.
            old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
            try:
                futures = [pool.submit(_run_chunk, fn, items[: size])]
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
            futures += [pool.submit(_run_chunk, fn, items[i : i + size]) for i in starts[1:]]
            pending = collections.deque(zip(starts, futures, strict=True))
            del futures  # a future keeps its result: each is let go once its items are given out
            while pending:
                i, f = pending.popleft()
                done = f.result()
                del f
                bar.update(sum(count(x) for x in items[i : i + size]))
                while done:
                    yield done.pop(0)
        except BaseException:  # GeneratorExit too: a caller that stops early stops the workers
            _stop(pool)
            raise
        pool.shutdown(wait=True)


def _map_ray(fn, items, workers, bar, initializer, initargs, count):
    from .extras import require

    require("ray")  # the CLIs check before any work; a library caller is told here
    import ray
    started = False
    if not ray.is_initialized():
        # An existing cluster is joined through RAY_ADDRESS; otherwise a local one is started
        # (Ray's own processes die with this one).
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
        started = True
    try:

        def _call(batch):
            if initializer is not None:
                initializer(*initargs)
            return [fn(x) for x in batch]

        remote = ray.remote(_call)
        size = max(1, len(items) // (workers * 4) or 1)
        batches = [items[i : i + size] for i in range(0, len(items), size)]
        refs = [remote.remote(b) for b in batches]
        results: list[Any] = [None] * len(refs)
        index = {r: i for i, r in enumerate(refs)}
        pending = list(refs)
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    results[index[ref]] = ray.get(ref)
                    bar.update(sum(count(x) for x in batches[index[ref]]))
        except BaseException:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=True)
            raise
        return [x for batch in results for x in batch]
    finally:
        if started:
            ray.shutdown()


__all__ = ["EXECUTORS", "default_workers", "iter_items", "map_items", "on_worker_exit", "worker_lifetime"]
