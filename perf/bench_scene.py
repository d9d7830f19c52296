"""Per-scene cost of one preset: generate + write USD + sample both point sets.

Usage: python perf/bench_scene.py --preset tiny --scenes 5
Runs in this process (run it fresh per preset: peak memory is the process's own).
Targets (issue 2): tiny ≤ 2 s per scene; mega (≥ 1M triangles) ≤ 60 s and ≤ 4 GB peak.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, peak_rss_mib, single_thread  # noqa: E402

single_thread()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--scenes", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    from gi_bench.generators import generate_scene, get_preset, scene_rng
    from gi_bench.points import sample_query_points, sample_scene_points
    from gi_bench.usd import write_usd

    preset = get_preset(args.preset)
    rows = []
    # warm-up: imports and caches (colour-science, pxr plugins) are a one-off per process
    t0 = time.perf_counter()
    generate_scene(preset, args.seed, 999_999)
    warmup = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.scenes):
            t0 = time.perf_counter()
            scene = generate_scene(preset, args.seed, i)
            t1 = time.perf_counter()
            write_usd(scene, Path(tmp) / f"s{i}.usdc", provenance={"preset": preset.name})
            t2 = time.perf_counter()
            sample_scene_points(scene, preset.scene_points, scene_rng(preset.name, args.seed, i, "scene_points"))
            sample_query_points(scene, preset.query_points, scene_rng(preset.name, args.seed, i, "query_points"))
            t3 = time.perf_counter()
            rows.append({"triangles": scene.num_triangles, "generate": t1 - t0, "write": t2 - t1,
                         "sample": t3 - t2, "total": t3 - t0})
            print(f"scene {i}: {rows[-1]}", flush=True)
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    emit({"bench": "scene", "preset": preset.name, "scenes": args.scenes, "median": med,
          "max_total_s": max(r["total"] for r in rows), "min_triangles": min(r["triangles"] for r in rows),
          "peak_rss_mib": peak_rss_mib(), "warmup_s": warmup,
          "scene_points": preset.scene_points, "query_points": preset.query_points})


if __name__ == "__main__":
    main()
