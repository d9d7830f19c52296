"""Tests of gi_bench.render.views: camera placement, the view raster, and the tier test that the
raster's ground truth, shaded, agrees with a conventional path-traced image of the same view.

The raster and consistency tests use a hand-built box room (4 × 3 × 2.5 m, a block on the
floor, a rect light under the ceiling, a one-sided panel seen from behind) whose surfaces,
normals and albedos are known exactly. Camera tests use generated tiny/small scenes.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from helpers.scenes import ALBEDO, LIGHT_RADIANCE, box_room, box_room_planes
from scipy.ndimage import uniform_filter

from gi_bench.dataset.exr import read_exr
from gi_bench.generators import generate_scene, scene_rng
from gi_bench.pipeline.views import write_view
from gi_bench.render.mitsuba_scene import to_mitsuba
from gi_bench.render.views import (
    EYE_HEIGHT,
    FOV_RANGE,
    PIXEL_BACK_FACE,
    PIXEL_CLASSES,
    PIXEL_LIGHT,
    PIXEL_MISS,
    PIXEL_NON_LAMBERTIAN,
    PIXEL_QUERY,
    SOLID_CLEARANCE,
    WALL_CLEARANCE,
    interior_mask,
    pixel_directions,
    place_cameras,
    render_path_traced,
    render_view,
)
from gi_bench.scene import Box, Camera

# ---------------------------------------------------------------------------------------------
# the box room (tests/helpers/scenes.py)

CAMERA = Camera("test", position=(0.5, 0.4, 1.6), target=(3.2, 2.4, 1.55), fov_deg=62.0, room=0)
W, H = 48, 32


@pytest.fixture(scope="module")
def converted():
    return to_mitsuba(box_room())


# ---------------------------------------------------------------------------------------------
# cameras

SCENES = [("tiny", 0, i) for i in range(4)] + [("small", 0, i) for i in range(3)]


def _shell(n: int = 48) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = k * math.pi * (3 - math.sqrt(5))
    return np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], 1)


@pytest.mark.parametrize("preset, seed, index", SCENES)
def test_cameras_are_valid(preset, seed, index):
    scene = generate_scene(preset, seed, index)
    cams = place_cameras(scene, 4, scene_rng(preset, seed, index, "cameras"))
    assert len(cams) == 4
    lit = {r.index for r in scene.rooms if r.lights_on}
    # independent of the placement code: probe every solid's own `contains` around the camera
    probes = np.concatenate([np.zeros((1, 3))] + [r * _shell() for r in (0.1, 0.2, SOLID_CLEARANCE - 0.005)])
    for cam in cams:
        room = scene.rooms[cam.room]
        x, y, z = cam.position
        assert cam.room in lit
        assert room.x0 + WALL_CLEARANCE <= x <= room.x1 - WALL_CLEARANCE
        assert room.y0 + WALL_CLEARANCE <= y <= room.y1 - WALL_CLEARANCE
        assert EYE_HEIGHT[0] - 1e-9 <= z - room.floor_z <= EYE_HEIGHT[1] + 1e-9 and z < room.ceiling_z
        assert FOV_RANGE[0] <= cam.fov_deg <= FOV_RANGE[1]
        pts = np.asarray(cam.position) + probes
        for solid in scene.solids:
            assert not solid.contains(pts).any(), f"camera {cam.name} within {SOLID_CLEARANCE} m of {solid}"
        view = np.asarray(cam.target) - np.asarray(cam.position)
        pitch = math.degrees(math.atan2(-view[2], np.hypot(view[0], view[1])))
        assert 3.0 <= pitch <= 30.0  # slightly downward
        assert np.hypot(view[0], view[1]) >= 1.0  # looking across the room, not at a wall up close


def test_cameras_are_deterministic():
    scene = generate_scene("tiny", 0, 3)
    a = place_cameras(scene, 5, scene_rng("tiny", 0, 3, "cameras"))
    b = place_cameras(scene, 5, scene_rng("tiny", 0, 3, "cameras"))
    c = place_cameras(scene, 5, np.random.default_rng(12345))
    assert a == b
    assert a != c
    assert len({cam.position for cam in a}) == 5


def test_cameras_raise_when_no_spot():
    scene = box_room()
    scene.solids.append(Box((2.0, 1.5, 1.25), (2.0, 1.5, 1.25)))  # the whole room is solid
    with pytest.raises(ValueError, match="box_room"):
        place_cameras(scene, 1, np.random.default_rng(0))
    low = box_room()
    low.rooms[0].ceiling_z = 1.6  # no eye height below the ceiling
    with pytest.raises(ValueError, match="no valid camera spot"):
        place_cameras(low, 1, np.random.default_rng(0))
    assert place_cameras(box_room(), 0, np.random.default_rng(0)) == []


# ---------------------------------------------------------------------------------------------
# raster


def test_raster_on_known_surfaces():
    r = render_view(box_room(), CAMERA, W, H, view_id="raster", target_rel_error=0.2, min_spp=8, max_spp=64,
                    pt_spp=0)
    cls = r.pixel_class
    assert cls.shape == (H, W)
    counts = np.bincount(cls.ravel(), minlength=len(PIXEL_CLASSES))
    assert counts[PIXEL_MISS] == 0  # closed room
    assert counts[PIXEL_LIGHT] > 10 and counts[PIXEL_BACK_FACE] > 10 and counts[PIXEL_QUERY] > W * H // 2
    assert r.counts["pixels"] == W * H and sum(r.counts[f"pixels_{c}"] for c in PIXEL_CLASSES) == W * H
    assert r.hit_mask.all() and r.query_mask.sum() == len(r.queries)

    # px / py: unique, in range, exactly the query pixels, row-major order
    assert r.queries.shape == (len(r.px), 9) and r.queries.dtype == np.float32
    flat = r.py.astype(np.int64) * W + r.px
    assert (np.diff(flat) > 0).all() and r.px.max() < W and r.py.max() < H
    assert (cls[r.py, r.px] == PIXEL_QUERY).all()

    pos, nrm, alb = (r.queries[:, k:k + 3].astype(np.float64) for k in (0, 3, 6))
    np.testing.assert_array_equal(r.layers["position"][r.py, r.px], r.queries[:, :3])
    dirs = pixel_directions(CAMERA, W, H)[flat]
    depth = r.layers["depth"][r.py, r.px].astype(np.float64)
    origin = np.asarray(CAMERA.position)
    np.testing.assert_allclose(pos, origin + depth[:, None] * dirs, atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(pos - origin, axis=1), depth, rtol=1e-5)
    assert (np.einsum("ij,ij->i", nrm, dirs) < 0).all()  # normals face the camera

    # every point lies on exactly the known surface, with its normal and albedo
    matched = np.zeros(len(pos), bool)
    for normal, axis, coord, lo, hi, albedo in box_room_planes():
        on = ((np.abs(pos[:, axis] - coord) < 1e-4) & (nrm @ normal > 0.99999)
              & (pos >= lo - 1e-4).all(1) & (pos <= hi + 1e-4).all(1))
        np.testing.assert_allclose(nrm[on], np.tile(normal, (on.sum(), 1)), atol=1e-6)
        np.testing.assert_allclose(alb[on], np.tile(albedo, (on.sum(), 1)), atol=1e-6)
        matched |= on
    assert matched.all(), f"{(~matched).sum()} query points on no known surface"
    assert np.array_equal(r.layers["albedo"][r.py, r.px], r.queries[:, 6:9])

    # light pixels show the light's radiance; back faces show nothing; ground truth is finite
    light = cls == PIXEL_LIGHT
    np.testing.assert_allclose(r.layers["emission"][light], LIGHT_RADIANCE, rtol=1e-6)
    np.testing.assert_allclose(r.beauty[light], LIGHT_RADIANCE, rtol=1e-6)
    assert (r.beauty[cls == PIXEL_BACK_FACE] == 0).all()
    assert np.isfinite(r.irradiance).all() and (r.irradiance > 0).all() and (r.spp >= 8).all()
    shaded = alb * r.irradiance / math.pi
    np.testing.assert_allclose(r.beauty[r.py, r.px], shaded, rtol=1e-5)


def test_glossy_pixels_are_queries_of_the_gather_estimator():
    glossy = box_room()
    glossy.materials["floor"] = dataclasses.replace(glossy.materials["floor"], roughness=0.5, metallic=0.0)
    settings = dict(target_rel_error=0.1, min_spp=32, max_spp=128, pt_spp=0, seed=3)
    r = render_view(glossy, CAMERA, W, H, view_id="glossy", **settings)
    only = render_view(glossy, CAMERA, W, H, view_id="lambertian_only", lambertian_only=True, **settings)
    plain = render_view(box_room(), CAMERA, W, H, view_id="plain", **settings)
    floor_px = only.pixel_class == PIXEL_NON_LAMBERTIAN
    assert floor_px.sum() > 50 and r.counts["pixels_non_lambertian"] == 0
    # the glossy floor's pixels are query pixels, estimated by the gather estimator, with the floor's diffuse colour
    assert (r.pixel_class[floor_px] == PIXEL_QUERY).all()
    assert r.counts["queries_gather"] == int(floor_px.sum()) and only.counts["queries_gather"] == 0
    assert r.counts["queries"] == only.counts["queries"] + int(floor_px.sum())
    on_floor = floor_px[r.py, r.px]
    np.testing.assert_allclose(r.queries[on_floor, 6:9], np.tile(ALBEDO["floor"], (on_floor.sum(), 1)), atol=1e-6)
    np.testing.assert_allclose(r.beauty[r.py, r.px], r.queries[:, 6:9] * r.irradiance / math.pi, rtol=1e-5)
    # irradiance does not depend on the floor's BSDF at the point; the room's light does, a little, through the
    # light the floor reflects onto walls and back: the floor's mean agrees with the Lambertian floor's within 10 %
    plain_on_floor = floor_px[plain.py, plain.px]
    np.testing.assert_allclose(r.irradiance[on_floor].mean(0), plain.irradiance[plain_on_floor].mean(0), rtol=0.1)


def test_clipping_range_hides_nearer_and_farther_surfaces():
    settings = dict(target_rel_error=0.3, min_spp=8, max_spp=16, pt_spp=0)
    full = render_view(box_room(), CAMERA, W, H, view_id="full", **settings)
    depth = full.layers["depth"]
    assert (full.pixel_class == PIXEL_MISS).sum() == 0  # a closed room
    far = render_view(box_room(), CAMERA, W, H, view_id="far", clip=(0.0, 2.5), **settings)
    seen = far.pixel_class != PIXEL_MISS
    # exactly the pixels whose surface lies within 2.5 m are seen, at the same depth
    np.testing.assert_array_equal(seen, depth <= 2.5)
    np.testing.assert_array_equal(far.layers["depth"][seen], depth[seen])
    near = render_view(box_room(), CAMERA, W, H, view_id="near", clip=(2.5, None), **settings)
    beyond = depth >= 2.5
    assert 0 < beyond.sum() < W * H
    np.testing.assert_array_equal(near.layers["depth"][beyond], depth[beyond])
    hit = near.pixel_class != PIXEL_MISS
    assert (near.layers["depth"][hit] >= 2.5 * (1 - 1e-9)).all()
    assert (hit & ~beyond).any()  # nearer surfaces skipped: the pixel sees what lies behind them


# ---------------------------------------------------------------------------------------------
# consistency with mi.render (tier test)


def _z_scores(r, second: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-pixel, per-channel z of (shaded ground truth − mean of two mi.render images) on `mask`.

    The path-traced image's per-pixel variance is estimated from the two renders,
    Var(single) ≈ (a − b)² / 2, averaged over the 5×5 masked neighbourhood (one difference is a
    1-dof estimate; 25 make it nearly exact); the mean of two has half of it.
    """
    a, b = r.pt_image.astype(np.float64), second.astype(np.float64)
    w = mask[..., None].astype(np.float64)
    var_single = uniform_filter((a - b) ** 2 * w, (5, 5, 1)) / np.maximum(uniform_filter(w, (5, 5, 1)), 1e-12) / 2
    se_shaded = r.layers["stderr"].astype(np.float64) * r.layers["albedo"] / math.pi
    pt = 0.5 * (a + b)
    z = (r.beauty[mask] - pt[mask]) / np.sqrt(se_shaded[mask] ** 2 + var_single[mask] / 2)
    return z, pt


