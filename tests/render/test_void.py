"""Points that look only into empty space are dropped as "open", never kept with a black reference
(found by the stress suite's degenerate-geometry axis: a flipped floor's sampled points were kept black)."""

from __future__ import annotations

import numpy as np
import pytest

from gi_bench.benchmark.stress.axes_geometry import write_room_usd
from gi_bench.render.void import faces_void, hemisphere_pattern


def _scene(tmp_path, variant):
    from gi_bench.usd import read_usd

    return read_usd(write_room_usd(tmp_path / f"{variant}.usda", variant))


def test_hemisphere_pattern_is_unit_cosine_distributed():
    d = hemisphere_pattern(4096)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    assert (d[:, 2] > 0).all()
    assert np.mean(d[:, 2]) == pytest.approx(2 / 3, abs=2e-3)  # E[cos θ] under a cosine density


def test_regression_flipped_floor_points_are_dropped_as_open_not_kept_black(tmp_path):
    from gi_bench.points import sample_query_points
    from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth

    scene = _scene(tmp_path, "flipped_floor")
    q = sample_query_points(scene, 300, np.random.default_rng(0))
    q = q if isinstance(q, np.ndarray) else q.values
    gt = query_ground_truth(scene, q, ReferenceSettings(target_rel_error=0.2, min_spp=16, max_spp=64))
    on_floor_outward = (np.abs(q[:, 2]) < 1e-4) & (q[:, 5] < 0)
    assert on_floor_outward.sum() > 20  # the flipped floor's points have their normal out of the room
    assert not (gt.keep & on_floor_outward).any()
    assert gt.stats["dropped"]["open"] == int(on_floor_outward.sum())
    assert (gt.irradiance.max(axis=1) > 0).all()  # nothing black is kept


def test_a_dark_closed_room_keeps_its_legitimate_zero_references(tmp_path):
    from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth

    scene = _scene(tmp_path, "baseline")
    scene.lights = []  # lights off: every reference is exactly 0, and correct
    q = np.array([[2.0, 1.5, 0.0, 0, 0, 1], [0.0, 1.0, 1.0, 1, 0, 0]], np.float32)
    gt = query_ground_truth(scene, q, ReferenceSettings(min_spp=8, max_spp=8, allow_dark=True))
    assert gt.keep.all() and (gt.irradiance == 0).all() and gt.stats["dropped"]["open"] == 0


def test_faces_void_tells_inside_from_outside(tmp_path):
    from gi_bench.render.mitsuba_scene import to_mitsuba

    converted = to_mitsuba(_scene(tmp_path, "baseline"))
    p = np.array([[2.0, 1.5, 0.0], [2.0, 1.5, 0.0], [0.0, 1.0, 1.0]])
    n = np.array([[0, 0, 1.0], [0, 0, -1.0], [-1.0, 0, 0]])  # into the room; out through the floor; out
    assert faces_void(converted.mi_scene, p, n).tolist() == [False, True, True]
