"""Bootstrap intervals over scenes and paired comparisons: coverage of the true mean on synthetic scenes with a
known mean over many seeded trials, the documented recipe, determinism, dB clipping and edge cases.

Coverage tolerances: a trial covers or not, so over T trials the measured coverage has a binomial standard
deviation sqrt(p(1 − p) / T) (0.0097 for p = 0.95, T = 500). Where the expected coverage is derived (normal
scenes: the percentile interval is about mean ± z·s_plugin/√n with s_plugin = s·sqrt((n − 1)/n), so it covers
with probability P(|t_{n−1}| ≤ z·sqrt((n − 1)/n)), 0.944 at n = 64) the test allows 3.5 of those deviations.
"""

import math

import numpy as np
import pytest
from scipy import stats

from gi_bench.errors import UsageError
from gi_bench.metrics.aggregate import PSNR_CAP_DB, mean_over_scenes
from gi_bench.metrics.intervals import (
    BOOTSTRAP_RESAMPLES,
    BOOTSTRAP_SEED,
    CONFIDENCE,
    bootstrap_ci,
    bootstrap_settings,
    ci_over_scenes,
    paired_difference,
)
from gi_bench.metrics.query import QUERY_METRICS, MetricInputError

TRIALS = 500


def _binomial_sd(p: float, trials: int = TRIALS) -> float:
    return math.sqrt(p * (1 - p) / trials)


def _normal_theory_coverage(n: int, level: float = CONFIDENCE) -> float:
    """Coverage of mean ± z·s_plugin/√n for normal scenes: P(|T_{n-1}| <= z·sqrt((n-1)/n))."""
    z = stats.norm.ppf((1 + level) / 2)
    return float(1 - 2 * stats.t.sf(z * math.sqrt((n - 1) / n), n - 1))


def _coverage(draw, true_mean: float, trials: int = TRIALS) -> float:
    hits = 0
    for k in range(trials):
        lo, hi = bootstrap_ci(draw(np.random.default_rng([7, k])))
        hits += lo <= true_mean <= hi
    return hits / trials


def test_the_defaults_are_the_documented_ones():
    assert (BOOTSTRAP_RESAMPLES, BOOTSTRAP_SEED, CONFIDENCE) == (2000, 0, 0.95)
    assert bootstrap_settings() == {"method": "percentile", "resamples": 2000, "seed": 0, "level": 0.95,
                                    "unit": "scene"}


def test_coverage_of_the_true_mean_on_normal_scenes_matches_theory():
    n = 64
    want = _normal_theory_coverage(n)
    assert want == pytest.approx(0.944, abs=1e-3)
    got = _coverage(lambda rng: rng.normal(3.0, 2.0, n), 3.0)
    assert abs(got - want) <= 3.5 * _binomial_sd(want), got


def test_coverage_of_the_true_mean_on_skewed_scenes_is_close_to_95_percent():
    # lognormal(0, 0.5): skewness 1.75, like per-scene relMSE values; mean exp(σ²/2). The percentile interval
    # undercovers a little for skewed scenes at n = 64 (plug-in width, no skewness correction): 0.02 allowed for
    # that below 0.95, then 3 binomial deviations on either side.
    n, sigma = 64, 0.5
    got = _coverage(lambda rng: rng.lognormal(0.0, sigma, n), math.exp(sigma**2 / 2))
    sd = _binomial_sd(0.95)
    assert 0.95 - 0.02 - 3 * sd <= got <= 0.95 + 3 * sd, got


def test_with_few_scenes_the_percentile_interval_undercovers_as_documented():
    # n = 8: the plug-in width alone predicts 0.891; the bootstrap of 8 values is a little below that
    n = 8
    want = _normal_theory_coverage(n)
    got = _coverage(lambda rng: rng.normal(0.0, 1.0, n), 0.0)
    assert abs(got - want) <= 3.5 * _binomial_sd(want), got
    assert got < 0.95 - 3 * _binomial_sd(0.95)  # really below nominal: the limit docs/metrics.md states


