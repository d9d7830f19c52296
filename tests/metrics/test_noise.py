"""Noise floors: closed form against Monte Carlo, small-noise limits, exact references."""

import math

import numpy as np
import pytest

from gi_bench.metrics.noise import (
    DEFAULT_DRAWS,
    monte_carlo_floor,
    noise_floors,
    relmse_floor,
)
from gi_bench.metrics.query import QUERY_METRICS, MetricInputError


def _reference(seed, m=200, rel_sigma=0.05):
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.5, 5.0, size=(m, 3))
    sigma = rel_sigma * gt * rng.uniform(0.5, 1.5, size=gt.shape)
    return gt, sigma


def test_relmse_closed_form_equals_monte_carlo_within_its_standard_error():
    gt, sigma = _reference(0, rel_sigma=0.1)  # g >= 6.7 σ: clipping at 0 never happens in practice
    mc = monte_carlo_floor("relmse", gt, sigma, rng=np.random.default_rng(1), draws=400)
    closed = relmse_floor(gt, sigma)
    assert closed == pytest.approx(np.mean(sigma**2 / (gt**2 + 0.01)), rel=1e-12)
    assert abs(mc.value - closed) < 4 * mc.stderr  # 4 standard errors: fails ~1 in 16,000 seeds
    assert mc.stderr < 0.05 * closed  # the check has teeth: a 20 % wrong closed form would fail


def test_small_noise_limits_of_the_log_metrics():
    # for σ << 1 + g, log1p(g + σz) - log1p(g) ≈ σz / (1 + g): Gaussian with scale s = σ / (1 + g)
    gt, sigma = _reference(2, m=2000, rel_sigma=0.01)
    s = sigma / (1 + gt)
    floors = noise_floors(gt, sigma, rng=np.random.default_rng(3), draws=8)
    assert floors["log_rmse"].value == pytest.approx(math.sqrt(np.mean(s**2)), rel=0.02)
    assert floors["log_l1"].value == pytest.approx(math.sqrt(2 / math.pi) * np.mean(s), rel=0.02)
    assert floors["smape"].value == pytest.approx(math.sqrt(2 / math.pi) * np.mean(sigma / gt), rel=0.02)
    peak = math.log1p(gt.max())
    expected_psnr = 10 * math.log10(peak**2 / np.mean(s**2))
    assert floors["psnr_log1p"].value == pytest.approx(expected_psnr, abs=0.2)


def test_exact_reference_has_zero_floors():
    gt, _ = _reference(4, m=20)
    floors = noise_floors(gt, np.zeros_like(gt), rng=np.random.default_rng(0))
    for name, floor in floors.items():
        expected = math.inf if QUERY_METRICS[name].higher_is_better else 0.0
        assert floor.value == expected, name
        assert floor.stderr == 0.0


def test_floors_grow_with_noise_and_are_reproducible():
    gt, sigma = _reference(5, m=100)
    lo = noise_floors(gt, sigma, rng=np.random.default_rng(6))
    hi = noise_floors(gt, 3 * sigma, rng=np.random.default_rng(6))
    for name in QUERY_METRICS:
        if QUERY_METRICS[name].higher_is_better:
            assert hi[name].value < lo[name].value
        else:
            assert hi[name].value > lo[name].value
    again = noise_floors(gt, sigma, rng=np.random.default_rng(6))
    assert again == lo
    other = noise_floors(gt, sigma, rng=np.random.default_rng(7))
    assert other["smape"].value != lo["smape"].value
    assert other["relmse"] == lo["relmse"]  # closed form: no randomness


def test_methods_are_labelled():
    gt, sigma = _reference(8, m=10)
    floors = noise_floors(gt, sigma, rng=np.random.default_rng(0))
    assert list(floors) == list(QUERY_METRICS)
    assert floors["relmse"].method == "closed_form" and floors["relmse"].draws == 0
    for name in ("smape", "log_l1", "log_rmse", "psnr_log1p"):
        assert floors[name].method == "monte_carlo" and floors[name].draws == DEFAULT_DRAWS
        assert floors[name].stderr > 0


def test_clipping_keeps_draws_valid_near_black():
    gt = np.zeros((50, 3))
    sigma = np.full((50, 3), 0.1)  # half the draws would be negative without the clip
    floors = noise_floors(gt, sigma, rng=np.random.default_rng(0))
    assert floors["smape"].value == pytest.approx(1.0, abs=0.1)  # 2 where the draw is > 0, 0 where clipped
    assert floors["psnr_log1p"].value == -math.inf  # black reference, noisy draw: the documented limit


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(sigma=np.ones((4, 3))), "shape of gt"),
        (dict(sigma=-np.ones((5, 3))), "negative"),
        (dict(sigma=np.full((5, 3), np.nan)), "NaN"),
        (dict(rng=np.random.RandomState(0)), "Generator"),
        (dict(draws=1), "draws"),
    ],
)
def test_bad_input(kwargs, message):
    args = dict(gt=np.ones((5, 3)), sigma=np.ones((5, 3)), rng=np.random.default_rng(0), draws=4) | kwargs
    with pytest.raises(MetricInputError, match=message):
        noise_floors(**args)
