"""read_usd on stages gi-bench did not write: third-party data and synthetic edge cases."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade, Vt

from gi_bench.errors import UsageError
from gi_bench.scene import Scene
from gi_bench.usd import UsdReadWarning, read_usd, write_usd

EXTERNAL = Path(__file__).resolve().parents[2].parent / "shared" / "external"
CAR_KIT = EXTERNAL / "usd-mini-car-kit"


def read_quiet(path) -> tuple[Scene, list[str]]:
    """read_usd, returning the UsdReadWarning messages it emitted."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = read_usd(path)
    emitted = [str(w.message) for w in caught if issubclass(w.category, UsdReadWarning)]
    assert emitted == scene.metadata["reader_warnings"]
    return scene, emitted


def new_stage(path: Path, up: str = "Z", mpu: float = 1.0) -> Usd.Stage:
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, mpu)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    return stage


def cube(center=(0.0, 0.0, 0.0), size=1.0) -> tuple[np.ndarray, list[list[int]]]:
    """8 corners and 6 outward, counter-clockwise (right-handed) quads."""
    c = np.asarray(center, float)
    pts = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    pts = c + (pts - 0.5) * size
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    for q in quads:  # make sure they face outward
        n = np.cross(pts[q[1]] - pts[q[0]], pts[q[2]] - pts[q[0]])
        assert np.dot(n, pts[q].mean(0) - c) > 0
    return pts, quads


def define_mesh(stage, path, points, polys, orientation=None, subdivision="none") -> UsdGeom.Mesh:
    mesh = UsdGeom.Mesh.Define(stage, path)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(points, np.float32)))
    mesh.CreateFaceVertexCountsAttr([len(p) for p in polys])
    mesh.CreateFaceVertexIndicesAttr([int(i) for p in polys for i in p])
    if subdivision is not None:
        mesh.CreateSubdivisionSchemeAttr(subdivision)
    if orientation:
        mesh.CreateOrientationAttr(orientation)
    return mesh


def preview_material(stage, path, diffuse=(0.5, 0.5, 0.5), **inputs) -> UsdShade.Material:
    material = UsdShade.Material.Define(stage, path)
    shader = UsdShade.Shader.Define(stage, f"{path}/Surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    if diffuse is not None:
        shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(*diffuse))
    types = {"roughness": Sdf.ValueTypeNames.Float, "metallic": Sdf.ValueTypeNames.Float,
             "useSpecularWorkflow": Sdf.ValueTypeNames.Int, "specularColor": Sdf.ValueTypeNames.Color3f,
             "emissiveColor": Sdf.ValueTypeNames.Color3f}
    for name, value in inputs.items():
        shader.CreateInput(name, types[name]).Set(Gf.Vec3f(*value) if isinstance(value, tuple) else value)
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    return material


def bind(prim, material) -> None:
    UsdShade.MaterialBindingAPI.Apply(prim if isinstance(prim, Usd.Prim) else prim.GetPrim()).Bind(material)


def srgb_to_linear(c):
    c = np.asarray(c, float)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def assert_outward(scene: Scene, center) -> None:
    for mesh in scene.meshes:
        tri = mesh.vertices[mesh.faces].astype(float)
        outward = tri.mean(axis=1) - np.asarray(center)
        assert np.all(np.einsum("fc,fc->f", mesh.face_normals(), outward) > 0), mesh.name
        corner_out = tri - np.asarray(center)
        assert np.all(np.einsum("fkc,fkc->fk", mesh.normals[mesh.faces], corner_out) > 0), mesh.name


# --- third-party data: the USD Mini Car Kit ----------------------------------------------------


def _car_kit() -> Path:
    if not CAR_KIT.is_dir():
        pytest.skip(f"external test data not found at {CAR_KIT}")
    return CAR_KIT


def _independent_triangles(stage: Usd.Stage) -> int:
    total = 0
    for prim in Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdGeom.Mesh):
            counts = np.asarray(UsdGeom.Mesh(prim).GetFaceVertexCountsAttr().Get())
            total += int((counts - 2).sum())
    return total


def _assert_warnings_name_prims(stage: Usd.Stage, messages: list[str]) -> None:
    for message in messages:
        path, sep, _ = message.partition(": ")
        assert sep and path.startswith("/"), message
        assert path == "/" or stage.GetPrimAtPath(path).IsValid(), message


@pytest.fixture(scope="module")
def vehicle_variants():
    path = _car_kit() / "assets" / "vehicles" / "vehicleVariants.usda"
    scene, emitted = read_quiet(path)
    return path, scene, emitted, Usd.Stage.Open(str(path))