def test_the_interval_is_the_documented_recipe():
    x = np.random.default_rng(3).lognormal(0.0, 1.0, 20)
    idx = np.random.default_rng(BOOTSTRAP_SEED).integers(0, len(x), size=(BOOTSTRAP_RESAMPLES, len(x)))
    want = np.quantile(x[idx].mean(axis=1), [0.025, 0.975])
    assert bootstrap_ci(x) == (float(want[0]), float(want[1]))
    lo, hi = bootstrap_ci(x, level=0.5)
    assert bootstrap_ci(x)[0] < lo < x.mean() < hi < bootstrap_ci(x)[1]  # a lower level is narrower
    assert x.min() <= bootstrap_ci(x)[0] and bootstrap_ci(x)[1] <= x.max()


def test_same_inputs_and_seed_give_the_same_interval():
    x = np.random.default_rng(4).normal(1.0, 0.3, 30)
    assert bootstrap_ci(x) == bootstrap_ci(x.copy()) == bootstrap_ci(list(x))
    assert bootstrap_ci(dict(zip([f"s{i}" for i in range(30)], x, strict=True))) == bootstrap_ci(x)
    other = bootstrap_ci(x, seed=1)
    assert other != bootstrap_ci(x)
    assert other == pytest.approx(bootstrap_ci(x), abs=0.02)  # resampling noise of 2000 resamples only
    a = {f"val_{i:07d}": v for i, v in enumerate(x)}
    b = {k: v + 0.1 for k, v in reversed(list(a.items()))}
    assert paired_difference(a, b) == paired_difference(dict(reversed(list(a.items()))), b)


def test_edge_cases_fewer_than_two_values_missing_values_and_constants():
    assert all(math.isnan(v) for v in bootstrap_ci([]))
    assert all(math.isnan(v) for v in bootstrap_ci([0.5]))
    assert all(math.isnan(v) for v in bootstrap_ci([0.5, None, math.nan]))
    assert bootstrap_ci([0.5, None, 0.7]) == bootstrap_ci([0.5, 0.7])  # a scene without the metric is left out
    assert bootstrap_ci([0.25] * 5) == (0.25, 0.25)  # every resample has that mean
    for bad in ([1.0, "x"], [[1.0, 2.0], [3.0, 4.0]]):
        with pytest.raises(MetricInputError, match="must be a number"):
            bootstrap_ci(bad)
    for bad in ({"resamples": 0}, {"resamples": 2.5}, {"seed": -1}, {"level": 1.0}, {"level": 0}):
        with pytest.raises(MetricInputError, match="; use e.g."):
            bootstrap_ci([1.0, 2.0], **bad)


def test_db_values_are_clipped_like_the_mean_over_scenes():
    finite = [30.0, 42.0, 35.0]
    assert bootstrap_ci([math.inf, "inf", *finite]) == bootstrap_ci([PSNR_CAP_DB, PSNR_CAP_DB, *finite])
    assert bootstrap_ci([-math.inf, *finite]) == bootstrap_ci([-PSNR_CAP_DB, *finite])
    # a finite value beyond the cap is clipped only when the metric is known to be in dB
    assert bootstrap_ci([120.0, *finite], metric="psnr_log1p") == bootstrap_ci([PSNR_CAP_DB, *finite])
    assert bootstrap_ci([120.0, *finite], metric="relmse") == bootstrap_ci([120.0, *finite])
    assert bootstrap_ci([120.0, *finite]) != bootstrap_ci([PSNR_CAP_DB, *finite])
    with pytest.raises(UsageError, match="did you mean 'psnr_log1p'"):
        bootstrap_ci(finite, metric="psnr_log1")
    # the interval is around the mean mean_over_scenes reports for the same scenes
    per_scene = {f"s{i}": {"psnr_log1p": v} for i, v in enumerate([math.inf, 120.0, *finite, 28.0])}
    mean = mean_over_scenes(per_scene, {"psnr_log1p": QUERY_METRICS["psnr_log1p"]})[0]["psnr_log1p"]
    lo, hi = ci_over_scenes(per_scene, {"psnr_log1p": QUERY_METRICS["psnr_log1p"]})["psnr_log1p"]
    assert lo < mean < hi <= PSNR_CAP_DB
    assert (lo, hi) == bootstrap_ci([v["psnr_log1p"] for v in per_scene.values()], metric="psnr_log1p")


