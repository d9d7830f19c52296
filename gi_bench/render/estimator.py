"""Query-point irradiance estimator: E(p, n) with its standard error, by Mitsuba's path tracer.

`estimate_irradiance(mi_scene, points, normals)` returns an `IrradianceEstimate`: per query point the
irradiance ``E`` [W/m², RGB] over the hemisphere of its normal, the standard error of that mean, the
samples spent, and whether the point passed the probe check (else a code of `REJECT_REASONS`). A probe
ray 1 mm above a Lambertian point returns ``Lo = Le + ρ/π · E`` from Mitsuba's own path integrator, so
``E = π (Lo − Le) / ρ``; non-Lambertian points go to a BSDF-independent gather estimator. Sampling is
adaptive (until a target relative standard error of luminance, or ``max_spp``), seeded and deterministic,
with one set of kernels per scene. The derivation, the probe check, the schedule, the stopping bias and
the tests behind it are in docs/references.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from gi_bench.render.backend import load_mitsuba
from gi_bench.render.mitsuba_scene import MitsubaScene

REJECT_REASONS: tuple[str, ...] = ("ok", "occluded", "back_facing", "black", "missed", "glossy")
REJECT_OK, REJECT_OCCLUDED, REJECT_BACK_FACING, REJECT_BLACK, REJECT_MISSED, REJECT_GLOSSY = range(6)

PROBE_OFFSET = 1e-3  # m: probe origin above the point (1e-6..4e-3 worked; docs/references.md)
PROBE_TOLERANCE = 0.5e-3  # m: accepted |t - PROBE_OFFSET| of the probe's hit
NORMAL_DOT_MIN = 0.9
BLACK_ALBEDO = 1e-3
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])  # Rec.709 luminance weights of linear RGB
RR_DEPTH = 5
GLOSSY_MODES = ("estimate", "reject", "all")
SCHEDULES = ("predict", "doubling")
STOP_ON = ("luminance", "channels")
STEPS_PER_OCTAVE = 4  # sample totals of the predict schedule: 4 per doubling (≤ 19 % apart)
SAFETY = 1.1  # the predicted need n·(rel/target)² is inflated by this
MAX_GROWTH = 8  # a round at most multiplies a point's samples by this
CHANNEL_FLOOR = 0.25  # stop_on="channels": a channel's error counts relative to ≥ this × luminance


@dataclass
class IrradianceEstimate:
    """Per-query-point irradiance estimates (M points)."""

    irradiance: np.ndarray  # [M, 3] float32, W/m², mean over samples (NaN where rejected)
    stderr: np.ndarray  # [M, 3] float32, standard error of the mean (NaN where rejected)
    spp: np.ndarray  # [M] uint32 samples spent (0 where rejected)
    valid: np.ndarray  # [M] bool: passed the probe check
    reject_reason: np.ndarray  # [M] uint8 index into REJECT_REASONS (0 = ok)
    paths: int  # total paths traced (= spp.sum())
    seconds: float  # wall time of the call, probe check included, after a sync
    rel_error: np.ndarray  # [M] float32 luminance relative standard error (NaN where rejected)
    rounds: int = 0  # sampling rounds run
    glossy: np.ndarray | None = None  # [M] bool: estimated by the BSDF-independent (glossy) estimator

    def reject_counts(self) -> dict[str, int]:
        """Number of points per reason code name ("ok" counts the valid ones)."""
        counts = np.bincount(self.reject_reason, minlength=len(REJECT_REASONS))
        return {name: int(c) for name, c in zip(REJECT_REASONS, counts, strict=True)}

    @property
    def paths_per_second(self) -> float:
        return self.paths / self.seconds if self.seconds > 0 else float("nan")


def _launch_seed(seed: int, launch: int) -> int:
    return int(np.random.SeedSequence([seed & 0xFFFFFFFF, seed >> 32, launch]).generate_state(1, np.uint32)[0])


def aligned_f32(a: np.ndarray) -> np.ndarray:
    """Contiguous float32 copy at a 64-byte boundary. Dr.Jit reads numpy input in place and
    marks the load's alignment in the kernel, so buffers of varying alignment would compile one
    kernel per alignment."""
    buf = np.empty(a.size + 16, np.float32)
    start = (-buf.ctypes.data % 64) // 4
    out = buf[start:start + a.size]
    out[:] = a
    return out


def _check_inputs(points, normals) -> tuple[np.ndarray, np.ndarray]:
    p = np.asarray(points, dtype=np.float64)
    n = np.asarray(normals, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or n.shape != p.shape:
        raise ValueError(f"points and normals must both be [M, 3]; got {p.shape} and {n.shape}")
    bad = ~(np.isfinite(p).all(1) & np.isfinite(n).all(1))
    if bad.any():
        raise ValueError(f"{int(bad.sum())} query points have non-finite positions or normals "
                         f"(first at index {int(np.flatnonzero(bad)[0])})")
    length = np.linalg.norm(n, axis=1)
    zero = length < 1e-6
    if zero.any():
        raise ValueError(f"{int(zero.sum())} query normals have (near-)zero length "
                         f"(first at index {int(np.flatnonzero(zero)[0])})")
    return p, n / length[:, None]


class _Tracer:
    """Mitsuba objects and the two kernels (probe, sample) for one scene."""

    def __init__(self, scene):
        mi, dr, _ = load_mitsuba()
        if not isinstance(scene, mi.Scene):
            raise TypeError(f"mi_scene must be a mitsuba Scene of the active variant, got {type(scene).__name__}")
        if not mi.is_rgb:
            raise ValueError(f"the estimator needs an RGB variant, not {mi.variant()}")
        self.mi, self.dr, self.scene = mi, dr, scene
        self.integrator = mi.load_dict({"type": "path", "max_depth": -1, "rr_depth": RR_DEPTH})
        self.sampler = mi.load_dict({"type": "independent"})
        self._params = None  # mi.traverse of the scene, once emitter_weight_keys has run

    def emitter_weight_keys(self) -> list[str]:
        """The `mi.traverse` keys of the emitters' ``sampling_weight``, in ``scene.emitters()`` order."""
        params = self.mi.traverse(self.scene)
        nodes = {k: params.properties[k][2] for k in params.keys()
                 if k.endswith("sampling_weight") and not k.endswith("silhouette_sampling_weight")}
        keys = []
        for emitter in self.scene.emitters():
            match = [k for k, node in nodes.items() if node == emitter]
            if len(match) != 1:
                raise ValueError("cannot find the sampling weight of every emitter of this scene")
            keys.append(match[0])
        self._params = params
        return keys

    def emitter_weights(self, keys: list[str]) -> np.ndarray:
        """[K] the current selection weights of the emitters named by `keys` (`emitter_weight_keys`)."""
        return np.array([float(np.asarray(self._params[k]).ravel()[0]) for k in keys])

    def set_emitter_weights(self, keys: list[str], weights: np.ndarray) -> None:
        """Set each emitter's selection weight (Mitsuba picks emitter k with probability w_k / Σw)."""
        for key, w in zip(keys, weights, strict=True):
            self._params[key] = float(w)
        self._params.update()

    def _vec(self, cls, a: np.ndarray):
        # one array per component: building from a (3, N) buffer recompiles (docs/references.md).
        # At least 2 rows: Dr.Jit turns a size-1 array into a broadcast literal, and a kernel
        # reading one would differ from the one reading a buffer (a launch of one point).
        if len(a) == 1:
            a = np.concatenate([a, a])
        return cls(*(self.mi.Float(aligned_f32(a[:, k])) for k in range(3)))

    def probe(self, p: np.ndarray, n: np.ndarray):
        """Probe check of B points: (reason [B] uint8, Le [B,3], rho [B,3], lambertian [B] bool).

        Reasons ``occluded``, ``missed`` and ``back_facing`` only: ``black`` (the lowest
        priority) depends on the estimator a point is routed to and is applied by the caller."""
        if len(p) == 1:  # a kernel of width 1 would bake its inputs in as literals: trace 2 lanes
            out = self.probe(np.concatenate([p, p]), np.concatenate([n, n]))
            return tuple(x[:1] for x in out)
        mi, dr = self.mi, self.dr
        qn = self._vec(mi.Vector3f, n)
        origin = self._vec(mi.Point3f, p + PROBE_OFFSET * n)
        ray = mi.Ray3f(origin, -qn)
        ray.maxt = mi.Float(2 * PROBE_OFFSET)
        si = self.scene.ray_intersect(ray)
        hit = si.is_valid()
        bsdf = si.bsdf()
        rho = bsdf.eval_diffuse_reflectance(si, hit)
        le = si.emitter(self.scene).eval(si, hit)
        flags = bsdf.flags()
        cos_g = dr.dot(si.n, qn)
        cos_s = dr.dot(si.sh_frame.n, qn)
        # inside test: the first surface seen from the probe origin along +n is seen from behind
        escape = self.scene.ray_intersect(mi.Ray3f(origin, qn))
        inside = escape.is_valid() & (dr.dot(escape.n, qn) > 0)
        out = [hit, si.t, cos_g, cos_s, inside, flags, rho, le]
        dr.eval(*out)
        hit, t, cos_g, cos_s, inside, flags = (np.asarray(x.numpy()) for x in out[:6])
        rho, le = _components(out[6]).T, _components(out[7]).T
        t = np.where(hit, t, np.inf)
        reason = np.full(len(p), REJECT_OK, np.uint8)
        lobes = flags.astype(np.int64) & int(mi.BSDFFlags.All)
        lambertian = lobes == int(mi.BSDFFlags.DiffuseReflection)
        mismatch = ~((cos_g > NORMAL_DOT_MIN) & (cos_s > NORMAL_DOT_MIN))
        in_window = np.abs(t - PROBE_OFFSET) <= PROBE_TOLERANCE
        early = t < PROBE_OFFSET - PROBE_TOLERANCE
        # assign in reverse priority so the first rule in the docstring wins
        reason[mismatch] = REJECT_BACK_FACING
        reason[~in_window] = REJECT_MISSED
        reason[early | inside] = REJECT_OCCLUDED
        return reason, le, rho, lambertian

    def sample(self, p: np.ndarray, n: np.ndarray, le: np.ndarray, rho: np.ndarray, spp: int, seed: int):
        """spp irradiance samples of each of P points, reduced per point in float64:
        (Σx [P, 3], Σx² [P, 3], ΣY² [P]) with Y the per-sample luminance."""
        mi, dr = self.mi, self.dr
        count = max(len(p) * spp, 2)  # width ≥ 2 (see _vec); a spare lane reads the padding row
        lane = dr.arange(mi.UInt32, count)
        pid = lane // dr.opaque(mi.UInt32, spp)

        def per_lane(cls, a):
            v = self._vec(cls, a)
            return cls(*(dr.gather(mi.Float, v[k], pid) for k in range(3)))

        origin = per_lane(mi.Point3f, p + PROBE_OFFSET * n)
        direction = per_lane(mi.Vector3f, -n)
        le_lane = per_lane(mi.Color3f, le)
        scale_lane = per_lane(mi.Color3f, math.pi / rho)
        ray = mi.Ray3f(origin, direction)
        ray.maxt = mi.Float(2 * PROBE_OFFSET)
        self.sampler.seed(dr.opaque(mi.UInt32, seed), count)
        with dr.suspend_grad():
            lo, _, _ = self.integrator.sample(self.scene, self.sampler, mi.RayDifferential3f(ray))
        e = (mi.Color3f(lo) - le_lane) * scale_lane
        dr.eval(e)
        return self._point_sums(e, len(p), spp)

    def sample_glossy(self, p: np.ndarray, n: np.ndarray, spp: int, seed: int):
        """spp BSDF-independent irradiance samples of each of P points (any BSDF at the point),
        reduced per point like `sample`. Per lane: the probe ray finds the surface interaction
        ``si`` at the point (the probe check guarantees the hit); then one emitter sample (NEE,
        visibility-tested) and one cosine-weighted direction about the shading normal, whose
        radiance is the ``path`` integrator's estimate on ``si.spawn_ray(d)``. The first hit's
        emission ``Le1`` is split off that radiance and MIS-weighted against NEE (power
        heuristic); the reflected rest ``L − Le1`` is not weighted (NEE cannot sample it):

            E ≈ w_nee · (Le/p_nee) · cos θ_nee  +  π · (L − Le1 + w_cos · Le1)

        with p_cos = cos θ / π. Delta emitters (point, spot, directional) are NEE-only (weight
        1; a cosine ray cannot hit them, their direction pdf is 0). A miss returns the
        environment emitter's radiance, which ``DirectionSample3f`` / ``pdf_emitter_direction``
        treat like any other emitter. The query surface's own emission is never added: NEE and
        the cosine ray start at ``si`` and only see what arrives there."""
        mi, dr = self.mi, self.dr
        count = max(len(p) * spp, 2)  # width ≥ 2 (see _vec); a spare lane reads the padding row
        lane = dr.arange(mi.UInt32, count)
        pid = lane // dr.opaque(mi.UInt32, spp)

        def per_lane(cls, a):
            v = self._vec(cls, a)
            return cls(*(dr.gather(mi.Float, v[k], pid) for k in range(3)))

        origin = per_lane(mi.Point3f, p + PROBE_OFFSET * n)
        direction = per_lane(mi.Vector3f, -n)
        probe = mi.Ray3f(origin, direction)
        probe.maxt = mi.Float(2 * PROBE_OFFSET)
        self.sampler.seed(dr.opaque(mi.UInt32, seed), count)
        inv_pi = 1.0 / math.pi
        with dr.suspend_grad():
            si = self.scene.ray_intersect(probe)
            frame_n = si.sh_frame.n
            # next-event estimation: em_weight = Le / p_nee, visibility included
            ds, em_weight = self.scene.sample_emitter_direction(si, self.sampler.next_2d(), True)
            cos_nee = dr.maximum(dr.dot(frame_n, ds.d), 0.0)
            w_nee = dr.select(ds.delta, 1.0, _power_heuristic(dr, ds.pdf, cos_nee * inv_pi))
            nee = mi.Color3f(em_weight) * (cos_nee * w_nee)
            # cosine-weighted gather direction, radiance by the path tracer
            local = mi.warp.square_to_cosine_hemisphere(self.sampler.next_2d())
            ray = si.spawn_ray(si.sh_frame.to_world(local))
            first = self.scene.ray_intersect(ray)
            ds_hit = mi.DirectionSample3f(self.scene, first, si)
            le_hit = mi.Color3f(ds_hit.emitter.eval(first))
            w_cos = _power_heuristic(dr, local.z * inv_pi, self.scene.pdf_emitter_direction(si, ds_hit))
            radiance, _, _ = self.integrator.sample(self.scene, self.sampler, mi.RayDifferential3f(ray))
            e = nee + math.pi * (mi.Color3f(radiance) - le_hit * (1.0 - w_cos))
        dr.eval(e)
        return self._point_sums(e, len(p), spp)

    def _point_sums(self, e, points: int, spp: int):
        """Per-point float64 sums of the evaluated samples e (lanes point-major): one kernel of
        `points` lanes, each summing its spp samples in order (deterministic; the loop bound is
        opaque, so one kernel serves every spp)."""
        mi, dr = self.mi, self.dr
        f64 = dr.float64_array_t(mi.Float)
        w = [float(c) for c in LUMINANCE]
        count = dr.opaque(mi.UInt32, spp)
        last = dr.opaque(mi.UInt32, dr.width(e[0]) - 1)
        lanes = max(points, 2)  # width ≥ 2 (see _vec); the spare lane's sums are dropped
        first = dr.arange(mi.UInt32, lanes) * count
        zero = dr.zeros(f64, lanes)

        def body(i, s1r, s1g, s1b, s2r, s2g, s2b, sy2):
            x = [f64(dr.gather(mi.Float, e[c], dr.minimum(first + i, last))) for c in range(3)]
            y = w[0] * x[0] + w[1] * x[1] + w[2] * x[2]
            return (i + 1, s1r + x[0], s1g + x[1], s1b + x[2],
                    s2r + x[0] * x[0], s2g + x[1] * x[1], s2b + x[2] * x[2], sy2 + y * y)

        state = (dr.zeros(mi.UInt32, lanes),) + (zero,) * 7
        out = dr.while_loop(state, lambda i, *_: i < count, body, mode="symbolic")[1:]
        dr.eval(*out)
        out = [np.asarray(v.numpy(), np.float64)[:points] for v in out]  # reading back syncs
        return np.stack(out[0:3], 1), np.stack(out[3:6], 1), out[6]