def test_car_kit_is_converted_to_z_up(vehicle_variants):
    _, scene, _, stage = vehicle_variants
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    # independent bounds: every composed mesh's points through its world matrix, in Y-up units
    xf_cache = UsdGeom.XformCache()
    world_points = []
    for prim in Usd.PrimRange.Stage(stage, Usd.TraverseInstanceProxies()):
        if prim.IsA(UsdGeom.Mesh):
            m = np.array(xf_cache.GetLocalToWorldTransform(prim))  # row-vector convention
            pts = np.asarray(UsdGeom.Mesh(prim).GetPointsAttr().Get(), float)
            world_points.append(pts @ m[:3, :3] + m[3, :3])
    allp = np.concatenate(world_points)
    src_lo, src_hi = allp.min(0), allp.max(0)
    lo, hi = scene.bounds()
    size = np.linalg.norm(src_hi - src_lo)
    # (x, y, z) Y-up -> (x, -z, y) Z-up
    assert np.allclose(lo, [src_lo[0], -src_hi[2], src_lo[1]], atol=1e-3 * size)
    assert np.allclose(hi, [src_hi[0], -src_lo[2], src_hi[1]], atol=1e-3 * size)
    extent = hi - lo
    assert extent[2] < extent[1]  # a vehicle is longer (now along Y) than it is tall (now along Z)
    # the body's floor lies on z = 0 (the wheels of this asset reach below it)
    body = [m for m in scene.meshes if scene.metadata["mesh_prims"][m.name].endswith("/geo/tractor")]
    assert body
    body_lo = min(float(m.vertices[:, 2].min()) for m in body)
    assert abs(body_lo) < 1e-3 * size


def test_car_kit_variant_selection_and_triangle_count(vehicle_variants):
    _, scene, _, stage = vehicle_variants
    assert scene.num_triangles == _independent_triangles(stage)
    sources = scene.metadata["mesh_prims"].values()
    assert all("/tractorFullAsset/" in p for p in sources)  # the authored variant selection
    # wheels come from referenced assets: 4 of them
    assert len({p.split("/")[3] for p in sources if "/wheel" in p}) == 4


def test_car_kit_other_variant_through_a_reference(tmp_path):
    kit = _car_kit()
    path = tmp_path / "pick.usda"
    stage = new_stage(path, up="Y")
    car = stage.DefinePrim("/World/car")
    car.GetReferences().AddReference(str(kit / "assets" / "vehicles" / "vehicleVariants.usda"))
    car.GetVariantSets().GetVariantSet("wheels").SetVariantSelection("sedan")
    stage.Save()
    scene, emitted = read_quiet(path)
    assert scene.num_triangles == _independent_triangles(Usd.Stage.Open(str(path)))
    assert all("/sedanFullAsset/" in p for p in scene.metadata["mesh_prims"].values())
    _assert_warnings_name_prims(Usd.Stage.Open(str(path)), emitted)


def test_car_kit_textures_give_per_face_albedo(vehicle_variants):
    _, scene, _, _ = vehicle_variants
    body = [m for m in scene.meshes if scene.metadata["mesh_prims"][m.name].endswith("/geo/tractor")]
    assert all(m.face_albedo is not None for m in body)
    albedo = np.concatenate([m.face_albedo for m in body])
    assert np.all((albedo >= 0) & (albedo <= 1))
    assert len(np.unique(albedo.round(4), axis=0)) > 1  # not one constant colour
    # the red body panels carry the sRGB-decoded colour of red.jpg
    red_texture = np.asarray(Image.open(CAR_KIT / "textures" / "global-colors" / "red.jpg").convert("RGB"))
    expected = srgb_to_linear(red_texture.reshape(-1, 3).mean(0) / 255.0)
    red = [m for m in body if m.material == "redMaterial"]
    assert red and np.allclose(red[0].face_albedo, expected, atol=2e-3)
    assert np.allclose(scene.materials["redMaterial"].albedo, expected, atol=2e-3)


def test_car_kit_textured_asset_and_warnings_name_prims(vehicle_variants):
    kit = _car_kit()
    path = kit / "assets" / "vehicles" / "sedan" / "asset" / "sedanFullAsset.usda"
    scene, emitted = read_quiet(path)
    stage = Usd.Stage.Open(str(path))
    assert scene.num_triangles == _independent_triangles(stage)
    textured = [m for m in scene.meshes if m.face_albedo is not None]
    assert textured and all(np.all((m.face_albedo >= 0) & (m.face_albedo <= 1)) for m in textured)
    assert len({tuple(m.face_albedo[0].round(4)) for m in textured}) > 2
    _assert_warnings_name_prims(stage, emitted)
    _, _, variant_warnings, variant_stage = vehicle_variants
    _assert_warnings_name_prims(variant_stage, variant_warnings)
    for mesh in scene.meshes:  # the scene.py winding rule holds after conversion
        dots = np.einsum("fkc,fc->fk", mesh.normals[mesh.faces], mesh.face_normals())
        assert np.all((dots > 0) | (np.linalg.norm(mesh.face_normals(), axis=1) == 0)[:, None])


# --- frames, units, instancing ------------------------------------------------------------------


def test_y_up_centimetres_become_z_up_metres(tmp_path):
    path = tmp_path / "cm.usda"
    stage = new_stage(path, up="Y", mpu=0.01)
    pts, quads = cube(center=(50, 350, -450), size=100)  # y is up in this stage
    define_mesh(stage, "/World/box", pts, quads)
    stage.Save()
    scene, _ = read_quiet(path)
    lo, hi = scene.bounds()
    assert np.allclose(hi - lo, [1, 1, 1], atol=1e-6)
    assert np.allclose(lo, [0.0, 4.0, 3.0], atol=1e-6)  # (x, -z, y) * 0.01
    assert np.isclose(sum(m.face_areas().sum() for m in scene.meshes), 6.0)
    assert_outward(scene, (0.5, 4.5, 3.5))


