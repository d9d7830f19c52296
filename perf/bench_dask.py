"""Throughput of `gi-bench generate --executor dask` with 1 and 2 workers (a LocalCluster of
single-threaded worker processes that the run starts and stops itself).

Usage: python perf/bench_dask.py --preset small --scenes 16 --repeat 2 [--no-local]
Reports the median wall time of each (cluster start-up and shutdown included), the ratio,
and, unless --no-local, the local executor with 2 workers as a baseline for Dask's overhead.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import add_reference_flags, emit, machine, time_generate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="small")
    ap.add_argument("--scenes", type=int, default=16)
    add_reference_flags(ap, default_references=True)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--no-local", action="store_true", help="skip the local-executor baseline")
    args = ap.parse_args()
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
