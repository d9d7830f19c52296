"""Scene -> OpenUSD stage (`.usdc` binary crate or `.usda` text), byte-deterministic.

Layout of a written stage (upAxis Z, metersPerUnit 1, defaultPrim ``/World``)::

    /World                      Xform, kind component
      /Geometry/<mesh>          UsdGeom.Mesh, triangles, vertex normals, material bound
      /Looks/<material>         UsdShade.Material with a UsdPreviewSurface ("PreviewSurface")
      /Lights/<light>           UsdLux Rect/Disk/Sphere/Distant/DomeLight, one xformOp:transform
      /Cameras/<camera>         UsdGeom.Camera (for viewers; the exact values are in the layer data)

Conventions of the mapping:

- Per-face albedo (`Mesh.face_albedo`) is ``primvars:displayColor`` with uniform
  interpolation; the bound material's ``diffuseColor`` is then connected to a
  ``UsdPrimvarReader_float3`` that reads ``displayColor`` and falls back to the material's
  constant albedo. Materials bound only to meshes without per-face albedo author a constant
  ``diffuseColor``.
- A purely diffuse material (``roughness is None and metallic is None``) is written as the
  Lambertian pattern of UsdPreviewSurface: ``useSpecularWorkflow = 1``,
  ``specularColor = (0, 0, 0)``, ``roughness = 1``. A glossy one writes
  ``useSpecularWorkflow = 0`` with the roughness and metallic it sets.
- ``emissiveColor`` is ``Material.emission`` (emitted radiance).
- A dome light is a ``DomeLight`` (top pole local +Y, as `Light` defines it) whose textured map
  is referenced by its source file (``Light.texture_file``, ``inputs:texture:format = latlong``),
  not copied.
- gi-bench data without a USD equivalent lives in the ``gibench:`` namespace: prims carry
  ``gibench:name`` (the original, unsanitised name), meshes ``gibench:category``,
  ``gibench:room`` and the per-face ``primvars:gibench:exposed``; materials ``gibench:key``
  (their key in ``Scene.materials``); lights and cameras ``gibench:room``.
  The root layer's ``customLayerData`` holds ``gibench:provenance`` (JSON of the provenance
  dict), ``gibench:version`` (the writing gi-bench), ``gibench:formatVersion`` (this
  mapping), flat copies of the provenance's preset/seed/scene index, and ``gibench:scene``
  (JSON of rooms, openings, solids, cameras and metadata) -- the key `read_usd` recognises.

Determinism: the stage is built in memory with no timestamps, host names or paths and
exported once; dictionaries are written with sorted keys, so the same scene and
provenance always give the same bytes.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import secrets
from pathlib import Path
from typing import Any

import numpy as np

from gi_bench import __version__
from gi_bench.errors import UsageError
from gi_bench.scene import Ball, Box, Camera, Cylinder, Light, Material, Mesh, Scene

try:
    from pxr import Gf, Kind, Sdf, Tf, Usd, UsdGeom, UsdLux, UsdShade, Vt
except ImportError as exc:  # pragma: no cover - exercised only without usd-core
    raise ImportError("gi_bench.usd needs OpenUSD's Python bindings: pip install usd-core") from exc

# customLayerData keys
SCENE_KEY = "gibench:scene"
PROVENANCE_KEY = "gibench:provenance"
FORMAT_KEY = "gibench:formatVersion"
# Version of the mapping described in the module docstring; bump on any change.
USD_FORMAT_VERSION = "1.0"

# Flat customLayerData copies of common provenance entries: provenance key -> layer key.
_FLAT_PROVENANCE = {
    "preset": "gibench:preset",
    "seed": "gibench:seed",
    "scene_index": "gibench:sceneIndex",
    "index": "gibench:sceneIndex",
    "scene_id": "gibench:sceneId",
}

SUFFIX_FORMATS = {".usdc": "usdc", ".usda": "usda", ".usd": "usdc"}

WORLD = "/World"
GEOMETRY = "/World/Geometry"
LOOKS = "/World/Looks"
LIGHTS = "/World/Lights"
CAMERAS = "/World/Cameras"

# Camera film back used to express a vertical field of view (any value works; the ratio
# verticalAperture / focalLength sets the fov).
_CAMERA_VERTICAL_APERTURE = 24.0


def write_usd(scene: Scene, path: str | Path, provenance: dict) -> None:
    """Write ``scene`` to ``path`` (format by suffix: .usdc/.usd crate, .usda text).

    ``provenance`` (gi-bench version, preset, seed, scene index, full config; any nested
    JSON-able dict) goes into the root layer's customLayerData. The file appears under its
    final name by one rename, so a reader never sees a partial file.
    """
    path = Path(path)
    fmt = SUFFIX_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise UsageError(f"cannot write {path}: unsupported suffix {path.suffix!r}; "
                         f"use one of {', '.join(SUFFIX_FORMATS)}")
    stage = build_stage(scene, provenance)
    layer = stage.GetRootLayer()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}; choose a writable folder") from exc
    # a dot-named scratch sibling; the suffix stays last so OpenUSD picks the format
    tmp = path.with_name(f".tmp-{path.stem}-{os.getpid()}-{secrets.token_hex(4)}{path.suffix}")
    try:
        ok = layer.Export(str(tmp), "", {"format": fmt} if path.suffix.lower() == ".usd" else {})
        if not ok:
            raise UsageError(f"cannot write {path}: OpenUSD failed to export the layer; "
                             "check the folder is writable and has free space")
        os.replace(tmp, path)
    except Tf.ErrorException as exc:
        raise UsageError(f"cannot write {path}: {_first_line(str(exc))}; "
                         "check the folder is writable and has free space") from exc
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror or exc}; "
                         "check the folder is writable and has free space") from exc
    finally:
        if tmp.exists():
            tmp.unlink()


def build_stage(scene: Scene, provenance: dict) -> Usd.Stage:
    """The in-memory stage `write_usd` exports (exposed for tests and tools)."""
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    world = UsdGeom.Xform.Define(stage, WORLD)
    stage.SetDefaultPrim(world.GetPrim())
    Usd.ModelAPI(world).SetKind(Kind.Tokens.component)

    layer = stage.GetRootLayer()
    layer.customLayerData = _layer_data(scene, provenance)

    per_face_materials = {m.material for m in scene.meshes if m.face_albedo is not None}
    used = {m.material for m in scene.meshes}
    missing = sorted(used - set(scene.materials))
    if missing:
        raise ValueError(f"meshes refer to materials missing from scene.materials: {missing}")

    materials: dict[str, UsdShade.Material] = {}
    if scene.materials:
        UsdGeom.Scope.Define(stage, LOOKS)
        names = _UniqueNames()
        for key, material in scene.materials.items():
            prim_path = f"{LOOKS}/{names.take(material.name or key)}"
            materials[key] = _define_material(stage, prim_path, material, key in per_face_materials)
            materials[key].GetPrim().CreateAttribute(
                "gibench:key", Sdf.ValueTypeNames.String, custom=True,
                variability=Sdf.VariabilityUniform).Set(key)

    if scene.meshes:
        UsdGeom.Scope.Define(stage, GEOMETRY)
        names = _UniqueNames()
        for mesh in scene.meshes:
            _define_mesh(stage, f"{GEOMETRY}/{names.take(mesh.name)}", mesh, materials[mesh.material])

    if scene.lights:
        UsdGeom.Scope.Define(stage, LIGHTS)
        names = _UniqueNames()
        for light in scene.lights:
            _define_light(stage, f"{LIGHTS}/{names.take(light.name)}", light)

    if scene.cameras:
        UsdGeom.Scope.Define(stage, CAMERAS)
        names = _UniqueNames()
        for camera in scene.cameras:
            _define_camera(stage, f"{CAMERAS}/{names.take(camera.name)}", camera)
    return stage


# --- names --------------------------------------------------------------------------------


def sanitize_name(name: str) -> str:
    """A valid ASCII prim name for ``name`` (invalid characters become ``_``)."""
    out = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if not out or out[0].isdigit():
        out = "_" + out
    return out


class _UniqueNames:
    """Sanitised names, made unique among siblings by a numeric suffix."""

    def __init__(self) -> None:
        self._taken: set[str] = set()
        self._next: dict[str, int] = {}  # next suffix to try per base, so n duplicates cost O(n)

    def take(self, name: str) -> str:
        return unique_name(sanitize_name(name), self._taken, self._next)


def unique_name(base: str, taken: set[str], next_suffix: dict[str, int]) -> str:
    """``base``, or ``base_k`` with the smallest untried k, that is not in ``taken`` (added)."""
    candidate = base
    k = next_suffix.get(base, 1)
    while candidate in taken:
        candidate = f"{base}_{k}"
        k += 1
    if candidate != base:
        next_suffix[base] = k
    taken.add(candidate)
    return candidate


def _set_name(prim: Usd.Prim, name: str) -> None:
    prim.CreateAttribute("gibench:name", Sdf.ValueTypeNames.String, custom=True,
                         variability=Sdf.VariabilityUniform).Set(name)


# --- layer data ---------------------------------------------------------------------------


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if isinstance(value, Path):
        return str(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def to_json(value: Any) -> str:
    """Deterministic compact JSON (sorted keys, numpy values converted)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=_json_default,
                      allow_nan=True)