def test_instances_are_expanded_at_their_transforms(tmp_path):
    path = tmp_path / "inst.usda"
    stage = new_stage(path)
    proto = stage.CreateClassPrim("/_prototypes")
    UsdGeom.Xform.Define(stage, "/_prototypes/crate")
    pts, quads = cube()
    define_mesh(stage, "/_prototypes/crate/geom", pts, quads)
    material = preview_material(stage, "/_prototypes/crate/red", diffuse=(0.8, 0.1, 0.1))
    bind(stage.GetPrimAtPath("/_prototypes/crate/geom"), material)
    assert proto
    for name, offset in (("a", (0, 0, 0)), ("b", (10, 0, 5))):
        inst = UsdGeom.Xform.Define(stage, f"/World/{name}")
        inst.GetPrim().GetReferences().AddInternalReference("/_prototypes/crate")
        inst.GetPrim().SetInstanceable(True)
        inst.AddTranslateOp().Set(Gf.Vec3d(*offset))
    stage.Save()
    assert Usd.Stage.Open(str(path)).GetPrimAtPath("/World/b").IsInstance()
    scene, _ = read_quiet(path)
    assert len(scene.meshes) == 2 and scene.num_triangles == 24
    centres = sorted(tuple(np.round(m.vertices.mean(0), 6)) for m in scene.meshes)
    assert centres == [(0.0, 0.0, 0.0), (10.0, 0.0, 5.0)]
    assert {scene.material_of(m).albedo for m in scene.meshes} == {(0.8, 0.1, 0.1)}


# --- polygons, winding, normals ---------------------------------------------------------------


def test_quads_and_pentagon_are_triangulated_with_area_preserved(tmp_path):
    path = tmp_path / "ngon.usda"
    stage = new_stage(path)
    quad = [(0, 0, 0), (2, 0, 0), (2, 1, 0), (0, 1, 0)]
    ang = np.deg2rad(90 + 72 * np.arange(5))
    pentagon = [(5 + math.cos(a), math.sin(a), 0.0) for a in ang]
    tri = [(0, 3, 0), (1, 3, 0), (0, 4, 0)]
    points = quad + pentagon + tri
    define_mesh(stage, "/World/flat", points, [[0, 1, 2, 3], [4, 5, 6, 7, 8], [9, 10, 11]])
    stage.Save()
    scene, _ = read_quiet(path)
    (mesh,) = scene.meshes
    assert mesh.num_faces == 2 + 3 + 1
    expected = 2.0 + 2.5 * math.sin(math.radians(72)) + 0.5
    assert math.isclose(mesh.face_areas().sum(), expected, rel_tol=1e-6)
    assert np.allclose(mesh.face_normals(), [0, 0, 1])
    assert np.allclose(mesh.normals, [0, 0, 1])


@pytest.mark.parametrize("normals", [None, "vertex", "faceVarying"])
@pytest.mark.parametrize("case", ["leftHanded", "mirrored", "leftHanded+mirrored"])
def test_left_handed_and_mirrored_meshes_face_outward(tmp_path, case, normals):
    path = tmp_path / "hand.usda"
    stage = new_stage(path)
    center = np.array([3.0, 1.0, 2.0])
    pts, quads = cube(center=center, size=2.0)
    left = case.startswith("leftHanded")
    polys = [q[::-1] for q in quads] if left else quads
    parent = UsdGeom.Xform.Define(stage, "/World/mirror")
    if "mirrored" in case:
        parent.AddScaleOp().Set(Gf.Vec3f(-1.0, 1.0, 1.0))
    mesh = define_mesh(stage, "/World/mirror/box", pts, polys, orientation="leftHanded" if left else None)
    if normals == "vertex":
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(((pts - center) / np.sqrt(3)).astype(np.float32)))
        mesh.SetNormalsInterpolation("vertex")
    elif normals == "faceVarying":
        per_corner = []
        for q in polys:
            n = pts[q].mean(0) - center
            per_corner += [n / np.linalg.norm(n)] * 4
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.asarray(per_corner, np.float32)))
        mesh.SetNormalsInterpolation("faceVarying")
    stage.Save()
    scene, emitted = read_quiet(path)
    assert not any("disagreed" in w for w in emitted), emitted
    world_center = center * ([-1, 1, 1] if "mirrored" in case else 1)
    assert_outward(scene, world_center)


@pytest.mark.parametrize("interp, where, expected_vertices", [
    ("faceVarying", "attribute", 24), ("uniform", "primvar", 24), ("vertex", "primvar", 8),
    ("constant", "attribute", 8),
])
def test_normal_interpolations(tmp_path, interp, where, expected_vertices):
    path = tmp_path / "normals.usda"
    stage = new_stage(path)
    pts, quads = cube(size=2.0)
    if interp == "constant":  # a single upward quad
        pts, quads = pts, [quads[1]]
    mesh = define_mesh(stage, "/World/box", pts, quads)
    face_n = [pts[q].mean(0) / np.linalg.norm(pts[q].mean(0)) for q in quads]
    values = {"faceVarying": [n for n in face_n for _ in range(4)], "uniform": face_n,
              "vertex": list(pts / np.linalg.norm(pts, axis=1, keepdims=True)), "constant": [face_n[0]]}[interp]
    values = np.asarray(values, np.float32)
    if where == "attribute":
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(values))
        mesh.SetNormalsInterpolation(interp)
    else:  # indexed primvars:normals, which wins over the attribute
        unique, indices = np.unique(values, axis=0, return_inverse=True)
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("normals", Sdf.ValueTypeNames.Normal3fArray, interp)
        pv.Set(Vt.Vec3fArray.FromNumpy(unique.astype(np.float32)))
        pv.SetIndices(Vt.IntArray.FromNumpy(indices.reshape(-1).astype(np.int32)))
        mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(-np.ones((len(pts), 3), np.float32)))
    stage.Save()
    scene, emitted = read_quiet(path)
    (out,) = scene.meshes
    assert len(out.vertices) == expected_vertices
    assert not any("disagreed" in w for w in emitted)
    if interp in ("faceVarying", "uniform", "constant"):
        assert np.allclose(out.normals[out.faces], out.face_normals()[:, None, :], atol=1e-6)
    else:
        assert np.allclose(out.normals, pts / np.linalg.norm(pts, axis=1, keepdims=True), atol=1e-6)


