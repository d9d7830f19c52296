"""Where the references' variance comes from, and what each lever saves (issue 13, part 2).

Usage: python perf/bench_variance.py [--scenes 6] [--queries 3000] [--spp 1024] [--rqmc-spp 64]
                                      [--rqmc-replicates 16] [--targets 0.03,0.035,...]

On the first `--scenes` `small` val scenes, `--queries` query points each (probe-valid, Lambertian):

1. Sources, at `--spp` fixed samples per point: the per-sample relative standard deviation σ of
   luminance (median, 95th percentile); the share of E that is direct light (the path tracer cut at
   one bounce, ``max_depth`` 2); the same for the 5 % of points with the largest σ (the tail, which
   sets the 95th percentile of the references' error).
2. Levers at fixed spp, each on its own against uniform emitter selection: the factor in samples at
   equal error, Σσ²(uniform) / Σσ²(lever) (what an uncapped adaptive run spends), and the same with
   each point's need capped like the `small` val setting (min(σ²/0.03², 2048) summed). Emitter
   selection by power and by room (`gi_bench.render.emitters`); randomized quasi-Monte Carlo
   (Mitsuba's ``ldsampler`` and ``multijitter``, one scrambled sequence per point) against
   ``independent``, each as `--rqmc-replicates` independent randomizations of `--rqmc-spp` samples,
   whose spread is the true error of the mean (an RQMC point's own sample variance is not).
3. The target: the adaptive estimator at the `small` val setting (3 %, 32–2048 spp), uniform
   against each emitter-selection lever, with the same seeds: each run's 95th-percentile relative
   standard error e95 and samples. Two factors: at the same settings, samples(uniform) /
   samples(lever) where the lever's e95 is no worse (conservative: the lever is also more precise);
   and samples(uniform) / the fewest samples of a lever run at any of `--targets` whose e95 is at
   most uniform's (a lower bound of the saving when the loosest target still reaches it).
4. Bias of those RQMC samplers where paths are long: a closed furnace box (six inward walls of albedo 0.5
   emitting radiance 1, so E = 2π everywhere), 60 points, 1,024 samples per point in sequences of 16
   (``sample_count`` 16, one sequence per 16 lanes), `--furnace-seeds` seeds: the mean against 2π,
   with its standard error from the spread over seeds and points, for ``independent``, ``multijitter``,
   ``ldsampler`` and ``stratified``.
Sample counts depend only on the seeds, not on the machine.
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
VAL_TARGET, VAL_MIN, VAL_MAX = 0.03, 32, 2048


def geo(values) -> float:
    return float(math.exp(np.mean(np.log(values))))


class Points:
    """One scene's Mitsuba objects and its probe-valid Lambertian points, ready for fixed-spp launches."""

    def __init__(self, index: int, queries: int):
        from gi_bench.generators import generate_scene, get_preset, scene_rng
        from gi_bench.points import sample_query_points
        from gi_bench.render import estimator as E
        from gi_bench.render.backend import load_mitsuba
        from gi_bench.render.mitsuba_scene import to_mitsuba

        self.mi = load_mitsuba()[0]
        preset = get_preset("small")
        self.scene = generate_scene(preset, 0, index)
        q = sample_query_points(self.scene, queries, scene_rng("small", 0, index, "query_points")).values
        self.converted = to_mitsuba(self.scene)
        self.tracer = E._Tracer(self.converted.mi_scene)
        p = self.converted.to_local(q[:, :3])
        n = q[:, 3:6].astype(np.float64)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        reason, le, rho, lam = self.tracer.probe(p, n)
        ok = (reason == E.REJECT_OK) & lam & (rho.min(1) >= E.BLACK_ALBEDO)
        self.world = q[ok, :3].astype(np.float64)
        self.p, self.n, self.le, self.rho = p[ok], n[ok], le[ok], rho[ok]
        self.keys = self.tracer.emitter_weight_keys()

    def fixed(self, spp: int, seed: int, group=None, weights=None, sel=None):
        """(luminance mean [P], per-sample luminance variance [P]) at fixed spp."""
        sel = np.arange(len(self.p)) if sel is None else sel
        if weights is not None:
            self.tracer.set_emitter_weights(self.keys, weights)
        s1, _, sy2 = self.tracer.sample(self.p[sel], self.n[sel], self.le[sel], self.rho[sel], spp, seed)
        y = (s1 @ LUM) / spp
        var = np.maximum(sy2 - (s1 @ LUM) ** 2 / spp, 0.0) / (spp - 1)
        return y, var

    def grouped(self, spp: int, seed: int, weights: np.ndarray, group: np.ndarray):
        y, v = np.zeros(len(self.p)), np.zeros(len(self.p))
        for g in np.unique(group):
            sel = np.flatnonzero(group == g)
            y[sel], v[sel] = self.fixed(spp, seed, weights=weights[g], sel=sel)
        self.tracer.set_emitter_weights(self.keys, np.ones(len(self.keys)))
        return y, v


