"""glTF 2.0 (.gltf with its buffers and images, or .glb) -> Scene; the rules are in `gi_bench.meshfiles`.

trimesh decodes the buffers, accessors, primitives and images (`trimesh.exchange.gltf.load_gltf`/`load_glb`, one
geometry per primitive in file order); this module reads the JSON itself for everything whose exact value matters
(material factors, which trimesh rounds to 8 bits, lights, node transforms, samplers, extensions), so each
trimesh geometry is matched to its (mesh, primitive) by that order and checked against the accessor counts.
"""

from __future__ import annotations

import importlib.util
import io
import json
import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from trimesh.exchange.gltf import load_glb, load_gltf
from trimesh.resolvers import FilePathResolver

from gi_bench.errors import UsageError
from gi_bench.meshfiles.common import (
    DEFAULT_ALBEDO,
    WarningLog,
    build_mesh,
    clip_non_negative,
    clip_unit,
    decoded_texture,
    face_texture,
    frame_rotation,
    frame_with_minus_z,
    image_pixels,
    transform_normals,
    transform_points,
    unique,
)
from gi_bench.scene import Light, Material, Scene

POINT_LIGHT_RADIUS = 0.01  # m: a glTF point or spot light becomes a sphere light this small
DEFAULT_MATERIAL = "default"  # a primitive without a material

_MODES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP", 4: "TRIANGLES", 5: "TRIANGLE_STRIP",
          6: "TRIANGLE_FAN"}
_TRIMESH_MODES = (0, 1, 4, 5)  # the primitive modes trimesh's loader returns a geometry for (the others it skips)
_TRIANGLE_MODES = (4, 5)
_WRAP = {33071: "clamp", 33648: "mirror", 10497: "repeat"}
_INT_MAX = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}  # componentType -> normalisation divisor
_GLB_MAGIC, _GLB_JSON = b"glTF", 0x4E4F534A
_READ_EXTENSIONS = {"KHR_lights_punctual", "KHR_materials_emissive_strength", "KHR_texture_transform",
                    "KHR_mesh_quantization"}
# extensions a file may require that still leave it readable (their parts are warned where they are used)
_REQUIRED_OK = _READ_EXTENSIONS | {"KHR_materials_pbrSpecularGlossiness", "KHR_materials_unlit",
                                   "KHR_texture_basisu", "EXT_texture_webp", "KHR_materials_variants"}


@dataclass
class _Mat:
    """A glTF material as read: its scene key and what per-face albedo needs."""

    key: str
    element: str
    base: np.ndarray                  # [3] linear baseColorFactor, clipped
    texture: np.ndarray | None        # decoded [H, W, 4] baseColorTexture, None when absent or reduced to its mean
    wrap: tuple[str, str]
    transform: tuple[np.ndarray, float, np.ndarray] | None  # KHR_texture_transform (offset, rotation, scale)
    default: bool = False             # the stand-in for primitives without a material


def _node_name(nodes: list, i: int) -> str:
    name = nodes[i].get("name") if isinstance(nodes[i], dict) else None
    return f"node {name!r}" if name else f"node {i}"