def _solid_to_dict(solid: Any) -> dict:
    kinds = {Box: "box", Cylinder: "cylinder", Ball: "ball"}
    kind = kinds.get(type(solid))
    if kind is None:
        raise ValueError(f"cannot write solid of type {type(solid).__name__}")
    return {"type": kind, **dataclasses.asdict(solid)}


def _layer_data(scene: Scene, provenance: dict) -> dict:
    scene_data = {
        "rooms": [dataclasses.asdict(r) for r in scene.rooms],
        "openings": [dataclasses.asdict(o) for o in scene.openings],
        "solids": [_solid_to_dict(s) for s in scene.solids],
        "cameras": [dataclasses.asdict(c) for c in scene.cameras],
        "metadata": scene.metadata,
    }
    data: dict[str, Any] = {
        FORMAT_KEY: USD_FORMAT_VERSION,
        "gibench:version": str(__version__),
        PROVENANCE_KEY: to_json(provenance),
        SCENE_KEY: to_json(scene_data),
    }
    for key, layer_key in _FLAT_PROVENANCE.items():
        value = provenance.get(key)
        if layer_key in data or value is None:
            continue
        if isinstance(value, (bool, np.bool_)):
            data[layer_key] = bool(value)
        elif isinstance(value, (int, np.integer)):
            data[layer_key] = int(value)
        elif isinstance(value, (float, np.floating)):
            data[layer_key] = float(value)
        elif isinstance(value, str):
            data[layer_key] = value
    return data


