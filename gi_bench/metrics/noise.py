"""Noise floors: the score each query metric would give if the only error were the reference's own noise.

The reference irradiance ``g`` is a Monte Carlo estimate with per-value standard error ``σ``
(``irradiance_stderr_*`` in ``ground_truth.parquet``). A model that is right in expectation still
scores worse than perfect against it; the floor is that expected score, shown next to every
result so that reference noise is not mistaken for model error.

Model of the noise: ``g' = max(g + σ·z, 0)``, ``z ~ N(0, 1)`` independent per value, scored as
``metric(pred=g', gt=g)`` — the first-order picture of an exact prediction against a noisy
reference (for small σ/g the roles of the two arguments are interchangeable).

How each floor is computed:

- ``relmse``: closed form ``mean(σ² / (g² + ε))``, ε = 0.01. It ignores the clipping at 0, which
  matters only where σ is comparable to g.
- ``smape``, ``log_l1``, ``log_rmse``, ``psnr_log1p``: Monte Carlo, the mean of the metric over
  ``draws`` independent draws of ``g'`` (default 16) from the generator passed in, with its
  standard error (sample std / sqrt(draws)). ``psnr_log1p`` is averaged in dB, over draws.

With σ = 0 every floor is exact: 0, and +inf for ``psnr_log1p``.

``relmse_corrected`` removes that floor from a model's relMSE instead of showing it beside it:
``mean(((p − g)² − σ²) / (g² + ε))`` = relMSE − relMSE floor, an estimate of the relMSE against the
noise-free truth (see its docstring; ``NOISE_CORRECTED_METRICS`` is its registry entry).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from gi_bench.metrics.query import (
    QUERY_METRICS,
    RELMSE_EPS,
    MetricInputError,
    MetricSpec,
    as_checked_array,
)

DEFAULT_DRAWS = 16
CLOSED_FORM = ("relmse",)


@dataclass(frozen=True)
class NoiseFloor:
    """One metric's floor: value, its Monte Carlo standard error (0 for a closed form), and how it was made."""

    value: float
    stderr: float
    method: str  # "closed_form" or "monte_carlo"
    draws: int  # 0 for a closed form


def _check(gt, sigma) -> tuple[np.ndarray, np.ndarray]:
    g = as_checked_array("gt", gt, ndim=2)
    s = as_checked_array("sigma", sigma, ndim=2)
    if s.shape != g.shape:
        raise MetricInputError(f"sigma must have the shape of gt {list(g.shape)}, got {list(s.shape)}")
    return g, s


def relmse_floor(gt, sigma) -> float:
    """Closed-form relMSE floor ``mean(σ² / (g² + ε))`` (unclipped Gaussian noise). Shapes [M, 3]."""
    g, s = _check(gt, sigma)
    return float(np.mean(s * s / (g * g + RELMSE_EPS)))


def relmse_corrected(pred, gt, sigma) -> float:
    """relMSE corrected for reference noise: ``mean(((p − g)² − σ²) / (g² + ε))``, ε = 0.01 (W·m⁻²)².

    Shapes [M, 3] each: the prediction ``p``, the reference ``g`` and its standard error ``σ`` (per query and
    channel). Why: the reference is ``g = t + e`` with the truth ``t``, ``E[e] = 0``, ``Var e = σ²``, so
    ``E[(p − g)²] = (p − t)² + σ²`` for a ``p`` independent of ``e``: the raw relMSE carries the closed-form
    noise floor ``mean(σ² / (g² + ε))`` on top of the error against the truth, and this is the raw value
    minus that floor. Approximation: the denominator uses the noisy ``g`` in place of ``t`` (the truth is not
    known), so the estimate is unbiased only to first order in ``σ / g``; it also takes σ as exact (it is
    itself an estimate) and ignores any correlation between ``e`` and the estimated σ.

    Unitless; lower is better; ≈ 0 in expectation for a prediction equal to the truth, ≈ the floor for one
    equal to a second, independent reference; it can be slightly negative by chance (the noise term is
    subtracted in expectation, not draw by draw). Equals `relmse` when σ = 0.
    """
    p = as_checked_array("pred", pred, ndim=2)
    g, s = _check(gt, sigma)
    if p.shape != g.shape:
        raise MetricInputError(f"pred and gt must have the same shape, got {list(p.shape)} and {list(g.shape)}")
    return float(np.mean(((p - g) ** 2 - s * s) / (g * g + RELMSE_EPS)))


NOISE_CORRECTED_METRICS: Mapping[str, MetricSpec] = {
    "relmse_corrected": MetricSpec(
        relmse_corrected, False, "1",
        "relMSE minus the references' noise term, mean(((p-g)^2 - s^2)/(g^2+0.01)), s = reference stderr; "
        "~0 for the truth"),
}
"""Query metrics that need the reference's standard error too: ``function(pred, gt, sigma)``."""


def noisy_reference(gt: np.ndarray, sigma: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One draw ``max(g + σ·z, 0)`` of a reference with the given standard error."""
    return np.maximum(gt + sigma * rng.standard_normal(gt.shape), 0.0)


def monte_carlo_floor(name: str, gt, sigma, *, rng: np.random.Generator, draws: int = DEFAULT_DRAWS) -> NoiseFloor:
    """Floor of query metric ``name`` by Monte Carlo: mean of ``metric(g', g)`` over ``draws`` draws."""
    if not isinstance(rng, np.random.Generator):
        raise MetricInputError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not isinstance(draws, int) or draws < 2:
        raise MetricInputError(f"draws must be an integer >= 2 (for a standard error), got {draws!r}")
    g, s = _check(gt, sigma)
    function = QUERY_METRICS[name].function
    if not s.any():  # exact reference: every draw equals g
        return NoiseFloor(function(g, g), 0.0, "monte_carlo", draws)
    values = np.array([function(noisy_reference(g, s, rng), g) for _ in range(draws)])
    if not np.isfinite(values).all():
        # only psnr_log1p can be infinite: +inf for a draw that happens to be exact, -inf for a black reference;
        # the mean of the draws is then that infinity (nan if both occur) and has no standard error
        return NoiseFloor(float(np.mean(values)), math.nan, "monte_carlo", draws)
    return NoiseFloor(float(values.mean()), float(values.std(ddof=1) / math.sqrt(draws)), "monte_carlo", draws)


def noise_floors(gt, sigma, *, rng: np.random.Generator, draws: int = DEFAULT_DRAWS) -> dict[str, NoiseFloor]:
    """The floor of every query metric of one scene: {metric: NoiseFloor}, in registry order.

    ``gt``, ``sigma``: [M, 3], finite, >= 0. ``rng`` drives the Monte Carlo floors (pass a seeded one
    for reproducible results); ``draws`` >= 2.
    """
    _check(gt, sigma)
    floors: dict[str, NoiseFloor] = {}
    for name in QUERY_METRICS:
        if name == "relmse":
            floors[name] = NoiseFloor(relmse_floor(gt, sigma), 0.0, "closed_form", 0)
        else:
            floors[name] = monte_carlo_floor(name, gt, sigma, rng=rng, draws=draws)
    return floors
