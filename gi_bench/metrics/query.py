"""Error metrics on query points: predicted against reference linear HDR irradiance.

Every metric here takes

    pred: [M, 3] float  predicted irradiance (W·m⁻², linear RGB, finite, >= 0)
    gt:   [M, 3] float  reference irradiance (same units and shape)

and returns one Python float. The mean is over all ``3·M`` values (channels are not weighted:
every channel of every query counts once). Arithmetic is done in float64 whatever the input dtype.

``QUERY_METRICS`` is the explicit registry: name -> ``MetricSpec(function, higher_is_better, unit,
description)``; ``get_query_metric(name)`` looks one up with a "did you mean" error.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from gi_bench.errors import UsageError

RELMSE_EPS = 0.01
"""ε of relMSE, in (W·m⁻²)²: keeps near-black references from dominating the mean."""


class MetricInputError(UsageError, ValueError):
    """A metric was given arrays it cannot score (shape, dtype, NaN/Inf, negative values, too small).

    A ``ValueError`` for library callers and a ``UsageError`` so that the command line reports it as
    one clear line.
    """


class MetricSpec(NamedTuple):
    """One registry entry."""

    function: Callable[..., float]
    higher_is_better: bool
    unit: str
    description: str


def as_checked_array(name: str, x, *, ndim: int, channels: int | None = 3) -> np.ndarray:
    """``x`` as a float64 array after checking dtype, rank, channel count, emptiness, finiteness and sign."""
    arr = np.asarray(x)
    if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise MetricInputError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    if arr.ndim != ndim or (channels is not None and arr.shape[-1] != channels):
        want = "[M, 3]" if ndim == 2 else "[H, W, 3]"
        raise MetricInputError(f"{name} must have shape {want}, got {list(arr.shape)}")
    if arr.size == 0:
        raise MetricInputError(f"{name} is empty: a metric needs at least one value")
    arr = arr.astype(np.float64, copy=False)
    finite = np.isfinite(arr)
    if not finite.all():
        raise MetricInputError(f"{name} has {int((~finite).sum())} NaN/Inf values: metrics need finite inputs")
    if (arr < 0).any():
        raise MetricInputError(
            f"{name} has {int((arr < 0).sum())} negative values (min {arr.min():.3g}): irradiance and radiance "
            "must be >= 0; clip or fix the model output"
        )
    return arr


def _pair(pred, gt) -> tuple[np.ndarray, np.ndarray]:
    p = as_checked_array("pred", pred, ndim=2)
    g = as_checked_array("gt", gt, ndim=2)
    if p.shape != g.shape:
        raise MetricInputError(f"pred and gt must have the same shape, got {list(p.shape)} and {list(g.shape)}")
    return p, g


def relmse(pred, gt) -> float:
    """Relative mean squared error: ``mean((p - g)² / (g² + ε))`` with ε = 0.01 (W·m⁻²)².

    Shapes [M, 3] each; unitless; range [0, ∞); lower is better; 0 only for a perfect prediction.
    """
    p, g = _pair(pred, gt)
    return float(np.mean((p - g) ** 2 / (g * g + RELMSE_EPS)))


def smape(pred, gt) -> float:
    """Symmetric mean absolute percentage error: ``mean(2|p - g| / (|p| + |g|))``.

    A value where both p and g are 0 contributes 0 (a perfect prediction of black), so the result is
    defined for every input. Shapes [M, 3] each; unitless; range [0, 2]; lower is better. Any value
    with exactly one of p, g equal to 0 contributes the maximum, 2.
    """
    p, g = _pair(pred, gt)
    num = 2.0 * np.abs(p - g)
    den = np.abs(p) + np.abs(g)
    ratio = np.divide(num, den, out=np.zeros_like(num), where=den > 0)
    return float(np.mean(ratio))


def _log_diff(pred, gt) -> tuple[np.ndarray, np.ndarray]:
    p, g = _pair(pred, gt)
    return np.log1p(p) - np.log1p(g), g


def _rms(d: np.ndarray) -> float:
    """``sqrt(mean(d²))`` without under- or overflow of ``d²`` (scaled by ``max |d|`` first)."""
    a = float(np.abs(d).max())
    return 0.0 if a == 0.0 else a * math.sqrt(np.mean((d / a) ** 2))


def log_l1(pred, gt) -> float:
    """Mean absolute error of log1p values: ``mean(|log(1 + p) - log(1 + g)|)``.

    Shapes [M, 3] each; unit: natural-log units of (1 + W·m⁻²); range [0, ∞); lower is better.
    """
    d, _ = _log_diff(pred, gt)
    return float(np.mean(np.abs(d)))


def log_rmse(pred, gt) -> float:
    """Root mean squared error of log1p values: ``sqrt(mean((log(1 + p) - log(1 + g))²))``.

    Shapes [M, 3] each; unit: natural-log units of (1 + W·m⁻²); range [0, ∞); lower is better.
    """
    d, _ = _log_diff(pred, gt)
    return _rms(d)


def psnr_log1p(pred, gt) -> float:
    """PSNR of log1p values: ``10·log10(peak² / mean((log(1 + p) - log(1 + g))²))``, peak = ``max log(1 + g)``.

    The peak comes from the reference only (so every model is scored against the same range).
    Shapes [M, 3] each; unit dB; range (-∞, +∞]; higher is better.

    Special cases, both the limit of the formula:
    - MSE = 0 (a perfect prediction): ``+inf``, also when the peak is 0.
    - peak = 0 (the reference is black everywhere) and MSE > 0: ``-inf``.
    Aggregation (`gi_bench.metrics.aggregate`) caps infinite values before averaging.
    """
    d, g = _log_diff(pred, gt)
    rmse = _rms(d)
    if rmse == 0.0:
        return math.inf
    peak = float(np.log1p(g.max()))
    if peak == 0.0:
        return -math.inf
    return 20.0 * (math.log10(peak) - math.log10(rmse))  # = 10 log10(peak² / MSE), with no under/overflow


QUERY_METRICS: Mapping[str, MetricSpec] = {
    "relmse": MetricSpec(relmse, False, "1", "relative MSE, mean((p-g)^2/(g^2+0.01)) over queries and channels"),
    "smape": MetricSpec(smape, False, "1", "symmetric MAPE, mean(2|p-g|/(|p|+|g|)), 0 where both are 0; in [0, 2]"),
    "log_l1": MetricSpec(log_l1, False, "log units", "mean |log1p(p) - log1p(g)|"),
    "log_rmse": MetricSpec(log_rmse, False, "log units", "RMSE of log1p(p) against log1p(g)"),
    "psnr_log1p": MetricSpec(psnr_log1p, True, "dB", "PSNR of log1p values, peak = max log1p(g); +inf if exact"),
}


def lookup(registry: Mapping[str, MetricSpec], name: str, kind: str) -> MetricSpec:
    """``registry[name]``, or a `UsageError` naming the closest known metric."""
    try:
        return registry[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(registry), n=1)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise UsageError(f"unknown {kind} metric {name!r}: {hint}known: {', '.join(registry)}") from None


def get_query_metric(name: str) -> MetricSpec:
    """The registry entry of query metric ``name`` (a `UsageError` with a suggestion if unknown)."""
    return lookup(QUERY_METRICS, name, "query")


def score_queries(pred, gt) -> dict[str, float]:
    """Every query metric of one scene: {metric name: value}, in registry order."""
    p, g = _pair(pred, gt)  # validate once, with the first problem named
    return {name: spec.function(p, g) for name, spec in QUERY_METRICS.items()}
