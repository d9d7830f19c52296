"""write_usd: stage layout, schemas, material patterns, provenance, determinism, validity."""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from pxr import Usd, UsdGeom, UsdLux, UsdShade

from gi_bench.errors import UsageError
from gi_bench.generators.geometry import TriSoup, add_box, add_cylinder
from gi_bench.scene import Camera, Light, Material, Opening, Room, Scene
from gi_bench.usd import validate_stage, write_usd

PROVENANCE = {
    "gi_bench_version": "0.1.0",
    "preset": "tiny",
    "seed": 7,
    "scene_index": 3,
    "config": {"rooms": {"min": 1, "max": 3}, "materials": ["a", "b"], "glossy": False},
}


def _rotation(axis, angle: float) -> np.ndarray:
    x, y, z = np.asarray(axis, float) / np.linalg.norm(axis)
    c, s = math.cos(angle), math.sin(angle)
    return np.array([
        [c + x * x * (1 - c), x * y * (1 - c) - z * s, x * z * (1 - c) + y * s],
        [y * x * (1 - c) + z * s, c + y * y * (1 - c), y * z * (1 - c) - x * s],
        [z * x * (1 - c) - y * s, z * y * (1 - c) + x * s, c + z * z * (1 - c)],
    ])


def _pose(axis, angle, t) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _rotation(axis, angle)
    m[:3, 3] = t
    return m


def make_scene() -> Scene:
    scene = Scene()
    scene.materials = {
        "wall white": Material("wall white", (0.8, 0.8, 0.75)),
        "glossy": Material("glossy", (0.3, 0.2, 0.1), roughness=0.25, metallic=0.5),
        "lamp": Material("lamp", (0.9, 0.9, 0.9), emission=(12.0, 10.0, 8.0)),
        "patterned": Material("patterned", (0.5, 0.4, 0.3)),
    }
    soup = TriSoup()
    add_box(soup, (0, 0, 1.5), (4, 3, 3), density=1, exposed={"-z": False})
    scene.meshes.append(soup.to_mesh("room 0/walls", "wall white", "wall", room=0))
    soup = TriSoup()
    add_box(soup, (1, 0.5, 0.4), (1.2, 0.6, 0.8), yaw=0.4, density=3)
    table = soup.to_mesh("table", "patterned", "table", room=0)
    table.face_albedo = np.random.default_rng(0).uniform(0.05, 0.95, (table.num_faces, 3)).astype(np.float32)
    scene.meshes.append(table)
    soup = TriSoup()
    add_cylinder(soup, (-1, -1, 0.5), 0.2, 1.0, density=2)
    scene.meshes.append(soup.to_mesh("lamp", "lamp", "lamp", room=0))
    soup = TriSoup()
    add_cylinder(soup, (-1, 1, 0.3), 0.3, 0.6, density=2, inner_radius=0.1)
    scene.meshes.append(soup.to_mesh("vase", "glossy", "decor", room=1))
    scene.lights = [
        Light("ceiling panel", "rect", _pose((1, 0, 0), 0.1, (0, 0, 2.95)), color=(1.0, 0.9, 0.8),
              intensity=20.0, exposure=1.0, normalize=True, width=1.2, height=0.6, room=0),
        Light("spot disk", "disk", _pose((0, 1, 1), 0.6, (1, 0, 2.5)), intensity=5.0, radius=0.15),
        Light("bulb", "sphere", _pose((1, 1, 0), 0.3, (0, 1, 2)), intensity=3.0, radius=0.05, normalize=True),
        Light("sun", "distant", _pose((1, 2, 3), 1.1, (0, 0, 0)), intensity=5000.0, angle=0.53),
    ]
    scene.rooms = [Room(0, -2, -1.5, 2, 1.5, 0, 3), Room(1, 2, -1.5, 4, 1.5, 0, 3, kind="bath")]
    scene.openings = [Opening("door", (1.9, 0.0, 0.0), (2.1, 0.9, 2.1), (0, 1))]
    scene.cameras = [Camera("cam", (1.0, 1.0, 1.6), (0.0, 0.0, 1.0), fov_deg=55.0)]
    scene.metadata = {"preset": "tiny", "outline": [[0, 0], [4, 3]], "ceiling_height": 3.0}
    return scene


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> tuple[Scene, Path, Usd.Stage]:
    scene = make_scene()
    path = tmp_path_factory.mktemp("writer") / "scene.usdc"
    write_usd(scene, path, PROVENANCE)
    stage = Usd.Stage.Open(str(path))
    return scene, path, stage


def test_stage_metadata(written):
    _, _, stage = written
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.HasAuthoredMetadata("upAxis") and stage.HasAuthoredMetadata("metersPerUnit")
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    default = stage.GetDefaultPrim()
    assert default.GetPath() == "/World" and default.IsA(UsdGeom.Xform)
    assert Usd.ModelAPI(default).GetKind() in ("component", "assembly")


