"""Views of a scene far from the origin (regression, stress axis units_and_offset): a scene 1e4 m away renders
its view references in a scene-centred frame, as its query references do, and agrees with the same scene at the
origin within noise; the world-frame conversion it replaced is biased (so the comparison can fail)."""

from __future__ import annotations

import numpy as np

from gi_bench.benchmark.stress.axes_geometry import write_room_usd
from gi_bench.benchmark.stress.axes_render import translated
from gi_bench.scene import Camera

OFFSET = np.array([1e4, 1e4, 5e3])


def _view(scene, camera, converted=None):
    from gi_bench.render.views import render_view

    return render_view(converted if converted is not None else scene, camera, 32, 24, view_id="view_00",
                       target_rel_error=0.1, min_spp=64, max_spp=256, seed=3, pt_spp=0)


def _outliers(a, b) -> float:
    both = (a.pixel_class == 1) & (b.pixel_class == 1)
    ea, eb = a.layers["irradiance"][both], b.layers["irradiance"][both]
    sa, sb = a.layers["stderr"][both], b.layers["stderr"][both]
    z = np.abs(ea.astype(np.float64) - eb) / np.sqrt(sa.astype(np.float64) ** 2 + sb.astype(np.float64) ** 2 + 1e-30)
    return float((z > 4).mean())


def _mean_z(a, b) -> float:
    """Mean over the common query pixels of (b − a) / σ: a bias of b, in units of the noise."""
    both = (a.pixel_class == 1) & (b.pixel_class == 1)
    ea, eb = a.layers["irradiance"][both].astype(np.float64), b.layers["irradiance"][both].astype(np.float64)
    sa, sb = a.layers["stderr"][both].astype(np.float64), b.layers["stderr"][both].astype(np.float64)
    return float(((eb - ea) / np.sqrt(sa ** 2 + sb ** 2 + 1e-30)).mean())


def test_regression_a_far_scenes_view_agrees_with_the_same_scene_at_the_origin(tmp_path):
    from gi_bench.render.mitsuba_scene import needs_centring, to_mitsuba
    from gi_bench.usd import read_usd

    near = read_usd(write_room_usd(tmp_path / "room.usda", "baseline"))
    far = translated(near, OFFSET)
    assert needs_centring(far) and not needs_centring(near)
    cam = Camera(name="c", position=(0.4, 0.4, 1.6), target=(3.5, 2.6, 0.4), up=(0, 0, 1), fov_deg=60.0)
    cam_far = Camera(name="c", position=tuple(np.add(cam.position, OFFSET)), target=tuple(np.add(cam.target, OFFSET)),
                     up=cam.up, fov_deg=cam.fov_deg)
    a, b = _view(near, cam), _view(far, cam_far)
    kept_a, kept_b = int((a.pixel_class == 1).sum()), int((b.pixel_class == 1).sum())
    assert kept_a > 600 and abs(kept_a - kept_b) < 10
    np.testing.assert_allclose(b.queries[:, :3], a.queries[:, :3] + OFFSET, atol=2e-3)  # world positions, float32
    assert _outliers(a, b) < 0.02 and abs(_mean_z(a, b)) < 0.15  # 768 pixels: 0.15 is 4 standard errors
    world = _view(far, cam_far, converted=to_mitsuba(far))  # the old world-frame conversion
    # biased (measured: +3 %, mean z +0.68; while the raster took Mitsuba's float32 hits, 57 pixels were lost too)
    assert _mean_z(a, world) > 0.3
