"""Benchmark scores from per-scene scores: every scene scored alone, then the plain mean over scenes.

Why not pool all queries of a split into one big array: scenes differ in query count and in
brightness, and a pooled relMSE or PSNR would be dominated by the largest and brightest scenes.
The benchmark asks "how well does a model do on a scene", so every scene weighs the same; the
per-scene values are kept next to the mean so a reader can see the spread and find outliers.

Infinite values: a PSNR (unit "dB") is +inf for an exact prediction (and ``psnr_log1p`` is -inf
when the reference of a scene is black everywhere). Before averaging, every dB value is clipped to
[-PSNR_CAP_DB, +PSNR_CAP_DB] = [-100, 100] dB; the per-scene values keep the true ±inf, and
``n_infinite`` counts them. 100 dB is an RMSE of 1e-5 of the peak, i.e. indistinguishable from
exact, so the cap is monotone (a better scene never lowers the mean) and an all-exact submission
scores exactly 100 dB. Other metrics are finite for valid inputs and are averaged as they are.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping

import numpy as np

from gi_bench.metrics.image import IMAGE_METRICS, score_view
from gi_bench.metrics.noise import DEFAULT_DRAWS, NOISE_CORRECTED_METRICS, noise_floors
from gi_bench.metrics.query import QUERY_METRICS, MetricInputError, MetricSpec, score_queries

PSNR_CAP_DB = 100.0

AGGREGATED_QUERY_METRICS: Mapping[str, MetricSpec] = {
    "relmse": QUERY_METRICS["relmse"],
    **NOISE_CORRECTED_METRICS,
    **QUERY_METRICS,
}
"""Every query metric `aggregate_queries` reports per scene: ``QUERY_METRICS`` and, after ``relmse``, the
noise-corrected ``relmse_corrected`` (which needs the reference's standard error, so it is not in
``QUERY_METRICS``, whose functions take (pred, gt) only)."""

SCORED_METRICS: Mapping[str, MetricSpec] = {**AGGREGATED_QUERY_METRICS, **IMAGE_METRICS}
"""Every metric a results file can hold: the aggregated query metrics, then the image metrics."""


def _capped(value: float, spec: MetricSpec) -> float:
    if spec.unit == "dB":
        return float(np.clip(value, -PSNR_CAP_DB, PSNR_CAP_DB))
    return value


def mean_over_scenes(
    per_scene: Mapping[str, Mapping[str, float]], registry: Mapping[str, MetricSpec]
) -> tuple[dict[str, float], dict[str, int]]:
    """({metric: mean over the scenes that have it}, {metric: number of ±inf per-scene values}).

    dB metrics are clipped to ±`PSNR_CAP_DB` before the mean (see module docstring). A metric no
    scene has is left out; metrics not in ``registry`` are an error.
    """
    means: dict[str, float] = {}
    n_infinite: dict[str, int] = {}
    for name, spec in registry.items():
        values = [float(scores[name]) for scores in per_scene.values() if name in scores]
        if not values:
            continue
        n_infinite[name] = sum(math.isinf(v) for v in values)
        means[name] = float(np.mean([_capped(v, spec) for v in values]))
    unknown = {name for scores in per_scene.values() for name in scores} - set(registry)
    if unknown:
        raise MetricInputError(f"unknown metrics {sorted(unknown)} in per-scene scores; known: {', '.join(registry)}")
    return means, n_infinite


def scene_seed(seed: int, scene_id: str) -> np.random.Generator:
    """The generator for one scene's noise floor: depends on (seed, scene_id) only, not on scene order."""
    return np.random.default_rng([seed, zlib.crc32(scene_id.encode("utf-8"))])


def _check_items(items: Mapping, arity: int, what: str, key: str = "scene") -> None:
    if not isinstance(items, Mapping) or not items:
        raise MetricInputError(f"expected a non-empty mapping {{{key}_id: {what}}}, got {type(items).__name__}")
    for item_id, item in items.items():
        if not isinstance(item_id, str):
            raise MetricInputError(f"{key} ids must be strings, got {item_id!r}")
        if not isinstance(item, tuple | list) or len(item) != arity:
            raise MetricInputError(f"{key} {item_id!r}: expected a tuple {what}, got {type(item).__name__}")


