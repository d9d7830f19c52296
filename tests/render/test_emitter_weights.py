"""Emitter selection weights: `estimate_irradiance(emitter_weights=, point_group=)` stays unbiased for any positive
weights (against the exact form factors of two lights over a floor), weights that follow the light save samples,
the scene's own weights come back, bad weights are refused; and `gi_bench.render.emitters` derives power and room
weights from a generated scene."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.analytic import rect_form_factor
from helpers.mitsuba_scenes import LIGHT_HALF, LIGHT_HEIGHT, LIGHT_L, rect, tangent_frame

from gi_bench.render.backend import load_mitsuba
from gi_bench.render.estimator import _Tracer, estimate_irradiance

mi, dr, _INFO = load_mitsuba()
T = mi.ScalarTransform4f
B_SHIFT = 3.0  # m along x: the second light's centre
B_SCALE = 0.2  # its radiance relative to the first's


def _light(x: float, radiance) -> dict:
    light = rect((x, 0, LIGHT_HEIGHT), (0, 0, -1), 1, 1, 0.0, radiance)
    _, _, n = tangent_frame((0, 0, -1))
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = (LIGHT_HALF[0], 0, 0), (0, -LIGHT_HALF[1], 0), n, (x, 0, LIGHT_HEIGHT)
    light["to_world"] = T(m.tolist())
    return light


def two_lights():
    """Two one-sided rectangular lights facing down over a big floor (no interreflection: E is direct light)."""
    return mi.load_dict({"type": "scene", "a": _light(0.0, LIGHT_L), "b": _light(B_SHIFT, B_SCALE * LIGHT_L),
                         "floor": rect((0, 0, 0), (0, 0, 1), 20, 20, 0.5)})


def exact(xy: np.ndarray) -> np.ndarray:
    hx, hy = LIGHT_HALF
    ff_a = np.array([rect_form_factor(x, y, -hx, hx, -hy, hy, LIGHT_HEIGHT) for x, y in xy])
    ff_b = np.array([rect_form_factor(x - B_SHIFT, y, -hx, hx, -hy, hy, LIGHT_HEIGHT) for x, y in xy])
    return math.pi * LIGHT_L[None, :] * (ff_a + B_SCALE * ff_b)[:, None]


XY = np.array([(0, 0), (0.3, 0.1), (-0.45, 0.2), (1.5, 0.0), (2.9, -0.1), (3.4, 0.3), (6.0, 1.0), (-2.0, -1.0)])


def _points():
    return np.column_stack([XY, np.zeros(len(XY))]), np.tile([0.0, 0.0, 1.0], (len(XY), 1))


def by_light(scene, a: float, b: float) -> np.ndarray:
    """Weights [K] in the scene's emitter order (``mi_scene.emitters()``) from the weights of lights a and b."""
    order = [key.split(".")[0] for key in _Tracer(scene).emitter_weight_keys()]
    assert sorted(order) == ["a", "b"]
    return np.array([{"a": a, "b": b}[name] for name in order])


def _weights(scene) -> list[float]:
    params = mi.traverse(scene)
    return [float(np.asarray(params[k]).ravel()[0]) for k in _Tracer(scene).emitter_weight_keys()]


@pytest.mark.parametrize("weights,groups", [
    (None, None),
    ([(1.0, 1.0)], None),
    ([(1.0, 20.0)], None),
    ([(20.0, 1.0)], None),
    ([(1.0, 20.0), (20.0, 1.0)], np.arange(len(XY)) % 2),
])
def test_any_positive_weights_are_unbiased(weights, groups):
    scene = two_lights()
    p, n = _points()
    table = None if weights is None else np.stack([by_light(scene, a, b) for a, b in weights])
    est = estimate_irradiance(scene, p, n, target_rel_error=0.005, min_spp=256, max_spp=65536, seed=3,
                              emitter_weights=table, point_group=groups)
    assert est.valid.all()
    expected = exact(XY)
    z = (est.irradiance - expected) / est.stderr
    assert np.abs(z).max() < 4, z
    # a 10 % bias would fail at most points (those under the less picked light have larger errors)
    assert np.median(est.stderr / expected) < 0.1 / 4


def test_weights_that_follow_the_light_save_samples_and_come_back():
    """Points under light a: picking a (nearly) always needs far fewer samples for the same error than picking
    each light half the time; the scene's own weights are in place again after the call."""
    scene = two_lights()
    p, n = _points()
    under_a = slice(0, 3)
    before = _weights(scene)
    kw = {"target_rel_error": 0.01, "min_spp": 32, "max_spp": 65536, "seed": 4}
    uniform = estimate_irradiance(scene, p[under_a], n[under_a], **kw)
    follow = estimate_irradiance(scene, p[under_a], n[under_a], emitter_weights=by_light(scene, 1.0, 0.01), **kw)
    assert _weights(scene) == before == [1.0, 1.0]
    assert uniform.rel_error.max() <= 0.01 and follow.rel_error.max() <= 0.01
    assert uniform.paths / follow.paths > 4, (uniform.paths, follow.paths)
    expected = exact(XY[under_a])
    assert np.abs((follow.irradiance - expected) / follow.stderr).max() < 4