# --- meshes -------------------------------------------------------------------------------


def _define_mesh(stage: Usd.Stage, prim_path: str, mesh: Mesh, material: UsdShade.Material) -> None:
    usd_mesh = UsdGeom.Mesh.Define(stage, prim_path)
    prim = usd_mesh.GetPrim()
    verts = np.ascontiguousarray(mesh.vertices, np.float32)
    faces = np.ascontiguousarray(mesh.faces, np.int32)
    normals = np.ascontiguousarray(mesh.normals, np.float32)
    if normals.shape != verts.shape:
        raise ValueError(f"mesh {mesh.name!r}: {normals.shape[0]} normals for {verts.shape[0]} vertices")
    if faces.size and (faces.min() < 0 or faces.max() >= len(verts)):
        raise ValueError(f"mesh {mesh.name!r}: face indices out of range")

    usd_mesh.CreatePointsAttr().Set(Vt.Vec3fArray.FromNumpy(verts))
    usd_mesh.CreateFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.full(len(faces), 3, np.int32)))
    usd_mesh.CreateFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(faces.reshape(-1)))
    usd_mesh.CreateNormalsAttr().Set(Vt.Vec3fArray.FromNumpy(normals))
    usd_mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    if len(verts):
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        usd_mesh.CreateExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.stack([lo, hi]).astype(np.float32)))
    else:
        usd_mesh.CreateExtentAttr().Set(Vt.Vec3fArray(2))
    usd_mesh.CreateSubdivisionSchemeAttr().Set(UsdGeom.Tokens.none)
    usd_mesh.CreateOrientationAttr().Set(UsdGeom.Tokens.rightHanded)

    primvars = UsdGeom.PrimvarsAPI(prim)
    if mesh.face_albedo is not None:
        albedo = np.ascontiguousarray(mesh.face_albedo, np.float32)
        if albedo.shape != (len(faces), 3):
            raise ValueError(f"mesh {mesh.name!r}: face_albedo shape {albedo.shape}, expected {(len(faces), 3)}")
        color = usd_mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.uniform)
        color.Set(Vt.Vec3fArray.FromNumpy(albedo))
    if mesh.exposed is not None:
        exposed = np.ascontiguousarray(mesh.exposed, bool)
        if exposed.shape != (len(faces),):
            raise ValueError(f"mesh {mesh.name!r}: exposed shape {exposed.shape}, expected {(len(faces),)}")
        pv = primvars.CreatePrimvar("gibench:exposed", Sdf.ValueTypeNames.BoolArray, UsdGeom.Tokens.uniform)
        pv.Set(Vt.BoolArray.FromNumpy(exposed))

    _set_name(prim, mesh.name)
    prim.CreateAttribute("gibench:category", Sdf.ValueTypeNames.String, custom=True,
                         variability=Sdf.VariabilityUniform).Set(mesh.category)
    prim.CreateAttribute("gibench:room", Sdf.ValueTypeNames.Int, custom=True,
                         variability=Sdf.VariabilityUniform).Set(int(mesh.room))
    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


