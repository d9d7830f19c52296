"""Cost of `paper`-scale references on this CPU, measured on a query subset and projected.

Usage: python perf/bench_reference_cost.py [--scenes 1] [--subset 32768]
For `paper` scene i: the 2,097,152 query points are sampled, a uniformly random subset of
`--subset` of them gets references at the preset's settings (2 % target, 32–4096 spp), and
the wall time and samples are scaled by 2,097,152 / subset (the estimator's cost per point
does not depend on how many points share a launch beyond batching). Reported: measured
seconds, samples, paths/s, the projected seconds per scene, and the projected machine-hours
and core-hours for the preset's 14,000 scenes. Views are not included (see RESULTS.md).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=1)
    ap.add_argument("--subset", type=int, default=32768)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from gi_bench.generators import generate_scene, get_preset, scene_rng
    from gi_bench.points import sample_query_points
    from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth

    preset = get_preset("paper")
    settings = ReferenceSettings(target_rel_error=preset.reference_target_rel_error,
                                 min_spp=preset.reference_min_spp, max_spp=preset.reference_max_spp, seed=7)
    per_scene, rows = [], []
    for i in range(args.scenes):
        scene = generate_scene(preset, 0, i)
        q = sample_query_points(scene, preset.query_points, scene_rng("paper", 0, i, "query_points")).values
        pick = np.random.default_rng(i).choice(len(q), args.subset, replace=False)
        t0 = time.perf_counter()
        gt = query_ground_truth(scene, q[np.sort(pick)], settings)
        wall = time.perf_counter() - t0
        scale = preset.query_points / args.subset
        per_scene.append(wall * scale)
        rows.append({"scene": i, "seconds": wall, "samples": gt.stats["spp_total"],
                     "paths_per_s": gt.stats["timing"]["paths_per_s"], "spp_median": gt.stats["spp_median"],
                     "rel_error_p95": gt.stats["rel_error_p95"], "converged": gt.stats["converged_fraction"],
                     "dropped": sum(gt.stats["dropped"].values())})
        print(f"scene {i}: {rows[-1]} -> {per_scene[-1]:.0f} s per full scene", flush=True)
    med = statistics.median(per_scene)
    cores = os.cpu_count() or 1
    emit({"bench": "reference_cost", "preset": "paper", "subset": args.subset, "scenes": rows,
          "projected_s_per_scene": med, "projected_machine_hours_14k": med * preset.num_scenes / 3600,
          "projected_core_hours_14k": med * preset.num_scenes * cores / 3600, "cores": cores})


if __name__ == "__main__":
    main()
