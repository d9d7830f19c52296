"""Executors: run one task function over many argument tuples, yielding results as they finish.

The contract a backend implements (`Executor`): ``map_unordered(fn, items)`` calls
``fn(*item)`` once per item and yields ``(item, result)`` in completion order. `fn` is a
module-level function and every item holds only picklable values, so a backend may run the
calls in other processes or on other machines (a Dask executor plugs in here: submit
``fn(*item)`` per item, yield from ``as_completed``). Callers must not depend on the order:
the dataset code sorts everything it writes.

`LocalExecutor` runs the calls in ``workers`` processes started with the "spawn" method.
Each worker is single-threaded (OMP/OpenBLAS/MKL thread counts are set to 1 before numpy
is imported there), so numeric results never depend on thread scheduling, and workers die
with their parent (Linux ``PR_SET_PDEATHSIG``), so a killed run leaves no stray writer.

This module imports nothing heavy at module level: worker processes import it first and
set the thread variables before numpy loads.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Iterator
from typing import Any

THREAD_ENV_VARS: tuple[str, ...] = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)

# Set in worker processes: the pid of the process that started the worker. Tasks compare
# it with os.getppid() before committing their output, so a worker whose parent died
# (e.g. SIGKILL on a platform without PDEATHSIG) does not keep publishing results.
_PARENT_PID: int | None = None


def parent_alive() -> bool:
    """False in a worker whose parent process has gone; True elsewhere."""
    return _PARENT_PID is None or os.getppid() == _PARENT_PID


def _init_worker(parent_pid: int) -> None:
    global _PARENT_PID
    for name in THREAD_ENV_VARS:
        os.environ[name] = "1"
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            pr_set_pdeathsig = 1
            libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):
            pass
    # Ctrl-C reaches the whole process group; the parent alone decides what to do.
    import signal as _signal

    _signal.signal(_signal.SIGINT, _signal.SIG_IGN)
    _PARENT_PID = parent_pid
    if os.getppid() != parent_pid:  # parent died before prctl took effect
        os._exit(1)


class Executor:
    """Interface of a task backend. Use as a context manager; `close()` frees its workers."""

    name: str = "base"

    def map_unordered(self, fn: Callable[..., Any], items: Iterable[tuple]) -> Iterator[tuple[tuple, Any]]:
        raise NotImplementedError

    def close(self, cancel: bool = False) -> None:
        pass

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(cancel=exc_type is not None)


class LocalExecutor(Executor):
    """`workers` single-threaded processes on this machine, one task per call of `fn`."""

    name = "local"

    def __init__(self, workers: int = 1) -> None:
        if workers < 1:
            raise ValueError("workers must be >= 1")
        self.workers = int(workers)
        self._pool = None

    def _ensure_pool(self):
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker,
                initargs=(os.getpid(),),
            )
        return self._pool

    def map_unordered(self, fn, items):
        from concurrent.futures import as_completed

        items = list(items)
        if not items:
            return
        pool = self._ensure_pool()
        futures = {pool.submit(fn, *item): item for item in items}
        try:
            for fut in as_completed(futures):
                yield futures[fut], fut.result()
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise

    def close(self, cancel: bool = False) -> None:
        """Wait for the workers to finish; with `cancel`, drop queued tasks and stop the
        running ones at once (their scratch folders are cleaned by the next run)."""
        if self._pool is None:
            return
        pool, self._pool = self._pool, None
        if cancel:
            # ProcessPoolExecutor has no public way to stop running tasks before 3.14.
            processes = list(getattr(pool, "_processes", {}).values())
            pool.shutdown(wait=False, cancel_futures=True)
            for proc in processes:
                try:
                    proc.kill()
                except (OSError, AttributeError):
                    pass
            for proc in processes:
                proc.join(timeout=5)
        else:
            pool.shutdown(wait=True)


EXECUTORS: dict[str, Callable[[int], Executor]] = {
    "local": LocalExecutor,
}


def make_executor(name: str, workers: int) -> Executor:
    """The executor registered as `name` (an explicit list, with a did-you-mean error)."""
    try:
        factory = EXECUTORS[name]
    except KeyError:
        import difflib

        from gi_bench.errors import UsageError

        close = difflib.get_close_matches(name, list(EXECUTORS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UsageError(f"unknown executor {name!r}{hint}; choose one of: {', '.join(EXECUTORS)}") from None
    return factory(workers)
