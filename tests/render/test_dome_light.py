"""DomeLight tiers: USD dome lights read, converted to Mitsuba's constant / envmap emitters and rendered.

Analytic cases on one open Lambertian plane (nothing else in the scene, so the plane only sees the dome):

- a uniform dome of radiance L gives E = π·L on any plane;
- a dome that is L above the horizon and black below gives E = π·L·(1 + n·up)/2 on a plane of normal n
  (the sky's view factor), for the pole conventions of UsdLux: a DomeLight's pole is its local +Y (so a Y-up
  stage's sky is up), a DomeLight_1's is the stage up axis (``poleAxis = "scene"``) or the axis it names;
- a dome bright on one half-space of its local frame, rotated by its transform, gives
  E = π·L·(1 + n·a)/2 with a the rotated half-space axis.

Each mean over 48 points on the plane is compared with the analytic value within 4 standard errors
(the estimator's own); the relative error is also held under 1.5 %.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from pxr import Gf, Sdf, Usd, UsdGeom, UsdLux, UsdShade

from gi_bench.dataset.exr import write_exr
from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth
from gi_bench.render.mitsuba_scene import ConversionWarning, to_mitsuba
from gi_bench.scene import Light, Material, Mesh, Scene
from gi_bench.usd import UsdReadWarning, read_usd, write_usd
from gi_bench.usd.images import read_rgbe_bytes, write_rgbe

L = 2.0
H, W = 256, 512  # fine enough that the bilinear blur at the horizon (half a texel) stays under 0.5 %
SETTINGS = ReferenceSettings(target_rel_error=0.01, min_spp=256, max_spp=4096, seed=1)


def _plane_stage(path: Path, up: str, normal) -> Usd.Stage:
    """A Lambertian 2 m × 2 m square of the given normal (stage coordinates), centred on the origin."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, up)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetDefaultPrim(UsdGeom.Xform.Define(stage, "/World").GetPrim())
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    a = np.cross(n, [0.3, 0.5, 0.7])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    mesh = UsdGeom.Mesh.Define(stage, "/World/plane")
    mesh.CreatePointsAttr([Gf.Vec3f(*p) for p in (-a - b, a - b, a + b, -a + b)])
    mesh.CreateFaceVertexCountsAttr([4])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2, 3])
    mesh.CreateSubdivisionSchemeAttr("none")
    material = UsdShade.Material.Define(stage, "/World/matte")
    shader = UsdShade.Shader.Define(stage, "/World/matte/surface")
    shader.CreateIdAttr("UsdPreviewSurface")
    shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.5, 0.5, 0.5))
    shader.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
    shader.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0, 0, 0))
    shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    material.CreateSurfaceOutput().ConnectToSource(shader.ConnectableAPI(), "surface")
    UsdShade.MaterialBindingAPI.Apply(mesh.GetPrim()).Bind(material)
    return stage


