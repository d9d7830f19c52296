"""perf/bench_dask.py --steady: which scenes count as run beside a busy worker.

The steady-state Dask figure in perf/RESULTS.md rests on `coverage` (the share of a task during
which the other worker ran a task) and `_settled` (when the 2-worker run may be stopped); both
read nothing but run.json records, so they are checked here on made-up records.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

PERF = Path(__file__).resolve().parents[2] / "perf"


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(PERF))
    try:
        spec = importlib.util.spec_from_file_location("bench_dask", PERF / "bench_dask.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.path.remove(str(PERF))


def rec(worker: str, start: float, end: float) -> dict:
    def stamp(s: float) -> str:
        return f"2026-12-18T10:{int(s) // 60:02d}:{s % 60:09.6f}Z"

    return {"status": "generated", "worker": worker, "wall_s": end - start,
            "started_utc": stamp(start), "finished_utc": stamp(end)}


def test_coverage_counts_only_the_other_workers_tasks(bench):
    runs = {"a0": rec("h:1", 0, 100), "b0": rec("h:2", 1, 151), "a1": rec("h:1", 100, 300)}
    assert bench.coverage(runs, "a0") == pytest.approx(0.99)  # b0 began 1 s late
    assert bench.coverage(runs, "b0") == pytest.approx(1.0)  # a0 then a1, back to back
    assert bench.coverage(runs, "a1") == pytest.approx(51 / 200)  # b0 ended at 151; nothing after


def test_a_run_is_settled_only_when_the_neighbours_tasks_have_finished(bench):
    wanted = ["a0", "b0"]
    runs = {"a0": rec("h:1", 0, 100), "b0": rec("h:2", 0.5, 150)}
    # a1 (running from 100 s) is not in run.json yet: b0's last 50 s are not known to be covered
    assert not bench._settled(runs, wanted, workers=2)
    runs["a1"] = rec("h:1", 100, 260)
    assert bench._settled(runs, wanted, workers=2)
    assert not bench._settled({"a0": runs["a0"]}, wanted, workers=2)  # b0 not done
    assert bench._settled({"a0": runs["a0"], "a1": runs["a1"]}, ["a0", "a1"], workers=1)