def _power_heuristic(dr, pdf_a, pdf_b):
    """MIS weight of strategy a against b (power heuristic, β = 2); 0 where undefined."""
    a2, b2 = pdf_a * pdf_a, pdf_b * pdf_b
    w = a2 / (a2 + b2)
    return dr.select(dr.isfinite(w), w, 0.0)


def _components(v, dtype=np.float64) -> np.ndarray:
    """[3, N] numpy copy of an evaluated 3-vector, one component at a time (the (3, N) export of a
    whole vector is a kernel with the lane count baked in, recompiled for every size)."""
    return np.stack([np.asarray(v[k].numpy(), dtype) for k in range(3)])


def spp_grid(min_spp: int, max_spp: int) -> np.ndarray:
    """The per-point sample totals the ``predict`` schedule may stop at: ``min_spp · 2^(k/S)``
    rounded, S = `STEPS_PER_OCTAVE`, below ``max_spp``, then ``max_spp`` itself (int64, sorted,
    unique)."""
    octaves = math.log2(max_spp / min_spp)
    k = np.arange(int(math.floor(octaves * STEPS_PER_OCTAVE)) + 1)
    grid = np.round(min_spp * 2.0 ** (k / STEPS_PER_OCTAVE)).astype(np.int64)
    return np.unique(np.concatenate([grid[grid < max_spp], [max_spp]]))


