"""Throughput of `gi-bench generate` with 1 and 2 local worker processes (each single-threaded).

Usage: python perf/bench_workers.py --preset small --scenes 8 --repeat 3
Reports the median wall time of each and the ratio (target: 2 workers ≥ 1.7× one worker).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402

# every worker single-threaded, Dr.Jit (Mitsuba) included, as the targets are stated
SINGLE_THREADED = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                   "GI_BENCH_THREADS_PER_WORKER": "1"}
EXTRA: list[str] = []  # extra `gi-bench generate` flags (e.g. --no-references)


def run(preset: str, scenes: int, workers: int) -> float:
    exe = Path(sys.executable).with_name("gi-bench")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([str(exe), "generate", "--out", str(Path(tmp) / "d"), "--preset", preset,
                        "--num-scenes", str(scenes), *EXTRA, "--workers", str(workers)],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       env=SINGLE_THREADED)
        return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="small")
    ap.add_argument("--scenes", type=int, default=8)
    ap.add_argument("--no-references", action="store_true", default=True,
                    help="time generation without the Mitsuba references")
    ap.add_argument("--references", dest="no_references", action="store_false")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    if args.no_references:
        EXTRA.append("--no-references")
    one, two = [], []
    for _ in range(args.repeat):  # interleave so drift on a noisy machine hits both
        one.append(run(args.preset, args.scenes, 1))
        two.append(run(args.preset, args.scenes, 2))
        print(f"1 worker {one[-1]:.1f} s, 2 workers {two[-1]:.1f} s", flush=True)
    m1, m2 = statistics.median(one), statistics.median(two)
    emit({"bench": "workers", "preset": args.preset, "scenes": args.scenes, "repeat": args.repeat,
          "median_1_worker_s": m1, "median_2_workers_s": m2, "speedup": m1 / m2})


if __name__ == "__main__":
    main()
