"""The local executor: every item runs once, in single-threaded spawned workers."""

import os

import pytest

from gi_bench.errors import UsageError
from gi_bench.pipeline.executors import (
    RENDER_THREADS_ENV,
    THREAD_ENV_VARS,
    LocalExecutor,
    make_executor,
    render_threads,
)


def _probe(k):
    return k * k, os.getpid(), {name: os.environ.get(name) for name in THREAD_ENV_VARS}


def _boom(k):
    if k == 2:
        raise RuntimeError("boom")
    return k


def test_local_executor_runs_every_item_in_single_threaded_workers():
    with LocalExecutor(workers=2) as ex:
        out = list(ex.map_unordered(_probe, [(k,) for k in range(6)]))
    assert sorted(item[0] for item, _ in out) == list(range(6))
    assert all(result[0] == item[0] ** 2 for item, result in out)
    assert all(result[1] != os.getpid() for _, result in out)
    assert all(set(result[2].values()) == {"1"} for _, result in out)


def test_errors_propagate():
    with pytest.raises(RuntimeError, match="boom"):
        with LocalExecutor(workers=1) as ex:
            list(ex.map_unordered(_boom, [(k,) for k in range(4)]))


def test_registry():
    assert isinstance(make_executor("local", 1), LocalExecutor)
    with pytest.raises(UsageError, match="did you mean 'local'"):
        make_executor("locl", 1)
    with pytest.raises(ValueError):
        LocalExecutor(0)


def _render_threads_in_worker():
    from gi_bench.render.backend import load_mitsuba

    return os.environ.get(RENDER_THREADS_ENV), load_mitsuba()[2].threads


@pytest.mark.parametrize("workers", [1, 2])
def test_workers_share_the_cores_with_mitsuba(workers, monkeypatch):
    # regression: Dr.Jit's pool took every core in every worker, so 2 workers were no faster than 1
    monkeypatch.delenv("GI_BENCH_THREADS_PER_WORKER", raising=False)
    expected = render_threads(workers)
    assert expected == max(1, (os.cpu_count() or 1) // workers)
    with LocalExecutor(workers=workers) as ex:
        out = [result for _, result in ex.map_unordered(_render_threads_in_worker, [()] * workers)]
    assert all(env == str(expected) and threads == expected for env, threads in out), out


def test_threads_per_worker_override(monkeypatch):
    monkeypatch.setenv("GI_BENCH_THREADS_PER_WORKER", "1")
    assert render_threads(1) == 1
    monkeypatch.setenv(RENDER_THREADS_ENV, "7")  # what Dask's nanny may leave behind: ignored
    monkeypatch.delenv("GI_BENCH_THREADS_PER_WORKER")
    assert render_threads(1) == max(1, os.cpu_count() or 1)
