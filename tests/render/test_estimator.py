"""Tests of gi_bench.render.estimator: analytic cases, linearity, calibration, adaptivity, probe check.

Tier 1 compares with closed forms (furnace box; floor under a rectangular light, exact form
factor) within 3 standard errors of the pooled or per-point estimate, with enough samples that
a 10 % bias would fail. Tier 2/3 checks the estimator's own error bars against a high-spp
reference (a calibration test), adaptivity, the probe check's reason codes and determinism.
Scenes are built directly with ``mi.load_dict`` (tests/helpers/mitsuba_scenes.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.analytic import rect_form_factor
from helpers.mitsuba_scenes import (
    LIGHT_HALF,
    LIGHT_HEIGHT,
    LIGHT_L,
    furnace,
    furnace_points,
    light_over_floor,
    rect,
    rect_points,
    room,
    room_points,
)
from scipy import integrate, stats

from gi_bench.render.backend import load_mitsuba
from gi_bench.render.estimator import (
    MAX_GROWTH,
    REJECT_BACK_FACING,
    REJECT_BLACK,
    REJECT_MISSED,
    REJECT_OCCLUDED,
    REJECT_OK,
    REJECT_REASONS,
    SAFETY,
    STEPS_PER_OCTAVE,
    _predicted_totals,
    estimate_irradiance,
    spp_grid,
)

mi, dr, _INFO = load_mitsuba()
T = mi.ScalarTransform4f


# ---------------------------------------------------------------------------------------------
# tier 1: analytic


@pytest.mark.parametrize("albedo", [0.5, 0.8])
def test_furnace_box(albedo):
    scene = furnace(albedo, radiance=1.0)
    p, n = furnace_points(8, np.random.default_rng(1))
    # seed-to-seed, the pooled z of this test had std 1.04 over 200 seeds (a = 0.8)
    est = estimate_irradiance(scene, p, n, min_spp=1024, max_spp=1024, seed=0)
    expected = math.pi * 1.0 / (1 - albedo)
    assert est.valid.all() and (est.spp == 1024).all()
    z = (est.irradiance - expected) / est.stderr
    assert np.abs(z).max() < 4.5, z  # per point (48 points × 3 channels)
    pooled = est.irradiance[:, 1].mean()
    pooled_se = math.sqrt((est.stderr[:, 1].astype(float) ** 2).sum()) / len(p)
    assert pooled_se < 0.1 * expected / 3  # a 10 % bias would fail
    assert abs(pooled - expected) < 3 * pooled_se, (pooled, expected, pooled_se)


def test_form_factor_closed_form_matches_quadrature():
    x0, x1, y0, y1, h = -0.5, 0.5, -0.25, 0.25, 1.0
    for px, py in [(0, 0), (0.3, 0.1), (0.8, 0.0), (5, 3), (-0.7, 0.6)]:
        def integrand(y, x, px=px, py=py):
            return h * h / ((x - px) ** 2 + (y - py) ** 2 + h * h) ** 2 / math.pi  # cos·cos/(π r²)
        num, _ = integrate.dblquad(integrand, x0, x1, y0, y1, epsabs=1e-12, epsrel=1e-10)
        assert rect_form_factor(px, py, x0, x1, y0, y1, h) == pytest.approx(num, rel=1e-8)


def test_point_under_rectangular_light():
    scene = light_over_floor()
    xy = np.array([(0, 0), (0.3, 0.1), (-0.45, 0.2), (0.8, 0.0), (0.0, -0.6), (1.5, 1.0), (5.0, 3.0)])
    p = np.column_stack([xy, np.zeros(len(xy))])
    n = np.tile([0.0, 0.0, 1.0], (len(xy), 1))
    est = estimate_irradiance(scene, p, n, target_rel_error=0.005, min_spp=256, max_spp=16384, seed=5)
    assert est.valid.all()
    hx, hy = LIGHT_HALF
    ff = np.array([rect_form_factor(x, y, -hx, hx, -hy, hy, LIGHT_HEIGHT) for x, y in xy])
    expected = LIGHT_L[None, :] * math.pi * ff[:, None]
    z = (est.irradiance - expected) / est.stderr
    assert np.abs(z).max() < 3, z
    assert (est.stderr / expected).max() < 0.1 / 3  # a 10 % bias would fail at every point


# ---------------------------------------------------------------------------------------------
# tier 2/3: linearity, calibration, adaptivity, probe check, determinism


def test_linear_in_light_radiance():
    p, n = room_points(40, np.random.default_rng(2))
    k = 3.7
    a = estimate_irradiance(room(2.0), p, n, min_spp=64, max_spp=64, seed=11)
    b = estimate_irradiance(room(2.0 * k), p, n, min_spp=64, max_spp=64, seed=11)
    np.testing.assert_allclose(b.irradiance, k * a.irradiance, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(b.stderr, k * a.stderr, rtol=1e-4, atol=1e-7)
    # the adaptive schedule is scale-invariant too
    a = estimate_irradiance(room(2.0), p, n, target_rel_error=0.05, min_spp=32, max_spp=512, seed=11)
    b = estimate_irradiance(room(2.0 * k), p, n, target_rel_error=0.05, min_spp=32, max_spp=512, seed=11)
    assert np.array_equal(a.spp, b.spp)
    np.testing.assert_allclose(b.irradiance, k * a.irradiance, rtol=1e-5, atol=1e-7)


def test_calibrated_against_high_spp_reference():
    scene = room()
    p, n = room_points(200, np.random.default_rng(7))
    # the production defaults (target 2 %, 32..4096 spp); the reference has ~5x smaller errors.
    # At looser targets (5 %, ~90 spp) the z-scores skew (−0.4) visibly: per-sample values are
    # right-skewed, so a low mean comes with a low standard error. Even at the defaults the
    # z-scores have mean ≈ −0.1 and skew ≈ −0.3, so this KS test is strict: 7 of 8 other seed
    # pairs passed it (the eighth had p = 1e-4 in one channel after a −0.28 mean shift).
    est = estimate_irradiance(scene, p, n, seed=1)
    ref = estimate_irradiance(scene, p, n, min_spp=16384, max_spp=16384, seed=2)
    assert est.valid.all() and ref.valid.all()
    z = (est.irradiance - ref.irradiance) / np.sqrt(est.stderr.astype(float) ** 2 + ref.stderr.astype(float) ** 2)
    for c in range(3):
        assert stats.kstest(z[:, c], "norm").pvalue > 1e-3, c
        assert 0.90 <= np.mean(np.abs(z[:, c]) < 2) <= 0.99, c


def test_adaptive_sampling():
    scene = room()
    rng = np.random.default_rng(4)
    bright_p, bright_n = rect_points((0.8, 1.2, 0), (0, 0, 1), 0.15, 0.15, 10, rng, margin=0)  # under the light
    dim_p, dim_n = rect_points((0.3, 1.0, 2.0), (0, 0, -1), 0.2, 0.6, 10, rng, margin=0)  # ceiling: indirect
    p, n = np.concatenate([bright_p, dim_p]), np.concatenate([bright_n, dim_n])
    target, lo, hi = 0.05, 32, 4096
    est = estimate_irradiance(scene, p, n, target_rel_error=target, min_spp=lo, max_spp=hi, seed=9)
    assert est.valid.all()
    assert ((est.rel_error <= target) | (est.spp == hi)).all()
    assert set(est.spp.tolist()) <= set(spp_grid(lo, hi).tolist())
    assert est.paths == int(est.spp.sum())
    assert np.median(est.spp[:10]) < np.median(est.spp[10:])
    # predicted totals: few rounds, and no point far past what its error asked for (a point that
    # needed one more round is at most one grid step (2^(1/4)) x SAFETY x (rel/target)² above)
    assert 2 <= est.rounds <= 5, est.rounds
    doubling = estimate_irradiance(scene, p, n, target_rel_error=target, min_spp=lo, max_spp=hi, seed=9,
                                   schedule="doubling")
    assert ((doubling.rel_error <= target) | (doubling.spp == hi)).all()
    assert set(doubling.spp.tolist()) <= {lo * 2**k for k in range(8)}
    assert doubling.rounds == int(np.log2(doubling.spp.max() // lo)) + 1
    # points done in a round stop there: the fixed-spp run shares the first launch exactly
    fixed = estimate_irradiance(scene, p, n, min_spp=lo, max_spp=lo, seed=9)
    assert (fixed.spp == lo).all() and fixed.rounds == 1 and fixed.paths == lo * len(p)
    for run in (est, doubling):
        first = run.spp == lo
        assert first.any()
        np.testing.assert_array_equal(run.irradiance[first], fixed.irradiance[first])
        assert not np.array_equal(run.irradiance[~first], fixed.irradiance[~first])
    # max_spp binds when the target is out of reach
    capped = estimate_irradiance(scene, p, n, target_rel_error=1e-4, min_spp=lo, max_spp=100, seed=9)
    assert (capped.spp == 100).all() and capped.rounds == 2 and (capped.rel_error > 1e-4).all()
    capped = estimate_irradiance(scene, p, n, target_rel_error=1e-4, min_spp=lo, max_spp=100, seed=9,
                                 schedule="doubling")
    assert (capped.spp == 100).all() and capped.rounds == 3 and (capped.rel_error > 1e-4).all()


def test_spp_grid_and_prediction():
    grid = spp_grid(32, 4096)
    assert grid[0] == 32 and grid[-1] == 4096 and (np.diff(grid) > 0).all()
    assert len(grid) == 7 * STEPS_PER_OCTAVE + 1 and 64 in grid and 2048 in grid
    assert spp_grid(16, 16).tolist() == [16] and spp_grid(32, 100)[-1] == 100
    count = np.array([32, 32, 32, 32, 256, 4000])
    rel = np.array([0.051, 0.1, 1.0, np.nan, 0.06, 0.5])
    out = _predicted_totals(count, rel, 0.05, grid)
    assert out[0] == grid[np.searchsorted(grid, 33)]  # at least one grid step
    assert out[1] == grid[np.searchsorted(grid, math.ceil(32 * 4 * SAFETY))]  # the prediction, rounded up
    assert out[2] == out[3] == 32 * MAX_GROWTH  # growth clamp, also for an undefined error
    assert out[4] >= 256 * 1.44 * SAFETY and out[5] == 4096  # rounded up onto the grid; capped at max_spp


def test_small_batches_split_points_and_samples():
    scene = room()
    p, n = room_points(12, np.random.default_rng(5))
    big = estimate_irradiance(scene, p, n, min_spp=2048, max_spp=2048, seed=1)
    small = estimate_irradiance(scene, p, n, min_spp=2048, max_spp=2048, seed=2, batch_lanes=1000)
    assert (small.spp == 2048).all() and small.paths == big.paths
    z = (small.irradiance - big.irradiance) / np.sqrt(small.stderr.astype(float) ** 2 + big.stderr.astype(float) ** 2)
    assert np.abs(z).max() < 4.5


def test_dark_scene_stops_at_min_spp_with_zero():
    scene = room(with_light=False)
    p, n = room_points(10, np.random.default_rng(6))
    est = estimate_irradiance(scene, p, n, min_spp=32, max_spp=4096)
    assert est.valid.all() and (est.spp == 32).all() and est.rounds == 1
    assert (est.irradiance == 0).all() and (est.stderr == 0).all() and (est.rel_error == 0).all()


def _probe_scene():
    d = {"type": "scene", "floor": rect((0, 0, 0), (0, 0, 1), 10, 10, 0.5),
         "light": rect((0, 0, 3), (0, 0, -1), 1, 1, 0.0, 5.0),
         "black": rect((-4, 0, 1), (1, 0, 0), 0.5, 0.5, 0.0),
         # a cube sunk into the floor (bottom 10 cm below it) and one floating 0.7 mm above it
         "sunk": {"type": "cube", "to_world": T().translate([2, 0, 0.2]) @ T().scale([0.5, 0.5, 0.3])},
         "floating": {"type": "cube", "to_world": T().translate([-2, 0, 0.3007]) @ T().scale([0.5, 0.5, 0.3])}}
    return mi.load_dict(d)


def test_probe_check_reason_codes():
    scene = _probe_scene()
    tilt = np.array([math.sin(math.radians(30)), 0, math.cos(math.radians(30))])
    cases = [  # (point, normal, expected code)
        ((3.0, 3.0, 0.0), (0, 0, 1), REJECT_OK),
        ((2.0, 0.0, 0.0), (0, 0, 1), REJECT_OCCLUDED),  # under the sunk cube (probe origin inside it)
        ((-2.0, 0.0, 0.0), (0, 0, 1), REJECT_OCCLUDED),  # under the floating cube (hit after 0.3 mm)
        ((2.0, 0.1, 0.2), (1, 0, 0), REJECT_OCCLUDED),  # inside the cube, no surface near
        ((3.0, -3.0, 0.0), (0, 0, -1), REJECT_BACK_FACING),  # flipped normal
        ((-3.0, 3.0, 0.0), tuple(tilt), REJECT_BACK_FACING),  # normal 30° off the surface's
        ((-4.0, 0.1, 1.0), (1, 0, 0), REJECT_BLACK),
        ((3.0, 3.0, 5.0), (0, 0, 1), REJECT_MISSED),  # empty space
        ((3.0, 2.0, 0.0012), (0, 0, 1), REJECT_MISSED),  # 1.2 mm above the floor: nothing at the point
        ((3.0, 1.0, 0.0003), (0, 0, 1), REJECT_OK),  # 0.3 mm off: within the tolerance
        ((-3.0, -3.0, 0.0), (0, 0, 1), REJECT_OK),
    ]
    p = np.array([c[0] for c in cases], float)
    n = np.array([c[1] for c in cases], float)
    code = np.array([c[2] for c in cases])
    est = estimate_irradiance(scene, p, n, min_spp=64, max_spp=64, seed=1)
    assert [REJECT_REASONS[c] for c in est.reject_reason] == [REJECT_REASONS[c] for c in code]
    ok = code == REJECT_OK
    assert np.array_equal(est.valid, ok)
    assert np.isnan(est.irradiance[~ok]).all() and np.isnan(est.stderr[~ok]).all() and (est.spp[~ok] == 0).all()
    assert np.isfinite(est.irradiance[ok]).all() and (est.irradiance[ok] > 0).all() and (est.spp[ok] == 64).all()
    assert est.paths == 64 * ok.sum()
    assert est.reject_counts() == {"ok": 3, "occluded": 3, "back_facing": 2, "black": 1, "missed": 2, "glossy": 0}
    # valid points are untouched by the rejected ones: same lanes as a run of the valid ones alone
    alone = estimate_irradiance(scene, p[ok], n[ok], min_spp=64, max_spp=64, seed=1)
    np.testing.assert_array_equal(alone.irradiance, est.irradiance[ok])
    np.testing.assert_array_equal(alone.stderr, est.stderr[ok])


def test_non_lambertian_query_surface_is_estimated_or_rejected_on_request():
    scene = mi.load_dict({"type": "scene", "metal": {"type": "rectangle", "bsdf": {"type": "roughconductor"}},
                          "light": {"type": "rectangle", "emitter": {"type": "area"},
                                    "to_world": mi.ScalarTransform4f().translate([0, 0, 2]).rotate([1, 0, 0], 180)}})
    p, n = np.zeros((1, 3)), np.array([[0, 0, 1.0]])
    est = estimate_irradiance(scene, p, n, min_spp=8, max_spp=8, glossy="reject")
    assert not est.valid[0] and REJECT_REASONS[est.reject_reason[0]] == "glossy"
    assert np.isnan(est.irradiance[0]).all() and est.spp[0] == 0
    est = estimate_irradiance(scene, p, n, min_spp=8, max_spp=8)  # default: the gather estimator
    assert est.valid[0] and est.glossy[0] and est.spp[0] == 8 and (est.irradiance[0] > 0).all()
    with pytest.raises(ValueError, match="glossy must be one of"):
        estimate_irradiance(scene, p, n, glossy="skip")


def test_bad_inputs():
    scene = room(with_light=False)
    p, n = np.zeros((2, 3)), np.array([[0, 0, 1.0], [0, 0, 1.0]])
    with pytest.raises(ValueError, match=r"\[M, 3\]"):
        estimate_irradiance(scene, p, n[:1])
    with pytest.raises(ValueError, match="zero length"):
        estimate_irradiance(scene, p, np.array([[0, 0, 1.0], [0, 0, 0]]))
    with pytest.raises(ValueError, match="non-finite"):
        estimate_irradiance(scene, np.array([[0, 0, np.nan], [0, 0, 0]]), n)
    with pytest.raises(ValueError, match="min_spp"):
        estimate_irradiance(scene, p, n, min_spp=64, max_spp=32)
    with pytest.raises(TypeError):
        estimate_irradiance("scene", p, n)
    empty = estimate_irradiance(scene, np.zeros((0, 3)), np.zeros((0, 3)))
    assert empty.irradiance.shape == (0, 3) and empty.paths == 0


def test_deterministic_and_seeded():
    scene = room()
    p, n = room_points(30, np.random.default_rng(8))
    kw = dict(target_rel_error=0.05, min_spp=32, max_spp=256)
    a = estimate_irradiance(scene, p, n, seed=21, **kw)
    b = estimate_irradiance(scene, p, n, seed=21, **kw)
    c = estimate_irradiance(scene, p, n, seed=22, **kw)
    for f in ("irradiance", "stderr", "spp", "reject_reason"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.irradiance, c.irradiance)


def test_kernels_are_reused_across_rounds_and_calls():
    scene = room()
    p, n = room_points(50, np.random.default_rng(9))
    estimate_irradiance(scene, p, n, target_rel_error=0.05, min_spp=32, max_spp=256, seed=1)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history_clear()
        estimate_irradiance(scene, p[:37], n[:37], target_rel_error=0.03, min_spp=32, max_spp=512, seed=5)
        # a launch of a single point (and a probe of one) must not bake its inputs in as literals
        estimate_irradiance(scene, p[:1], n[:1], target_rel_error=0.03, min_spp=32, max_spp=512, seed=6)
        jit = [k for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert jit and all(k["cache_hit"] for k in jit), [(k["size"], k["cache_hit"]) for k in jit]