def test_meshes_have_the_required_attributes(written):
    scene, _, stage = written
    prims = stage.GetPrimAtPath("/World/Geometry").GetChildren()
    assert [p.GetAttribute("gibench:name").Get() for p in prims] == [m.name for m in scene.meshes]
    for prim, mesh in zip(prims, scene.meshes, strict=True):
        assert prim.IsA(UsdGeom.Mesh)
        usd = UsdGeom.Mesh(prim)
        counts = np.asarray(usd.GetFaceVertexCountsAttr().Get())
        assert counts.shape == (mesh.num_faces,) and np.all(counts == 3)
        assert np.array_equal(np.asarray(usd.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3), mesh.faces)
        assert np.array_equal(np.asarray(usd.GetPointsAttr().Get()), mesh.vertices)
        assert np.array_equal(np.asarray(usd.GetNormalsAttr().Get()), mesh.normals)
        assert usd.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
        extent = np.asarray(usd.GetExtentAttr().Get())
        assert np.array_equal(extent, np.stack([mesh.vertices.min(0), mesh.vertices.max(0)]))
        assert usd.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
        assert usd.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded
        assert prim.GetAttribute("gibench:category").Get() == mesh.category
        assert prim.GetAttribute("gibench:room").Get() == mesh.room
        exposed = UsdGeom.PrimvarsAPI(prim).GetPrimvar("gibench:exposed")
        assert exposed.GetInterpolation() == UsdGeom.Tokens.uniform
        assert np.array_equal(np.asarray(exposed.Get(), bool), mesh.exposed)
    # names are sanitised into valid, unique prim names
    assert prims[0].GetName() == "room_0_walls"


def test_materials_are_bound_with_the_binding_api(written):
    scene, _, stage = written
    for prim, mesh in zip(stage.GetPrimAtPath("/World/Geometry").GetChildren(), scene.meshes, strict=True):
        assert prim.HasAPI(UsdShade.MaterialBindingAPI)
        bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        assert bound.GetPrim().GetAttribute("gibench:key").Get() == mesh.material
        assert str(bound.GetPath()).startswith("/World/Looks/")


def _surface(stage, name) -> UsdShade.Shader:
    material = UsdShade.Material(stage.GetPrimAtPath(f"/World/Looks/{name}"))
    shader, _, _ = material.ComputeSurfaceSource()
    assert shader.GetShaderId() == "UsdPreviewSurface"
    return shader


def test_diffuse_material_is_lambertian_and_glossy_is_not(written):
    _, _, stage = written
    diffuse = _surface(stage, "wall_white")
    assert diffuse.GetInput("useSpecularWorkflow").Get() == 1
    assert tuple(diffuse.GetInput("specularColor").Get()) == (0.0, 0.0, 0.0)
    assert diffuse.GetInput("roughness").Get() == 1.0
    assert np.allclose(diffuse.GetInput("diffuseColor").Get(), (0.8, 0.8, 0.75))
    glossy = _surface(stage, "glossy")
    assert glossy.GetInput("useSpecularWorkflow").Get() == 0
    assert glossy.GetInput("roughness").Get() == pytest.approx(0.25)
    assert glossy.GetInput("metallic").Get() == pytest.approx(0.5)
    lamp = _surface(stage, "lamp")
    assert np.allclose(lamp.GetInput("emissiveColor").Get(), (12.0, 10.0, 8.0))


def test_per_face_albedo_is_uniform_display_color_read_by_a_primvar_reader(written):
    scene, _, stage = written
    table = stage.GetPrimAtPath("/World/Geometry/table")
    color = UsdGeom.Mesh(table).GetDisplayColorPrimvar()
    assert color.GetInterpolation() == UsdGeom.Tokens.uniform
    assert np.array_equal(np.asarray(color.Get()), scene.meshes[1].face_albedo)
    diffuse = _surface(stage, "patterned").GetInput("diffuseColor")
    source, output, _ = diffuse.GetConnectedSource()
    reader = UsdShade.Shader(source.GetPrim())
    assert output == "result"
    assert reader.GetShaderId() == "UsdPrimvarReader_float3"
    assert reader.GetInput("varname").Get() == "displayColor"
    assert np.allclose(reader.GetInput("fallback").Get(), (0.5, 0.4, 0.3))
    # meshes without per-face albedo author no displayColor and keep constant diffuse colours
    assert not UsdGeom.Mesh(stage.GetPrimAtPath("/World/Geometry/lamp")).GetDisplayColorPrimvar().HasValue()
    assert not _surface(stage, "lamp").GetInput("diffuseColor").HasConnectedSource()