def test_inverted_normals_are_made_to_agree_with_the_winding(tmp_path):
    path = tmp_path / "inverted.usda"
    stage = new_stage(path)
    pts, quads = cube(size=2.0)
    mesh = define_mesh(stage, "/World/box", pts, quads)
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy((-pts / np.sqrt(3)).astype(np.float32)))
    mesh.SetNormalsInterpolation("vertex")
    stage.Save()
    scene, emitted = read_quiet(path)
    assert any(w.startswith("/World/box: normals disagreed") for w in emitted)
    assert len(scene.meshes[0].vertices) == 8  # flipped in place, layout kept
    assert_outward(scene, (0, 0, 0))


# --- materials ---------------------------------------------------------------------------------


def _textured_scene(tmp_path: Path) -> Path:
    """A root stage referencing a material layer in another folder that uses a texture.

    The texture is 8x8 with four uniform 4x4 blocks; each of four quads maps inside one block.
    """
    blocks = {(0, 0): (200, 30, 30), (1, 0): (30, 200, 30), (0, 1): (30, 30, 200), (1, 1): (250, 250, 20)}
    img = np.zeros((8, 8, 3), np.uint8)
    for (bx, by), colour in blocks.items():  # by = 0 is the bottom (t < 0.5) half of the image
        img[(1 - by) * 4:(2 - by) * 4, bx * 4:(bx + 1) * 4] = colour
    (tmp_path / "textures").mkdir()
    Image.fromarray(img).save(tmp_path / "textures" / "blocks.png")

    (tmp_path / "materials").mkdir()
    lib = Usd.Stage.CreateNew(str(tmp_path / "materials" / "lib.usda"))
    lib.SetDefaultPrim(UsdGeom.Scope.Define(lib, "/Looks").GetPrim())
    for name, space, scale, bias in (("srgb", "auto", (1, 1, 1, 1), (0, 0, 0, 0)),
                                      ("raw", "raw", (0.5, 0.5, 0.5, 1), (0.1, 0.1, 0.1, 0))):
        material = preview_material(lib, f"/Looks/{name}", diffuse=None)
        surface = UsdShade.Shader(lib.GetPrimAtPath(f"/Looks/{name}/Surface"))
        tex = UsdShade.Shader.Define(lib, f"/Looks/{name}/Texture")
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set("../textures/blocks.png")
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set(space)
        tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*scale))
        tex.CreateInput("bias", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*bias))
        st = UsdShade.Shader.Define(lib, f"/Looks/{name}/ST")
        st.CreateIdAttr("UsdPrimvarReader_float2")
        st.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(
            st.CreateOutput("result", Sdf.ValueTypeNames.Float2))
        surface.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
            tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
        assert material
    lib.Save()

    path = tmp_path / "scene.usda"
    stage = new_stage(path)
    stage.DefinePrim("/World/Looks").GetReferences().AddReference("./materials/lib.usda")
    for k, name in enumerate(("srgb", "raw")):
        points, polys, uvs = [], [], []
        for q, ((bx, by), _) in enumerate(sorted(blocks.items())):
            base = len(points)
            x0, y0 = 2.0 * q, 3.0 * k
            points += [(x0, y0, 0), (x0 + 1, y0, 0), (x0 + 1, y0 + 1, 0), (x0, y0 + 1, 0)]
            polys.append([base, base + 1, base + 2, base + 3])
            wrap = 1.0 if q == 3 else 0.0  # st beyond 1 repeats
            u0, v0 = 0.5 * bx + 0.1 + wrap, 0.5 * by + 0.1
            uvs += [(u0, v0), (u0 + 0.3, v0), (u0 + 0.3, v0 + 0.3), (u0, v0 + 0.3)]
        mesh = define_mesh(stage, f"/World/{name}_quads", points, polys)
        pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar("st", Sdf.ValueTypeNames.TexCoord2fArray,
                                                     UsdGeom.Tokens.faceVarying)
        pv.Set(Vt.Vec2fArray.FromNumpy(np.asarray(uvs, np.float32)))
        bind(mesh, UsdShade.Material(stage.GetPrimAtPath(f"/World/Looks/{name}")))
    stage.Save()
    return path


