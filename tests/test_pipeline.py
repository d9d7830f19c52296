"""Generated scenes through the whole issue-2 pipeline: USD validity, round trip, point sets."""

import dataclasses

import numpy as np
import pytest

from gi_bench.generators import generate_scene, get_preset, scene_rng
from gi_bench.points import EDGE_OFFSET, sample_query_points, sample_scene_points
from gi_bench.usd import read_usd, validate_stage, write_usd

CASES = [("tiny", 0), ("small", 1), ("small", 2)]


@pytest.fixture(scope="module", params=CASES, ids=[f"{p}-{i}" for p, i in CASES])
def written(request, tmp_path_factory):
    preset, index = request.param
    if preset == "small" and index == 2:  # one glossy, patterned scene with sky panels too
        preset = dataclasses.replace(get_preset("small"), glossy=True, pattern_prob=1.0, exterior_emitter=True)
    scene = generate_scene(preset, 0, index)
    path = tmp_path_factory.mktemp("usd") / "scene.usdc"
    write_usd(scene, path, provenance={"preset": scene.metadata["preset"], "seed": 0, "index": index})
    return scene, path


def test_generated_stage_passes_usd_validation(written):
    _, path = written
    assert validate_stage(path) == []


def test_generate_write_read_round_trip(written):
    scene, path = written
    back = read_usd(path)
    assert [m.name for m in back.meshes] == [m.name for m in scene.meshes]
    for a, b in zip(scene.meshes, back.meshes, strict=True):
        np.testing.assert_array_equal(a.vertices, b.vertices)
        np.testing.assert_array_equal(a.faces, b.faces)
        np.testing.assert_allclose(a.normals, b.normals, atol=1e-6)
        np.testing.assert_array_equal(a.exposed_mask(), b.exposed_mask())
        assert (a.material, a.category, a.room) == (b.material, b.category, b.room)
        if a.face_albedo is not None:
            np.testing.assert_array_equal(a.face_albedo, b.face_albedo)
    assert sorted(back.materials) == sorted(scene.materials)
    for key, a in scene.materials.items():
        b = back.materials[key]
        np.testing.assert_allclose(a.albedo, b.albedo, rtol=1e-6)
        np.testing.assert_allclose(a.emission, b.emission, rtol=1e-6)
        assert (a.roughness is None) == (b.roughness is None) and a.is_glossy == b.is_glossy
    assert len(back.lights) == len(scene.lights)
    for a, b in zip(scene.lights, back.lights, strict=True):
        assert (a.name, a.kind) == (b.name, b.kind)
        np.testing.assert_allclose(a.transform, b.transform, atol=1e-6)
        np.testing.assert_allclose(a.radiance(), b.radiance(), rtol=1e-5)
        assert a.area() == pytest.approx(b.area(), rel=1e-6)
    assert [(r.x0, r.y1, r.kind, r.lights_on) for r in back.rooms] == \
        [(r.x0, r.y1, r.kind, r.lights_on) for r in scene.rooms]
    assert back.any_glossy == scene.any_glossy


def test_point_sets_of_generated_scenes_stay_in_the_air(written):
    scene, _ = written
    name = scene.metadata["preset"]
    idx = scene.metadata["index"]
    sp = sample_scene_points(scene, 3000, scene_rng(name, 0, idx, "scene_points")).values
    qp = sample_query_points(scene, 20000, scene_rng(name, 0, idx, "query_points")).values
    assert sp.shape == (3000, 12) and qp.shape == (20000, 9)
    # (sky panels outside windows are scene points too; they face in from outside)
    for pts in (sp[sp[:, 9:12].max(axis=1) == 0], qp):
        p, n = pts[:, :3].astype(np.float64), pts[:, 3:6].astype(np.float64)
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
        probe = p + 0.005 * n
        in_room = np.zeros(len(p), bool)
        for r in scene.rooms:
            in_room |= np.all((probe > [r.x0, r.y0, r.floor_z]) & (probe < [r.x1, r.y1, r.ceiling_z]), axis=1)
        for o in scene.openings:
            in_room |= np.all((probe > o.lo) & (probe < o.hi), axis=1)
        assert in_room.all(), "a point faces away from every room (outside the building?)"
        for s in scene.solids:
            assert not s.contains(p + EDGE_OFFSET * n).any()
    # light surfaces are scene points only, with their radiance as emission
    assert (sp[:, 9:12].max(axis=1) > 0).any()
    assert (qp[:, 6:9] >= 0.02 - 1e-6).all() and (qp[:, 6:9] <= 0.9 + 1e-6).all()
