"""Throughput of `gi-bench generate --executor dask` with 1 and 2 workers (a LocalCluster of
single-threaded worker processes that the run starts and stops itself).

Usage: python perf/bench_dask.py --preset small --scenes 16 --repeat 2 [--no-local]
Reports the median wall time of each (cluster start-up and shutdown included), the ratio,
and, unless --no-local, the local executor with 2 workers as a baseline for Dask's overhead.

    python perf/bench_dask.py --preset small --steady

measures steady-state throughput instead, for presets whose scenes are too slow to run many:
one worker renders the first two scenes of the preset; then two workers render the first four
and the run is stopped once the first two are done and so are the tasks that ran beside them.
Each task's start and end (run.json) show which scenes ran while the other worker was busy the
whole time; over those scenes

    speedup = 2 * sum(seconds alone) / sum(seconds beside a busy worker)

which is the ratio of scenes per hour that two workers keep up against one, without the
start-up and tail effects that make wall-time ratios of a few unequal scenes meaningless.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import SINGLE_THREADED_ENV, add_reference_flags, emit, machine, time_generate  # noqa: E402


def _utc(text: str) -> datetime:
    return datetime.strptime(text, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=UTC)


def _scene_runs(out: Path) -> dict:
    """scene id -> that scene's record in the newest run of out/run.json ({} until written)."""
    try:
        runs = json.loads((out / "run.json").read_text())["runs"]
    except (OSError, ValueError, KeyError):
        return {}
    return {sid: rec for sid, rec in runs[-1]["scenes"].items() if rec.get("status") == "generated"} if runs else {}


def _settled(runs: dict, wanted: list[str], workers: int) -> bool:
    """Every wanted scene is done and, with 2+ workers, was beside a busy worker the whole time as
    far as the finished tasks show (a neighbour's task still running is not in run.json yet)."""
    if not set(wanted) <= set(runs):
        return False
    return workers == 1 or all(coverage(runs, sid) >= MIN_COVERAGE for sid in wanted)


def run_until(preset: str, scenes: int, workers: int, wanted: list[str], tmp: Path) -> dict:
    """Run `generate --executor dask` until every scene in `wanted` is done and (2+ workers)
    the tasks that ran beside them are done too, or the run ends; then interrupt it (Ctrl-C, so
    it shuts its cluster down). Returns the run's per-scene records."""
    exe = Path(sys.executable).with_name("gi-bench")
    out = tmp / f"d{workers}"
    cmd = [str(exe), "generate", "--out", str(out), "--preset", preset, "--num-scenes", str(scenes),
           "--workers", str(workers), "--executor", "dask"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, **SINGLE_THREADED_ENV}, start_new_session=True)
    try:
        while proc.poll() is None and not _settled(_scene_runs(out), wanted, workers):
            time.sleep(2.0)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    runs = _scene_runs(out)
    missing = [sid for sid in wanted if sid not in runs]
    if missing:
        raise SystemExit(f"bench_dask: the {workers}-worker run ended without {missing} (rc {proc.returncode})")
    return runs


def coverage(runs: dict, sid: str) -> float:
    """The fraction of scene `sid`'s task during which another worker was running a task."""
    me = runs[sid]
    start, end = _utc(me["started_utc"]), _utc(me["finished_utc"])
    busy = 0.0
    for k, r in runs.items():  # one worker runs one task at a time, so the other's tasks never overlap
        if k != sid and r.get("worker") != me["worker"]:
            a, b = max(start, _utc(r["started_utc"])), min(end, _utc(r["finished_utc"]))
            busy += max(0.0, (b - a).total_seconds())
    return busy / max((end - start).total_seconds(), 1e-9)


# a scene counts as run "beside a busy worker" when the other worker was busy for this share of it
# (the two workers of a fresh cluster start their first tasks a second or so apart)
MIN_COVERAGE = 0.99


def _times(runs: dict, sids: list[str]) -> str:
    return ", ".join(f"{k} {float(runs[k]['wall_s']):.1f} s" for k in sids)


def steady(preset: str) -> None:
    from gi_bench.dataset.layout import scene_id
    from gi_bench.generators.presets import get_preset

    first = [scene_id(s, i) for s, i in get_preset(preset).scene_indices(2)]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        alone = run_until(preset, 2, 1, first, Path(tmp))
        one_wall = time.perf_counter() - t0
        print(f"1 worker: {_times(alone, first)} ({one_wall:.0f} s)", flush=True)
        t0 = time.perf_counter()
        pair = run_until(preset, 4, 2, first, Path(tmp))
        two_wall = time.perf_counter() - t0
    cover = {sid: coverage(pair, sid) for sid in first}
    used = [sid for sid in first if cover[sid] >= MIN_COVERAGE]
    print(f"2 workers: {_times(pair, first)} ({two_wall:.0f} s until stopped); share of each beside a busy "
          f"worker: {', '.join(f'{k} {v:.3f}' for k, v in cover.items())}", flush=True)
    if not used:
        raise SystemExit("bench_dask: no scene ran beside a busy worker the whole time; no steady-state figure")
    alone_s = sum(float(alone[k]["wall_s"]) for k in used)
    pair_s = sum(float(pair[k]["wall_s"]) for k in used)
    emit({"bench": "dask-steady", "preset": preset, "machine": machine(), "load_avg_1min": os.getloadavg()[0],
          "scenes": used, "alone_s": {k: alone[k]["wall_s"] for k in used},
          "beside_busy_s": {k: pair[k]["wall_s"] for k in used},
          "workers_of_pair": sorted({pair[k]["worker"] for k in first}), "coverage": cover,
          "one_worker_wall_s": one_wall, "two_workers_wall_until_stopped_s": two_wall,
          "speedup": 2.0 * alone_s / pair_s})


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="small")
    ap.add_argument("--scenes", type=int, default=16)
    add_reference_flags(ap, default_references=True)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--no-local", action="store_true", help="skip the local-executor baseline")
    ap.add_argument("--steady", action="store_true", help="steady-state throughput per scene (see the docstring)")
    args = ap.parse_args()
    if args.steady:
        steady(args.preset)
        return
    one, two, local = [], [], []
    for _ in range(args.repeat):  # interleave so drift on a noisy machine hits all
        one.append(time_generate(args.preset, args.scenes, 1, "dask", args.references))
        two.append(time_generate(args.preset, args.scenes, 2, "dask", args.references))
        line = f"dask 1 worker {one[-1]:.1f} s, dask 2 workers {two[-1]:.1f} s"
        if not args.no_local:
            local.append(time_generate(args.preset, args.scenes, 2, "local", args.references))
            line += f", local 2 workers {local[-1]:.1f} s"
        print(line, flush=True)
    m1, m2 = statistics.median(one), statistics.median(two)
    result = {"bench": "dask", "preset": args.preset, "scenes": args.scenes, "repeat": args.repeat,
              "machine": machine(), "load_avg_1min": os.getloadavg()[0],
              "median_dask_1_worker_s": m1, "median_dask_2_workers_s": m2, "speedup": m1 / m2}
    if local:
        result["median_local_2_workers_s"] = statistics.median(local)
    emit(result)


if __name__ == "__main__":
    main()