@pytest.mark.parametrize("mode", ["fixed", "adaptive"])
def test_raster_ground_truth_matches_path_traced_image(converted, mode):
    spp = {"min_spp": 256, "max_spp": 256} if mode == "fixed" else {"min_spp": 32, "max_spp": 4096}
    r = render_view(converted, CAMERA, W, H, view_id="consistency", target_rel_error=0.05, seed=1, pt_spp=256, **spp)
    second, _ = render_path_traced(converted, CAMERA, W, H, 256, seed=r.pt_seed + 1)
    mask = interior_mask(r)
    assert mask.sum() > 0.5 * W * H  # the edge mask keeps most of the image
    z, pt = _z_scores(r, second, mask)
    assert np.isfinite(z).all()
    # means over the mask agree within 2 % per channel
    np.testing.assert_allclose(r.beauty[mask].mean(0), pt[mask].mean(0), rtol=0.02)
    # per-pixel agreement within the noise of both. Fixed spp is unbiased: mean z ≈ 0. The
    # adaptive rule stops early on runs that have not met their rare large samples (a known
    # bias of ≈ −0.07 × target on luminance, estimator docs), which a 950-pixel mean sees.
    assert (np.abs(z.mean(0)) < 0.2).all() if mode == "fixed" else (np.abs(z.mean(0)) < 0.45).all()
    assert ((z.std(0) > 0.85) & (z.std(0) < 1.25)).all()  # error bars neither too small nor too large
    assert (np.abs(z) > 4).mean() < 0.01
    # light-prim interiors: the path tracer sees exactly the emitted radiance; back faces are black
    light = (uniform_filter((r.pixel_class == PIXEL_LIGHT).astype(float), 3) > 0.999)
    assert light.sum() > 4
    np.testing.assert_allclose(r.pt_image[light], LIGHT_RADIANCE, rtol=1e-4)
    back = (uniform_filter((r.pixel_class == PIXEL_BACK_FACE).astype(float), 3) > 0.999)
    assert back.sum() > 4 and (r.pt_image[back] == 0).all()
    assert r.pt_spp == 256 and r.pt_seconds > 0