def test_same_weights_same_seed_same_result():
    scene = two_lights()
    p, n = _points()
    kw = {"target_rel_error": 0.05, "min_spp": 32, "max_spp": 1024, "seed": 9,
          "emitter_weights": np.array([[1.0, 3.0], [2.0, 1.0]]), "point_group": np.arange(len(XY)) % 2}
    a, b = estimate_irradiance(scene, p, n, **kw), estimate_irradiance(scene, p, n, **kw)
    assert np.array_equal(a.irradiance, b.irradiance) and np.array_equal(a.spp, b.spp)


@pytest.mark.parametrize("kw,needle", [
    ({"emitter_weights": np.array([1.0, 0.0])}, "finite and > 0"),
    ({"emitter_weights": np.array([1.0, np.nan])}, "finite and > 0"),
    ({"emitter_weights": np.array([1.0, 2.0, 3.0])}, r"\[groups, 2\]"),
    ({"emitter_weights": np.ones((2, 2)), "point_group": np.full(len(XY), 2)}, r"integers in \[0, 2\)"),
    ({"emitter_weights": np.ones((2, 2)), "point_group": np.zeros(3, int)}, "point_group must be"),
    ({"point_group": np.zeros(len(XY), int)}, "point_group needs emitter_weights"),
])
def test_bad_weights_are_refused(kw, needle):
    p, n = _points()
    with pytest.raises(ValueError, match=needle):
        estimate_irradiance(two_lights(), p, n, target_rel_error=0.1, min_spp=4, max_spp=8, **kw)


# --- gi_bench.render.emitters ------------------------------------------------------------------


def test_power_and_rooms_of_a_generated_scenes_emitters():
    from gi_bench.generators import generate_scene
    from gi_bench.render.emitters import LUMINANCE, emitter_table, power_weights
    from gi_bench.render.mitsuba_scene import to_mitsuba

    scene = generate_scene("tiny", 0, 3)  # two rooms: a panel in each, a lamp bulb (sphere) in room 1
    converted = to_mitsuba(scene)
    power, room = emitter_table(converted, scene)
    by_name = {e.get_shape().id(): k for k, e in enumerate(converted.mi_scene.emitters())}
    lit = [g for g in converted.groups if g.kind == "light" and g.shape.emitter() is not None]
    assert len(lit) == 3 and len(by_name) == len(power)
    for g in lit:
        light = scene.lights[g.light]
        k = by_name[g.name]
        assert power[k] == pytest.approx(math.pi * light.area() * float(light.radiance() @ LUMINANCE), rel=1e-3)
        assert room[k] == light.room
    w = power_weights(power)
    assert w.max() == 1.0 and np.allclose(w, power / power.max())
    assert np.array_equal(power_weights(np.array([2.0, 0.0, 1.0])), [1.0, 1.0, 0.5])  # no surface: the largest
    assert np.array_equal(power_weights(np.zeros(2)), [1.0, 1.0])


def test_room_weights_favour_the_points_own_room():
    from gi_bench.generators import generate_scene
    from gi_bench.render.emitters import OTHER_ROOM, emitter_table, point_rooms, power_weights, selection_weights
    from gi_bench.render.mitsuba_scene import to_mitsuba

    scene = generate_scene("tiny", 0, 3)
    converted = to_mitsuba(scene)
    r0, r1 = scene.rooms
    mid = lambda r: ((r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2, (r.floor_z + r.ceiling_z) / 2)  # noqa: E731
    pts = np.array([mid(r0), mid(r1), (r0.x0, r0.y0, r0.floor_z), (1e3, 1e3, 0.0)])
    assert point_rooms(scene, pts).tolist() == [0, 1, 0, -1]
    power, light_room = emitter_table(converted, scene)
    base = power_weights(power)
    w, g = selection_weights("room", converted, scene, pts)
    assert g.tolist() == [1, 2, 1, 0] and w.shape == (3, len(power))
    assert np.array_equal(w[0], base)
    for group, r in ((1, r0), (2, r1)):
        own = light_room == r.index
        assert own.any() and np.array_equal(w[group][own], base[own])
        assert np.allclose(w[group][~own], base[~own] * OTHER_ROOM)
    wp, gp = selection_weights("power", converted, scene, pts)
    assert np.array_equal(wp, base[None]) and not gp.any()
    assert selection_weights("uniform", converted, scene, pts) == (None, None)
    with pytest.raises(ValueError, match="emitter sampling must be one of"):
        selection_weights("guided", converted, scene, pts)
