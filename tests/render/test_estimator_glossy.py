"""Tests of the BSDF-independent (gather) estimator used for non-Lambertian query points.

Tier 1: a point on a glossy floor (the principled BSDF `to_mitsuba` builds for a glossy
gi-bench material, rough conductor, rough plastic, smooth plastic = a dielectric coating over
a diffuse base) under a rectangular area light with nothing else reflecting: the exact
point-to-rectangle form factor within 3 standard errors, at points below, beside and far
from the light; a constant environment (E = π L), a point light (E = I cos θ / r²) and a
directional light; an emissive glossy floor whose own emission must not count. Tier 2/3: on
Lambertian points it agrees with the probe estimator; its standard error is calibrated
against a high-spp reference; a small generated glossy room has no point rejected as glossy.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from helpers.analytic import rect_form_factor
from helpers.mitsuba_scenes import LIGHT_HALF, LIGHT_HEIGHT, LIGHT_L, T, mi, rect, room, room_points
from scipy import stats

from gi_bench.generators import generate_scene, get_preset
from gi_bench.points import sample_query_points
from gi_bench.render.estimator import REJECT_REASONS, estimate_irradiance
from gi_bench.render.mitsuba_scene import to_mitsuba
from gi_bench.scene import Light, Material, Mesh, Scene

XY = np.array([(0, 0), (0.3, 0.1), (-0.45, 0.2), (0.8, 0.0), (0.0, -0.6), (1.5, 1.0), (5.0, 3.0)])  # below/beside/far


def _floor_points():
    return np.column_stack([XY, np.zeros(len(XY))]), np.tile([0.0, 0.0, 1.0], (len(XY), 1))


def _expected_under_light(radiance=LIGHT_L) -> np.ndarray:
    hx, hy = LIGHT_HALF
    ff = np.array([rect_form_factor(x, y, -hx, hx, -hy, hy, LIGHT_HEIGHT) for x, y in XY])
    return np.asarray(radiance, float)[None, :] * math.pi * ff[:, None]


def _light() -> dict:
    """The light of `light_over_floor`: one-sided, facing down, x/y half extents LIGHT_HALF."""
    light = rect((0, 0, LIGHT_HEIGHT), (0, 0, -1), 1, 1, 0.0, LIGHT_L)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = (LIGHT_HALF[0], 0, 0), (0, -LIGHT_HALF[1], 0), (0, 0, -1), \
        (0, 0, LIGHT_HEIGHT)
    light["to_world"] = T(m.tolist())
    return light


def _raw_glossy_floor(bsdf: dict, floor_emission=None):
    """`light_over_floor` with the floor's BSDF replaced (and optionally emitting itself)."""
    floor = rect((0, 0, 0), (0, 0, 1), 20, 20, 0.5)
    floor["bsdf"] = bsdf
    if floor_emission is not None:
        floor["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": floor_emission}}
    return mi.load_dict({"type": "scene", "light": _light(), "floor": floor})


def _gi_bench_glossy_floor():
    """The same setup as a gi-bench Scene through `to_mitsuba`: a glossy floor mesh (principled
    BSDF with mesh-attribute roughness/metallic) under a rect Light of radiance LIGHT_L."""
    h = 20.0
    verts = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], np.float32)
    faces = np.array([[0, 1, 2], [0, 2, 3]], np.int64)
    floor = Mesh("floor", verts, faces, np.tile([0.0, 0.0, 1.0], (4, 1)).astype(np.float32), "gloss")
    pose = np.eye(4)
    pose[2, 3] = LIGHT_HEIGHT
    light = Light("panel", "rect", transform=pose, width=2 * LIGHT_HALF[0], height=2 * LIGHT_HALF[1],
                  intensity=1.0, color=tuple(float(c) for c in LIGHT_L))
    mat = Material("gloss", albedo=(0.6, 0.5, 0.4), roughness=0.3, metallic=0.5)
    assert mat.is_glossy
    converted = to_mitsuba(Scene(meshes=[floor], materials={"gloss": mat}, lights=[light]))
    assert converted.stats["groups"]["glossy"] == 1
    return converted.mi_scene


