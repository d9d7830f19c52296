"""Point-set sampling at the published scale: 20,000 scene points + 2,097,152 queries.

Usage: python perf/bench_points.py --scenes 3     (target ≤ 10 s per paper scene)
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, peak_rss_mib, single_thread  # noqa: E402

single_thread()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=3)
    args = ap.parse_args()
    from gi_bench.generators import generate_scene, get_preset, scene_rng
    from gi_bench.points import sample_query_points, sample_scene_points

    preset = get_preset("paper")
    times, tris = [], []
    for i in range(args.scenes):
        scene = generate_scene(preset, 0, i)
        t0 = time.perf_counter()
        sp = sample_scene_points(scene, preset.scene_points, scene_rng("paper", 0, i, "scene_points"))
        qp = sample_query_points(scene, preset.query_points, scene_rng("paper", 0, i, "query_points"))
        times.append(time.perf_counter() - t0)
        tris.append(scene.num_triangles)
        assert len(sp.values) == 20_000 and len(qp.values) == 2_097_152
        print(f"scene {i}: {times[-1]:.2f} s, {scene.num_triangles} triangles, {len(scene.solids)} solids", flush=True)
    emit({"bench": "points", "preset": "paper", "scenes": args.scenes, "median_s": statistics.median(times),
          "max_s": max(times), "triangles": tris, "peak_rss_mib": peak_rss_mib()})


if __name__ == "__main__":
    main()