def sources(pts: Points, spp: int) -> dict:
    mi = pts.mi
    y, v = pts.fixed(spp, 11)
    good = y > 0
    sigma = np.sqrt(v[good]) / y[good]
    full = pts.tracer.integrator
    pts.tracer.integrator = mi.load_dict({"type": "path", "max_depth": 2})
    yd, _ = pts.fixed(spp, 12)
    pts.tracer.integrator = full
    direct = yd[good] / y[good]
    tail = sigma >= np.percentile(sigma, 95)
    return {"points": int(good.sum()), "sigma_median": float(np.median(sigma)),
            "sigma_p95": float(np.percentile(sigma, 95)), "direct_share_median": float(np.median(direct)),
            "tail_direct_share_median": float(np.median(direct[tail])),
            "tail_mean_E_over_all": float(y[good][tail].mean() / y[good].mean())}


def levers_fixed(pts: Points, spp: int, rqmc_spp: int, replicates: int) -> dict:
    from gi_bench.render.emitters import selection_weights

    y0, v0 = pts.fixed(spp, 21)
    good = y0 > 0
    r0 = v0[good] / y0[good] ** 2
    out = {}
    for mode in ("power", "room"):
        w, g = selection_weights(mode, pts.converted, pts.scene, pts.world)
        y, v = pts.grouped(spp, 22, w, g)
        r = v[good] / np.maximum(y[good], 1e-30) ** 2
        out[mode] = {"sum": float(r0.sum() / r.sum()),
                     "capped": float(np.minimum(r0 / VAL_TARGET**2, VAL_MAX).sum()
                                     / np.minimum(r / VAL_TARGET**2, VAL_MAX).sum())}
    mi = pts.mi
    eff = {}
    for kind in ("independent", "ldsampler", "multijitter"):
        ys = []
        for rep in range(replicates):
            if kind == "independent":
                pts.tracer.sampler = mi.load_dict({"type": "independent"})
            else:
                pts.tracer.sampler = mi.load_dict({"type": kind, "sample_count": rqmc_spp})
                pts.tracer.sampler.set_samples_per_wavefront(rqmc_spp)
            ys.append(pts.fixed(rqmc_spp, 300 + rep)[0])
        ys = np.array(ys)[:, good]
        eff[kind] = float((rqmc_spp * ys.var(0, ddof=1) / ys.mean(0) ** 2).sum())
    pts.tracer.sampler = mi.load_dict({"type": "independent"})
    for kind in ("ldsampler", "multijitter"):
        out[kind] = {"sum": eff["independent"] / eff[kind]}
    return out


def adaptive_target(pts: Points, targets: list[float]) -> dict:
    from gi_bench.render.emitters import selection_weights
    from gi_bench.render.estimator import estimate_irradiance

    def run(target, mode):
        w, g = selection_weights(mode, pts.converted, pts.scene, pts.world)
        est = estimate_irradiance(pts.converted, pts.world, pts.n, target_rel_error=target, min_spp=VAL_MIN,
                                  max_spp=VAL_MAX, seed=5, emitter_weights=w, point_group=g)
        ok = est.valid & np.isfinite(est.rel_error)  # the estimator's own luminance relative error
        return float(np.percentile(est.rel_error[ok], 95)), int(est.spp[est.valid].sum())

    e_u, s_u = run(VAL_TARGET, "uniform")
    out = {"uniform": {"e95": e_u, "samples": s_u}}
    for mode in ("power", "room"):
        curve = sorted({t: run(t, mode) for t in targets}.items())
        at_same = dict(curve)[VAL_TARGET]
        reach = [s for _, (e, s) in curve if e <= e_u]
        out[mode] = {"curve": [(t, e, s) for t, (e, s) in curve], "e95_same_settings": at_same[0],
                     "samples_same_settings": at_same[1],
                     # same settings: fewer samples and an e95 no worse (else not comparable: None)
                     "factor_same_settings": s_u / at_same[1] if at_same[0] <= e_u else None,
                     # the fewest samples of a run (any target) whose e95 is at most uniform's
                     "samples_at_uniform_e95": min(reach) if reach else None,
                     "factor": s_u / min(reach) if reach else None,
                     "loosest_target_reaches": bool(reach) and curve[-1][1][0] <= e_u}
    return out