def test_uv_texture_becomes_per_face_albedo(tmp_path):
    path = _textured_scene(tmp_path)
    scene, emitted = read_quiet(path)
    assert not emitted, emitted
    by_name = {m.name: m for m in scene.meshes}
    blocks = [(200, 30, 30), (30, 30, 200), (30, 200, 30), (250, 250, 20)]  # sorted (bx, by) order
    srgb = np.repeat(srgb_to_linear(np.asarray(blocks) / 255.0), 2, axis=0)  # 2 triangles per quad
    assert np.allclose(by_name["srgb_quads"].face_albedo, srgb, atol=1e-5)
    raw = np.repeat(np.asarray(blocks) / 255.0 * 0.5 + 0.1, 2, axis=0)
    assert np.allclose(by_name["raw_quads"].face_albedo, raw, atol=1e-5)
    # the material's constant albedo is the texture mean
    assert np.allclose(scene.materials["srgb"].albedo, srgb.mean(0), atol=1e-5)


def test_missing_texture_warns_and_falls_back(tmp_path):
    path = _textured_scene(tmp_path)
    (tmp_path / "textures" / "blocks.png").unlink()
    scene, emitted = read_quiet(path)
    assert any(w.startswith("/World/Looks/srgb/Texture: ") and "not found" in w for w in emitted), emitted
    assert all(m.face_albedo is None for m in scene.meshes)
    assert np.allclose(scene.materials["srgb"].albedo, 0.5)


def test_primvar_reader_display_color_and_unbound_meshes(tmp_path):
    path = tmp_path / "colors.usda"
    stage = new_stage(path)
    pts, quads = cube()
    # material reading a vertex-interpolated displayColor through UsdPrimvarReader_float3
    material = preview_material(stage, "/World/Looks/vc", diffuse=None)
    reader = UsdShade.Shader.Define(stage, "/World/Looks/vc/Reader")
    reader.CreateIdAttr("UsdPrimvarReader_float3")
    reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("displayColor")
    UsdShade.Shader(stage.GetPrimAtPath("/World/Looks/vc/Surface")).CreateInput(
        "diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        reader.CreateOutput("result", Sdf.ValueTypeNames.Float3))
    colors = np.random.default_rng(1).uniform(0, 1, (8, 3)).astype(np.float32)
    vc = define_mesh(stage, "/World/vertex_colored", pts, quads)
    vc.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex).Set(Vt.Vec3fArray.FromNumpy(colors))
    bind(vc, material)
    # no material, uniform displayColor
    plain = define_mesh(stage, "/World/unbound", pts + 3, quads)
    face_colors = np.random.default_rng(2).uniform(0, 1, (6, 3)).astype(np.float32)
    plain.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform).Set(Vt.Vec3fArray.FromNumpy(face_colors))
    # neither material nor displayColor
    define_mesh(stage, "/World/bare", pts + 6, quads)
    stage.Save()
    scene, emitted = read_quiet(path)
    meshes = {m.name: m for m in scene.meshes}
    tri_vertices = []  # each output triangle's source vertex ids, in fan order
    for q in quads:
        tri_vertices += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
    assert np.allclose(meshes["vertex_colored"].face_albedo, colors[np.asarray(tri_vertices)].mean(1), atol=1e-6)
    assert np.allclose(meshes["unbound"].face_albedo, np.repeat(face_colors, 2, axis=0))
    assert meshes["bare"].face_albedo is None
    assert scene.material_of(meshes["bare"]).albedo == (0.5, 0.5, 0.5)
    assert any(w.startswith("/World/bare: ") and "grey" in w for w in emitted), emitted


def test_geom_subsets_split_a_mesh_per_material(tmp_path):
    path = tmp_path / "subsets.usda"
    stage = new_stage(path)
    pts, quads = cube()
    mesh = define_mesh(stage, "/World/box", pts, quads)
    red = preview_material(stage, "/World/Looks/red", diffuse=(0.9, 0.1, 0.1))
    blue = preview_material(stage, "/World/Looks/blue", diffuse=(0.1, 0.1, 0.9))
    bind(mesh, red)
    subset = UsdGeom.Subset.CreateGeomSubset(mesh, "top", UsdGeom.Tokens.face, Vt.IntArray([1, 3]),
                                             UsdShade.Tokens.materialBind)
    bind(subset.GetPrim(), blue)
    stage.Save()
    scene, _ = read_quiet(path)
    by_material = {m.material: m for m in scene.meshes}
    assert set(by_material) == {"red", "blue"}
    assert by_material["blue"].num_faces == 4 and by_material["red"].num_faces == 8
    assert scene.materials["blue"].albedo == (0.1, 0.1, 0.9)
    # no normals: one vertex per polygon corner, and each part keeps only its own corners
    assert sorted(len(m.vertices) for m in scene.meshes) == [8, 16]


def test_bindings_are_computed_for_the_full_purpose(tmp_path):
    path = tmp_path / "purposes.usda"
    stage = new_stage(path)
    pts, quads = cube()
    full_only = define_mesh(stage, "/World/full_only", pts, quads)
    both = define_mesh(stage, "/World/both", pts + 2.0, quads)
    preview_only = define_mesh(stage, "/World/preview_only", pts + 4.0, quads)
    red = preview_material(stage, "/World/Looks/red", diffuse=(0.9, 0.1, 0.1))
    blue = preview_material(stage, "/World/Looks/blue", diffuse=(0.1, 0.1, 0.9))
    green = preview_material(stage, "/World/Looks/green", diffuse=(0.1, 0.9, 0.1))
    UsdShade.MaterialBindingAPI.Apply(full_only.GetPrim()).Bind(red, materialPurpose=UsdShade.Tokens.full)
    api = UsdShade.MaterialBindingAPI.Apply(both.GetPrim())
    api.Bind(blue)  # all-purpose
    api.Bind(red, materialPurpose=UsdShade.Tokens.full)  # wins over all-purpose
    api = UsdShade.MaterialBindingAPI.Apply(preview_only.GetPrim())
    api.Bind(green, materialPurpose=UsdShade.Tokens.preview)  # not what a renderer uses
    stage.Save()
    scene, messages = read_quiet(path)
    material = {m.name: scene.materials[m.material] for m in scene.meshes}
    assert material["full_only"].albedo == (0.9, 0.1, 0.1)
    assert material["both"].albedo == (0.9, 0.1, 0.1)
    assert material["preview_only"].albedo != (0.1, 0.9, 0.1)  # the reader's default material
    assert any("preview_only" in m and "no bound material" in m for m in messages), messages