def test_ci_over_scenes_sorts_scenes_and_skips_absent_metrics():
    rng = np.random.default_rng(5)
    per_scene = {f"val_{i:07d}": {"relmse": float(rng.lognormal()), "smape": float(rng.uniform())} for i in (3, 1, 2)}
    per_scene["val_0000009"] = {"relmse": 0.4}  # no smape
    out = ci_over_scenes(per_scene, QUERY_METRICS)
    assert list(out) == ["relmse", "smape"]
    ordered = [per_scene[s] for s in sorted(per_scene)]
    assert out["relmse"] == bootstrap_ci([v["relmse"] for v in ordered])
    assert out["smape"] == bootstrap_ci([v["smape"] for v in ordered if "smape" in v])


def _paired_scenes(rng, n, shift):
    """Scenes whose difficulty varies a lot (shared by both methods) and two methods that differ by `shift`
    on average, each with its own small per-scene noise."""
    scene = rng.lognormal(0.0, 1.0, n)
    a = scene + shift + rng.normal(0.0, 0.05, n)
    b = scene + rng.normal(0.0, 0.05, n)
    ids = [f"val_{i:07d}" for i in range(n)]
    return dict(zip(ids, a, strict=True)), dict(zip(ids, b, strict=True))


def test_paired_difference_of_a_known_shift_covers_it_and_is_significant():
    n, shift = 64, 0.1
    covered = significant = 0
    for k in range(TRIALS):
        a, b = _paired_scenes(np.random.default_rng([8, k]), n, shift)
        out = paired_difference(a, b)
        covered += out["ci95"][0] <= shift <= out["ci95"][1]
        significant += out["significant"]
    want = _normal_theory_coverage(n)  # the differences are normal: the shift plus two normal noises
    assert abs(covered / TRIALS - want) <= 3.5 * _binomial_sd(want)
    # shift / standard error of the mean difference = 0.1 / (0.05·√2 / 8) ≈ 11: missed with probability ~1e-20
    assert significant == TRIALS
    # pairing is what finds it: the per-method intervals overlap, as the scenes' spread dwarfs the shift
    a, b = _paired_scenes(np.random.default_rng(9), n, shift)
    out = paired_difference(a, b)
    assert out["scenes"] == n and out["significant"]
    assert out["mean_diff"] == pytest.approx(np.mean(list(a.values())) - np.mean(list(b.values())), rel=1e-12)
    (alo, ahi), (blo, bhi) = bootstrap_ci(list(a.values())), bootstrap_ci(list(b.values()))
    assert alo < bhi and blo < ahi


def test_paired_difference_without_a_shift_covers_zero_about_95_percent_of_the_time():
    n = 64
    covered = significant = 0
    for k in range(TRIALS):
        a, b = _paired_scenes(np.random.default_rng([10, k]), n, 0.0)
        out = paired_difference(a, b)
        covered += out["ci95"][0] <= 0.0 <= out["ci95"][1]
        significant += out["significant"]
    want = _normal_theory_coverage(n)
    assert abs(covered / TRIALS - want) <= 3.5 * _binomial_sd(want)
    assert significant == TRIALS - covered  # significant exactly when the interval excludes 0


def test_paired_difference_uses_common_scenes_and_refuses_fewer_than_two():
    a = {"val_0000001": 1.0, "val_0000002": 2.0, "val_0000003": 4.0, "val_0000004": None}
    b = {"val_0000002": 1.5, "val_0000003": 3.0, "val_0000004": 1.0, "val_0000005": 9.0}
    out = paired_difference(a, b)
    assert out["scenes"] == 2 and out["mean_diff"] == pytest.approx(0.75)  # scenes 2 and 3 only
    assert paired_difference(a, a) == {"mean_diff": 0.0, "ci95": [0.0, 0.0], "scenes": 3, "significant": False}
    with pytest.raises(ValueError, match="at least 2 scenes scored by both"):
        paired_difference(a, {"val_0000001": 1.0, "val_0000009": 2.0})
    with pytest.raises(ValueError, match="mapping"):
        paired_difference([1.0, 2.0], b)
    # dB: both exact on a scene ("inf" in results.json) is a difference of 0, not nan
    psnr = paired_difference({"s1": "inf", "s2": 30.0, "s3": 31.0}, {"s1": math.inf, "s2": 29.0, "s3": 30.0},
                             metric="psnr_log1p")
    assert psnr["mean_diff"] == pytest.approx(2 / 3) and psnr["scenes"] == 3
