"""Query-point metrics against loop-based reference formulas, closed forms and properties."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from gi_bench.errors import UsageError
from gi_bench.metrics.query import (
    QUERY_METRICS,
    MetricInputError,
    get_query_metric,
    log_l1,
    log_rmse,
    psnr_log1p,
    relmse,
    score_queries,
    smape,
)

# Reference formulas evaluated value by value in plain Python; agreement within 1e-12 relative
# (only float64 summation order differs).
REF_TOL = 1e-12


def _values(pred, gt):
    return [(float(p), float(g)) for p, g in zip(np.ravel(pred), np.ravel(gt), strict=True)]


def ref_relmse(pred, gt):
    pairs = _values(pred, gt)
    return sum((p - g) ** 2 / (g**2 + 0.01) for p, g in pairs) / len(pairs)


def ref_smape(pred, gt):
    total = 0.0
    pairs = _values(pred, gt)
    for p, g in pairs:
        if p == 0 and g == 0:
            continue
        total += 2 * abs(p - g) / (abs(p) + abs(g))
    return total / len(pairs)


def ref_log_l1(pred, gt):
    pairs = _values(pred, gt)
    return sum(abs(math.log(1 + p) - math.log(1 + g)) for p, g in pairs) / len(pairs)


def ref_log_rmse(pred, gt):
    pairs = _values(pred, gt)
    return math.sqrt(sum((math.log(1 + p) - math.log(1 + g)) ** 2 for p, g in pairs) / len(pairs))


def ref_psnr_log1p(pred, gt):
    peak = max(math.log(1 + g) for _, g in _values(pred, gt))
    return 20 * math.log10(peak / ref_log_rmse(pred, gt))


REFERENCES = {
    "relmse": ref_relmse,
    "smape": ref_smape,
    "log_l1": ref_log_l1,
    "log_rmse": ref_log_rmse,
    "psnr_log1p": ref_psnr_log1p,
}


def _pair(seed, m=64, zeros=True):
    rng = np.random.default_rng(seed)
    gt = rng.lognormal(0.0, 1.5, size=(m, 3))
    pred = gt * rng.lognormal(0.0, 0.3, size=(m, 3))
    if zeros:
        gt[:3] = 0.0  # black references, as under furniture
        pred[1] = 0.0
    return pred, gt


@pytest.mark.parametrize("name", list(QUERY_METRICS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_loop_reference(name, seed):
    pred, gt = _pair(seed)
    got = QUERY_METRICS[name].function(pred, gt)
    assert isinstance(got, float)
    assert got == pytest.approx(REFERENCES[name](pred, gt), rel=REF_TOL)


def test_float32_input_gives_the_float64_result_of_the_same_values():
    pred, gt = _pair(3)
    p32, g32 = pred.astype(np.float32), gt.astype(np.float32)
    for name, spec in QUERY_METRICS.items():
        assert spec.function(p32, g32) == pytest.approx(REFERENCES[name](p32, g32), rel=REF_TOL)


def test_perfect_prediction():
    _, gt = _pair(4)
    assert relmse(gt, gt) == 0.0
    assert smape(gt, gt) == 0.0
    assert log_l1(gt, gt) == 0.0
    assert log_rmse(gt, gt) == 0.0
    assert psnr_log1p(gt, gt) == math.inf


def test_all_black_reference_psnr_limits():
    zero = np.zeros((5, 3))
    assert psnr_log1p(zero, zero) == math.inf
    assert psnr_log1p(zero + 0.5, zero) == -math.inf
    assert smape(zero, zero) == 0.0  # 0/0 values count as exact


def test_constant_offset_closed_forms():
    g0, c = 2.0, 0.5
    gt = np.full((10, 3), g0)
    pred = gt + c
    assert relmse(pred, gt) == pytest.approx(c**2 / (g0**2 + 0.01), rel=1e-14)
    assert smape(pred, gt) == pytest.approx(2 * c / (2 * g0 + c), rel=1e-14)
    # a prediction off by a factor e in (1 + x) is off by exactly 1 in log1p
    rng = np.random.default_rng(5)
    gt = rng.uniform(0.0, 3.0, size=(20, 3))
    gt[0, 0] = math.e**2 - 1  # peak log1p(g) = 2
    up = math.e * (1 + gt) - 1
    assert log_l1(up, gt) == pytest.approx(1.0, rel=1e-12)
    assert log_rmse(up, gt) == pytest.approx(1.0, rel=1e-12)
    assert psnr_log1p(up, gt) == pytest.approx(20 * math.log10(2.0), rel=1e-12)


def test_smape_extremes():
    gt = np.ones((4, 3))
    assert smape(np.zeros((4, 3)), gt) == 2.0  # predicting black for a lit point is the worst value
    assert smape(2 * gt, gt) == pytest.approx(2 / 3)


def test_symmetries():
    pred, gt = _pair(6)
    for f in (smape, log_l1, log_rmse):
        assert f(pred, gt) == pytest.approx(f(gt, pred), rel=1e-14)
    # relMSE normalises by the reference, so it is not symmetric
    assert relmse(pred, gt) != pytest.approx(relmse(gt, pred), rel=1e-3)
    # psnr_log1p depends on |log error| only: mirrored errors in log space score the same
    d = np.random.default_rng(7).uniform(0.0, 0.5, size=gt.shape)
    up = np.expm1(np.log1p(gt) + d)
    down = np.expm1(np.maximum(np.log1p(gt) - d, 0.0))
    keep = np.log1p(gt) >= d  # only where mirroring stays >= 0
    assert psnr_log1p(up[keep.all(1)], gt[keep.all(1)]) == pytest.approx(
        psnr_log1p(down[keep.all(1)], gt[keep.all(1)]), rel=1e-9
    )


def test_channel_and_row_order_do_not_matter():
    pred, gt = _pair(8)
    perm = np.random.default_rng(9).permutation(len(gt))
    for f in (relmse, smape, log_l1, log_rmse, psnr_log1p):
        assert f(pred[perm][:, ::-1], gt[perm][:, ::-1]) == pytest.approx(f(pred, gt), rel=1e-12)


values = arrays(np.float64, (7, 3), elements=st.floats(0.0, 1e4, allow_nan=False, allow_infinity=False))


@settings(max_examples=60, deadline=None)
@given(values, values)
def test_properties(pred, gt):
    assert relmse(pred, gt) >= 0.0
    assert 0.0 <= smape(pred, gt) <= 2.0
    l1, rmse = log_l1(pred, gt), log_rmse(pred, gt)
    assert 0.0 <= l1 <= rmse * (1 + 1e-12) + 1e-300  # RMS >= mean absolute value
    psnr = psnr_log1p(pred, gt)
    if np.array_equal(pred, gt):
        assert psnr == math.inf
    elif math.log1p(gt.max()) > 1e-100 and rmse > 1e-100:
        # the plain ratio form, only where the ratio neither under- nor overflows (hypothesis finds
        # subnormal peaks and errors, where this reference formula loses digits but the metric does not)
        assert psnr == pytest.approx(20 * math.log10(math.log1p(gt.max()) / rmse), rel=1e-9, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(values, st.floats(1.01, 10.0))
def test_errors_grow_with_a_larger_scaling_error(gt, factor):
    small, large = gt * factor, gt * factor**2
    assert relmse(large, gt) >= relmse(small, gt)
    assert log_l1(large, gt) >= log_l1(small, gt)
    assert smape(large, gt) >= smape(small, gt) - 1e-15


@pytest.mark.parametrize(
    "pred, gt, message",
    [
        (np.ones((4, 2)), np.ones((4, 2)), r"shape \[M, 3\]"),
        (np.ones(3), np.ones(3), r"shape \[M, 3\]"),
        (np.ones((4, 3)), np.ones((5, 3)), "same shape"),
        (np.zeros((0, 3)), np.zeros((0, 3)), "empty"),
        (np.full((2, 3), np.nan), np.ones((2, 3)), "NaN/Inf"),
        (np.ones((2, 3)), np.full((2, 3), np.inf), "NaN/Inf"),
        (-np.ones((2, 3)), np.ones((2, 3)), "negative"),
        (np.ones((2, 3), dtype=bool), np.ones((2, 3)), "dtype bool"),
        ([["a", "b", "c"]], np.ones((1, 3)), "dtype"),
    ],
)
@pytest.mark.parametrize("name", list(QUERY_METRICS))
def test_bad_input_raises_a_clear_value_error(name, pred, gt, message):
    with pytest.raises(ValueError, match=message) as info:
        QUERY_METRICS[name].function(pred, gt)
    assert isinstance(info.value, MetricInputError) and isinstance(info.value, UsageError)
    assert "\n" not in str(info.value)


def test_registry():
    assert [n for n, s in QUERY_METRICS.items() if s.higher_is_better] == ["psnr_log1p"]
    for name, spec in QUERY_METRICS.items():
        assert spec.function.__doc__ and spec.unit and spec.description
        assert get_query_metric(name) is spec
    with pytest.raises(UsageError, match="did you mean 'relmse'"):
        get_query_metric("relmes")
    pred, gt = _pair(10)
    assert score_queries(pred, gt) == {n: s.function(pred, gt) for n, s in QUERY_METRICS.items()}