GLOSSY_FLOORS = {
    "gi_bench_principled": _gi_bench_glossy_floor,
    "roughconductor": lambda: _raw_glossy_floor({"type": "roughconductor", "alpha": 0.2}),
    "roughplastic": lambda: _raw_glossy_floor({"type": "roughplastic", "alpha": 0.3}),
    "coated_diffuse": lambda: _raw_glossy_floor({"type": "plastic"}),  # smooth dielectric over diffuse
}


@pytest.mark.parametrize("floor", list(GLOSSY_FLOORS))
def test_glossy_point_under_rectangular_light(floor):
    scene = GLOSSY_FLOORS[floor]()
    p, n = _floor_points()
    est = estimate_irradiance(scene, p, n, target_rel_error=0.005, min_spp=256, max_spp=16384, seed=5)
    assert est.valid.all() and est.glossy.all(), est.reject_counts()
    expected = _expected_under_light()
    z = (est.irradiance - expected) / est.stderr
    assert np.abs(z).max() < 3, z
    assert (est.stderr / expected).max() < 0.1 / 3  # a 10 % bias would fail at every point


def test_own_emission_is_not_irradiance():
    scene = _raw_glossy_floor({"type": "roughconductor"}, floor_emission=[3.0, 3.0, 3.0])
    p, n = _floor_points()
    est = estimate_irradiance(scene, p, n, target_rel_error=0.005, min_spp=256, max_spp=16384, seed=6)
    assert est.valid.all() and est.glossy.all()
    z = (est.irradiance - _expected_under_light()) / est.stderr
    assert np.abs(z).max() < 3, z


def _floor_with(emitter: dict, bsdf: dict | None = None):
    floor = rect((0, 0, 0), (0, 0, 1), 20, 20, 0.5)
    floor["bsdf"] = bsdf or {"type": "roughconductor", "alpha": 0.3}
    return mi.load_dict({"type": "scene", "floor": floor, "emitter": emitter})


def test_constant_environment_gives_pi_l():
    env = np.array([0.5, 1.0, 2.0])
    scene = _floor_with({"type": "constant", "radiance": {"type": "rgb", "value": env.tolist()}})
    p, n = _floor_points()
    est = estimate_irradiance(scene, p, n, target_rel_error=0.002, min_spp=64, max_spp=4096, seed=7)
    assert est.valid.all() and est.glossy.all()
    # NEE and cosine rays both see the environment: the MIS-combined estimate is exact in mean
    z = (est.irradiance - math.pi * env[None, :]) / est.stderr
    assert np.abs(z).max() < 3, z
    assert (est.stderr / (math.pi * env)).max() < 0.1 / 3


def test_delta_emitters_point_and_directional():
    intensity = np.array([4.0, 2.0, 1.0])
    pos = np.array([0.3, -0.2, 1.5])
    scene = _floor_with({"type": "point", "position": pos.tolist(),
                         "intensity": {"type": "rgb", "value": intensity.tolist()}})
    p, n = _floor_points()
    est = estimate_irradiance(scene, p, n, min_spp=16, max_spp=16, seed=8)
    d = pos[None, :] - p
    r2 = (d * d).sum(1)
    expected = intensity[None, :] * (pos[2] / np.sqrt(r2) / r2)[:, None]
    # a delta light with nothing else reflecting: NEE alone, every sample is exact
    np.testing.assert_allclose(est.irradiance, expected, rtol=1e-4)
    direction = np.array([1.0, 0.5, -2.0])
    direction /= np.linalg.norm(direction)
    scene = _floor_with({"type": "directional", "direction": direction.tolist(),
                         "irradiance": {"type": "rgb", "value": intensity.tolist()}})
    est = estimate_irradiance(scene, p, n, min_spp=16, max_spp=16, seed=8)
    np.testing.assert_allclose(est.irradiance, np.tile(intensity * -direction[2], (len(p), 1)), rtol=1e-4)


