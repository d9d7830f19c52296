"""Noise floors: closed form against Monte Carlo, small-noise limits, exact references."""

import math

import numpy as np
import pytest

from gi_bench.metrics.noise import (
    DEFAULT_DRAWS,
    monte_carlo_floor,
    noise_floors,
    relmse_corrected,
    relmse_floor,
)
from gi_bench.metrics.query import QUERY_METRICS, RELMSE_EPS, MetricInputError, relmse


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


# --- relMSE corrected for reference noise ------------------------------------------------------------------


def _mean_and_se(terms: np.ndarray) -> tuple[float, float]:
    return float(terms.mean()), float(terms.std(ddof=1) / math.sqrt(terms.size))


def _second_order_bias(t: np.ndarray, sigma: np.ndarray) -> float:
    """E[(e² − σ²) / (g² + ε)] for g = t + e, e ~ N(0, σ²), to order σ⁴: the denominator uses g, not t.

    With f(g) = 1 / (g² + ε), E[(e² − σ²)(f(t) + f'(t)e + f''(t)e²/2)] = f''(t)(3σ⁴ − σ⁴)/2 = f''(t)σ⁴,
    f''(t) = (6t² − 2ε) / (t² + ε)³."""
    return float(np.mean(sigma**4 * (6 * t**2 - 2 * RELMSE_EPS) / (t**2 + RELMSE_EPS) ** 3))


def test_relmse_corrected_is_the_raw_value_minus_the_closed_form_floor():
    gt, sigma = _reference(11, m=50)
    pred = gt * np.random.default_rng(12).lognormal(0.0, 0.2, gt.shape)
    assert relmse_corrected(pred, gt, sigma) == pytest.approx(relmse(pred, gt) - relmse_floor(gt, sigma), rel=1e-12)
    assert relmse_corrected(pred, gt, np.zeros_like(gt)) == relmse(pred, gt)  # exact references: nothing to remove
    # a copy of the noisy reference itself shares its noise: −floor, the documented negative case
    assert relmse_corrected(gt, gt, sigma) == pytest.approx(-relmse_floor(gt, sigma), rel=1e-12)
    with pytest.raises(MetricInputError, match="shape"):
        relmse_corrected(pred[:10], gt, sigma)
    with pytest.raises(MetricInputError, match="shape of gt"):
        relmse_corrected(pred, gt, sigma[:10])


def test_relmse_corrected_on_synthetic_references_with_a_known_truth():
    """The truth scores corrected ≈ 0 (raw ≈ floor); a second, independent reference scores corrected ≈ the floor
    (its own noise is its true error) and raw ≈ 2 × floor. Each within 4 standard errors of the mean of the
    per-value terms, after the second-order bias of the g-denominator (derived in `_second_order_bias`)."""
    rng = np.random.default_rng(13)
    t = rng.uniform(0.5, 5.0, (20000, 3))
    sigma = t * rng.uniform(0.01, 0.05, t.shape)  # t >= 20 σ: never clipped at 0
    g1, g2 = (t + sigma * rng.standard_normal(t.shape) for _ in range(2))
    floor = relmse_floor(g1, sigma)
    den = g1**2 + RELMSE_EPS
    bias = _second_order_bias(t, sigma)
    assert 0 < bias < 0.01 * floor  # small, but kept in the expectation

    # the truth: E[corrected] = bias, E[raw] = E[floor] + bias
    mean, se = _mean_and_se(((t - g1) ** 2 - sigma**2) / den)
    assert relmse_corrected(t, g1, sigma) == pytest.approx(mean, rel=1e-9)
    assert abs(mean - bias) <= 4 * se
    assert se < 0.01 * floor  # the check has teeth: a corrected value of 3 % of the floor would fail
    assert relmse(t, g1) == pytest.approx(floor + mean, rel=1e-9)

    # a second, independent reference: E[corrected] = E[floor] + bias, E[raw] = 2 E[floor] + bias
    mean, se = _mean_and_se(((g2 - g1) ** 2 - sigma**2) / den - sigma**2 / den)
    corrected = relmse_corrected(g2, g1, sigma)
    assert corrected - floor == pytest.approx(mean, rel=1e-6, abs=1e-15)
    assert abs(mean - bias) <= 4 * se and se < 0.02 * floor
    raw_mean, raw_se = _mean_and_se((g2 - g1) ** 2 / den - 2 * sigma**2 / den)
    assert relmse(g2, g1) - 2 * floor == pytest.approx(raw_mean, rel=1e-6, abs=1e-15)
    assert abs(raw_mean - bias) <= 4 * raw_se
    assert relmse(g2, g1) / floor == pytest.approx(2.0, abs=0.05)
    assert corrected / floor == pytest.approx(1.0, abs=0.05)


def test_relmse_corrected_on_real_references_of_two_seeds(tmp_path):
    """Mitsuba references of one room, fixed spp (no adaptive stopping): a second 64-spp reference scored against
    the first has corrected ≈ its own noise term mean(σ₂² / (g₁² + ε)) and raw ≈ the first's floor plus that; a
    1024-spp reference (σ 4× smaller: nearly the truth) has corrected ≈ its own, 16× smaller, noise term."""
    from gi_bench.benchmark.stress.axes_geometry import write_room_usd
    from gi_bench.points import sample_query_points
    from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth
    from gi_bench.usd import read_usd

    scene = read_usd(write_room_usd(tmp_path / "room.usda", "baseline"))
    q = sample_query_points(scene, 2000, np.random.default_rng(0))
    q = q if isinstance(q, np.ndarray) else q.values
    refs = [query_ground_truth(scene, q, ReferenceSettings(min_spp=spp, max_spp=spp, seed=seed))
            for seed, spp in ((0, 64), (1, 64), (2, 1024))]

    def full(ref, name):  # [M, 3] in query order, NaN where the probe check dropped the point
        out = np.full((len(q), 3), np.nan)
        out[ref.keep] = getattr(ref, name)
        return out

    kept = np.logical_and.reduce([r.keep for r in refs])
    assert kept.sum() > 1500
    (g1, s1), (g2, s2), (g3, s3) = ((full(r, "irradiance")[kept], full(r, "stderr")[kept]) for r in refs)
    floor = relmse_floor(g1, s1)
    den = g1**2 + RELMSE_EPS
    for pred, s_pred, raw_ratio in ((g2, s2, 2.0), (g3, s3, 1.0)):
        own = float(np.mean(s_pred**2 / den))  # the prediction's true error: its own reference noise
        mean, se = _mean_and_se(((pred - g1) ** 2 - s1**2) / den - s_pred**2 / den)
        assert relmse_corrected(pred, g1, s1) == pytest.approx(own + mean, rel=1e-6)
        assert abs(mean) <= 4 * se
        assert relmse(pred, g1) / floor == pytest.approx(raw_ratio, rel=0.15)
    assert relmse_corrected(g2, g1, s1) / floor == pytest.approx(1.0, rel=0.15)
    assert relmse_corrected(g3, g1, s1) < 0.15 * floor
