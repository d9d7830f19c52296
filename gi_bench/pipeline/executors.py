"""Executors: run one task function over many argument tuples, yielding results as they finish.

The contract a backend implements (`Executor`): ``map_unordered(fn, items)`` calls
``fn(*item)`` once per item and yields ``(item, result)`` in completion order. `fn` is a
module-level function and every item holds only picklable values, so a backend may run the
calls in other processes or on other machines (a Dask executor plugs in here: submit
``fn(*item)`` per item, yield from ``as_completed``). Callers must not depend on the order:
the dataset code sorts everything it writes. ``start()`` may be called first to acquire
resources that can fail for reasons the user must fix (e.g. an unreachable scheduler), so
such errors come before anything is written; backends start lazily otherwise.

`LocalExecutor` runs the calls in ``workers`` processes started with the "spawn" method.
Each worker is single-threaded (OMP/OpenBLAS/MKL thread counts are set to 1 before numpy
is imported there), so numeric results never depend on thread scheduling, and workers die
with their parent (Linux ``PR_SET_PDEATHSIG``), so a killed run leaves no stray writer.

`DaskExecutor` runs one Dask task per call, on a `distributed.LocalCluster` of ``workers``
single-threaded worker processes that it starts and stops itself, or on an existing cluster
(``address``, a ``tcp://HOST:PORT`` scheduler address) that it only connects to. A worker
that dies mid-task has its tasks rescheduled on the others by the scheduler; task functions
must therefore be safe to run twice (the scene task commits atomically and never replaces
a complete folder, so a rerun is harmless).

This module imports nothing heavy at module level: worker processes import it first and
set the thread variables before numpy loads, and dask is imported only by `DaskExecutor`.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
from collections.abc import Callable, Iterable, Iterator
from typing import Any
from urllib.parse import urlsplit

from gi_bench.errors import GiBenchError, UsageError

THREAD_ENV_VARS: tuple[str, ...] = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)

# Dr.Jit (Mitsuba) runs its own thread pool; workers get cores // workers threads each, so
# workers × threads per worker equals the machine's cores and nothing is oversubscribed.
RENDER_THREADS_ENV = "GI_BENCH_RENDER_THREADS"


# A user's override of the threads per worker (e.g. 1 to compare single-threaded workers).
# Distinct from RENDER_THREADS_ENV, which Dask's nanny may leave set in the parent process.
THREADS_PER_WORKER_ENV = "GI_BENCH_THREADS_PER_WORKER"


def render_threads(workers: int) -> int:
    """Dr.Jit threads per worker: cores // workers, or GI_BENCH_THREADS_PER_WORKER when set."""
    given = os.environ.get(THREADS_PER_WORKER_ENV, "")
    if given.isdigit() and int(given) > 0:
        return int(given)
    return max(1, (os.cpu_count() or 1) // max(1, int(workers)))


# Set in worker processes: the pid of the process that started the worker. Tasks compare
# it with os.getppid() before committing their output, so a worker whose parent died
# (e.g. SIGKILL on a platform without PDEATHSIG) does not keep publishing results.
_PARENT_PID: int | None = None


def parent_alive() -> bool:
    """False in a worker whose parent process has gone; True elsewhere."""
    return _PARENT_PID is None or os.getppid() == _PARENT_PID


def _init_worker(parent_pid: int, threads: int = 1) -> None:
    global _PARENT_PID
    for name in THREAD_ENV_VARS:
        os.environ[name] = "1"
    os.environ[RENDER_THREADS_ENV] = str(threads)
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

    def start(self) -> None:
        """Acquire workers or connections now (optional; idempotent)."""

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
                initargs=(os.getpid(), render_threads(self.workers)),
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


# --- Dask ----------------------------------------------------------------------------------------

DASK_INSTALL_HINT = 'pip install "dask[distributed]"'
# Retries of a task that raised (e.g. a transient file-system error). Tasks whose worker
# died are rescheduled by the scheduler without counting against this (it gives up on a
# task after `distributed.scheduler.allowed-failures` such deaths, raising KilledWorker).
DASK_TASK_RETRIES = 2


def check_dask_address(address: Any) -> str | None:
    """Why `address` is not a scheduler address ``tcp://HOST:PORT``, or None when it is."""
    problem = (f"--dask-address must look like tcp://HOST:PORT, got {address!r}; "
               "pass the address that 'dask scheduler' prints")
    if not isinstance(address, str) or not address:
        return problem
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError:
        return problem
    if (parts.scheme != "tcp" or not parts.hostname or port is None or not 0 < port < 65536
            or parts.username is not None or parts.password is not None
            or parts.path not in ("", "/") or parts.query or parts.fragment or address != address.strip()):
        return problem
    return None


def _import_distributed():
    """The `distributed` module, or a one-line UsageError telling how to install it."""
    try:
        import distributed
    except ImportError:
        raise UsageError(f"--executor dask needs the dask and distributed packages; "
                         f"install them with {DASK_INSTALL_HINT}") from None
    return distributed


def dask_setup(worker) -> None:
    """Dask preload hook, run in each worker process of a cluster `DaskExecutor` starts:
    Ctrl-C reaches the whole process group, and the parent alone decides what to do (it
    shuts the cluster down), as with the local executor's workers."""
    import signal

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


class _SingleThreadedEnviron:
    """Temporarily set the thread variables to 1 in this process's environment.

    Dask worker processes are spawned and import numpy (via distributed itself) before the
    Nanny's ``env`` reaches them, so the variables must already be in the environment they
    inherit. The Nanny records them at construction (``distributed.nanny.pre-spawn-environ``,
    which the OS environment overrides) and sets them again before every restart.
    """

    def __enter__(self):
        self.saved = {name: os.environ.get(name) for name in THREAD_ENV_VARS}
        os.environ.update({name: "1" for name in THREAD_ENV_VARS})
        return self

    def __exit__(self, *exc) -> None:
        for name, value in self.saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


class _SigintHeldBack:
    """Block SIGINT in this (main) thread while a local cluster starts.

    Threads started meanwhile (the cluster's event loop, which spawns every worker process,
    restarts included) inherit the blocked mask, and so do those processes: a Ctrl-C never
    reaches a worker, not even while it starts up, and the parent shuts the cluster down.
    A SIGINT that arrives meanwhile is delivered to this thread when the block is lifted.
    """

    def __enter__(self):
        import signal

        self.saved = None
        if hasattr(signal, "pthread_sigmask") and threading.current_thread() is threading.main_thread():
            try:  # it unblocks SIGINT when it starts, so start it first
                from multiprocessing import resource_tracker

                resource_tracker.ensure_running()
            except (ImportError, OSError):
                pass
            self.saved = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        return self

    def __exit__(self, *exc) -> None:
        import signal

        if self.saved is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self.saved)


