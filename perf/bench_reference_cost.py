"""Cost of `paper`-scale references on this CPU, measured on a query subset and projected.

Usage: python perf/bench_reference_cost.py [--scenes 1] [--subset 32768] [--view-res 128]
For `paper` scene i: the 2,097,152 query points are sampled, a uniformly random subset of
`--subset` of them gets references at the preset's settings (2 % target, 32–4096 spp), and
the wall time and samples are scaled by 2,097,152 / subset (the estimator's cost per point
does not depend on how many points share a launch beyond batching). Reported: measured
seconds, samples, paths/s, the projected seconds per scene, and the projected machine-hours
and core-hours for the preset's 14,000 scenes.

Views: one of the scene's cameras is rendered at `--view-res`² (raster queries with their
references at the same settings, and the `mi.render` image at the preset's spp) and its
times are scaled by the pixel ratio to the preset's resolution (512², cost per pixel does not
depend on the resolution beyond batching), times the preset's views (4) per scene. `--view-res
0` skips the views.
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
    ap.add_argument("--view-res", type=int, default=128)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from gi_bench.generators import generate_scene, get_preset, scene_rng
    from gi_bench.points import sample_query_points
    from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth
    from gi_bench.render.mitsuba_scene import to_mitsuba
    from gi_bench.render.views import place_cameras, render_view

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
        row = {"scene": i, "seconds": wall, "samples": gt.stats["spp_total"],
               "paths_per_s": gt.stats["timing"]["paths_per_s"], "spp_median": gt.stats["spp_median"],
               "rel_error_p95": gt.stats["rel_error_p95"], "converged": gt.stats["converged_fraction"],
               "dropped": sum(gt.stats["dropped"].values()), "queries_projected_s": wall * scale}
        total = wall * scale
        if args.view_res > 0 and preset.views > 0:
            camera = place_cameras(scene, 1, scene_rng("paper", 0, i, "cameras"))[0]
            view = render_view(to_mitsuba(scene), camera, args.view_res, args.view_res, view_id="view_00",
                               target_rel_error=preset.reference_target_rel_error, min_spp=preset.reference_min_spp,
                               max_spp=preset.reference_max_spp, seed=11, pt_spp=preset.view_pt_spp)
            pixel_scale = preset.view_width * preset.view_height / args.view_res**2
            sec = view.stats.get("seconds", {})
            gt_s = float(sec.get("raster", 0.0)) + float(sec.get("ground_truth", 0.0))
            row["view"] = {"resolution": args.view_res, "queries": int(len(view.queries)),
                           "ground_truth_s": gt_s, "ground_truth_samples": int(view.spp.sum()),
                           "spp_median": float(np.median(view.spp)) if len(view.spp) else 0.0,
                           "path_traced_s": float(view.pt_seconds), "pt_spp": int(view.pt_spp),
                           "projected_s_per_view": (gt_s + float(view.pt_seconds)) * pixel_scale,
                           "projected_pt_s_per_view": float(view.pt_seconds) * pixel_scale}
            row["views_projected_s"] = row["view"]["projected_s_per_view"] * preset.views
            total += row["views_projected_s"]
        per_scene.append(total)
        rows.append(row)
        print(f"scene {i}: {rows[-1]} -> {per_scene[-1]:.0f} s per full scene", flush=True)
    med = statistics.median(per_scene)
    cores = os.cpu_count() or 1
    emit({"bench": "reference_cost", "preset": "paper", "subset": args.subset, "scenes": rows,
          "projected_s_per_scene": med, "projected_machine_hours_14k": med * preset.num_scenes / 3600,
          "projected_core_hours_14k": med * preset.num_scenes * cores / 3600, "cores": cores})


if __name__ == "__main__":
    main()