# --- materials ----------------------------------------------------------------------------


def _define_material(stage: Usd.Stage, prim_path: str, material: Material, reads_display_color: bool
                     ) -> UsdShade.Material:
    usd_material = UsdShade.Material.Define(stage, prim_path)
    _set_name(usd_material.GetPrim(), material.name)
    shader = UsdShade.Shader.Define(stage, f"{prim_path}/PreviewSurface")
    shader.CreateIdAttr("UsdPreviewSurface")
    albedo = Gf.Vec3f(*(float(c) for c in material.albedo))
    diffuse = shader.CreateInput("diffuseColor", Sdf.ValueTypeNames.Color3f)
    if reads_display_color:
        reader = UsdShade.Shader.Define(stage, f"{prim_path}/DisplayColorReader")
        reader.CreateIdAttr("UsdPrimvarReader_float3")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("displayColor")
        reader.CreateInput("fallback", Sdf.ValueTypeNames.Float3).Set(albedo)
        result = reader.CreateOutput("result", Sdf.ValueTypeNames.Float3)
        diffuse.ConnectToSource(result)
    else:
        diffuse.Set(albedo)
    shader.CreateInput("emissiveColor", Sdf.ValueTypeNames.Color3f).Set(
        Gf.Vec3f(*(float(c) for c in material.emission)))
    if material.roughness is None and material.metallic is None:
        # Lambertian in UsdPreviewSurface terms: no specular lobe at all.
        shader.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(1)
        shader.CreateInput("specularColor", Sdf.ValueTypeNames.Color3f).Set(Gf.Vec3f(0.0, 0.0, 0.0))
        shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(1.0)
    else:
        shader.CreateInput("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(0)
        if material.roughness is not None:
            shader.CreateInput("roughness", Sdf.ValueTypeNames.Float).Set(float(material.roughness))
        if material.metallic is not None:
            shader.CreateInput("metallic", Sdf.ValueTypeNames.Float).Set(float(material.metallic))
    surface = shader.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    usd_material.CreateSurfaceOutput().ConnectToSource(surface)
    return usd_material


# --- lights and cameras -------------------------------------------------------------------

_LIGHT_SCHEMAS = {
    "rect": UsdLux.RectLight,
    "disk": UsdLux.DiskLight,
    "sphere": UsdLux.SphereLight,
    "distant": UsdLux.DistantLight,
    "dome": UsdLux.DomeLight,
}


def _matrix(transform: np.ndarray) -> Gf.Matrix4d:
    """Column-vector 4x4 (numpy) -> Gf.Matrix4d (row-vector convention)."""
    return Gf.Matrix4d(np.asarray(transform, np.float64).T.tolist())


def _define_light(stage: Usd.Stage, prim_path: str, light: Light) -> None:
    usd_light = _LIGHT_SCHEMAS[light.kind].Define(stage, prim_path)
    usd_light.AddTransformOp().Set(_matrix(light.transform))
    usd_light.CreateIntensityAttr().Set(float(light.intensity))
    usd_light.CreateExposureAttr().Set(float(light.exposure))
    usd_light.CreateColorAttr().Set(Gf.Vec3f(*(float(c) for c in light.color)))
    usd_light.CreateNormalizeAttr().Set(bool(light.normalize))
    if light.kind == "rect":
        usd_light.CreateWidthAttr().Set(float(light.width))
        usd_light.CreateHeightAttr().Set(float(light.height))
    elif light.kind in ("disk", "sphere"):
        usd_light.CreateRadiusAttr().Set(float(light.radius))
    elif light.kind == "distant":
        usd_light.CreateAngleAttr().Set(float(light.angle))
    elif light.texture is not None:
        if not light.texture_file:
            raise ValueError(f"dome light {light.name!r} has a texture but no texture_file to reference; "
                             "set Light.texture_file to the image it was read from")
        usd_light.CreateTextureFileAttr().Set(Sdf.AssetPath(str(light.texture_file)))
        usd_light.CreateTextureFormatAttr().Set(UsdLux.Tokens.latlong)
    if light.kind == "sphere":
        usd_light.CreateTreatAsPointAttr().Set(False)
    prim = usd_light.GetPrim()
    _set_name(prim, light.name)
    prim.CreateAttribute("gibench:room", Sdf.ValueTypeNames.Int, custom=True,
                         variability=Sdf.VariabilityUniform).Set(int(light.room))


def camera_matrix(camera: Camera) -> np.ndarray:
    """[4, 4] local-to-world of a USD camera (looks along local −Z, local +Y up)."""
    pos = np.asarray(camera.position, np.float64)
    forward = np.asarray(camera.target, np.float64) - pos
    forward /= max(np.linalg.norm(forward), 1e-300)
    right = np.cross(forward, np.asarray(camera.up, np.float64))
    if np.linalg.norm(right) < 1e-12:  # up parallel to the view direction
        right = np.cross(forward, [1.0, 0.0, 0.0] if abs(forward[0]) < 0.9 else [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = right, up, -forward, pos
    return out


def _define_camera(stage: Usd.Stage, prim_path: str, camera: Camera) -> None:
    usd_camera = UsdGeom.Camera.Define(stage, prim_path)
    usd_camera.AddTransformOp().Set(_matrix(camera_matrix(camera)))
    aperture = _CAMERA_VERTICAL_APERTURE
    focal = 0.5 * aperture / math.tan(math.radians(camera.fov_deg) / 2.0)
    usd_camera.CreateProjectionAttr().Set(UsdGeom.Tokens.perspective)
    usd_camera.CreateVerticalApertureAttr().Set(float(aperture))
    usd_camera.CreateHorizontalApertureAttr().Set(float(aperture))
    usd_camera.CreateFocalLengthAttr().Set(float(focal))
    distance = float(np.linalg.norm(np.subtract(camera.target, camera.position)))
    usd_camera.CreateFocusDistanceAttr().Set(distance)
    prim = usd_camera.GetPrim()
    _set_name(prim, camera.name)
    prim.CreateAttribute("gibench:room", Sdf.ValueTypeNames.Int, custom=True,
                         variability=Sdf.VariabilityUniform).Set(int(camera.room))


def _first_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else "unknown error"