def test_gather_agrees_with_probe_on_lambertian_points():
    scene = room()
    p, n = room_points(120, np.random.default_rng(11))
    probe = estimate_irradiance(scene, p, n, min_spp=512, max_spp=512, seed=1)
    gather = estimate_irradiance(scene, p, n, min_spp=512, max_spp=512, seed=2, glossy="all")
    assert probe.valid.all() and gather.valid.all() and gather.glossy.all() and not probe.glossy.any()
    z = (gather.irradiance - probe.irradiance) / np.sqrt(gather.stderr.astype(float) ** 2
                                                         + probe.stderr.astype(float) ** 2)
    for c in range(3):
        # the mean z of 120 independent points has std 1/sqrt(120) = 0.09 if unbiased
        assert abs(z[:, c].mean()) < 3.5 / math.sqrt(len(p)), (c, z[:, c].mean())
        assert 0.8 < z[:, c].std() < 1.25, (c, z[:, c].std())
    # and a pooled relative bias: a 1 % difference would fail (pooled stderr ~0.2 %)
    y_probe, y_gather = probe.irradiance.sum(0), gather.irradiance.sum(0)
    se = np.sqrt((probe.stderr.astype(float) ** 2).sum(0) + (gather.stderr.astype(float) ** 2).sum(0))
    assert (se / y_probe < 0.01 / 3).all()
    assert (np.abs(y_gather - y_probe) < 3 * se).all(), (y_gather / y_probe - 1, se / y_probe)


def test_gather_stderr_is_calibrated_against_high_spp_reference():
    scene = room(glossy=True)
    p, n = room_points(200, np.random.default_rng(12))
    est = estimate_irradiance(scene, p, n, min_spp=256, max_spp=256, seed=1)
    ref = estimate_irradiance(scene, p, n, min_spp=16384, max_spp=16384, seed=2)
    assert est.valid.all() and est.glossy.all()
    z = (est.irradiance - ref.irradiance) / np.sqrt(est.stderr.astype(float) ** 2 + ref.stderr.astype(float) ** 2)
    for c in range(3):
        assert stats.kstest(z[:, c], "norm").pvalue > 1e-3, c
        assert 0.90 <= np.mean(np.abs(z[:, c]) < 2) <= 0.99, c


def test_generated_glossy_room_rejects_nothing_as_glossy():
    preset = dataclasses.replace(get_preset("tiny"), glossy=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        scene = generate_scene(preset, 0, 5)
        converted = to_mitsuba(scene)
    assert scene.any_glossy and converted.stats["groups"]["glossy"] == 1
    q = sample_query_points(scene, 400, np.random.default_rng(3)).values
    est = estimate_irradiance(converted.mi_scene, q[:, :3], q[:, 3:6], target_rel_error=0.1, min_spp=16,
                              max_spp=256, seed=4)
    counts = est.reject_counts()
    assert counts["glossy"] == 0 and est.glossy.sum() > 40, counts
    assert np.isfinite(est.irradiance[est.valid]).all() and (est.irradiance[est.valid] >= 0).all()
    assert est.valid.mean() > 0.95
    reject = estimate_irradiance(converted.mi_scene, q[:, :3], q[:, 3:6], min_spp=16, max_spp=16, glossy="reject")
    assert reject.reject_counts()["glossy"] == int(est.glossy.sum())
    assert "glossy" in REJECT_REASONS


def test_black_glossy_point_is_estimated_not_rejected():
    scene = _raw_glossy_floor({"type": "roughconductor", "specular_reflectance": {"type": "rgb", "value": 0.0}})
    p, n = _floor_points()
    est = estimate_irradiance(scene, p, n, min_spp=64, max_spp=64, seed=9)
    assert est.valid.all() and est.glossy.all(), est.reject_counts()
    rejected = estimate_irradiance(scene, p, n, min_spp=64, max_spp=64, seed=9, glossy="reject")
    # the old rule: a glossy point whose diffuse reflectance is black is reported as black
    assert rejected.reject_counts()["black"] == len(p)