def test_preview_surface_parameters(tmp_path):
    path = tmp_path / "params.usda"
    stage = new_stage(path)
    cases = {
        "lambert": dict(useSpecularWorkflow=1, specularColor=(0.0, 0.0, 0.0), roughness=1.0),
        "metal": dict(roughness=0.3, metallic=0.7),
        "defaults": {},
        "glow": dict(emissiveColor=(4.0, 3.0, 2.0)),
    }
    for k, (name, inputs) in enumerate(cases.items()):
        pts, quads = cube(center=(3 * k, 0, 0))
        mesh = define_mesh(stage, f"/World/{name}_box", pts, quads)
        bind(mesh, preview_material(stage, f"/World/Looks/{name}", diffuse=None if name == "defaults"
                                    else (0.2, 0.4, 0.6), **inputs))
    stage.Save()
    scene, _ = read_quiet(path)
    mats = scene.materials
    assert (mats["lambert"].roughness, mats["lambert"].metallic) == (None, None)
    assert not mats["lambert"].is_glossy
    assert (mats["metal"].roughness, mats["metal"].metallic) == (0.3, 0.7)
    assert (mats["defaults"].roughness, mats["defaults"].metallic) == (0.5, 0.0)  # spec fallbacks
    assert mats["defaults"].albedo == (0.18, 0.18, 0.18)
    assert mats["glow"].emission == (4.0, 3.0, 2.0) and mats["lambert"].albedo == (0.2, 0.4, 0.6)


# --- unsupported things warn ----------------------------------------------------------------------


def test_unsupported_prims_warn_naming_them(tmp_path):
    path = tmp_path / "unsupported.usda"
    stage = new_stage(path)
    UsdLux.CylinderLight.Define(stage, "/World/Tube")
    UsdGeom.Capsule.Define(stage, "/World/Pill")
    UsdGeom.BasisCurves.Define(stage, "/World/Hair")
    pts, quads = cube()
    mesh = define_mesh(stage, "/World/holey", pts, quads, subdivision=None)  # catmullClark by default
    mesh.CreateHoleIndicesAttr([2])
    stage.Save()
    scene, emitted = read_quiet(path)
    text = "\n".join(emitted)
    for prim, what in (("/World/Tube", "CylinderLight"),
                       ("/World/Pill", "Capsule"), ("/World/Hair", "BasisCurves")):
        assert any(w.startswith(f"{prim}: ") and what in w for w in emitted), (prim, text)
    assert any(w.startswith("/World/holey: ") and "hole" in w for w in emitted), text
    # refined as the USD fallback says, with one warning that the scheme was not authored
    assert [w for w in emitted if "subdivision" in w] == [
        "/World/holey: subdivisionScheme is not authored: refined as catmullClark, the USD fallback (author "
        "'none' for a polygonal mesh, or pass --subdivision-level 0)"], text
    # the default level 2 refines each cage quad into 16; the hole's children are cut out
    assert scene.lights == [] and scene.num_triangles == 5 * 16 * 2


