"""Whole scenes: purity, independence of streams, physical sanity, presets' promises."""

import dataclasses

import numpy as np
import pytest

from gi_bench.generators import generate_scene, get_preset, scene_seed_sequence
from gi_bench.generators.materials import ALBEDO_MAX, ALBEDO_MIN


def _same(a, b):
    assert [m.name for m in a.meshes] == [m.name for m in b.meshes]
    for ma, mb in zip(a.meshes, b.meshes, strict=True):
        np.testing.assert_array_equal(ma.vertices, mb.vertices)
        np.testing.assert_array_equal(ma.faces, mb.faces)
        if ma.face_albedo is not None:
            np.testing.assert_array_equal(ma.face_albedo, mb.face_albedo)
    assert a.materials == b.materials
    def key(s):
        return [(lt.name, lt.intensity, lt.color) for lt in s.lights]

    assert key(a) == key(b)


def test_scene_is_a_pure_function_of_preset_seed_index():
    _same(generate_scene("small", 3, 5), generate_scene("small", 3, 5))
    a, b, c = generate_scene("small", 3, 5), generate_scene("small", 4, 5), generate_scene("small", 3, 6)
    assert a.num_triangles != b.num_triangles or a.materials != b.materials
    assert a.num_triangles != c.num_triangles or a.materials != c.materials
    # the preset's name is part of the key: same seed and index in another preset differ
    assert scene_seed_sequence("tiny", 0, 0).generate_state(4).tolist() != \
        scene_seed_sequence("small", 0, 0).generate_state(4).tolist()


def test_streams_are_independent():
    base = get_preset("small")
    more_lamps = dataclasses.replace(base, lights_off_prob=0.0, strip_prob=1.0)
    a, b = generate_scene(base, 1, 2), generate_scene(more_lamps, 1, 2)
    # lighting choices change, the walls stay put
    np.testing.assert_array_equal(a.meshes[0].vertices, b.meshes[0].vertices)
    assert [r.x0 for r in a.rooms] == [r.x0 for r in b.rooms]


@pytest.mark.parametrize("index", range(12))
def test_scene_sanity(index):
    scene = generate_scene("small", 0, index)
    lo, hi = scene.bounds()
    for m in scene.meshes:
        assert m.material in scene.materials
        assert np.isfinite(m.vertices).all() and m.num_faces > 0
        alb = m.albedo_per_face(scene.materials[m.material])
        assert alb.min() >= ALBEDO_MIN - 1e-7 and alb.max() <= ALBEDO_MAX + 1e-7
        fn = m.face_normals()
        vn = m.normals[m.faces].mean(axis=1)
        assert ((fn * vn).sum(axis=1) > 0).all(), f"{m.name}: vertex normals disagree with winding"
    assert any(r.lights_on for r in scene.rooms)
    assert scene.lights or any(mat.is_emissive for mat in scene.materials.values())
    for lt in scene.lights:
        p = lt.position
        assert all(not s.contains(p[None])[0] for s in scene.solids), f"{lt.name} is inside a solid"
        assert any(r.x0 < p[0] < r.x1 and r.y0 < p[1] < r.y1 and r.floor_z < p[2] < r.ceiling_z
                   for r in scene.rooms), f"{lt.name} is outside every room"
        assert lt.radiance().min() > 0


def test_lights_off_in_some_rooms_never_all():
    dark = dataclasses.replace(get_preset("small"), lights_off_prob=1.0, min_rooms=2)
    for i in range(6):
        scene = generate_scene(dark, 0, i)
        on = [r.lights_on for r in scene.rooms]
        assert sum(on) == 1, on
        assert all(lt.room == next(r.index for r in scene.rooms if r.lights_on) for lt in scene.lights)


def test_light_count_grows_with_room_area():
    counts, areas = [], []
    for i in range(20):
        scene = generate_scene(dataclasses.replace(get_preset("small"), lights_off_prob=0.0), 0, i)
        counts.append(sum(lt.kind == "rect" for lt in scene.lights))
        areas.append(sum(r.area for r in scene.rooms))
    assert np.corrcoef(areas, counts)[0, 1] > 0.5


def test_glossy_is_recorded_only_where_asked():
    assert not any(generate_scene("small", 0, i).any_glossy for i in range(4))
    glossy = dataclasses.replace(get_preset("small"), glossy=True)
    assert any(generate_scene(glossy, 0, i).any_glossy for i in range(4))


def test_spatially_varying_albedo_on_some_surfaces():
    patterned = dataclasses.replace(get_preset("small"), pattern_prob=1.0)
    scene = generate_scene(patterned, 0, 0)
    floor = next(m for m in scene.meshes if m.category == "floor")
    assert floor.face_albedo is not None and floor.face_albedo.std(axis=0).max() > 0.01


def test_exterior_sky_panels_face_in():
    sky = dataclasses.replace(get_preset("small"), exterior_emitter=True, window_prob=1.0)
    scene = generate_scene(sky, 0, 0)
    panels = [lt for lt in scene.lights if lt.name.startswith("sky_")]
    assert panels
    for lt in panels:
        room = scene.rooms[lt.room]
        centre = np.array([(room.x0 + room.x1) / 2, (room.y0 + room.y1) / 2, lt.position[2]])
        assert lt.direction @ (centre - lt.position) > 0


@pytest.mark.slow
def test_mega_preset_reaches_a_million_triangles():
    scene = generate_scene("mega", 0, 0)
    assert scene.num_triangles >= 1_000_000
    assert len(scene.rooms) >= 4