def furnace_bias(seeds: int) -> dict:
    from gi_bench.render import estimator as E
    from gi_bench.render.backend import load_mitsuba

    mi = load_mitsuba()[0]
    albedo = 0.5
    walls = {}
    faces = [((0, 0, -1), (0, 0, 1)), ((0, 0, 1), (0, 0, -1)), ((-1, 0, 0), (1, 0, 0)), ((1, 0, 0), (-1, 0, 0)),
             ((0, -1, 0), (0, 1, 0)), ((0, 1, 0), (0, -1, 0))]
    rng = np.random.default_rng(0)
    ps, ns = [], []
    for i, (c, nrm) in enumerate(faces):
        nrm = np.array(nrm, float)
        axis = np.eye(3)[int(np.argmin(np.abs(nrm)))]
        u = axis - nrm * (axis @ nrm)
        u /= np.linalg.norm(u)
        v = np.cross(nrm, u)
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = u, v, nrm, c
        walls[f"wall{i}"] = {"type": "rectangle", "to_world": mi.ScalarTransform4f(m.tolist()),
                             "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [albedo] * 3}},
                             "emitter": {"type": "area", "radiance": {"type": "rgb", "value": [1.0] * 3}}}
        st = rng.uniform(-0.9, 0.9, (10, 2))
        ps.append(np.asarray(c, float) + st[:, :1] * u + st[:, 1:] * v)
        ns.append(np.tile(nrm, (10, 1)))
    scene = mi.load_dict({"type": "scene", **walls})
    p, n = np.concatenate(ps), np.concatenate(ns)
    tracer = E._Tracer(scene)
    _, le, rho, _ = tracer.probe(p, n)
    expected = 2 * math.pi
    out = {}
    for kind in ("independent", "multijitter", "ldsampler", "stratified"):
        if kind == "independent":
            tracer.sampler = mi.load_dict({"type": "independent"})
        else:
            tracer.sampler = mi.load_dict({"type": kind, "sample_count": 16})
            tracer.sampler.set_samples_per_wavefront(16)
        means = np.array([tracer.sample(p, n, le, rho, 1024, 700 + s)[0].mean(1) / 1024 for s in range(seeds)])
        out[kind] = {"relative_bias": float(means.mean() / expected - 1),
                     "se": float(means.std(ddof=1) / math.sqrt(means.size) / expected)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenes", type=int, default=6)
    ap.add_argument("--queries", type=int, default=3000)
    ap.add_argument("--spp", type=int, default=1024)
    ap.add_argument("--rqmc-spp", type=int, default=64)
    ap.add_argument("--rqmc-replicates", type=int, default=16)
    ap.add_argument("--targets", default="0.03,0.035,0.04,0.05,0.06")
    ap.add_argument("--furnace-seeds", type=int, default=20)
    ap.add_argument("--only-furnace", action="store_true", help="run part 4 only")
    args = ap.parse_args()
    if args.only_furnace:
        furnace = furnace_bias(args.furnace_seeds)
        print(furnace, flush=True)
        emit({"bench": "variance", "furnace": furnace})
        return
    warnings.simplefilter("ignore")
    from gi_bench.generators import get_preset

    first = get_preset("small").split_ranges["val"][0]
    targets = [float(t) for t in args.targets.split(",")]
    rows = []
    for k in range(args.scenes):
        index = first + k
        pts = Points(index, args.queries)
        row = {"scene": f"val_{index:07d}", "emitters": len(pts.keys), "rooms": len(pts.scene.rooms),
               "sources": sources(pts, args.spp),
               "fixed": levers_fixed(pts, args.spp, args.rqmc_spp, args.rqmc_replicates),
               "adaptive": adaptive_target(pts, targets)}
        rows.append(row)
        print(row, flush=True)
    summary = {
        "sigma_median": float(np.median([r["sources"]["sigma_median"] for r in rows])),
        "sigma_p95": float(np.median([r["sources"]["sigma_p95"] for r in rows])),
        "direct_share_median": float(np.median([r["sources"]["direct_share_median"] for r in rows])),
        "tail_direct_share_median": float(np.median([r["sources"]["tail_direct_share_median"] for r in rows])),
        "tail_mean_E_over_all": float(np.median([r["sources"]["tail_mean_E_over_all"] for r in rows])),
        "fixed": {m: {k: geo([r["fixed"][m][k] for r in rows]) for k in rows[0]["fixed"][m]}
                  for m in rows[0]["fixed"]},
        "adaptive": {},
    }
    for m in ("power", "room"):
        same = [r["adaptive"][m]["factor_same_settings"] for r in rows]
        best = [r["adaptive"][m]["factor"] for r in rows]
        summary["adaptive"][m] = {
            "factors_same_settings": same, "factors": best,
            "factor_same_settings_geomean": geo(same) if None not in same else None,
            "factor_geomean": geo(best) if None not in best else None,
            "samples_uniform": sum(r["adaptive"]["uniform"]["samples"] for r in rows),
            "samples_same_settings": sum(r["adaptive"][m]["samples_same_settings"] for r in rows),
            "e95_uniform": [r["adaptive"]["uniform"]["e95"] for r in rows],
            "e95_same_settings": [r["adaptive"][m]["e95_same_settings"] for r in rows]}
    summary["furnace"] = furnace_bias(args.furnace_seeds)
    print(summary, flush=True)
    emit({"bench": "variance", "scenes": args.scenes, "queries": args.queries, "spp": args.spp,
          "rqmc_spp": args.rqmc_spp, "rqmc_replicates": args.rqmc_replicates, "rows": rows, "summary": summary})


if __name__ == "__main__":
    main()