def _predicted_totals(count: np.ndarray, rel: np.ndarray, target: float, grid: np.ndarray) -> np.ndarray:
    """Next sample total per point from its current error: ``n · (rel/target)² · SAFETY``,
    at least one grid step and at most ``MAX_GROWTH × n``, rounded up onto `grid` (so at
    most ``max_spp``). Error estimates are noisy (the pilot is 32 samples): the margin and
    the clamp bound the overshoot of an over-estimate, an under-estimate costs one round."""
    ratio = np.nan_to_num(np.asarray(rel, np.float64) / target, nan=np.inf, posinf=np.inf)
    with np.errstate(over="ignore", invalid="ignore"):
        need = count * np.minimum(ratio * ratio * SAFETY, float(MAX_GROWTH))
    need = np.maximum(np.ceil(need), count + 1)
    idx = np.minimum(np.searchsorted(grid, need, side="left"), len(grid) - 1)
    return grid[idx]


def estimate_irradiance(mi_scene, points: np.ndarray, normals: np.ndarray, *, target_rel_error: float = 0.02,
                        min_spp: int = 32, max_spp: int = 4096, seed: int = 0,
                        batch_lanes: int = 2**21, glossy: str = "estimate", schedule: str = "predict",
                        stop_on: str = "luminance", emitter_weights: np.ndarray | None = None,
                        point_group: np.ndarray | None = None) -> IrradianceEstimate:
    """Irradiance at query points (positions [M,3], normals [M,3]) of a loaded Mitsuba scene.

    mi_scene: an ``mi.Scene``, or a `MitsubaScene` from `to_mitsuba` (its ``origin`` is
        subtracted from the points: a scene-centred conversion, see the module docstring).

    Samples each valid point until its relative standard error (``stop_on``) is at most
    ``target_rel_error`` or ``max_spp`` samples were spent (``min_spp = max_spp``: fixed
    spp). See the module docstring for the estimators, the probe check and the schedule.

    glossy: ``"estimate"`` (default) estimates points on non-Lambertian surfaces with the
        BSDF-independent gather estimator; ``"reject"`` rejects them with reason ``glossy``
        (the behaviour before it existed); ``"all"`` sends every valid point, Lambertian ones
        too, to the gather estimator (for validation: slower than the probe estimator).
    schedule: ``"predict"`` (default: per-point totals predicted from the current error) or
        ``"doubling"`` (every round doubles the sample count; kept for comparison).
    stop_on: ``"luminance"`` (default: the luminance relative error) or ``"channels"`` (the
        largest per-channel relative error, see `CHANNEL_FLOOR`).
    emitter_weights: [G, K] positive selection weights of the scene's K emitters (``mi_scene.emitters()``
        order) for G groups of points; a point of group g picks emitter k with probability
        ``w[g, k] / Σ_k w[g, k]`` for next-event estimation at every vertex of its paths, and Mitsuba's MIS
        weights use the same probabilities, so any positive weights give an unbiased estimate (the
        variance changes). None (default): Mitsuba's own (uniform unless the scene sets weights).
        The scene's weights are restored on return.
    point_group: [M] group of each point, in [0, G) (default: every point in group 0).
    """
    t_start = time.perf_counter()
    if not target_rel_error > 0:
        raise ValueError(f"target_rel_error must be > 0, got {target_rel_error}")
    if min_spp < 2 or max_spp < min_spp:
        raise ValueError(f"need 2 <= min_spp <= max_spp, got min_spp={min_spp}, max_spp={max_spp}")
    if batch_lanes < 1:
        raise ValueError(f"batch_lanes must be >= 1, got {batch_lanes}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    for name, value, allowed in (("glossy", glossy, GLOSSY_MODES), ("schedule", schedule, SCHEDULES),
                                 ("stop_on", stop_on, STOP_ON)):
        if value not in allowed:
            raise ValueError(f"{name} must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    p, n = _check_inputs(points, normals)

    if isinstance(mi_scene, MitsubaScene):
        p = mi_scene.to_local(p)
        mi_scene = mi_scene.mi_scene
    m = len(p)
    tracer = _Tracer(mi_scene)
    weights, group = _check_emitter_weights(emitter_weights, point_group, m, len(mi_scene.emitters()))
    if weights is None:
        return _estimate(tracer, p, n, target_rel_error, min_spp, max_spp, seed, batch_lanes, glossy, schedule,
                         stop_on, group, t_start)
    keys = tracer.emitter_weight_keys()
    saved = tracer.emitter_weights(keys)
    try:
        return _estimate(tracer, p, n, target_rel_error, min_spp, max_spp, seed, batch_lanes, glossy, schedule,
                         stop_on, group, t_start, weights=weights, keys=keys)
    finally:
        tracer.set_emitter_weights(keys, saved)


def _check_emitter_weights(weights, group, m: int, emitters: int) -> tuple[np.ndarray | None, np.ndarray]:
    if weights is None:
        if group is not None:
            raise ValueError("point_group needs emitter_weights")
        return None, np.zeros(m, np.int64)
    w = np.asarray(weights, np.float64)
    if w.ndim == 1:
        w = w[None]
    if w.ndim != 2 or w.shape[1] != emitters:
        raise ValueError(f"emitter_weights must be [groups, {emitters}] (one weight per emitter of the scene), "
                         f"got shape {np.shape(weights)}")
    if not (np.isfinite(w).all() and (w > 0).all()):
        raise ValueError("emitter_weights must be finite and > 0 (a weight of 0 would bias the estimate of any "
                         "light that can contribute)")
    g = np.zeros(m, np.int64) if group is None else np.asarray(group)
    if g.shape != (m,) or not np.issubdtype(g.dtype, np.integer) or (m and (g.min() < 0 or g.max() >= len(w))):
        raise ValueError(f"point_group must be [{m}] integers in [0, {len(w)})")
    return w, g.astype(np.int64)


def _estimate(tracer: _Tracer, p, n, target_rel_error, min_spp, max_spp, seed, batch_lanes, glossy, schedule,
              stop_on, point_group, t_start, weights: np.ndarray | None = None,
              keys: list[str] | None = None) -> IrradianceEstimate:
    m = len(p)
    current = [-1]

    def use_group(g: int) -> None:
        if weights is not None and current[0] != g:
            tracer.set_emitter_weights(keys, weights[g])
            current[0] = g

    reason = np.zeros(m, np.uint8)
    le = np.zeros((m, 3))
    rho = np.ones((m, 3))
    lambertian = np.ones(m, bool)
    for start in range(0, m, batch_lanes):
        sl = slice(start, min(m, start + batch_lanes))
        reason[sl], le[sl], rho[sl], lambertian[sl] = tracer.probe(p[sl], n[sl])
    # route: the probe estimator divides by ρ, so "black" concerns its points only
    gather = ~lambertian if glossy != "all" else np.ones(m, bool)
    black = ~(rho.min(axis=1) >= BLACK_ALBEDO)
    if glossy == "reject":  # the rule before the gather estimator existed: black, then glossy
        reason[(reason == REJECT_OK) & black] = REJECT_BLACK
        reason[(reason == REJECT_OK) & gather] = REJECT_GLOSSY
    else:
        reason[(reason == REJECT_OK) & black & ~gather] = REJECT_BLACK
    valid = reason == REJECT_OK
    route_glossy = valid & gather

    s1 = np.zeros((m, 3))  # Σx per channel
    s2 = np.zeros((m, 3))  # Σx² per channel
    sy2 = np.zeros(m)  # Σ Y² of per-sample luminance
    count = np.zeros(m, np.int64)
    total = np.where(valid, min_spp, 0).astype(np.int64)  # per-point sample total after this round
    grid = spp_grid(min_spp, max_spp)
    todo = np.flatnonzero(valid)
    launch, rounds = 0, 0
    while todo.size:
        add = total[todo] - count[todo]
        # one launch per (point group, estimator, added samples): the sample count of a launch is a
        # single opaque scalar, so groups of any size reuse the same kernels
        keys_of = zip(point_group[todo].tolist(), route_glossy[todo].tolist(), add.tolist(), strict=True)
        for g_id, kind, k_add in sorted(set(keys_of)):
            use_group(g_id)
            members = todo[(point_group[todo] == g_id) & (route_glossy[todo] == kind) & (add == k_add)]
            chunk = min(k_add, batch_lanes)
            group = max(1, batch_lanes // chunk)
            for g in range(0, members.size, group):
                ids = members[g:g + group]
                for s0 in range(0, k_add, chunk):
                    k = min(chunk, k_add - s0)
                    lseed = _launch_seed(seed, launch)
                    if kind:
                        a1, a2, ay2 = tracer.sample_glossy(p[ids], n[ids], k, lseed)
                    else:
                        a1, a2, ay2 = tracer.sample(p[ids], n[ids], le[ids], rho[ids], k, lseed)
                    launch += 1
                    # a NaN or inf sample makes its point's sums non-finite (finite float32 samples
                    # cannot overflow a float64 sum)
                    bad = ~(np.isfinite(a2).all(1) & np.isfinite(ay2))
                    if bad.any():
                        raise FloatingPointError(f"Mitsuba returned non-finite radiance samples at {int(bad.sum())} "
                                                 f"query points (first at index {int(ids[bad][0])})")
                    s1[ids] += a1
                    s2[ids] += a2
                    sy2[ids] += ay2
        count[todo] = total[todo]
        rounds += 1
        err = _stop_error(s1[todo], s2[todo], sy2[todo], count[todo], stop_on)
        more = (err > target_rel_error) & (count[todo] < max_spp)
        todo, err = todo[more], err[more]
        if schedule == "doubling":
            total[todo] = np.minimum(2 * count[todo], max_spp)
        else:
            total[todo] = _predicted_totals(count[todo], err, target_rel_error, grid)

    with np.errstate(invalid="ignore", divide="ignore"):
        nn = count[:, None].astype(np.float64)
        mean = s1 / nn
        var = np.maximum(s2 - s1 * s1 / nn, 0.0) / (nn - 1)
        se = np.sqrt(var / nn)
    mean[~valid] = np.nan
    se[~valid] = np.nan
    rel = np.full(m, np.nan)
    rel[valid] = _relative_error(s1[valid], sy2[valid], count[valid])
    paths = int(count.sum())
    return IrradianceEstimate(irradiance=mean.astype(np.float32), stderr=se.astype(np.float32),
                              spp=count.astype(np.uint32), valid=valid, reject_reason=reason, paths=paths,
                              seconds=time.perf_counter() - t_start, rel_error=rel.astype(np.float32),
                              rounds=rounds, glossy=route_glossy)


def _relative_error(s1: np.ndarray, sy2: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Luminance standard error / luminance mean from running sums; 0 where every sample is 0."""
    nn = count.astype(np.float64)
    sy1 = s1 @ LUMINANCE
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.maximum(sy2 - sy1 * sy1 / nn, 0.0) / (nn - 1)
        rel = np.sqrt(var / nn) / (sy1 / nn)
    return np.where(sy2 == 0, 0.0, rel)


def _stop_error(s1: np.ndarray, s2: np.ndarray, sy2: np.ndarray, count: np.ndarray, stop_on: str) -> np.ndarray:
    """The error the schedule stops on: luminance relative error, or (``channels``) the largest
    channel standard error over max(channel mean, `CHANNEL_FLOOR` · luminance mean)."""
    lum = _relative_error(s1, sy2, count)
    if stop_on == "luminance":
        return lum
    nn = count.astype(np.float64)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        se = np.sqrt(np.maximum(s2 - s1 * s1 / nn, 0.0) / (nn - 1) / nn)
        floor = CHANNEL_FLOOR * (s1 @ LUMINANCE)[:, None] / nn
        rel = se / np.maximum(s1 / nn, floor)
    rel = np.where(se == 0, 0.0, rel)
    return np.maximum(rel.max(axis=1), lum)