def test_lights_take_the_scale_of_their_world_transform(tmp_path):
    path = tmp_path / "lights.usda"
    stage = new_stage(path, up="Y", mpu=0.01)
    rig = UsdGeom.Xform.Define(stage, "/World/Rig")
    rig.AddTranslateOp().Set(Gf.Vec3d(100.0, 250.0, -50.0))
    rig.AddRotateXYZOp().Set(Gf.Vec3f(30.0, 10.0, -20.0))
    rig.AddScaleOp().Set(Gf.Vec3f(2.0, 2.0, 2.0))
    rect = UsdLux.RectLight.Define(stage, "/World/Rig/Rect")
    rect.CreateWidthAttr(100.0)
    rect.CreateHeightAttr(50.0)
    rect.CreateIntensityAttr(10.0)
    rect.CreateExposureAttr(1.0)
    rect.CreateColorAttr(Gf.Vec3f(1.0, 0.5, 0.25))
    rect.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 10.0))
    disk = UsdLux.DiskLight.Define(stage, "/World/Rig/Disk")
    disk.CreateRadiusAttr(10.0)
    disk.CreateIntensityAttr(100.0)
    disk.CreateNormalizeAttr(True)
    sphere = UsdLux.SphereLight.Define(stage, "/World/Rig/Sphere")
    sphere.CreateRadiusAttr(5.0)
    UsdLux.DistantLight.Define(stage, "/World/Rig/Sun").CreateAngleAttr(1.0)
    squash = UsdGeom.Xform.Define(stage, "/World/Squash")
    squash.AddScaleOp().Set(Gf.Vec3f(1.0, 3.0, 1.0))
    UsdLux.SphereLight.Define(stage, "/World/Squash/Odd")
    stage.Save()
    scene, emitted = read_quiet(path)
    lights = {lt.name: lt for lt in scene.lights}
    factor = 2.0 * 0.01
    assert math.isclose(lights["Rect"].width, 100 * factor, rel_tol=1e-6)
    assert math.isclose(lights["Rect"].height, 50 * factor, rel_tol=1e-6)
    assert math.isclose(lights["Disk"].radius, 10 * factor, rel_tol=1e-6)
    assert math.isclose(lights["Sphere"].radius, 5 * factor, rel_tol=1e-6)
    assert math.isclose(lights["Sun"].angle, 1.0, rel_tol=1e-6)
    # rigid transforms whose -Z matches the composed world transform (Y up -> Z up)
    world = np.array(UsdGeom.XformCache().GetLocalToWorldTransform(stage.GetPrimAtPath("/World/Rig/Rect"))).T
    to_z = np.diag([1.0, 1.0, 1.0, 1.0])
    to_z[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    expected = to_z @ world
    for light in scene.lights:
        r = light.transform[:3, :3]
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(r), 1.0)
    rect_out = lights["Rect"]
    assert np.allclose(rect_out.position, expected[:3, 3] * 0.01, atol=1e-9)
    minus_z = -expected[:3, 2] / np.linalg.norm(expected[:3, 2])
    assert np.allclose(rect_out.direction, minus_z, atol=1e-9)
    # radiance per UsdLux: unnormalized is unchanged; normalized divides by the world area
    assert np.allclose(rect_out.radiance(), 10.0 * 2.0 * np.array([1.0, 0.5, 0.25]))
    assert np.allclose(lights["Disk"].radiance(), 100.0 / (math.pi * (10 * factor) ** 2))
    assert any(w.startswith("/World/Squash/Odd: ") and "non-uniform" in w for w in emitted), emitted
    assert not any(w.startswith("/World/Rig") for w in emitted), emitted


def test_round_trip_of_a_read_scene_keeps_it(tmp_path):
    """Read third-party -> write ours -> read again gives the same geometry."""
    path = _textured_scene(tmp_path)
    first, _ = read_quiet(path)
    out = tmp_path / "ours.usdc"
    write_usd(first, out, {"source": "test"})
    second, emitted = read_quiet(out)
    assert not emitted
    for a, b in zip(first.meshes, second.meshes, strict=True):
        assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
        assert np.array_equal(a.face_albedo, b.face_albedo)


# --- bad input files -------------------------------------------------------------------------------


def _truncated_crate(tmp_path: Path) -> Path:
    good = tmp_path / "good.usdc"
    stage = new_stage(good)
    pts, quads = cube()
    define_mesh(stage, "/World/box", pts, quads)
    stage.Save()
    data = good.read_bytes()
    bad = tmp_path / "truncated.usdc"
    bad.write_bytes(data[: len(data) // 2])
    return bad


@pytest.mark.parametrize("kind", ["missing", "directory", "garbage", "garbage_usd", "text_garbage",
                                  "truncated", "not_usd_suffix"])
def test_bad_files_raise_one_line_usage_errors(tmp_path, kind):
    if kind == "missing":
        path = tmp_path / "nope.usdc"
    elif kind == "directory":
        path = tmp_path / "folder.usd"
        path.mkdir()
    elif kind == "garbage":
        path = tmp_path / "garbage.usdc"
        path.write_bytes(bytes(range(256)) * 4)
    elif kind == "garbage_usd":
        path = tmp_path / "garbage.usd"
        path.write_bytes(b"\x00\xffnot a crate" * 50)
    elif kind == "text_garbage":
        path = tmp_path / "broken.usda"
        path.write_text("#usda 1.0\ndef Mesh \"m\" {\n  point3f[] points = [(0, 0\n")
    elif kind == "truncated":
        path = _truncated_crate(tmp_path)
    else:
        path = tmp_path / "notes.txt"
        path.write_text("hello")
    with pytest.raises(UsageError) as info:
        read_usd(path)
    message = str(info.value)
    assert "\n" not in message and path.name in message, message
    assert "Traceback" not in message and "pxrInternal" not in message


# --- more composition and prim kinds --------------------------------------------------------------


def test_payloads_are_loaded(tmp_path):
    part = new_stage(tmp_path / "part.usda")
    pts, quads = cube(size=2.0)
    define_mesh(part, "/World/box", pts, quads)
    part.Save()
    path = tmp_path / "root.usda"
    stage = new_stage(path)
    holder = UsdGeom.Xform.Define(stage, "/World/holder")
    holder.GetPrim().GetPayloads().AddPayload("./part.usda")
    holder.AddTranslateOp().Set(Gf.Vec3d(0.0, 0.0, 5.0))
    stage.Save()
    scene, _ = read_quiet(path)
    assert scene.num_triangles == 12
    assert np.allclose(scene.meshes[0].vertices.mean(0), [0.0, 0.0, 5.0])


def test_usdz_package_with_textures(tmp_path):
    from pxr import UsdUtils

    path = _textured_scene(tmp_path)
    package = tmp_path / "packed.usdz"
    assert UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(path)), str(package))
    loose, _ = read_quiet(path)
    packed, emitted = read_quiet(package)
    assert not emitted, emitted
    for a, b in zip(loose.meshes, packed.meshes, strict=True):
        assert np.allclose(a.face_albedo, b.face_albedo)


