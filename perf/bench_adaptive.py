"""Adaptive sampling against fixed spp: samples needed for the same 95th-percentile error.

Usage: python perf/bench_adaptive.py [--preset small] [--index 1] [--queries 4000] [--target 0.05]
                                     [--schedules predict,doubling] [--stop-on luminance] [--seeds 1]
On a generated scene's query points: (1) the adaptive estimator at `--target` (max spp 4096)
gives a 95th-percentile relative standard error e95 and a sample total S_adaptive; (2) a
fixed-spp pilot (256 spp) measures each point's per-sample relative standard deviation σ_i,
so a fixed budget of n spp per point has relative errors σ_i/√n; the n that gives the same
e95 is (p95(σ)/e95)², and S_fixed = points · n; (3) a fixed run at that n checks the
prediction, and when the fixed run's e95 is still above the adaptive one, n is corrected once
by the measured ratio and rerun. Target (issue 3): S_fixed / S_adaptive ≥ 2.

Every schedule in `--schedules` (`estimate_irradiance(schedule=...)`) is measured in the same
run against the same pilot; `--seeds K` repeats each schedule's adaptive run (and its fixed
comparison) with K seeds and reports the median ratio. Sample counts do not depend on the
machine's speed, only on the seeds. The top-level fields describe the first schedule.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit  # noqa: E402

LUM = np.array([0.2126, 0.7152, 0.0722])


def rel_err(est):
    y = est.irradiance.astype(np.float64) @ LUM
    sy = np.sqrt((est.stderr.astype(np.float64) ** 2) @ LUM**2)
    return np.divide(sy, y, out=np.zeros_like(y), where=y > 0)


def compare(ms, p, n, sigma_of, args, schedule: str, seed: int) -> dict:
    """One adaptive run and the fixed spp that reaches its e95 (module docstring, steps 1-3)."""
    from gi_bench.render.estimator import estimate_irradiance

    adaptive = estimate_irradiance(ms, p, n, target_rel_error=args.target, min_spp=32, max_spp=4096,
                                   seed=seed, schedule=schedule, stop_on=args.stop_on)
    ok = adaptive.valid & (adaptive.irradiance @ LUM > 0)
    e95 = float(np.percentile(rel_err(adaptive)[ok], 95))
    s_adaptive = int(adaptive.spp[ok].sum())
    sigma = sigma_of(ok)
    n_fixed = int(math.ceil((np.percentile(sigma, 95) / e95) ** 2))
    fixed = estimate_irradiance(ms, p, n, target_rel_error=1e-9, min_spp=n_fixed, max_spp=n_fixed, seed=seed + 2)
    e95_fixed = float(np.percentile(rel_err(fixed)[ok], 95))
    first_guess = (n_fixed, e95_fixed)
    if e95_fixed > e95:  # the pilot's σ is itself noisy: correct once with the measured error
        n_fixed = int(math.ceil(n_fixed * (e95_fixed / e95) ** 2))
        fixed = estimate_irradiance(ms, p, n, target_rel_error=1e-9, min_spp=n_fixed, max_spp=n_fixed,
                                    seed=seed + 3)
        e95_fixed = float(np.percentile(rel_err(fixed)[ok], 95))
    s_fixed = int(ok.sum()) * n_fixed
    print(f"{schedule} (seed {seed}): e95 {e95:.4f}, {s_adaptive} samples, {adaptive.rounds} rounds; fixed "
          f"{n_fixed} spp: e95 {e95_fixed:.4f}, {s_fixed} samples; ratio {s_fixed / s_adaptive:.2f}", flush=True)
    return {"schedule": schedule, "seed": seed, "points": int(ok.sum()), "e95_adaptive": e95,
            "samples_adaptive": s_adaptive, "rounds": adaptive.rounds, "seconds_adaptive": adaptive.seconds,
            "fixed_spp": n_fixed, "e95_fixed": e95_fixed, "samples_fixed": s_fixed, "ratio": s_fixed / s_adaptive,
            "converged_fraction": float((rel_err(adaptive)[ok] <= args.target).mean()),
            "first_fixed_guess": {"spp": first_guess[0], "e95": first_guess[1]}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="small")
    ap.add_argument("--index", type=int, default=1)
    ap.add_argument("--queries", type=int, default=4000)
    ap.add_argument("--target", type=float, default=0.05)
    ap.add_argument("--schedules", default="predict,doubling")
    ap.add_argument("--stop-on", default="luminance")
    ap.add_argument("--seeds", type=int, default=1)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from gi_bench.generators import generate_scene, scene_rng
    from gi_bench.points import sample_query_points
    from gi_bench.render.estimator import estimate_irradiance
    from gi_bench.render.mitsuba_scene import to_mitsuba

    scene = generate_scene(args.preset, 0, args.index)
    q = sample_query_points(scene, args.queries, scene_rng(args.preset, 0, args.index, "query_points")).values
    ms = to_mitsuba(scene).mi_scene
    p, n = q[:, :3], q[:, 3:6]
    pilot = estimate_irradiance(ms, p, n, target_rel_error=1e-9, min_spp=256, max_spp=256, seed=2)
    pilot_rel = rel_err(pilot)

    def sigma_of(ok):
        return pilot_rel[ok] * math.sqrt(256)

    runs = {}
    for schedule in args.schedules.split(","):
        runs[schedule] = [compare(ms, p, n, sigma_of, args, schedule, 1 + 10 * k) for k in range(args.seeds)]
    summary = {}
    for schedule, rs in runs.items():
        summary[schedule] = {"ratio_median": float(np.median([r["ratio"] for r in rs])),
                             "ratios": [r["ratio"] for r in rs],
                             "samples_adaptive_median": float(np.median([r["samples_adaptive"] for r in rs])),
                             "rounds_median": float(np.median([r["rounds"] for r in rs]))}
        print(f"{schedule}: median ratio {summary[schedule]['ratio_median']:.2f} over {len(rs)} seed(s)")
    first = runs[args.schedules.split(",")[0]][0]
    emit({"bench": "adaptive", "preset": args.preset, "index": args.index, "target": args.target,
          "stop_on": args.stop_on, **{k: v for k, v in first.items() if k != "seed"},
          "ratio": summary[first["schedule"]]["ratio_median"], "summary": summary,
          "runs": {s: rs for s, rs in runs.items()}})


if __name__ == "__main__":
    main()
