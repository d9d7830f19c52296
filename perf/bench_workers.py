"""Throughput of `gi-bench generate` with 1 and 2 local worker processes (each single-threaded).

Usage: python perf/bench_workers.py --preset small --scenes 8 --repeat 3
Reports the median wall time of each and the ratio (target: 2 workers ≥ 1.7× one worker).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import add_reference_flags, emit, time_generate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="small")
    ap.add_argument("--scenes", type=int, default=8)
    add_reference_flags(ap, default_references=False)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    one, two = [], []
    for _ in range(args.repeat):  # interleave so drift on a noisy machine hits both
        one.append(time_generate(args.preset, args.scenes, 1, references=args.references))
        two.append(time_generate(args.preset, args.scenes, 2, references=args.references))
        print(f"1 worker {one[-1]:.1f} s, 2 workers {two[-1]:.1f} s", flush=True)
    m1, m2 = statistics.median(one), statistics.median(two)
    emit({"bench": "workers", "preset": args.preset, "scenes": args.scenes, "repeat": args.repeat,
          "median_1_worker_s": m1, "median_2_workers_s": m2, "speedup": m1 / m2})


if __name__ == "__main__":
    main()
