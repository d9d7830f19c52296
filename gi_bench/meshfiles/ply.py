"""PLY (ASCII or binary) -> Scene: one mesh, albedo from its vertex or face colours; rules in `gi_bench.meshfiles`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from gi_bench.errors import UsageError
from gi_bench.meshfiles.common import (
    DEFAULT_ALBEDO,
    WarningLog,
    build_mesh,
    clip_unit,
    frame_rotation,
    srgb_to_linear,
    transform_normals,
    unique,
)
from gi_bench.scene import Material, Scene

_COLOR = ("red", "green", "blue")
_VERTEX_READ = {"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "alpha"}
_FACE_READ = {"vertex_indices", "vertex_index", "red", "green", "blue", "alpha"}
_TEXCOORDS = {"s", "t", "u", "v", "texture_u", "texture_v", "texture_s", "texture_t", "texcoord"}


def _raw_colors(element: dict | None, count: int) -> tuple[np.ndarray, np.ndarray | None] | None:
    """(linear RGB [count, 3], alpha [count] or None) of a raw PLY element's colour properties, None when absent.

    Integer colours are sRGB-encoded (divided by their type's maximum, then decoded); float colours are linear.
    """
    if element is None or not all(c in element.get("properties", {}) for c in _COLOR):
        return None
    data = element["data"]
    if not isinstance(data, dict):
        return None
    columns = [np.asarray(data[c]).reshape(-1) for c in _COLOR]
    if any(len(c) != count for c in columns):
        return None
    rgb = np.stack(columns, axis=1)
    if np.issubdtype(rgb.dtype, np.integer):
        rgb = srgb_to_linear(rgb.astype(np.float64) / float(np.iinfo(rgb.dtype).max))
    else:
        rgb = rgb.astype(np.float64)
    alpha = None
    if "alpha" in data:
        raw_alpha = np.asarray(data["alpha"]).reshape(-1)
        top = float(np.iinfo(raw_alpha.dtype).max) if np.issubdtype(raw_alpha.dtype, np.integer) else 1.0
        alpha = raw_alpha.astype(np.float64) / top
    return rgb, alpha


class PlyReader:
    def __init__(self, path: Path, log: WarningLog, up_axis: str = "z") -> None:
        self.path = path
        self.log = log
        self.rotation = frame_rotation(up_axis)

    def read(self) -> Scene:
        try:
            loaded = trimesh.load(str(self.path), file_type="ply", process=False)
        except Exception as exc:  # trimesh raises many types for a broken header or body
            msg = " ".join(str(exc).split())[:200] or "no message"
            raise UsageError(f"cannot read {self.path}: trimesh cannot read it as PLY ({type(exc).__name__}: {msg}); "
                             "pass a valid .ply file or re-export it") from None
        scene = Scene()
        name = self.path.stem or "ply"
        element = f"mesh {name!r}"
        if isinstance(loaded, trimesh.Scene):  # a file of several geometries: read the triangle meshes
            geometries = [g for g in loaded.geometry.values()]
        else:
            geometries = [loaded]
        meshes = [g for g in geometries if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not meshes:
            self.log.warn("the file", "no faces (a point cloud or empty); nothing to read")
            scene.metadata["mesh_elements"] = {}
            return scene
        geom = meshes[0]
        raw = geom.metadata.get("_ply_raw") or {}
        self._check_properties(raw)
        faces = np.asarray(geom.faces, np.int64).reshape(-1, 3)
        albedo = self._face_albedo(geom, raw, faces, element)
        normals = None
        if all(k in raw.get("vertex", {}).get("properties", {}) for k in ("nx", "ny", "nz")):
            normals = transform_normals(_matrix(self.rotation), np.asarray(geom.vertex_normals, np.float64))
        key = unique(name, set())
        if albedo is None:
            self.log.warn(element, f"no vertex or face colours; read as grey {DEFAULT_ALBEDO[0]} Lambertian")
            material = Material(key, albedo=DEFAULT_ALBEDO)
        else:
            material = Material(key, albedo=tuple(float(c) for c in albedo.mean(axis=0)))
        mesh = build_mesh(name, np.asarray(geom.vertices, np.float64) @ self.rotation.T, faces, normals, key, self.log,
                          element, face_albedo=albedo)
        scene.materials[key] = material
        if mesh is not None:
            scene.meshes.append(mesh)
        scene.metadata["mesh_elements"] = {name: element} if mesh is not None else {}
        return scene

    def _check_properties(self, raw: dict) -> None:
        for elem_name, elem in raw.items():
            props = set(elem.get("properties", {}))
            if elem_name == "vertex":
                unread = props - _VERTEX_READ
            elif elem_name == "face":
                unread = props - _FACE_READ
            else:
                self.log.warn(f"element {elem_name!r}", "not read")
                continue
            tex = sorted(unread & _TEXCOORDS)
            if tex:
                self.log.warn(f"element {elem_name!r}", f"texture coordinates ({', '.join(tex)}) are not read (a PLY "
                                                        "names no texture); the albedo is the colours")
            other = sorted(unread - _TEXCOORDS)
            if other:
                self.log.warn(f"element {elem_name!r}", f"properties {', '.join(other)} are not read")

    def _face_albedo(self, geom, raw: dict, faces: np.ndarray, element: str) -> np.ndarray | None:
        """[F, 3] albedo: the mean of the corners' vertex colours, else the face colours; None without colours."""
        vertex = _raw_colors(raw.get("vertex"), len(geom.vertices))
        face = _raw_colors(raw.get("face"), len(faces))
        kind = getattr(geom.visual, "kind", None)
        if vertex is None and kind == "vertex":  # no raw data: trimesh's 8-bit colours
            vc = np.asarray(geom.visual.vertex_colors, np.float64) / 255.0
            vertex = srgb_to_linear(vc[:, :3]), vc[:, 3]
        if face is None and kind == "face" and vertex is None:
            fc = np.asarray(geom.visual.face_colors, np.float64) / 255.0
            face = srgb_to_linear(fc[:, :3]), fc[:, 3]
        if vertex is not None:
            if face is not None:
                self.log.warn(element, "has vertex and face colours; read the vertex colours")
            rgb, alpha = vertex
            per_face = rgb[faces].mean(axis=1)
        elif face is not None:
            rgb, alpha = face
            per_face = rgb
        else:
            return None
        if alpha is not None and (alpha < 1.0).any():
            self.log.warn(element, "alpha (transparency) is not supported; read as opaque")
        return clip_unit(per_face, self.log, element, "colour").astype(np.float32)


def _matrix(rotation: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = rotation
    return m


def read_ply(path: Path, log: WarningLog, up_axis: str = "z") -> Scene:
    return PlyReader(path, log, up_axis).read()
