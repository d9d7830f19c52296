"""Throughput of the query-point estimator against `mi.render` of the same scene, equal samples.

Usage: python perf/bench_estimator.py [--res 256] [--spp 64] [--repeat 3]
Scene: a closed 2 m box room (coloured diffuse walls, a floating cube, a one-sided ceiling
light), `path` integrator with max_depth -1 (Russian roulette from depth 5) for both. The
renderer traces res² pixels × spp camera paths (box filter, independent sampler); the
estimator traces res² query points on the room's surfaces × spp probe paths (fixed spp:
min_spp = max_spp), its probe check included in its time. paths/s = paths / seconds, each
timed after a sync, median of `--repeat` runs after one warm-up run of each (kernel compile).
Target (issue): estimator paths/s ≥ 0.9 × renderer paths/s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, peak_rss_mib  # noqa: E402

WALLS = [  # center, inward normal, albedo
    ((1, 1, 0), (0, 0, 1), (0.6, 0.6, 0.6)), ((1, 1, 2), (0, 0, -1), (0.7, 0.7, 0.7)),
    ((0, 1, 1), (1, 0, 0), (0.7, 0.2, 0.2)), ((2, 1, 1), (-1, 0, 0), (0.2, 0.7, 0.2)),
    ((1, 2, 1), (0, -1, 0), (0.5, 0.5, 0.6)), ((1, 0, 1), (0, 1, 0), (0.5, 0.5, 0.5)),
]


def _frame(normal):
    n = np.asarray(normal, float)
    axis = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = axis - n * (axis @ n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u), n


def build_scene(mi, res: int, spp: int):
    T = mi.ScalarTransform4f

    def rect(center, normal, half, albedo, radiance=None):
        u, v, n = _frame(normal)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = u * half, v * half, n, center
        d = {"type": "rectangle", "to_world": T(m.tolist()),
             "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [float(a) for a in albedo]}}}
        if radiance is not None:
            d["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": radiance}}
        return d

    d = {"type": "scene", "integrator": {"type": "path", "max_depth": -1},
         "sensor": {"type": "perspective", "fov": 75,
                    "to_world": T().look_at(origin=[1.0, 0.05, 1.2], target=[1.0, 2.0, 0.8], up=[0, 0, 1]),
                    "sampler": {"type": "independent", "sample_count": spp},
                    "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}}},
         "light": rect((1, 1, 1.99), (0, 0, -1), 0.3, (0, 0, 0), 8.0),
         "block": {"type": "cube", "to_world": T().translate([1.3, 0.7, 0.5]) @ T().scale(0.25),
                   "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.4, 0.5, 0.7]}}}}
    for i, (c, n, a) in enumerate(WALLS):
        d[f"wall{i}"] = rect(c, n, 1.0, a)
    return mi.load_dict(d)


def query_points(m: int, rng: np.random.Generator):
    """m points uniform on the six walls (5 cm from the edges), normals inward, none on the
    ceiling above the light (the 1 cm gap there is rejected as occluded)."""
    face = rng.integers(0, len(WALLS), 2 * m)
    s = rng.uniform(-0.95, 0.95, (2 * m, 2))
    keep = ~((face == 1) & (np.abs(s).max(axis=1) < 0.35))
    face, s = face[keep][:m], s[keep][:m]
    p = np.empty((m, 3))
    n = np.empty((m, 3))
    for i, (c, nn, _) in enumerate(WALLS):
        sel = face == i
        u, v, w = _frame(nn)
        p[sel] = np.asarray(c, float) + s[sel, :1] * u + s[sel, 1:] * v
        n[sel] = w
    return p, n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from gi_bench.render.backend import load_mitsuba
    from gi_bench.render.estimator import estimate_irradiance

    mi, dr, info = load_mitsuba()
    scene = build_scene(mi, args.res, args.spp)
    pixels = args.res * args.res
    p, n = query_points(pixels, np.random.default_rng(0))

    def render(seed: int) -> float:
        t0 = time.perf_counter()
        img = mi.render(scene, spp=args.spp, seed=seed)
        dr.eval(img)
        dr.sync_thread()
        return time.perf_counter() - t0

    def estimate(seed: int) -> tuple[float, int]:
        est = estimate_irradiance(scene, p, n, min_spp=args.spp, max_spp=args.spp, seed=seed)
        assert est.valid.all(), est.reject_counts()
        return est.seconds, est.paths

    render(0)
    estimate(0)
    render_s, est_s = [], []
    for r in range(args.repeat):  # interleaved so drifts of the machine hit both alike
        render_s.append(render(r + 1))
        seconds, paths = estimate(r + 1)
        est_s.append(seconds)
        print(f"run {r}: render {render_s[-1]:.3f} s, estimator {seconds:.3f} s", flush=True)
    render_paths = pixels * args.spp
    r_med, e_med = statistics.median(render_s), statistics.median(est_s)
    render_pps, est_pps = render_paths / r_med, paths / e_med
    emit({"bench": "estimator", "res": args.res, "spp": args.spp, "repeat": args.repeat,
          "render_s": r_med, "estimator_s": e_med, "render_paths_per_s": render_pps,
          "estimator_paths_per_s": est_pps, "ratio": est_pps / render_pps, "target_ratio": 0.9,
          "ok": est_pps >= 0.9 * render_pps, "render_runs_s": render_s, "estimator_runs_s": est_s,
          "device": info.device, "variant": info.variant, "threads": info.threads, "machine": machine(),
          "peak_rss_mib": peak_rss_mib()})


if __name__ == "__main__":
    main()
