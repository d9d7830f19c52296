"""write_usd -> read_usd is a faithful round trip of a generated-style scene."""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import pytest

from gi_bench.generators.geometry import TriSoup, add_box, add_cylinder, add_quad, add_sphere
from gi_bench.scene import Ball, Box, Camera, Light, Material, Opening, Room, Scene
from gi_bench.usd import UsdReadWarning, read_usd, write_usd


def _pose(axis, angle: float, t) -> np.ndarray:
    x, y, z = np.asarray(axis, float) / np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    m = np.eye(4)
    m[:3, :3] = [
        [c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
        [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
        [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)],
    ]
    m[:3, 3] = t
    return m


def build_scene() -> Scene:
    rng = np.random.default_rng(42)
    scene = Scene()
    scene.materials = {
        "plaster": Material("plaster", tuple(rng.uniform(0.5, 0.9, 3))),
        "oak": Material("oak", (0.45, 0.3, 0.15)),
        "steel": Material("steel", (0.6, 0.6, 0.65), roughness=0.35, metallic=1.0),
        "varnish": Material("varnish", (0.2, 0.1, 0.05), roughness=0.1),
        "lampshade": Material("lampshade", (0.9, 0.85, 0.8), emission=(30.0, 25.0, 20.0)),
    }
    solids = []
    soup = TriSoup()
    solids.append(add_box(soup, (0, 0, 1.4), (5, 4, 2.8), density=2, exposed={"-z": False, "+z": True}))
    scene.meshes.append(soup.to_mesh("room 0 / shell", "plaster", "wall", room=0))
    soup = TriSoup()
    solids.append(add_box(soup, (1.0, 0.5, 0.375), (1.4, 0.8, 0.75), yaw=0.35, density=5,
                          exposed={"-z": False}))
    table = soup.to_mesh("table#1", "oak", "table", room=0)
    table.face_albedo = rng.uniform(0.05, 0.95, (table.num_faces, 3)).astype(np.float32)
    scene.meshes.append(table)
    soup = TriSoup()  # same material, no per-face albedo: reads the material's constant albedo
    solids.append(add_box(soup, (1.0, -1.2, 0.25), (0.5, 0.5, 0.5), density=2))
    scene.meshes.append(soup.to_mesh("crate", "oak", "storage", room=0))
    soup = TriSoup()
    solids.append(add_cylinder(soup, (-1.5, -1.0, 0.4), 0.25, 0.8, density=4, bottom_exposed=False))
    scene.meshes.append(soup.to_mesh("stool", "steel", "chair", room=0))
    soup = TriSoup()
    solids.append(add_cylinder(soup, (-1.5, 1.2, 0.25), 0.3, 0.5, density=3, inner_radius=0.2))
    scene.meshes.append(soup.to_mesh("bin", "varnish", "decor", room=1))
    soup = TriSoup()
    solids.append(add_sphere(soup, (0.5, -1.2, 2.4), 0.15, density=6))
    scene.meshes.append(soup.to_mesh("bulb", "lampshade", "lamp", room=1))
    soup = TriSoup()
    add_quad(soup, (-2.5, -2.0, 2.8), (0, 4, 0), (5, 0, 0), density=1, exposed=False)
    scene.meshes.append(soup.to_mesh("ceiling", "plaster", "ceiling", room=-1))
    scene.solids = solids
    scene.lights = [
        Light("panel/0", "rect", _pose((1, 0.2, 0), math.pi + 0.05, (0.2, 0.1, 2.75)), color=(1.0, 0.95, 0.9),
              intensity=15.0, exposure=1.5, normalize=True, width=1.2, height=0.4, room=0),
        Light("downlight", "disk", _pose((0.3, 1, 0.2), 2.8, (1.2, -0.4, 2.7)), color=(0.9, 0.9, 1.0),
              intensity=40.0, exposure=-0.5, radius=0.08, room=0),
        Light("globe", "sphere", _pose((1, 1, 1), 0.9, (-1.0, 1.0, 2.0)), intensity=7.5, radius=0.12,
              normalize=True, room=1),
        Light("sun", "distant", _pose((0.4, -1, 0.3), 2.2, (0, 0, 0)), color=(1.0, 0.97, 0.92),
              intensity=80000.0, angle=0.53),
    ]
    scene.rooms = [Room(0, -2.5, -2.0, 2.5, 2.0, 0.0, 2.8),
                   Room(1, 2.5, -2.0, 4.5, 2.0, 0.0, 2.8, kind="bathroom", lights_on=False)]
    scene.openings = [Opening("door", (2.4, -0.5, 0.0), (2.6, 0.4, 2.1), (0, 1)),
                      Opening("window", (-2.6, -0.6, 0.9), (-2.4, 0.6, 2.0), (0,))]
    scene.cameras = [Camera("view 0", (2.0, 1.5, 1.6), (0.0, 0.0, 1.0), fov_deg=62.5, room=0)]
    scene.metadata = {"preset": "unit", "seed": 5, "index": 2, "outline": [[0.0, 0.0], [7.0, 4.0]],
                      "nested": {"a": [1, 2, 3], "b": None, "c": "text"}}
    return scene


@pytest.fixture(scope="module")
def source() -> Scene:
    return build_scene()


@pytest.fixture(scope="module", params=[".usdc", ".usda"])
def restored(request, source, tmp_path_factory) -> Scene:
    path = tmp_path_factory.mktemp("rt") / f"scene{request.param}"
    write_usd(source, path, {"preset": "unit", "seed": 5, "scene_index": 2})
    with warnings.catch_warnings():
        warnings.simplefilter("error", UsdReadWarning)  # our own files read without warnings
        return read_usd(path)


def test_meshes_round_trip_exactly(source, restored):
    assert [m.name for m in restored.meshes] == [m.name for m in source.meshes]
    for a, b in zip(source.meshes, restored.meshes, strict=True):
        assert b.vertices.dtype == np.float32 and np.array_equal(a.vertices, b.vertices), a.name
        assert np.array_equal(a.faces, b.faces), a.name
        assert np.allclose(a.normals, b.normals, atol=1e-6), a.name
        assert (a.category, a.room, a.material) == (b.category, b.room, b.material)
        assert np.array_equal(a.exposed_mask(), b.exposed_mask()), a.name
        assert (a.face_albedo is None) == (b.face_albedo is None), a.name
        if a.face_albedo is not None:
            assert np.array_equal(a.face_albedo, b.face_albedo)


def test_materials_round_trip(source, restored):
    assert list(restored.materials) == list(source.materials)
    for key, a in source.materials.items():
        b = restored.materials[key]
        assert b.name == a.name
        assert np.array_equal(np.float32(a.albedo), np.float32(b.albedo)), key
        assert np.array_equal(np.float32(a.emission), np.float32(b.emission)), key
        assert (a.roughness is None) == (b.roughness is None) and (a.metallic is None) == (b.metallic is None)
        if a.roughness is not None:
            assert np.float32(a.roughness) == np.float32(b.roughness)
        if a.metallic is not None:
            assert np.float32(a.metallic) == np.float32(b.metallic)
        assert a.is_glossy == b.is_glossy and a.is_emissive == b.is_emissive
    # per-face albedo drives the same albedo per face
    for a, b in zip(source.meshes, restored.meshes, strict=True):
        assert np.allclose(a.albedo_per_face(source.material_of(a)), b.albedo_per_face(restored.material_of(b)))


def test_lights_round_trip(source, restored):
    assert len(restored.lights) == len(source.lights)
    for a, b in zip(source.lights, restored.lights, strict=True):
        assert (a.name, a.kind, a.normalize, a.room) == (b.name, b.kind, b.normalize, b.room)
        assert np.allclose(a.transform, b.transform, atol=1e-12)
        assert np.isclose(a.intensity, b.intensity, rtol=1e-7) and np.isclose(a.exposure, b.exposure, rtol=1e-7)
        assert np.allclose(a.color, b.color, rtol=1e-7)
        for size in ("width", "height", "radius", "angle"):
            assert np.isclose(getattr(a, size), getattr(b, size), rtol=1e-7), (a.name, size)
        assert np.allclose(a.radiance(), b.radiance(), rtol=1e-6)


def test_layout_data_round_trip(source, restored):
    assert restored.rooms == source.rooms
    assert restored.openings == source.openings
    assert restored.cameras == source.cameras
    assert len(restored.solids) == len(source.solids)
    for a, b in zip(source.solids, restored.solids, strict=True):
        assert type(a) is type(b) and a == b
    assert isinstance(restored.solids[0], Box) and isinstance(restored.solids[-1], Ball)
    meta = dict(restored.metadata)
    assert meta.pop("reader_warnings") == []
    assert meta == source.metadata


def test_reading_twice_after_overwrite_sees_the_new_file(tmp_path, source):
    from pxr import Usd

    path = tmp_path / "scene.usdc"
    write_usd(source, path, {})
    held = Usd.Stage.Open(str(path))  # keeps the old layer alive in OpenUSD's layer registry
    first = read_usd(path)
    changed = build_scene()
    changed.meshes = changed.meshes[:2]
    write_usd(changed, path, {})
    second = read_usd(path)
    assert len(first.meshes) == len(source.meshes) and len(second.meshes) == 2
    assert held.GetPrimAtPath("/World/Geometry").IsValid()


@pytest.mark.slow
def test_million_triangles_write_fast_and_round_trip(tmp_path):
    scene = Scene(materials={"m": Material("m")})
    for i in range(4):
        soup = TriSoup()
        add_box(soup, (3.0 * i, 0, 0), (2, 2, 2), density=102)
        mesh = soup.to_mesh(f"box{i}", "m", "object")
        mesh.face_albedo = np.random.default_rng(i).uniform(0, 1, (mesh.num_faces, 3)).astype(np.float32)
        scene.meshes.append(mesh)
    assert scene.num_triangles >= 1_000_000
    path = tmp_path / "big.usdc"
    t0 = time.perf_counter()
    write_usd(scene, path, {})
    elapsed = time.perf_counter() - t0
    assert elapsed < 10.0, f"writing {scene.num_triangles} triangles took {elapsed:.1f} s"
    back = read_usd(path)
    assert back.num_triangles == scene.num_triangles
    assert np.array_equal(back.meshes[-1].vertices, scene.meshes[-1].vertices)
    assert np.array_equal(back.meshes[-1].face_albedo, scene.meshes[-1].face_albedo)