# ---------------------------------------------------------------------------------------------
# files


def test_write_view_on_generated_scene(tmp_path):
    scene = generate_scene("tiny", 0, 1)
    cam = place_cameras(scene, 1, scene_rng("tiny", 0, 1, "cameras"))[0]
    r = render_view(scene, cam, 24, 16, view_id="view_000", target_rel_error=0.2, min_spp=8, max_spp=64, pt_spp=4)
    assert r.counts["queries"] > 0.5 * 24 * 16
    paths = write_view(tmp_path, r)
    names = sorted(p.name for p in (tmp_path / "views").iterdir())
    assert names == ["view_000.exr", "view_000.json", "view_000.png", "view_000_pt.exr", "view_000_pt.png"]
    record = json.loads(paths["json"].read_text())
    assert record["resolution"] == {"width": 24, "height": 16}
    assert record["camera"]["position"] == list(cam.position) and record["camera"]["fov_deg"] == cam.fov_deg
    assert record["counts"]["queries"] == len(r.queries)
    # wall times are not content (they go to run.json), so the JSON is reproducible byte for byte
    assert record["path_traced"]["spp"] == 4 and r.pt_seconds > 0 and "seconds" not in json.dumps(record)
    assert record["files"]["exr"] == "views/view_000.exr"
    layers = read_exr(paths["exr"])
    assert {"beauty", "albedo", "normal", "position", "depth", "irradiance", "stderr"} <= set(layers)
    for name, a in layers.items():
        np.testing.assert_array_equal(a, r.layers[name])
    np.testing.assert_array_equal(read_exr(paths["pt_exr"])["beauty"], r.pt_image)
    with pytest.raises(ValueError, match="view_id"):
        render_view(scene, cam, 4, 4, view_id="../evil", pt_spp=0)