def _quaternion_matrix(q) -> np.ndarray:
    x, y, z, w = (float(c) for c in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if n == 0:
        return np.eye(3)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _local_matrix(node: dict) -> np.ndarray:
    """[4, 4] column-vector parent-from-node transform: ``matrix`` (column-major) or T·R·S."""
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T
    m = np.eye(4)
    m[:3, :3] = _quaternion_matrix(node.get("rotation", (0, 0, 0, 1))) @ np.diag(
        np.asarray(node.get("scale", (1, 1, 1)), np.float64).reshape(3))
    m[:3, 3] = np.asarray(node.get("translation", (0, 0, 0)), np.float64).reshape(3)
    return m


def read_header(path: Path) -> tuple[dict, bytes]:
    """(the glTF JSON, the file's bytes); `UsageError` for a file that is not glTF 2.0."""
    data = path.read_bytes()
    if data[:4] == _GLB_MAGIC:
        if len(data) < 20:
            raise UsageError(f"cannot read {path}: the GLB file is truncated (no JSON chunk); re-export it")
        version, _length = struct.unpack_from("<II", data, 4)
        chunk_length, chunk_type = struct.unpack_from("<II", data, 12)
        if version != 2:
            raise UsageError(f"cannot read {path}: GLB container version {version}; only glTF 2.0 is read, re-export "
                             "it as glTF 2.0")
        if chunk_type != _GLB_JSON or 20 + chunk_length > len(data):
            raise UsageError(f"cannot read {path}: the GLB file is truncated or its first chunk is not JSON; "
                             "re-export it")
        text = data[20:20 + chunk_length]
    elif path.suffix.lower() == ".glb":
        raise UsageError(f"cannot read {path}: not a binary glTF file (it does not start with 'glTF'); pass a valid "
                         ".glb file or re-export it")
    else:
        text = data
    try:
        header = json.loads(text.decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise UsageError(f"cannot read {path}: its glTF JSON is not valid ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:160]}); pass a valid .gltf/.glb file or re-export it") from None
    if not isinstance(header, dict):
        raise UsageError(f"cannot read {path}: its glTF JSON is not an object; pass a valid .gltf/.glb file")
    version = str(header.get("asset", {}).get("version", "")) if isinstance(header.get("asset"), dict) else ""
    if not version.startswith("2."):
        raise UsageError(f"cannot read {path}: asset.version is {version or 'missing'!r}; only glTF 2.0 is read, "
                         "re-export it as glTF 2.0")
    return header, data


class GltfReader:
    """Reads one glTF file; `current` names the element being read (for errors)."""

    def __init__(self, path: Path, log: WarningLog) -> None:
        self.path = path
        self.log = log
        self.current = "the file"
        self.scene = Scene()
        self.mesh_names: set[str] = set()
        self.light_names: set[str] = set()
        self.material_names: set[str] = set()
        self.mats: dict[int, _Mat] = {}
        self.tm_materials: dict[int, Any] = {}
        self.elements: dict[str, str] = {}
        self.rotation = frame_rotation("y")

    # -- file level --

    def read(self) -> Scene:
        header, data = read_header(self.path)
        self.header = header
        self._check_required()
        geometry = self._trimesh_geometry(data)
        self.accessors = header.get("accessors", [])
        self.materials = header.get("materials", [])
        self.nodes = header.get("nodes", [])
        self.prims = self._match_primitives(geometry)
        lights_ext = header.get("extensions", {}).get("KHR_lights_punctual", {})
        self.light_defs = lights_ext.get("lights", []) if isinstance(lights_ext, dict) else []
        for name in sorted(set(header.get("extensions", {})) - {"KHR_lights_punctual"}):
            self.log.warn("the file", f"extension {name} is not supported; ignored")

        for k, anim in enumerate(header.get("animations", [])):
            name = anim.get("name")
            self.log.warn(f"animation {name!r}" if name else f"animation {k}",
                          "not played; every node is read at its rest transform")
        conv = np.eye(4)
        conv[:3, :3] = self.rotation
        for index, world in self._traverse():
            self._read_node(index, conv @ world)
        self.scene.metadata["mesh_elements"] = dict(self.elements)
        if not self.scene.meshes:
            self.log.warn("the file", "no triangle mesh in the scene")
        return self.scene

    def _check_required(self) -> None:
        required = set(self.header.get("extensionsRequired", []))
        missing = sorted(required - _REQUIRED_OK)
        if "KHR_draco_mesh_compression" in missing:
            if importlib.util.find_spec("DracoPy") is not None:  # trimesh decodes Draco with it
                missing.remove("KHR_draco_mesh_compression")
        if missing:
            raise UsageError(f"cannot read {self.path}: it requires the glTF extension(s) {', '.join(missing)}, "
                             "which gi-bench cannot read; re-export the file without them")

    def _trimesh_geometry(self, data: bytes) -> list[dict]:
        loader = load_glb if data[:4] == _GLB_MAGIC else load_gltf
        try:
            kwargs = loader(io.BytesIO(data), resolver=FilePathResolver(str(self.path)))
        except UsageError:
            raise
        except Exception as exc:  # trimesh raises many types for broken buffers, accessors and URIs
            msg = " ".join(str(exc).split())[:200] or "no message"
            raise UsageError(f"cannot read {self.path}: trimesh cannot load its buffers or primitives "
                             f"({type(exc).__name__}: {msg}); check that its .bin and image files sit beside it, "
                             "or re-export it") from None
        return list(kwargs.get("geometry", {}).values())

    def _match_primitives(self, geometry: list[dict]) -> dict[tuple[int, int], dict]:
        """{(mesh, primitive): trimesh geometry kwargs} for the primitives trimesh returned (file order)."""
        expected = [(m, k) for m, mesh in enumerate(self.header.get("meshes", []))
                    for k, prim in enumerate(mesh.get("primitives", [])) if prim.get("mode", 4) in _TRIMESH_MODES]
        if len(expected) != len(geometry):
            raise UsageError(f"cannot read {self.path}: trimesh returned {len(geometry)} primitive(s) where the file "
                             f"has {len(expected)}; re-export the file")
        out = {}
        for (m, k), geom in zip(expected, geometry, strict=True):
            prim = self.header["meshes"][m]["primitives"][k]
            count = self.accessors[prim["attributes"]["POSITION"]].get("count")
            if count != len(geom.get("vertices", ())):
                raise UsageError(f"cannot read {self.path}: mesh {m} primitive {k} has {count} positions but trimesh "
                                 f"read {len(geom.get('vertices', ()))}; re-export the file")
            out[(m, k)] = geom
            visual = geom.get("visual")
            if "material" in prim and visual is not None and getattr(visual, "material", None) is not None:
                self.tm_materials.setdefault(int(prim["material"]), visual.material)
        return out

    def _traverse(self):
        """(node index, [4, 4] world transform in the file's frame) of every node of the scene, parents first."""
        nodes = self.nodes
        scenes = self.header.get("scenes", [])
        if scenes:
            chosen = int(self.header.get("scene", 0))
            if len(scenes) > 1:
                self.log.warn("the file", f"{len(scenes)} scenes; read scene {chosen} only")
            roots = list(scenes[chosen].get("nodes", []))
        else:
            children = {c for n in nodes for c in n.get("children", [])}
            roots = [i for i in range(len(nodes)) if i not in children]
            if nodes:
                self.log.warn("the file", "no scenes; read every root node")
        seen: set[int] = set()
        stack = [(int(r), np.eye(4)) for r in reversed(roots)]
        while stack:
            index, parent = stack.pop()
            if index in seen:
                self.log.warn(_node_name(nodes, index), "reached twice (a node has one parent in glTF); read once")
                continue
            seen.add(index)
            world = parent @ _local_matrix(nodes[index])
            yield index, world
            stack.extend((int(c), world) for c in reversed(nodes[index].get("children", [])))

    # -- nodes --

    def _read_node(self, index: int, world: np.ndarray) -> None:
        node = self.nodes[index]
        element = _node_name(self.nodes, index)
        self.current = element
        if not np.isfinite(world).all():
            self.log.warn(element, "world transform is not finite; skipped")
            return
        if "camera" in node:
            self.log.warn(element, f"camera {node['camera']} is not read (gi-bench places its own cameras)")
        if "skin" in node:
            self.log.warn(element, "skin not applied; the mesh is read at the node's transform")
        for name in sorted(set(node.get("extensions", {})) - {"KHR_lights_punctual"}):
            self.log.warn(element, f"extension {name} is not supported; ignored")
        if "mesh" in node:
            self._read_mesh(int(node["mesh"]), node, element, world)
        light = node.get("extensions", {}).get("KHR_lights_punctual")
        if isinstance(light, dict) and "light" in light:
            self._read_light(int(light["light"]), node, element, world)

    def _read_mesh(self, m: int, node: dict, node_element: str, world: np.ndarray) -> None:
        mesh = self.header["meshes"][m]
        mesh_name = mesh.get("name") or f"mesh_{m}"
        prims = mesh.get("primitives", [])
        if "weights" in mesh or "weights" in node or any("targets" in p for p in prims):
            self.log.warn(f"mesh {mesh_name!r}", "morph targets not applied; read the base shape")
        flip = np.linalg.det(world[:3, :3]) < 0  # the spec: a negative determinant reverses the winding
        base_name = node.get("name") or mesh_name
        for k, prim in enumerate(prims):
            element = f"{node_element} mesh {mesh_name!r}" + (f" primitive {k}" if len(prims) > 1 else "")
            self.current = element
            mode = int(prim.get("mode", 4))
            if mode not in _TRIANGLE_MODES:
                self.log.warn(element, f"mode {_MODES.get(mode, mode)} is not a triangle surface; skipped")
                continue
            for name in sorted(set(prim.get("extensions", {}))):
                self.log.warn(element, f"extension {name} is not supported; ignored")
            geom = self.prims[(m, k)]
            faces = np.asarray(geom.get("faces"), np.int64).reshape(-1, 3)
            if flip:
                faces = faces[:, [0, 2, 1]]
            mat = self._material(prim.get("material"))
            albedo = self._face_albedo(mat, geom, prim, faces, element)
            positions = self._positions(geom, prim, element)
            normals = None
            if "NORMAL" in prim.get("attributes", {}) and geom.get("vertex_normals") is not None:
                normals = transform_normals(world, np.asarray(geom["vertex_normals"], np.float64))
            name = unique(base_name if len(prims) == 1 else f"{base_name}_{k}", self.mesh_names)
            built = build_mesh(name, transform_points(world, positions), faces, normals, mat.key, self.log, element,
                               face_albedo=albedo)
            if built is not None:
                self.scene.meshes.append(built)
                self.elements[name] = element

    def _positions(self, geom: dict, prim: dict, element: str) -> np.ndarray:
        acc = self.accessors[prim["attributes"]["POSITION"]]
        positions = np.asarray(geom["vertices"], np.float64)
        if acc.get("normalized") and acc.get("componentType") in _INT_MAX:
            positions = np.maximum(positions / _INT_MAX[acc["componentType"]], -1.0)
        if "sparse" in acc:
            self.log.warn(element, "POSITION is a sparse accessor; its sparse values are not applied")
        return positions

    # -- materials --

    def _texture_image(self, index: int, which: str):
        tm = self.tm_materials.get(index)
        return getattr(tm, which, None) if tm is not None else None

    def _material(self, index) -> _Mat:
        key = -1 if index is None else int(index)
        if key in self.mats:
            return self.mats[key]
        if index is None:
            mat = _Mat(unique(DEFAULT_MATERIAL, self.material_names), "a primitive without material",
                       np.asarray(DEFAULT_ALBEDO), None, ("repeat", "repeat"), None, default=True)
            self.log.warn(f"material {mat.key!r}", f"primitives without a material read as Lambertian, grey "
                                                   f"{DEFAULT_ALBEDO[0]} (or their COLOR_0)")
            self.scene.materials[mat.key] = Material(mat.key, albedo=DEFAULT_ALBEDO)
            self.mats[key] = mat
            return mat
        spec = self.materials[key]
        name = spec.get("name") or f"material_{key}"
        element = f"material {name!r}"
        notes: list[str] = []
        pbr = spec.get("pbrMetallicRoughness", {})
        factor = np.asarray(pbr.get("baseColorFactor", (1.0, 1.0, 1.0, 1.0)), np.float64).reshape(4)
        base = clip_unit(factor[:3], self.log, element, "baseColorFactor")
        albedo = base.copy()
        texture, wrap, transform = None, ("repeat", "repeat"), None
        info = pbr.get("baseColorTexture")
        if info is not None:
            image = self._texture_image(key, "baseColorTexture")
            tex_coord, transform, extra = self._texture_info(info)
            notes += [f"baseColorTexture {e}" for e in extra]
            if image is None:
                notes.append("baseColorTexture could not be loaded; used baseColorFactor alone")
            else:
                pixels = decoded_texture(image)
                albedo = base * pixels[:, :, :3].reshape(-1, 3).mean(axis=0)
                if tex_coord != 0:
                    notes.append(f"baseColorTexture uses TEXCOORD_{tex_coord} (only TEXCOORD_0 is read); reduced "
                                 "to its mean")
                else:
                    texture, wrap = pixels, self._wrap(info)
        alpha_mode = spec.get("alphaMode", "OPAQUE")
        if alpha_mode != "OPAQUE":
            notes.append(f"alphaMode {alpha_mode} (transparency) is not supported; read as opaque")
        if spec.get("doubleSided", False):
            notes.append("doubleSided is not supported; read one-sided (the front is the counter-clockwise side)")
        for tex in ("normalTexture", "occlusionTexture"):
            if tex in spec:
                notes.append(f"{tex} is not supported; ignored")

        emissive = np.asarray(spec.get("emissiveFactor", (0.0, 0.0, 0.0)), np.float64).reshape(3)
        extensions = spec.get("extensions", {})
        strength = extensions.get("KHR_materials_emissive_strength", {}).get("emissiveStrength", 1.0)
        emissive = emissive * float(strength)
        if "emissiveTexture" in spec:
            image = self._texture_image(key, "emissiveTexture")
            if image is None:
                notes.append("emissiveTexture could not be loaded; used emissiveFactor alone")
            else:
                mean = decoded_texture(image)[:, :, :3].reshape(-1, 3).mean(axis=0)
                emissive = emissive * mean
                notes.append("emissiveTexture reduced to its mean (emission is per material)")
        emission = clip_non_negative(emissive, self.log, element, "emission")

        roughness = float(pbr.get("roughnessFactor", 1.0))
        metallic = float(pbr.get("metallicFactor", 1.0))
        if "metallicRoughnessTexture" in pbr:
            image = self._texture_image(key, "metallicRoughnessTexture")
            if image is None:
                notes.append("metallicRoughnessTexture could not be loaded; used the factors alone")
            else:
                mean = image_pixels(image)[0].reshape(-1, 4).mean(axis=0)  # linear: G roughness, B metallic
                roughness, metallic = roughness * float(mean[1]), metallic * float(mean[2])
                notes.append("metallicRoughnessTexture reduced to its mean (roughness and metallic are per material)")
        roughness = float(np.clip(roughness, 0.0, 1.0))
        metallic = float(np.clip(metallic, 0.0, 1.0))
        for ext in sorted(set(extensions) - {"KHR_materials_emissive_strength"}):
            notes.append(f"extension {ext} is not supported; ignored")
        if notes:
            self.log.warn(element, "; ".join(notes))
        mat_key = unique(name, self.material_names)
        self.scene.materials[mat_key] = Material(
            mat_key, albedo=tuple(float(c) for c in np.clip(albedo, 0.0, 1.0)),
            emission=tuple(float(c) for c in emission), roughness=roughness, metallic=metallic)
        mat = _Mat(mat_key, element, base, texture, wrap, transform)
        self.mats[key] = mat
        return mat

    def _texture_info(self, info: dict) -> tuple[int, tuple | None, list[str]]:
        """(texCoord, KHR_texture_transform (offset, rotation, scale) or None, notes) of a textureInfo."""
        tex_coord = int(info.get("texCoord", 0))
        transform = None
        notes = []
        for ext, value in info.get("extensions", {}).items():
            if ext == "KHR_texture_transform":
                transform = (np.asarray(value.get("offset", (0.0, 0.0)), np.float64),
                             float(value.get("rotation", 0.0)),
                             np.asarray(value.get("scale", (1.0, 1.0)), np.float64))
                tex_coord = int(value.get("texCoord", tex_coord))
            else:
                notes.append(f"extension {ext} is not supported; ignored")
        return tex_coord, transform, notes

    def _wrap(self, info: dict) -> tuple[str, str]:
        texture = self.header.get("textures", [])[int(info["index"])]
        sampler = self.header.get("samplers", [])[int(texture["sampler"])] if "sampler" in texture else {}
        return _WRAP.get(sampler.get("wrapS", 10497), "repeat"), _WRAP.get(sampler.get("wrapT", 10497), "repeat")

    def _face_albedo(self, mat: _Mat, geom: dict, prim: dict, faces: np.ndarray, element: str) -> np.ndarray | None:
        """[F, 3] per-face albedo of a primitive (base colour texture × COLOR_0), None when it is constant."""
        per_face = None
        attributes = prim.get("attributes", {})
        if mat.texture is not None:
            visual = geom.get("visual")
            uv = getattr(visual, "uv", None) if visual is not None else None
            uv_acc = self.accessors[attributes["TEXCOORD_0"]] if "TEXCOORD_0" in attributes else {}
            if uv is None or len(uv) != len(geom["vertices"]):
                self.log.warn(element, f"no TEXCOORD_0 for the baseColorTexture of {mat.element}; used the "
                                       "texture's mean")
            elif uv_acc.get("normalized"):
                self.log.warn(element, "TEXCOORD_0 is a normalized integer accessor (not supported); used the "
                                       "texture's mean")
            else:
                uv = np.asarray(uv, np.float64)
                if mat.transform is not None:
                    uv = _texture_transform(uv, *mat.transform)
                tex = face_texture(mat.texture, uv, faces, *mat.wrap)[:, :3]
                per_face = mat.base[None, :] * tex
        if "COLOR_0" in attributes:
            colors = self._vertex_colors(geom, attributes["COLOR_0"], element)
            if colors is not None:
                corner_mean = colors[faces].mean(axis=1)
                if per_face is None:  # COLOR_0 multiplies the base colour (1 without a material, as in glTF)
                    constant = np.ones(3) if mat.default else np.asarray(self.scene.materials[mat.key].albedo)
                    per_face = np.broadcast_to(constant, corner_mean.shape)
                per_face = per_face * corner_mean
        if per_face is None:
            return None
        return clip_unit(per_face, self.log, element, "albedo").astype(np.float32)

    def _vertex_colors(self, geom: dict, accessor: int, element: str) -> np.ndarray | None:
        visual = geom.get("visual")
        raw = None
        if visual is not None and hasattr(visual, "vertex_attributes"):
            raw = visual.vertex_attributes.get("color")
        if raw is None:
            raw = geom.get("vertex_colors")
        if raw is None or len(raw) != len(geom["vertices"]):
            self.log.warn(element, "COLOR_0 could not be read; ignored")
            return None
        colors = np.asarray(raw, np.float64).reshape(len(raw), -1)[:, :3]
        ctype = self.accessors[accessor].get("componentType")
        if ctype in _INT_MAX:
            colors = colors / _INT_MAX[ctype]
        return colors

    # -- lights --

    def _read_light(self, index: int, node: dict, node_element: str, world: np.ndarray) -> None:
        spec = self.light_defs[index]
        name = spec.get("name") or node.get("name") or f"light_{index}"
        element = f"light {name!r} ({node_element})"
        self.current = element
        kind = spec.get("type")
        color = tuple(float(c) for c in np.asarray(spec.get("color", (1.0, 1.0, 1.0)), np.float64).reshape(3))
        intensity = float(spec.get("intensity", 1.0))
        if not math.isfinite(intensity) or intensity < 0:
            self.log.warn(element, f"intensity {intensity} is negative or not finite; skipped")
            return
        if "range" in spec:
            self.log.warn(element, f"range {spec['range']} is not supported; the light falls off as 1/d² without a "
                                   "cut-off")
        position = world[:3, 3].copy()
        if kind in ("point", "spot"):
            if kind == "spot":
                cone = spec.get("spot", {})
                self.log.warn(element, f"spot cone (innerConeAngle {cone.get('innerConeAngle', 0.0):g}, "
                                       f"outerConeAngle {cone.get('outerConeAngle', math.pi / 4):g} rad) is not "
                                       "supported; read as a point light of the same intensity in every direction")
            transform = np.eye(4)
            transform[:3, 3] = position
            radiance = intensity / (math.pi * POINT_LIGHT_RADIUS**2)  # a sphere of radiance L has intensity L·πr²
            light = Light(name=unique(name, self.light_names), kind="sphere", transform=transform, color=color,
                          intensity=radiance, radius=POINT_LIGHT_RADIUS)
        elif kind == "directional":
            direction = world[:3, :3] @ np.array([0.0, 0.0, -1.0])
            if not np.linalg.norm(direction) > 0:
                self.log.warn(element, "node transform has no direction (zero scale); skipped")
                return
            light = Light(name=unique(name, self.light_names), kind="distant",
                          transform=frame_with_minus_z(direction, position), color=color, intensity=intensity,
                          normalize=True)
        else:
            self.log.warn(element, f"light type {kind!r} is not supported (point, spot, directional are); skipped")
            return
        self.scene.lights.append(light)


def _texture_transform(uv: np.ndarray, offset: np.ndarray, rotation: float, scale: np.ndarray) -> np.ndarray:
    """KHR_texture_transform (T·R·S in glTF's top-left uv) applied to trimesh's bottom-left uv."""
    u, v = uv[:, 0], 1.0 - uv[:, 1]
    c, s = math.cos(rotation), math.sin(rotation)
    su, sv = u * scale[0], v * scale[1]
    u2 = c * su + s * sv + offset[0]
    v2 = -s * su + c * sv + offset[1]
    return np.stack([u2, 1.0 - v2], axis=1)


def read_gltf(path: Path, log: WarningLog) -> Scene:
    """The scene of a glTF 2.0 file; `UsageError` (naming the element being read) for one gi-bench cannot read."""
    reader = GltfReader(path, log)
    try:
        return reader.read()
    except UsageError:
        raise
    except (TypeError, ValueError, LookupError, ArithmeticError, AttributeError) as exc:
        msg = " ".join(str(exc).split())[:200] or "no message"
        raise UsageError(f"cannot read {path}: {reader.current} is not valid glTF ({type(exc).__name__}: {msg}); "
                         "re-export the file") from exc
