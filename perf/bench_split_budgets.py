"""Reference budgets per split (issue 13): what a dataset's references cost with each split's settings
against one setting for every split, and how long a `small` train scene takes.

Usage: python perf/bench_split_budgets.py [--subset 16384] [--view-res 64] [--small-repeat 3]
                                           [--bias-points 2000] [--bias-seeds 8]

1. `paper`, projected to the preset's default dataset (14,000 scenes: 13,790 train, 105 val, 105
   test). On train scene 0, a uniformly random subset of `--subset` of its 2,097,152 query points
   gets references twice, same points and seed: at the preset's flat setting (2 %, 32–4096 spp, what
   every split used before) and at the train split's (`Preset.settings("train")`). One camera's view
   is rendered at `--view-res`² at the flat setting and scaled by the pixel ratio to 512² (per pixel,
   the raster's cost does not depend on the resolution beyond batching), times the preset's views.
   Per scene: before = 2,097,152 queries at the flat setting + 4 views, every split; after = a train
   scene's queries at the train setting (no views) and a val/test scene's 131,072 queries at the flat
   setting (the val/test setting is the flat one) + 4 views. The figure is the ratio of the whole
   dataset's cost, in samples (machine-independent) and in seconds (this CPU); core-hours = seconds ×
   cores.
2. `small` train scene: wall time of `gi-bench generate --preset small --num-scenes 1` (one train
   scene with references, process start-up included) into a fresh folder, median of `--small-repeat`.
3. Stopping bias at the train setting: `--bias-points` query points of `small` val scene 1,000,000
   estimated at the train setting with `--bias-seeds` seeds, and at a fixed spp of the same mean
   budget (no stopping rule) with as many seeds, both against one fixed 4,096-spp reference, all with
   generate's emitter selection; the difference of the two arms' pooled relative deviations is the
   stopping bias (the reference's own error cancels), and each arm's z-scores show how far its
   standard errors can be trusted.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402

LUM = np.array([0.2126, 0.7152, 0.0722])


def paper_costs(subset: int, view_res: int) -> dict:
    from gi_bench.generators import generate_scene, get_preset, scene_rng
    from gi_bench.points import sample_query_points
    from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth
    from gi_bench.render.mitsuba_scene import to_mitsuba
    from gi_bench.render.views import place_cameras, render_view

    preset = get_preset("paper")
    flat = ReferenceSettings(target_rel_error=preset.reference_target_rel_error, min_spp=preset.reference_min_spp,
                             max_spp=preset.reference_max_spp, seed=7)
    tr = preset.settings("train")
    train = ReferenceSettings(target_rel_error=tr.target_rel_error, min_spp=tr.min_spp, max_spp=tr.max_spp, seed=7)
    scene = generate_scene(preset, 0, 0)
    q = sample_query_points(scene, preset.query_points, scene_rng("paper", 0, 0, "query_points")).values
    pick = np.sort(np.random.default_rng(0).choice(len(q), subset, replace=False))
    out: dict = {"subset": subset}
    for name, settings in (("flat", flat), ("train", train)):
        t0 = time.perf_counter()
        gt = query_ground_truth(scene, q[pick], settings)
        wall = time.perf_counter() - t0
        out[name] = {"seconds": wall, "samples": int(gt.stats["spp_total"]), "queries": subset,
                     "spp_median": gt.stats["spp_median"], "rel_error_median": gt.stats["rel_error_median"],
                     "rel_error_p95": gt.stats["rel_error_p95"], "paths_per_s": gt.stats["timing"]["paths_per_s"]}
        print(f"paper train scene 0, {subset} queries at the {name} setting: {out[name]}", flush=True)
    camera = place_cameras(scene, 1, scene_rng("paper", 0, 0, "cameras"))[0]
    view = render_view(to_mitsuba(scene), camera, view_res, view_res, view_id="view_00",
                       target_rel_error=flat.target_rel_error, min_spp=flat.min_spp, max_spp=flat.max_spp, seed=11,
                       pt_spp=preset.view_pt_spp)
    sec = view.stats.get("seconds", {})
    pixel_scale = preset.view_width * preset.view_height / view_res**2
    view_s = (float(sec.get("raster", 0.0)) + float(sec.get("ground_truth", 0.0)) + float(view.pt_seconds))
    view_samples = int(view.spp.sum()) + view_res * view_res * int(view.pt_spp)
    out["view"] = {"resolution": view_res, "seconds": view_s, "samples": view_samples,
                   "projected_s": view_s * pixel_scale, "projected_samples": view_samples * pixel_scale}
    print(f"one view at {view_res}²: {out['view']}", flush=True)

    counts = preset.split_counts(preset.num_scenes)
    full, evaluation = preset.query_points, preset.settings("test").query_points
    assert preset.settings("val") == preset.settings("test")
    assert preset.settings("test").target_rel_error == flat.target_rel_error
    for unit in ("seconds", "samples"):
        per_query_flat = out["flat"][unit] / subset
        per_query_train = out["train"][unit] / subset
        views = preset.views * out["view"][f"projected_{'s' if unit == 'seconds' else 'samples'}"]
        before_scene = full * per_query_flat + views
        train_scene = full * per_query_train + (tr.views and views)
        eval_scene = evaluation * per_query_flat + views
        before = preset.num_scenes * before_scene
        after = counts["train"] * train_scene + (counts["val"] + counts["test"]) * eval_scene
        out[unit] = {"before_per_scene": before_scene, "train_scene": train_scene, "eval_scene": eval_scene,
                     "before_dataset": before, "after_dataset": after, "ratio": before / after}
    cores = os.cpu_count() or 1
    out["core_hours_before"] = out["seconds"]["before_dataset"] * cores / 3600
    out["core_hours_after"] = out["seconds"]["after_dataset"] * cores / 3600
    out["split_counts"] = counts
    return out


def small_train_scene(repeat: int) -> dict:
    exe = Path(sys.executable).with_name("gi-bench")
    walls, metas = [], []
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "d"
            t0 = time.perf_counter()
            subprocess.run([str(exe), "generate", "--preset", "small", "--num-scenes", "1", "--out", str(out)],
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            walls.append(time.perf_counter() - t0)
            import json

            metas.append(json.loads((out / "scenes" / "train_0000000" / "meta.json").read_text())["references"])
    ref = metas[0]
    return {"wall_s": walls, "median_s": statistics.median(walls), "queries": ref["queries_kept"],
            "samples": ref["spp_total"], "spp_median": ref["spp_median"], "rel_error_median": ref["rel_error_median"],
            "rel_error_p95": ref["rel_error_p95"]}


def stopping_bias(points: int, seeds: int) -> dict:
    """The train setting's adaptive estimates against fixed-spp estimates of about the same budget (no stopping
    rule, so no stopping bias), both with `seeds` seeds, both against one fixed 4,096-spp reference; the
    difference of the two cancels the reference's own error."""
    from gi_bench.generators import generate_scene, get_preset, scene_rng
    from gi_bench.points import sample_query_points
    from gi_bench.render.emitters import DEFAULT_EMITTER_SAMPLING, selection_weights
    from gi_bench.render.estimator import estimate_irradiance
    from gi_bench.render.mitsuba_scene import to_mitsuba

    preset = get_preset("small")
    st = preset.settings("train")
    index = preset.split_ranges["val"][0]
    scene = generate_scene(preset, 0, index)
    q = sample_query_points(scene, points, scene_rng("small", 0, index, "query_points")).values
    ms = to_mitsuba(scene)
    p, n = q[:, :3], q[:, 3:6]
    # every arm (and the reference) with the emitter selection that generate uses
    w, g = selection_weights(DEFAULT_EMITTER_SAMPLING, ms, scene, p)
    ref = estimate_irradiance(ms, p, n, target_rel_error=1e-9, min_spp=4096, max_spp=4096, seed=1,
                              emitter_weights=w, point_group=g)
    ok = ref.valid & (ref.irradiance @ LUM > 0)
    y_ref = ref.irradiance[ok].astype(np.float64) @ LUM
    se_ref = np.sqrt((ref.stderr[ok].astype(np.float64) ** 2) @ LUM**2)
    arms: dict = {}
    fixed_spp = None
    for arm in ("adaptive", "fixed"):
        rel, zs, spent = [], [], []
        for s in range(seeds):
            if arm == "adaptive":
                est = estimate_irradiance(ms, p, n, target_rel_error=st.target_rel_error, min_spp=st.min_spp,
                                          max_spp=st.max_spp, seed=100 + s, emitter_weights=w, point_group=g)
            else:
                est = estimate_irradiance(ms, p, n, target_rel_error=1e-9, min_spp=fixed_spp, max_spp=fixed_spp,
                                          seed=200 + s, emitter_weights=w, point_group=g)
            y = est.irradiance[ok].astype(np.float64) @ LUM
            se = np.sqrt((est.stderr[ok].astype(np.float64) ** 2) @ LUM**2)
            rel.append(float((y - y_ref).sum() / y_ref.sum()))
            zs.append((y - y_ref) / np.sqrt(se**2 + se_ref**2))
            spent.append(int(est.spp[ok].sum()))
        if arm == "adaptive":
            fixed_spp = max(2, int(round(np.mean(spent) / ok.sum())))
        z = np.concatenate(zs)
        b = np.array(rel)
        arms[arm] = {"samples_mean": float(np.mean(spent)), "rel_vs_reference": b.tolist(),
                     "rel_vs_reference_mean": float(b.mean()), "z_mean": float(z.mean()), "z_std": float(z.std()),
                     "within_2sigma": float((np.abs(z) <= 2).mean())}
    diff = np.array(arms["adaptive"]["rel_vs_reference"]) - np.array(arms["fixed"]["rel_vs_reference"])
    return {"points": int(ok.sum()), "seeds": seeds, "scene": f"val_{index:07d}", "reference_spp": 4096,
            "emitter_sampling": DEFAULT_EMITTER_SAMPLING,
            "fixed_spp": fixed_spp, "arms": arms, "stopping_bias": float(diff.mean()),
            "stopping_bias_se": float(np.sqrt(np.var(arms["adaptive"]["rel_vs_reference"], ddof=1) / seeds
                                              + np.var(arms["fixed"]["rel_vs_reference"], ddof=1) / seeds))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subset", type=int, default=16384)
    ap.add_argument("--view-res", type=int, default=64)
    ap.add_argument("--small-repeat", type=int, default=3)
    ap.add_argument("--bias-points", type=int, default=2000)
    ap.add_argument("--bias-seeds", type=int, default=8)
    ap.add_argument("--parts", default="small,paper,bias", help="which of small, paper, bias to run")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    parts = set(args.parts.split(","))
    result: dict = {"bench": "split_budgets", "cores": os.cpu_count()}
    if "small" in parts:
        result["small_train_scene"] = small_train_scene(args.small_repeat)
        print(f"small train scene: {result['small_train_scene']}", flush=True)
    if "paper" in parts:
        paper = result["paper"] = paper_costs(args.subset, args.view_res)
        print(f"paper dataset: samples ratio {paper['samples']['ratio']:.1f}x, seconds ratio "
              f"{paper['seconds']['ratio']:.1f}x; {paper['core_hours_before']:,.0f} -> "
              f"{paper['core_hours_after']:,.0f} core-hours", flush=True)
    if "bias" in parts:
        result["stopping_bias"] = stopping_bias(args.bias_points, args.bias_seeds)
        print(f"stopping bias at the train setting: {result['stopping_bias']}", flush=True)
    emit(result)


if __name__ == "__main__":
    main()
