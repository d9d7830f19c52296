"""Tests of the render stress axes (gi_bench/benchmark/stress/axes_render.py) and of the bugs they found.

The three axes run in the quick profile and must give well-formed checks that pass, except the two
finding documented in the module that cannot be fixed here: Mitsuba's infinite-variance Russian
roulette at albedo 0.99 (a known limitation), which must fail with a note naming the cause. The other
finding — the production reference (`query_ground_truth`) of a scene 1e4 m from the origin was biased
by Mitsuba's ray offsets — is fixed (a scene-centred frame for far scenes) and must now pass. The closed
forms are checked against quadrature, and a deliberately wrong analytic value must fail a check.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import integrate

from gi_bench.benchmark.stress import axes_render as ar
from gi_bench.benchmark.stress.checks import Check, StressContext
from gi_bench.render.mitsuba_scene import FAR_FROM_ORIGIN, ConversionWarning, to_mitsuba


def _run(axis: str, tmp_path) -> list[Check]:
    ctx = StressContext(profile="quick", seed=0, scratch=tmp_path)
    checks = list(ar.AXES[axis](ctx))
    assert checks
    for c in checks:
        assert isinstance(c, Check) and c.axis == axis and c.case and c.subject and c.quantity
        assert c.seconds > 0
        if c.tolerance is not None:
            assert c.value is not None and math.isfinite(c.value), c
            if c.finite:
                assert c.passed == (c.value <= c.tolerance), c
        c.to_dict()  # serialisable
    return checks


def test_registry_names():
    assert set(ar.AXES) == {"light_scale", "units_and_offset", "extreme_materials_lights"}
    assert all(callable(f) for f in ar.AXES.values())


def test_light_scale_quick(tmp_path):
    checks = _run("light_scale", tmp_path)
    assert {c.case for c in checks} == {f"scale 1e{k:+d}" for k in ar.SCALE_EXPONENTS}
    failed = [c for c in checks if not c.passed]
    assert not failed, failed
    assert all(c.finite for c in checks)
    linear = [c for c in checks if "E_s/s" in c.quantity]
    assert len(linear) == 2 * (len(ar.SCALE_EXPONENTS) - 1)


def test_units_and_offset_quick(tmp_path):
    checks = _run("units_and_offset", tmp_path)
    cases = {c.case for c in checks}
    assert {f"metersPerUnit {u:g}" for u in ar.UNITS} <= cases and f"offset {ar.OFFSET:g} m" in cases
    production = [c for c in checks if "query_ground_truth" in c.subject]
    assert production
    for c in checks:  # the reader, the rescaled references, the scene-centred and the production references
        assert c.passed, c
    assert any("centre=True" in c.subject for c in checks)


def test_extreme_materials_lights_quick(tmp_path):
    checks = _run("extreme_materials_lights", tmp_path)
    for c in checks:
        if c.case == "furnace albedo 0.99" and not c.passed:
            assert "Russian roulette" in c.note and "infinite" in c.note, c
            continue
        assert c.passed, c
    cases = {c.case for c in checks}
    for needle in ("furnace albedo 0", "furnace albedo 1", "tiny bright emitter", "grazing", "doorway", "lights off"):
        assert any(needle in case for case in cases), needle


# --- closed forms and helpers -------------------------------------------------------------------


def test_form_factors_match_quadrature():
    x0, x1, y0, y1, h = -0.5, 0.5, -0.25, 0.25, 1.0
    corners = np.array([(x0, y0, h), (x1, y0, h), (x1, y1, h), (x0, y1, h)])
    for px, py in [(0, 0), (0.3, 0.1), (0.8, 0.0), (5, 3)]:
        def integrand(y, x, px=px, py=py):
            return h * h / ((x - px) ** 2 + (y - py) ** 2 + h * h) ** 2 / math.pi
        num, _ = integrate.dblquad(integrand, x0, x1, y0, y1, epsabs=1e-12, epsrel=1e-10)
        assert ar.rect_form_factor(px, py, x0, x1, y0, y1, h) == pytest.approx(num, rel=1e-8)
        assert ar.polygon_form_factor((px, py, 0), ar.UP, corners) == pytest.approx(num, rel=1e-8)
    # the grazing light: vertical rectangle x = 2, y in [-w/2, w/2], z in [z0, z1], facing the point
    _, corners = ar.grazing_light_scene()
    ys, zs = corners[:, 1], corners[:, 2]
    for px in (-1.0, 0.5, 1.2):
        def vertical(z, y, px=px):
            dx = 2.0 - px
            r2 = dx * dx + y * y + z * z
            return z * dx / (math.pi * r2 * r2)  # cos at the floor (z/r) · cos at the light (dx/r) / (π r²)
        num, _ = integrate.dblquad(vertical, ys.min(), ys.max(), zs.min(), zs.max(), epsabs=1e-13, epsrel=1e-10)
        assert ar.polygon_form_factor((px, 0, 0), ar.UP, corners) == pytest.approx(num, rel=1e-7)


def test_scene_builders_are_well_formed():
    for scene in (ar.row_of_rooms(3, (0,)), ar.furnace_scene(0.5, 1.0), ar.light_over_floor()):
        for m in scene.meshes:
            fn = m.face_normals()
            assert np.allclose(np.linalg.norm(fn, axis=1), 1.0)
            assert np.allclose(fn, m.normals[m.faces[:, 0]], atol=1e-6)
    box = ar.furnace_scene(0.5, 1.0).meshes[0]
    centroids = box.vertices[box.faces].mean(axis=1)
    assert (np.einsum("ij,ij->i", box.face_normals(), -centroids) > 0).all()  # every wall faces inward
    p, n, which = ar.room_points(3, 10, np.random.default_rng(0))
    assert p.shape == (30, 3) and set(which.tolist()) == {0, 1, 2} and np.allclose(np.abs(n[:, 2]), 1)
    light = ar.light_over_floor(area_factor=1e-4).lights[0]
    big = ar.light_over_floor().lights[0]
    assert light.area() * light.radiance().max() == pytest.approx(big.area() * big.radiance().max(), rel=1e-12)
    scaled = ar.scaled_lights(ar.furnace_scene(0.5, 2.0), 10.0)
    assert scaled.materials["wall"].emission == (20.0, 20.0, 20.0)


def test_a_wrong_analytic_value_fails_the_check():
    p = ar._floor_points(8, np.random.default_rng(3))
    n = np.tile(ar.UP, (8, 1))
    est = ar._estimate(ar.light_over_floor(), p, n, 256, 1)
    right = ar.analytic_z(est.irradiance, est.stderr, ar._under_light_expected(p))
    wrong = ar.analytic_z(est.irradiance, est.stderr, 1.1 * ar._under_light_expected(p))
    assert right <= ar.Z_MAX < wrong
    failing = ar.check("light_scale", "deliberately wrong", "reference", "z", wrong, ar.Z_MAX)
    assert not failing.passed
    # a shifted reference is caught by the outlier fraction and the pooled z
    irr, se = est.irradiance, est.stderr
    assert ar.outlier_fraction(irr, se, irr, se) == 0.0 and ar.pooled_z(irr, se, irr, se) == 0.0
    assert ar.outlier_fraction(1.2 * irr, se, irr, se) > ar.OUTLIER_FRACTION
    assert ar.pooled_z(1.2 * irr, se, irr, se) > ar.Z_MAX
    # a non-finite reference never passes
    bad = irr.copy()
    bad[0, 0] = np.nan
    assert not ar.check("x", "y", "z", "q", ar.analytic_z(bad, se, ar._under_light_expected(p)), ar.Z_MAX).passed
    assert not ar.check("x", "y", "z", "q", 0.0, 1.0, finite=ar._finite(bad)).passed


# --- regression: a scene far from the origin (found by the units_and_offset axis) ----------------


def _pooled_luminance_z(a, b) -> float:
    y = np.array([0.2126, 0.7152, 0.0722])
    ya, yb = a.irradiance.astype(float) @ y, b.irradiance.astype(float) @ y
    sa, sb = np.sqrt(a.stderr.astype(float) ** 2 @ y**2), np.sqrt(b.stderr.astype(float) ** 2 @ y**2)
    return abs(ya.mean() - yb.mean()) / (math.sqrt((sa**2).sum() + (sb**2).sum()) / len(ya))


def test_regression_far_from_origin_world_frame_bias_fixed_by_centred_frame():
    """Bug: at 1e4 m Mitsuba spawns rays ~0.9 m off their surface, so the references of a translated scene
    were biased (+6 % here). Fix: to_mitsuba(scene, centre=True) + estimate_irradiance(MitsubaScene)."""
    scene = ar.row_of_rooms(2, (0,))
    p, n, _ = ar.room_points(2, 60, np.random.default_rng(0))
    base = ar._estimate(scene, p, n, 64, 1)
    d = np.full(3, 1e4)
    far = ar.translated(scene, d)
    pf = (p + d).astype(np.float32).astype(np.float64)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        world = to_mitsuba(far)
    assert any(issubclass(w.category, ConversionWarning) and "centre=True" in str(w.message) for w in caught)
    assert any("centre=True" in w for w in world.stats["warnings"])
    assert not world.origin.any()
    centred = to_mitsuba(far, centre=True)
    assert np.allclose(centred.origin, d + np.round(np.mean(scene.bounds(), axis=0)), atol=1.0)
    assert not any("centre=True" in w for w in centred.stats["warnings"])
    fixed = ar._estimate(centred, pf, n, 64, 1)
    assert fixed.valid.all() and base.valid.all()
    assert _pooled_luminance_z(fixed, base) < ar.Z_MAX
    assert ar.outlier_fraction(fixed.irradiance, fixed.stderr, base.irradiance, base.stderr) <= ar.OUTLIER_FRACTION
    # the scene is sensitive to the bug: the world-frame conversion is visibly biased
    biased = ar._estimate(world, pf, n, 64, 1)
    assert _pooled_luminance_z(biased, base) > ar.Z_MAX


def test_centred_frame_changes_nothing_near_the_origin():
    scene = ar.row_of_rooms(1, (0,))
    p, n, _ = ar.room_points(1, 20, np.random.default_rng(1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plain = to_mitsuba(scene)
    assert not any("centre=True" in str(w.message) for w in caught)  # 3 m from the origin: no warning
    assert np.abs(np.concatenate([m.vertices for m in scene.meshes])).max() < FAR_FROM_ORIGIN
    a = ar._estimate(plain.mi_scene, p, n, 32, 2)
    b = ar._estimate(plain, p, n, 32, 2)  # a MitsubaScene with origin 0: the same kernels, the same numbers
    np.testing.assert_array_equal(a.irradiance, b.irradiance)
    c = ar._estimate(to_mitsuba(scene, centre=True), p, n, 32, 2)
    assert c.valid.all() and _pooled_luminance_z(c, a) < ar.Z_MAX