class DaskExecutor(Executor):
    """One Dask task per call of `fn`: on a local cluster of `workers` single-threaded
    processes (started here, closed by `close()`), or, with `address`, on the existing
    cluster of that scheduler (connected to, never closed; `workers` is then unused).

    `connect_timeout` (seconds) bounds the wait for a remote scheduler; None uses Dask's
    ``distributed.comm.timeouts.connect`` setting (e.g. ``DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s``).
    """

    name = "dask"

    def __init__(self, workers: int = 1, address: str | None = None, retries: int = DASK_TASK_RETRIES,
                 connect_timeout: float | None = None) -> None:
        if workers < 1:
            raise ValueError("workers must be >= 1")
        if address is not None:
            problem = check_dask_address(address)
            if problem:
                raise UsageError(problem)
        _import_distributed()  # a missing install is reported before anything else happens
        self.workers = int(workers)
        self.address = address
        self.retries = int(retries)
        self.connect_timeout = connect_timeout
        self._client = None
        self._cluster = None

    @property
    def client(self):
        """The `distributed.Client` (after `start()`), e.g. to inspect the cluster."""
        return self._client

    def start(self) -> None:
        """Connect to the scheduler, or start the local cluster. Idempotent."""
        if self._client is not None:
            return
        distributed = _import_distributed()
        if self.address is not None:
            self._client = self._connect(distributed)
        else:
            self._start_local_cluster(distributed)

    def _connect(self, distributed):
        import dask

        timeout = self.connect_timeout
        if timeout is None:
            timeout = dask.config.get("distributed.comm.timeouts.connect")
        try:
            return distributed.Client(self.address, timeout=timeout, set_as_default=False)
        except Exception as exc:  # OSError/TimeoutError for no answer, others for a non-Dask peer
            reason = " ".join(str(exc).split()) or type(exc).__name__
            raise GiBenchError(
                f"cannot reach the Dask scheduler at {self.address} ({reason}); "
                "start one with 'dask scheduler' or drop --dask-address"
            ) from None

    def _start_local_cluster(self, distributed) -> None:
        import dask

        one = {name: "1" for name in THREAD_ENV_VARS}
        one[RENDER_THREADS_ENV] = str(render_threads(self.workers))
        pre_spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **one}
        with _SingleThreadedEnviron(), dask.config.set({"distributed.nanny.pre-spawn-environ": pre_spawn}), \
                _SigintHeldBack():
            try:
                self._cluster = distributed.LocalCluster(
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    silence_logs=logging.ERROR,
                    memory_limit=0,  # like the local executor: no nanny memory kills
                    env=one,
                    preload=[__name__],  # runs dask_setup() above in every worker
                )
            except Exception as exc:
                cause = exc.__cause__ or exc
                reason = " ".join(str(cause).split())[:200] or type(cause).__name__
                raise GiBenchError(
                    f"cannot start a local Dask cluster of {self.workers} worker(s) ({reason}); "
                    "a script that calls gi-bench must guard its code with if __name__ == '__main__', "
                    "or use --executor local"
                ) from None
        # (a Ctrl-C held back above is raised on leaving the block; the caller's close() then
        # shuts the cluster down)
        self._client = distributed.Client(self._cluster, set_as_default=False)

    def map_unordered(self, fn, items):
        items = list(items)
        if not items:
            return
        self.start()
        distributed = _import_distributed()
        client = self._client
        futures = {client.submit(fn, *item, pure=False, retries=self.retries): item for item in items}
        try:
            for fut in distributed.as_completed(list(futures), loop=client.loop):
                item = futures.pop(fut)
                yield item, self._result(distributed, fut)
        except BaseException:
            if futures:
                try:
                    client.cancel(list(futures))
                except Exception:
                    pass
            raise

    def _result(self, distributed, fut):
        import dask

        try:
            return fut.result()
        except distributed.KilledWorker:
            allowed = dask.config.get("distributed.scheduler.allowed-failures")
            raise GiBenchError(
                f"a task's Dask worker died {allowed + 1} times (e.g. out of memory); "
                "check the workers' logs and rerun to resume"
            ) from None
        except distributed.CancelledError:
            where = f"the Dask scheduler at {self.address}" if self.address else "the local Dask cluster"
            raise GiBenchError(
                f"a task was cancelled by {where} (scheduler gone or restarted?); rerun to resume"
            ) from None

    def close(self, cancel: bool = False) -> None:
        """Disconnect; a cluster started here is shut down (its running tasks stop at once:
        their scratch folders are cleaned by the next run). A remote cluster is left
        running: queued tasks are dropped with the connection, running ones finish."""
        client, cluster = self._client, self._cluster
        self._client = self._cluster = None
        if client is not None:
            try:
                client.close()
            except Exception:
                pass
        if cluster is not None:
            try:
                cluster.close()
            except Exception:
                pass


EXECUTORS: dict[str, Callable[..., Executor]] = {
    "local": LocalExecutor,
    "dask": DaskExecutor,
}


def make_executor(name: str, workers: int, **options: Any) -> Executor:
    """The executor registered as `name` (an explicit list, with a did-you-mean error).

    `options` go to its constructor (e.g. ``address=`` for "dask")."""
    try:
        factory = EXECUTORS[name]
    except KeyError:
        import difflib

        from gi_bench.errors import UsageError

        close = difflib.get_close_matches(name, list(EXECUTORS), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UsageError(f"unknown executor {name!r}{hint}; choose one of: {', '.join(EXECUTORS)}") from None
    return factory(workers, **options)