def test_lights_have_usdlux_attributes_and_one_transform_op(written):
    scene, _, stage = written
    prims = stage.GetPrimAtPath("/World/Lights").GetChildren()
    schemas = {"rect": UsdLux.RectLight, "disk": UsdLux.DiskLight, "sphere": UsdLux.SphereLight,
               "distant": UsdLux.DistantLight}
    for prim, light in zip(prims, scene.lights, strict=True):
        assert prim.IsA(schemas[light.kind])
        assert prim.GetAttribute("gibench:name").Get() == light.name
        api = UsdLux.LightAPI(prim)
        assert api.GetIntensityAttr().Get() == pytest.approx(light.intensity)
        assert api.GetExposureAttr().Get() == pytest.approx(light.exposure)
        assert np.allclose(api.GetColorAttr().Get(), light.color)
        assert api.GetNormalizeAttr().Get() == light.normalize
        ops = UsdGeom.Xformable(prim).GetOrderedXformOps()
        assert [op.GetOpType() for op in ops] == [UsdGeom.XformOp.TypeTransform]
        assert np.allclose(np.array(ops[0].Get()).T, light.transform)
    assert UsdLux.RectLight(prims[0]).GetWidthAttr().Get() == pytest.approx(1.2)
    assert UsdLux.RectLight(prims[0]).GetHeightAttr().Get() == pytest.approx(0.6)
    assert UsdLux.DiskLight(prims[1]).GetRadiusAttr().Get() == pytest.approx(0.15)
    assert UsdLux.SphereLight(prims[2]).GetRadiusAttr().Get() == pytest.approx(0.05)
    assert UsdLux.DistantLight(prims[3]).GetAngleAttr().Get() == pytest.approx(0.53)


def test_provenance_is_in_custom_layer_data(written):
    scene, _, stage = written
    data = stage.GetRootLayer().customLayerData
    assert json.loads(data["gibench:provenance"]) == PROVENANCE
    assert data["gibench:preset"] == "tiny"
    assert data["gibench:seed"] == 7
    assert data["gibench:sceneIndex"] == 3
    assert data["gibench:version"]
    stored = json.loads(data["gibench:scene"])
    assert stored["metadata"] == scene.metadata
    assert len(stored["rooms"]) == 2 and stored["openings"][0]["kind"] == "door"


@pytest.mark.parametrize("suffix", [".usdc", ".usda"])
def test_output_is_byte_deterministic(tmp_path, suffix):
    digests = set()
    for k in range(2):
        path = tmp_path / f"run{k}" / f"scene{suffix}"  # different folders: nothing path-dependent
        write_usd(make_scene(), path, PROVENANCE)
        digests.add(hashlib.sha256(path.read_bytes()).hexdigest())
    assert len(digests) == 1
    if suffix == ".usda":
        text = (tmp_path / "run0" / f"scene{suffix}").read_text()
        assert str(tmp_path) not in text and "run0" not in text


def test_output_is_identical_across_processes(tmp_path):
    """A fresh interpreter (other hash seed, other cwd) writes the same bytes."""
    here = tmp_path / "here.usdc"
    write_usd(make_scene(), here, PROVENANCE)
    script = textwrap.dedent(f"""
        import importlib.util, sys
        spec = importlib.util.spec_from_file_location("writer_tests", {str(Path(__file__).resolve())!r})
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        from gi_bench.usd import write_usd
        write_usd(module.make_scene(), sys.argv[1], module.PROVENANCE)
    """)
    there = tmp_path / "sub" / "there.usdc"
    env = dict(os.environ, PYTHONHASHSEED="12345")
    subprocess.run([sys.executable, "-c", script, str(there)], check=True, cwd=tmp_path, env=env)
    assert here.read_bytes() == there.read_bytes()


def test_written_stage_passes_every_validator(written, tmp_path):
    _, path, _ = written
    assert validate_stage(path) == []
    text = tmp_path / "scene.usda"
    write_usd(make_scene(), text, PROVENANCE)
    assert validate_stage(text) == []


def test_duplicate_names_stay_unique_and_are_kept(tmp_path):
    scene = make_scene()
    scene.meshes[1].name = "room 0/walls"  # sanitises to the same prim name as mesh 0
    scene.meshes[2].name = "room_0_walls"
    path = tmp_path / "dup.usda"
    write_usd(scene, path, {})
    stage = Usd.Stage.Open(str(path))
    prims = stage.GetPrimAtPath("/World/Geometry").GetChildren()
    assert len({p.GetName() for p in prims}) == len(prims)
    assert [p.GetAttribute("gibench:name").Get() for p in prims][:3] == ["room 0/walls"] * 2 + ["room_0_walls"]


def test_unsupported_suffix_is_a_usage_error(tmp_path):
    with pytest.raises(UsageError, match=r"\.obj"):
        write_usd(make_scene(), tmp_path / "scene.obj", {})


def test_usd_suffix_is_binary_crate(tmp_path):
    path = tmp_path / "scene.usd"
    write_usd(make_scene(), path, {})
    assert path.read_bytes()[:8] == b"PXR-USDC"
    assert not list(tmp_path.glob(".tmp-*"))