def _plane_irradiance(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean E [3], its standard error [3], the plane's normal in gi-bench's frame) over 48 points."""
    v = scene.meshes[0].vertices.astype(np.float64)
    e1, e2 = v[1] - v[0], v[3] - v[0]
    n = np.cross(e1, e2)
    n /= np.linalg.norm(n)
    uv = np.random.default_rng(0).uniform(0.2, 0.8, (48, 2))
    q = np.concatenate([v[0] + uv[:, :1] * e1 + uv[:, 1:] * e2, np.tile(n, (48, 1))], axis=1)
    gt = query_ground_truth(scene, q, SETTINGS)
    assert gt.keep.all()
    return gt.irradiance.mean(0), np.sqrt((gt.stderr.astype(np.float64) ** 2).sum(0)) / len(q), n


def _assert_agrees(mean, se, expected) -> None:
    expected = np.broadcast_to(np.asarray(expected, np.float64), (3,))
    z = (mean - expected) / se
    assert (np.abs(z) < 4).all(), f"E {mean} vs analytic {expected}: z {z}"
    np.testing.assert_allclose(mean, expected, rtol=0.015)


def _read(path: Path) -> tuple[Scene, list[str]]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = read_usd(path)
    return scene, [str(w.message) for w in caught if issubclass(w.category, UsdReadWarning)]


def _sky(path: Path) -> Path:
    """Lat-long: L above the horizon (rows of the top half), 0 below, as a Radiance .hdr."""
    tex = np.zeros((H, W, 3), np.float32)
    tex[: H // 2] = 1.0
    write_rgbe(path, tex)
    return path


def test_uniform_dome_gives_pi_l_on_any_plane(tmp_path):
    colour = (1.0, 0.5, 0.25)
    for k, normal in enumerate([(0.2, 0.1, 1.0), (1.0, -0.3, -0.6)]):
        stage = _plane_stage(tmp_path / f"uniform{k}.usda", "Z", normal)
        dome = UsdLux.DomeLight.Define(stage, "/World/dome")
        dome.CreateIntensityAttr(L / 2)
        dome.CreateExposureAttr(1.0)  # L = intensity · 2^exposure · colour
        dome.CreateColorAttr(Gf.Vec3f(*colour))
        stage.Save()
        scene, messages = _read(tmp_path / f"uniform{k}.usda")
        assert not messages, messages
        (light,) = scene.lights
        assert light.kind == "dome" and light.texture is None and light.is_infinite
        np.testing.assert_allclose(light.radiance(), L * np.asarray(colour))
        mean, se, _ = _plane_irradiance(scene)
        _assert_agrees(mean, se, math.pi * L * np.asarray(colour))


@pytest.mark.parametrize("case", ["domelight_y_up", "domelight1_scene_z_up", "domelight1_pole_y_on_z_up"])
def test_sky_dome_gives_the_view_factor_on_tilted_planes(tmp_path, case):
    sky = _sky(tmp_path / "sky.hdr")
    up_axis = "Y" if case == "domelight_y_up" else "Z"
    # the sky's pole in gi-bench's Z-up frame: a Y-up stage's +Y is +Z; DomeLight_1 with poleAxis Y stays +Y
    pole = np.array([0.0, 1.0, 0.0]) if case == "domelight1_pole_y_on_z_up" else np.array([0.0, 0.0, 1.0])
    for k, normal in enumerate([(0.0, 0.0, 1.0), (1.0, 0.0, 0.5), (0.0, -1.0, 0.2), (0.3, 0.2, -1.0)]):
        stage_normal = np.asarray(normal)[[0, 2, 1]] * [1, 1, -1] if up_axis == "Y" else normal  # Z-up (x,y,z)
        path = tmp_path / f"{case}_{k}.usda"
        stage = _plane_stage(path, up_axis, stage_normal)
        if case == "domelight_y_up":
            dome = UsdLux.DomeLight.Define(stage, "/World/dome")
        else:
            dome = UsdLux.DomeLight_1.Define(stage, "/World/dome")
            if case == "domelight1_pole_y_on_z_up":
                dome.CreatePoleAxisAttr("Y")
        dome.CreateIntensityAttr(L)
        dome.CreateTextureFileAttr(Sdf.AssetPath("sky.hdr"))  # relative to the layer
        stage.Save()
        scene, messages = _read(path)
        assert not messages, messages
        assert scene.lights[0].texture.shape == (H, W, 3) and scene.lights[0].texture_file == str(sky)
        mean, se, n = _plane_irradiance(scene)
        _assert_agrees(mean, se, math.pi * L * (1.0 + n @ pole) / 2.0)


def test_textured_dome_is_rotated_by_its_transform(tmp_path):
    # EXR texture, bright where the dome's local x > 0: longitude in (0, π), the image's left half
    tex = np.zeros((H, W, 3), np.float32)
    tex[:, : W // 2] = (1.0, 0.8, 0.6)
    write_exr(tmp_path / "half.exr", {"beauty": tex})
    rotation = Gf.Rotation(Gf.Vec3d(0.3, 1.0, 0.2), 70.0)
    axis = np.array(rotation.TransformDir(Gf.Vec3d(1, 0, 0)))  # local +x in the (Z-up) stage frame
    perp = np.cross(axis, (0.0, 0.0, 1.0))
    # (not −axis itself: a plane that sees none of the bright half gets E = 0, which the void check drops)
    for k, normal in enumerate([axis, -axis + 0.6 * perp, perp, (0.2, 0.9, 0.4)]):
        path = tmp_path / f"rotated_{k}.usda"
        stage = _plane_stage(path, "Z", normal)
        dome = UsdLux.DomeLight.Define(stage, "/World/dome")
        dome.CreateIntensityAttr(L)
        dome.CreateTextureFileAttr(Sdf.AssetPath("half.exr"))
        dome.CreateTextureFormatAttr(UsdLux.Tokens.latlong)
        dome.AddTransformOp().Set(Gf.Matrix4d().SetRotate(rotation))
        stage.Save()
        scene, messages = _read(path)
        assert not messages, messages
        mean, se, n = _plane_irradiance(scene)
        _assert_agrees(mean, se, math.pi * L * (1.0 + n @ axis) / 2.0 * np.array([1.0, 0.8, 0.6]))


def test_dome_texture_formats_and_warnings(tmp_path):
    # 8-bit PNG is sRGB-decoded; EXR and HDR are linear
    grey = np.full((4, 8, 3), 188, np.uint8)  # sRGB 188/255 = linear 0.5029
    Image.fromarray(grey).save(tmp_path / "grey.png")
    stage = _plane_stage(tmp_path / "png.usda", "Z", (0, 0, 1))
    dome = UsdLux.DomeLight.Define(stage, "/World/dome")
    dome.CreateTextureFileAttr(Sdf.AssetPath("grey.png"))
    second = UsdLux.DomeLight.Define(stage, "/World/second")
    second.CreateTextureFileAttr(Sdf.AssetPath("missing.exr"))
    odd = UsdLux.DomeLight.Define(stage, "/World/mirrored_ball")
    odd.CreateTextureFileAttr(Sdf.AssetPath("grey.png"))
    odd.CreateTextureFormatAttr(UsdLux.Tokens.mirroredBall)
    stage.Save()
    scene, messages = _read(tmp_path / "png.usda")
    texture = scene.lights[0].texture
    np.testing.assert_allclose(texture, ((188 / 255 + 0.055) / 1.055) ** 2.4, rtol=1e-5)
    assert any("/World/second" in m and "not found" in m for m in messages), messages
    assert any("/World/mirrored_ball" in m and "mirroredBall" in m for m in messages), messages
    assert not any("2:1" in m for m in messages), messages  # 8x4 is a lat-long shape
    # Mitsuba renders one environment: the second dome is skipped with a conversion warning
    with pytest.warns(ConversionWarning, match="second dome light"):
        converted = to_mitsuba(scene)
    assert converted.stats["emitters_by_kind"]["environment"] == 1
    assert any("second dome light" in w for w in converted.stats["warnings"])


def test_rgbe_files_round_trip_and_bad_ones_are_refused(tmp_path):
    rng = np.random.default_rng(3)
    px = np.exp(rng.normal(0, 3, (5, 7, 3))).astype(np.float32)
    write_rgbe(tmp_path / "x.hdr", px)
    back = read_rgbe_bytes((tmp_path / "x.hdr").read_bytes())
    assert back.shape == px.shape
    # 8-bit shared-exponent mantissas: within one step of 2^-8 of each pixel's largest channel
    assert (np.abs(back - px) <= px.max(axis=2, keepdims=True) / 128).all()
    from gi_bench.usd.images import ImageFormatError

    with pytest.raises(ImageFormatError, match="resolution"):
        read_rgbe_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n+X 4 -Y 2\n")
    with pytest.raises(ImageFormatError, match="ends"):
        read_rgbe_bytes(b"#?RADIANCE\n\n-Y 2 +X 4\n" + bytes(8))


def test_written_dome_reads_back_the_same(tmp_path):
    sky = _sky(tmp_path / "sky.hdr")
    texture = read_rgbe_bytes(sky.read_bytes())
    transform = np.eye(4)
    c, s = math.cos(0.4), math.sin(0.4)
    transform[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    quad = Mesh("floor", np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]), [[0, 1, 2], [0, 2, 3]],
                np.tile([0, 0, 1.0], (4, 1)), "matte")
    scene = Scene(meshes=[quad], materials={"matte": Material("matte")},
                  lights=[Light("sky", "dome", transform, color=(1.0, 0.9, 0.8), intensity=3.0, texture=texture,
                                texture_file=str(sky))])
    write_usd(scene, tmp_path / "scene.usda", {"kind": "test"})
    back, messages = _read(tmp_path / "scene.usda")
    assert not messages, messages
    (light,) = back.lights
    assert light.kind == "dome" and light.intensity == 3.0 and light.color == pytest.approx((1.0, 0.9, 0.8))
    np.testing.assert_allclose(light.transform[:3, :3], transform[:3, :3], atol=1e-12)
    np.testing.assert_array_equal(light.texture, texture)
    with pytest.raises(ValueError, match="texture_file"):
        write_usd(Scene(meshes=[quad], materials=scene.materials,
                        lights=[Light("sky", "dome", texture=texture)]), tmp_path / "bad.usda", {})