def test_cameras_are_read_in_the_z_up_frame(tmp_path):
    path = tmp_path / "cam.usda"
    stage = new_stage(path, up="Y")
    cam = UsdGeom.Camera.Define(stage, "/World/Cam")
    cam.CreateFocalLengthAttr(50.0)
    cam.CreateVerticalApertureAttr(24.0)
    cam.AddTranslateOp().Set(Gf.Vec3d(1.0, 2.0, 3.0))
    pts, quads = cube()
    define_mesh(stage, "/World/box", pts, quads)
    stage.Save()
    scene, _ = read_quiet(path)
    (camera,) = scene.cameras
    assert np.allclose(camera.position, (1.0, -3.0, 2.0))
    direction = np.subtract(camera.target, camera.position)
    assert np.allclose(direction / np.linalg.norm(direction), (0.0, 1.0, 0.0))  # Y-up -Z -> Z-up +Y
    assert np.allclose(camera.up, (0.0, 0.0, 1.0))
    assert math.isclose(camera.fov_deg, math.degrees(2 * math.atan(12.0 / 50.0)), rel_tol=1e-6)


def test_unsupported_shading_and_skipped_prims_warn(tmp_path):
    path = tmp_path / "shading.usda"
    stage = new_stage(path)
    pts, quads = cube()
    # a surface that is not UsdPreviewSurface
    mtlx = UsdShade.Material.Define(stage, "/World/Looks/mtlx")
    shader = UsdShade.Shader.Define(stage, "/World/Looks/mtlx/Standard")
    shader.CreateIdAttr("ND_standard_surface_surfaceshader")
    mtlx.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "out")
    bind(define_mesh(stage, "/World/a", pts, quads), mtlx)
    # UsdPreviewSurface whose diffuseColor comes from an unknown node
    odd = preview_material(stage, "/World/Looks/odd", diffuse=None)
    noise = UsdShade.Shader.Define(stage, "/World/Looks/odd/Noise")
    noise.CreateIdAttr("ND_noise3d_color3")
    UsdShade.Shader(stage.GetPrimAtPath("/World/Looks/odd/Surface")).CreateInput(
        "diffuseColor", Sdf.ValueTypeNames.Color3f).ConnectToSource(
        noise.CreateOutput("out", Sdf.ValueTypeNames.Color3f))
    bind(define_mesh(stage, "/World/b", pts + 2, quads), odd)
    # a mesh light, an invisible mesh and a guide
    lit = define_mesh(stage, "/World/glowing", pts + 4, quads)
    UsdLux.MeshLightAPI.Apply(lit.GetPrim())
    define_mesh(stage, "/World/hidden", pts + 6, quads).CreateVisibilityAttr(UsdGeom.Tokens.invisible)
    define_mesh(stage, "/World/guide", pts + 8, quads).CreatePurposeAttr(UsdGeom.Tokens.guide)
    stage.Save()
    scene, emitted = read_quiet(path)
    expected = [("/World/Looks/mtlx", "not UsdPreviewSurface"), ("/World/Looks/odd/Noise", "not supported"),
                ("/World/glowing", "MeshLightAPI"), ("/World/hidden", "invisible"), ("/World/guide", "guide")]
    for prim, what in expected:
        assert any(w.startswith(f"{prim}: ") and what in w for w in emitted), (prim, emitted)
    assert sorted(m.name for m in scene.meshes) == ["a", "b", "glowing"]
    assert scene.materials["mtlx"].albedo == (0.5, 0.5, 0.5)


def test_time_sampled_only_values_are_read_at_the_earliest_sample(tmp_path):
    path = tmp_path / "anim.usda"
    stage = new_stage(path)
    pts, quads = cube()
    mesh = UsdGeom.Mesh.Define(stage, "/World/anim/box")
    mesh.CreateFaceVertexCountsAttr([4] * 6)
    mesh.CreateFaceVertexIndicesAttr([i for q in quads for i in q])
    mesh.CreateSubdivisionSchemeAttr("none")
    for t, shift in ((10.0, 0.0), (20.0, 1.0)):
        mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy((pts + shift).astype(np.float32)), t)
    op = UsdGeom.Xform.Define(stage, "/World/anim").AddTranslateOp()
    op.Set(Gf.Vec3d(5.0, 0.0, 0.0), 10.0)
    op.Set(Gf.Vec3d(9.0, 0.0, 0.0), 20.0)
    stage.Save()
    scene, emitted = read_quiet(path)
    assert np.allclose(scene.meshes[0].vertices.mean(0), [5.0, 0.0, 0.0])
    assert any(w.startswith("/World/anim/box: points has only time samples") for w in emitted), emitted
    assert any(w.startswith("/World/anim/box: transform has only time samples") for w in emitted), emitted


def test_non_finite_points_drop_their_faces_with_a_warning(tmp_path):
    path = tmp_path / "nan.usda"
    stage = new_stage(path)
    pts, quads = cube()
    pts[7] = np.nan
    define_mesh(stage, "/World/box", pts, quads)
    stage.Save()
    scene, emitted = read_quiet(path)
    assert scene.num_triangles == 2 * 3  # the three quads around corner 7 are gone
    assert np.isfinite(scene.meshes[0].vertices).all()
    assert any(w.startswith("/World/box: 1 points are not finite") for w in emitted), emitted
