"""Query-point ground truth of a scene: Mitsuba references with their noise, and what was dropped.

`query_ground_truth(scene, queries, settings)` converts the scene to Mitsuba
(`to_mitsuba`), runs the adaptive probe-ray estimator (`estimate_irradiance`) on the query
points and returns, for the points that pass the probe check, irradiance (W·m⁻²), its
standard error and the samples spent. Points the probe check rejects (occluded, inside
geometry, back-facing, black) and points with a zero estimate that look only into empty space
(``open``: a flipped or exterior face, `gi_bench.render.void`) are dropped by the caller from both the queries and the
ground truth, and counted per reason in the scene's metadata, never kept silently.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from gi_bench.render.emitters import DEFAULT_EMITTER_SAMPLING, EMITTER_SAMPLING, selection_weights
from gi_bench.render.estimator import LUMINANCE, REJECT_REASONS, estimate_irradiance
from gi_bench.render.mitsuba_scene import FAR_FROM_ORIGIN, _reach, to_mitsuba
from gi_bench.scene import Scene


@dataclass(frozen=True)
class ReferenceSettings:
    target_rel_error: float = 0.02
    min_spp: int = 32
    max_spp: int = 4096
    seed: int = 0
    allow_dark: bool = False
    # how next-event estimation picks an emitter (`gi_bench.render.emitters`): uniform, power or room
    emitter_sampling: str = DEFAULT_EMITTER_SAMPLING

    def validate(self) -> list[str]:
        problems = []
        if self.emitter_sampling not in EMITTER_SAMPLING:
            problems.append(f"emitter sampling must be one of {', '.join(EMITTER_SAMPLING)}, got "
                            f"{self.emitter_sampling!r}")
        if not 0 < self.target_rel_error < 1:
            problems.append(f"target relative error must be in (0, 1), got {self.target_rel_error}")
        if self.min_spp < 2:
            problems.append(f"min spp must be at least 2 (a standard error needs two samples), got {self.min_spp}")
        if self.max_spp < self.min_spp:
            problems.append(f"max spp ({self.max_spp}) must be at least min spp ({self.min_spp})")
        return problems

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class QueryGroundTruth:
    keep: np.ndarray        # [M] bool: passed the probe check
    irradiance: np.ndarray  # [K, 3] float32 for the kept points, in input order
    stderr: np.ndarray      # [K, 3] float32
    spp: np.ndarray         # [K] uint32
    stats: dict = field(default_factory=dict)


def _relative_error(irradiance: np.ndarray, stderr: np.ndarray) -> np.ndarray:
    y = irradiance.astype(np.float64) @ LUMINANCE
    sy = np.sqrt((stderr.astype(np.float64) ** 2) @ (LUMINANCE**2))
    return np.divide(sy, y, out=np.zeros_like(y), where=y > 0)


def query_ground_truth(scene: Scene, queries: np.ndarray, settings: ReferenceSettings,
                       glossy: str = "estimate") -> QueryGroundTruth:
    """Reference irradiance at query points ([M, 9] or at least [M, 6]: position, normal).

    glossy: ``"estimate"`` (default) estimates points on non-Lambertian surfaces with the BSDF-independent
    gather estimator; ``"reject"`` drops them (reason ``glossy``). ``stats["estimators"]`` counts the kept
    points per estimator (``probe``: Lambertian, ``gather``: the others)."""
    # Far from the origin Mitsuba's ray offsets grow with |p| and bias the references (stress axis
    # units_and_offset): render such a scene in a scene-centred frame. Near the origin nothing changes.
    far = _reach(scene) > FAR_FROM_ORIGIN
    converted = to_mitsuba(scene, allow_dark=settings.allow_dark, centre=far)
    q = np.asarray(queries, np.float32)
    weights, group = selection_weights(settings.emitter_sampling, converted, scene, q[:, :3])
    est = estimate_irradiance(converted, q[:, :3], q[:, 3:6], target_rel_error=settings.target_rel_error,
                              min_spp=settings.min_spp, max_spp=settings.max_spp, seed=settings.seed,
                              emitter_weights=weights, point_group=group, glossy=glossy)
    keep = np.asarray(est.valid, bool)
    # a point whose estimate is exactly zero may look into empty space (a flipped face, an exterior face):
    # drop it as "open" rather than keep a black reference (gi_bench.render.void)
    zero = keep & np.all(np.nan_to_num(est.irradiance, nan=1.0) == 0.0, axis=1)
    open_ = np.zeros(len(q), bool)
    if zero.any():
        from gi_bench.render.void import faces_void

        open_[zero] = faces_void(converted.mi_scene, converted.to_local(q[zero, :3]), q[zero, 3:6])
    keep &= ~open_
    gather = np.zeros(len(q), bool) if est.glossy is None else np.asarray(est.glossy, bool)
    irr, err = est.irradiance[keep], est.stderr[keep]
    spp = est.spp[keep].astype(np.uint32)
    rel = _relative_error(irr, err)
    dropped = {name: int((est.reject_reason == code).sum()) for code, name in enumerate(REJECT_REASONS) if code}
    dropped["open"] = int(open_.sum())
    stats = {
        "queries_in": int(len(q)),
        "queries_kept": int(keep.sum()),
        "dropped": dropped,
        "estimators": {"probe": int((keep & ~gather).sum()), "gather": int((keep & gather).sum())},
        "spp_total": int(est.spp.sum()),
        "spp_median": float(np.median(spp)) if len(spp) else 0.0,
        "spp_max": int(spp.max()) if len(spp) else 0,
        "rel_error_median": float(np.median(rel)) if len(rel) else 0.0,
        "rel_error_p95": float(np.percentile(rel, 95)) if len(rel) else 0.0,
        "converged_fraction": float((rel <= settings.target_rel_error).mean()) if len(rel) else 1.0,
        "settings": settings.to_dict(),
        "backend": converted.stats.get("backend", {}),
    }
    timing = {"seconds": float(est.seconds), "paths": int(est.paths),
              "paths_per_s": float(est.paths / est.seconds) if est.seconds > 0 else 0.0}
    return QueryGroundTruth(keep=keep, irradiance=irr.astype(np.float32), stderr=err.astype(np.float32), spp=spp,
                            stats={**stats, "timing": timing})
