"""How sure a split's score is: bootstrap confidence intervals over scenes, and paired comparisons.

A split's score is the plain mean over its scenes (`gi_bench.metrics.aggregate`); the scenes are a
sample, so the mean has sampling error. Its 95 % interval here is the **percentile bootstrap** over
scenes: draw ``resamples`` sets of ``n`` scene indices with replacement, take the mean of each set,
and report the ``(1 − level)/2`` and ``(1 + level)/2`` quantiles of those means (numpy's default
linear interpolation). The unit of resampling is the scene, because scenes are what the benchmark
treats as independent; queries of one scene are not.

Why percentile and not BCa: with the few scenes of a small split (4 to 64) the BCa acceleration,
a jackknife estimate of skewness, is itself too noisy to help, while the percentile interval is
simple, exact to reproduce, and cannot leave the range of the scene values. Its known cost: it
undercovers for small ``n`` (its width is that of the plug-in standard error, ``sqrt((n−1)/n)``
of the unbiased one, and it does not correct for skewness). ``tests/metrics/test_intervals.py``
measures its coverage on skewed synthetic scenes.

Reproducible: resampling indices come from ``numpy.random.default_rng(seed)`` (``BOOTSTRAP_SEED``
= 0, ``BOOTSTRAP_RESAMPLES`` = 2000 by default), so identical inputs give bit-identical intervals.

Conventions shared with `mean_over_scenes`:

- NaN values (a scene without the metric; ``null`` in results.json) are left out.
- dB values are clipped to ±`PSNR_CAP_DB` before resampling. Pass ``metric=`` (a registered metric
  name) and every value of a dB metric is clipped, exactly as the mean does; without it only
  infinite values are clipped (to ±cap), which is the same thing unless a finite dB value lies
  beyond the cap. Only dB metrics can be infinite.
- Fewer than 2 values give ``(nan, nan)``: one scene says nothing about the spread over scenes, and a
  zero-width interval would claim a certainty the data do not have. (results.json writes ``null``.)
- All values equal give ``(v, v)``: every resample has that mean.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from gi_bench.metrics.aggregate import PSNR_CAP_DB, SCORED_METRICS
from gi_bench.metrics.query import MetricInputError, MetricSpec, lookup

BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95
BOOTSTRAP_METHOD = "percentile"



def bootstrap_settings(
    *, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED, level: float = CONFIDENCE
) -> dict:
    """The ``bootstrap`` block of results.json: how every ``ci95`` in it was made."""
    _check_settings(resamples, seed, level)
    return {"method": BOOTSTRAP_METHOD, "resamples": resamples, "seed": seed, "level": level, "unit": "scene"}


def _check_settings(resamples, seed, level) -> None:
    if isinstance(resamples, bool) or not isinstance(resamples, int) or resamples < 1:
        raise MetricInputError(f"resamples must be an integer >= 1, got {resamples!r}; use e.g. "
                               f"{BOOTSTRAP_RESAMPLES}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise MetricInputError(f"seed must be an integer >= 0, got {seed!r}; use e.g. {BOOTSTRAP_SEED}")
    if isinstance(level, bool) or not isinstance(level, int | float) or not 0.0 < level < 1.0:
        raise MetricInputError(f"level must be a number in (0, 1), got {level!r}; use e.g. {CONFIDENCE}")


def _as_float(v) -> float:
    """A per-scene value as a float: None -> NaN; numbers and the strings "inf"/"-inf" of results.json as they are."""
    if v is None:
        return math.nan
    try:
        return float(v)
    except (TypeError, ValueError):
        raise MetricInputError(f"a per-scene value must be a number, 'inf', '-inf' or None, got {v!r}; "
                               "pass the values of results.json's per_scene block") from None


def _clip(x: np.ndarray, metric: str | None) -> np.ndarray:
    """`x` with dB values clipped as `mean_over_scenes` clips them (see the module docstring)."""
    if metric is not None and lookup(SCORED_METRICS, metric, "scored").unit == "dB":
        return np.clip(x, -PSNR_CAP_DB, PSNR_CAP_DB)
    return np.where(np.isinf(x), np.sign(x) * PSNR_CAP_DB, x)


def _values(values: Iterable, metric: str | None) -> np.ndarray:
    if isinstance(values, Mapping):
        values = values.values()
    x = np.array([_as_float(v) for v in values], dtype=np.float64)
    return _clip(x[~np.isnan(x)], metric)


def resampled_means(x: np.ndarray, *, resamples: int = BOOTSTRAP_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> np.ndarray:
    """The means of ``resamples`` bootstrap resamples of the 1-D array ``x`` (scene indices drawn with replacement
    from ``default_rng(seed)``, one row of ``len(x)`` indices per resample): shape [resamples]."""
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(x), size=(resamples, len(x)))
    return x[idx].mean(axis=1)


def _interval(x: np.ndarray, resamples: int, seed: int, level: float) -> tuple[float, float]:
    if len(x) < 2:
        return math.nan, math.nan
    if (x == x[0]).all():
        return float(x[0]), float(x[0])
    lo, hi = np.quantile(resampled_means(x, resamples=resamples, seed=seed), [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def bootstrap_ci(
    values,
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CONFIDENCE,
    metric: str | None = None,
) -> tuple[float, float]:
    """Percentile-bootstrap interval ``(lo, hi)`` of the mean over scenes of ``values`` (one per scene).

    ``values``: a sequence (or a mapping {scene_id: value}, in its order) of numbers, ``"inf"``/``"-inf"``
    or None. NaN/None are left out; dB values are clipped to ±`PSNR_CAP_DB` (all of them when ``metric``
    names a dB metric, else only the infinite ones); fewer than 2 values left give ``(nan, nan)``.
    ``level`` in (0, 1) is the coverage asked for (0.95); identical inputs and seed give identical output.
    """
    _check_settings(resamples, seed, level)
    return _interval(_values(values, metric), resamples, seed, level)


def paired_difference(
    a: Mapping,
    b: Mapping,
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CONFIDENCE,
    metric: str | None = None,
) -> dict:
    """Method A against method B on the scenes both were scored on: the mean per-scene difference and its interval.

    ``a``, ``b``: {scene_id: value} of one metric (results.json ``per_scene`` values: numbers, "inf"/"-inf",
    None). Only scenes in both with a value in both are used, in sorted id order (so the result does not
    depend on the mappings' order); dB values are clipped as in `bootstrap_ci` before the differences
    ``d_i = a_i − b_i`` are taken. The interval is the percentile bootstrap of the mean of ``d``, i.e. scenes
    resampled jointly for both methods (paired), which cancels the scene-to-scene spread the two share.

    Returns ``{"mean_diff": mean(d), "ci95": [lo, hi] (the ``level`` interval), "scenes": n,
    "significant": the interval excludes 0}``. Whether a positive difference is good depends on the
    metric's direction (``MetricSpec.higher_is_better``). Fewer than 2 common scenes raise
    `MetricInputError` (a ``ValueError``).
    """
    _check_settings(resamples, seed, level)
    for name, m in (("a", a), ("b", b)):
        if not isinstance(m, Mapping):
            raise MetricInputError(f"{name} must be a mapping {{scene_id: value}}, got {type(m).__name__}; pass a "
                                   "per_scene block of one metric")
    pairs = [(_as_float(a[s]), _as_float(b[s])) for s in sorted(set(a) & set(b), key=str)]
    pairs = [(x, y) for x, y in pairs if not (math.isnan(x) or math.isnan(y))]
    if len(pairs) < 2:
        raise MetricInputError(f"a paired comparison needs at least 2 scenes scored by both methods, got {len(pairs)}; "
                               "compare results of the same split")
    x = _clip(np.array(pairs, dtype=np.float64), metric)
    d = x[:, 0] - x[:, 1]
    lo, hi = _interval(d, resamples, seed, level)
    return {"mean_diff": float(np.mean(d)), "ci95": [lo, hi], "scenes": len(d), "significant": bool(lo > 0 or hi < 0)}


def ci_over_scenes(
    per_scene: Mapping[str, Mapping[str, float]],
    registry: Mapping[str, MetricSpec],
    *,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
    level: float = CONFIDENCE,
) -> dict[str, tuple[float, float]]:
    """{metric: (lo, hi)} for every metric of ``registry`` some scene has: the `bootstrap_ci` of its per-scene
    values (scenes in sorted id order, dB metrics clipped), beside what `mean_over_scenes` returns."""
    _check_settings(resamples, seed, level)
    out: dict[str, tuple[float, float]] = {}
    for name, spec in registry.items():
        values = [float(per_scene[s][name]) for s in sorted(per_scene) if name in per_scene[s]]
        if not values:
            continue
        x = np.array(values, dtype=np.float64)
        x = x[~np.isnan(x)]
        if spec.unit == "dB":
            x = np.clip(x, -PSNR_CAP_DB, PSNR_CAP_DB)
        out[name] = _interval(x, resamples, seed, level)
    return out