def aggregate_queries(
    scenes: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]], *, seed: int, draws: int = DEFAULT_DRAWS
) -> dict:
    """Score a split on its query points: ``{scene_id: (pred, gt, sigma)}`` (each [M_s, 3]) -> results.

    Returns::

        {"n_scenes": S,
         "per_scene": {scene_id: {metric: value}},   # QUERY_METRICS and relmse_corrected
         "mean": {metric: mean over scenes},
         "n_infinite": {metric: scenes with a ±inf value},
         "per_scene_noise_floor": {scene_id: {metric: floor}},   # QUERY_METRICS only
         "noise_floor": {metric: mean over scenes of the floors},
         "noise_floor_method": {metric: "closed_form" | "monte_carlo"},
         "noise_floor_draws": draws,
         "psnr_cap_db": PSNR_CAP_DB}

    ``seed`` fixes the Monte Carlo floors (scene ``s`` uses ``scene_seed(seed, s)``). A bad scene
    raises `MetricInputError` naming it.
    """
    _check_items(scenes, 3, "(pred, gt, sigma)")
    per_scene: dict[str, dict[str, float]] = {}
    floors: dict[str, dict[str, float]] = {}
    methods: dict[str, str] = {}
    for scene_id, (pred, gt, sigma) in scenes.items():
        try:
            scores = {**score_queries(pred, gt),
                      **{name: spec.function(pred, gt, sigma) for name, spec in NOISE_CORRECTED_METRICS.items()}}
            per_scene[scene_id] = {name: scores[name] for name in AGGREGATED_QUERY_METRICS}
            scene_floors = noise_floors(gt, sigma, rng=scene_seed(seed, scene_id), draws=draws)
        except MetricInputError as exc:
            raise MetricInputError(f"scene {scene_id!r}: {exc}") from None
        floors[scene_id] = {name: f.value for name, f in scene_floors.items()}
        methods = {name: f.method for name, f in scene_floors.items()}
    means, n_infinite = mean_over_scenes(per_scene, AGGREGATED_QUERY_METRICS)
    floor_means, _ = mean_over_scenes(floors, QUERY_METRICS)
    return {
        "n_scenes": len(per_scene),
        "per_scene": per_scene,
        "mean": means,
        "n_infinite": n_infinite,
        "per_scene_noise_floor": floors,
        "noise_floor": floor_means,
        "noise_floor_method": methods,
        "noise_floor_draws": draws,
        "psnr_cap_db": PSNR_CAP_DB,
    }


def aggregate_views(scenes: Mapping[str, Mapping[str, tuple]]) -> dict:
    """Score a split on its views: ``{scene_id: {view_id: (pred, gt, mask)}}`` -> results.

    A scene's value is the mean over its views (dB values capped as above), then the split's value is
    the mean over scenes. Returns ``{"n_scenes", "per_scene", "mean", "n_infinite", "absent",
    "psnr_cap_db"}``; per-scene values are these (capped, finite) means over views, ``n_infinite``
    counts views with a ±inf value, and ``absent`` maps a metric to the reason it was not computed
    (e.g. LPIPS without offline weights), for metrics that no view could compute.
    """
    if not isinstance(scenes, Mapping) or not scenes:
        raise MetricInputError("scenes must be a non-empty mapping {scene_id: {view_id: (pred, gt, mask)}}")
    per_scene: dict[str, dict[str, float]] = {}
    absent: dict[str, str] = {}
    n_infinite: dict[str, int] = {}
    for scene_id, views in scenes.items():
        try:
            _check_items(views, 3, "(pred, gt, mask)", key="view")
        except MetricInputError as exc:
            raise MetricInputError(f"scene {scene_id!r}: {exc}") from None
        per_view: dict[str, dict[str, float]] = {}
        for view_id, (pred, gt, mask) in views.items():
            try:
                per_view[view_id], missing = score_view(pred, gt, mask)
            except MetricInputError as exc:
                raise MetricInputError(f"scene {scene_id!r} view {view_id!r}: {exc}") from None
            for name, reason in missing.items():
                absent.setdefault(name, reason)
        per_scene[scene_id], scene_infinite = mean_over_scenes(per_view, IMAGE_METRICS)
        for name, count in scene_infinite.items():
            n_infinite[name] = n_infinite.get(name, 0) + count
    means, _ = mean_over_scenes(per_scene, IMAGE_METRICS)
    return {
        "n_scenes": len(per_scene),
        "per_scene": per_scene,
        "mean": means,
        "n_infinite": n_infinite,
        "absent": {name: reason for name, reason in absent.items() if name not in means},
        "psnr_cap_db": PSNR_CAP_DB,
    }
