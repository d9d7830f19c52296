"""Wavefront OBJ + MTL -> Scene; the rules are in `gi_bench.meshfiles`.

trimesh reads the geometry (``v``/``vt``/``vn``/``f``, polygons triangulated, one geometry per material); this module
parses the MTL files named by ``mtllib`` itself, so that ``Kd`` and ``Ke`` keep their exact values (trimesh rounds
them to 8 bits) and every statement it does not read is named in a warning.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from PIL import Image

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
    transform_normals,
    transform_points,
    unique,
)
from gi_bench.scene import Material, Scene

DEFAULT_MATERIAL = "default"  # faces without a (known) material
# read: Kd, Ke, map_Kd. Ignored without a warning: they change nothing a path tracer computes from a Lambertian
# surface (ambient terms, the index of refraction of an opaque surface, the illumination model number, the
# specular exponent, which a warning about Ks covers when Ks is not black).
_READ = {"newmtl", "kd", "ke", "map_kd"}
_SILENT = {"ka", "map_ka", "ni", "illum", "ns"}
_NEUTRAL = {"ks": (0.0, 0.0, 0.0), "d": (1.0,), "tr": (0.0,), "tf": (1.0, 1.0, 1.0)}  # values that change nothing


@dataclass
class MtlMaterial:
    """One ``newmtl`` block: its statements as written (key lower-cased -> (key as written, rest of the line))."""

    name: str
    folder: Path
    statements: dict[str, tuple[str, str]] = field(default_factory=dict)


def parse_mtl(text: str, folder: Path) -> dict[str, MtlMaterial]:
    """The materials of an MTL file's text; `folder` is where its texture paths are relative to."""
    out: dict[str, MtlMaterial] = {}
    current: MtlMaterial | None = None
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        key, _, rest = line.partition(" ")
        rest = rest.strip()
        if key.lower() == "newmtl":
            current = MtlMaterial(rest, folder)
            out[rest] = current
        elif current is not None:
            current.statements[key.lower()] = (key, rest)
    return out


def _numbers(rest: str) -> tuple[float, ...] | None:
    try:
        values = tuple(float(x) for x in rest.split())
    except ValueError:
        return None
    return values or None


def _neutral(key: str, rest: str) -> bool:
    values = _numbers(rest)
    if values is None or key not in _NEUTRAL:
        return False
    want = _NEUTRAL[key]
    return len(values) in (1, len(want)) and all(v == want[min(i, len(want) - 1)] for i, v in enumerate(values))


class ObjReader:
    def __init__(self, path: Path, log: WarningLog, up_axis: str = "y") -> None:
        self.path = path
        self.log = log
        self.rotation = frame_rotation(up_axis)
        self.scene = Scene()
        self.material_names: set[str] = set()
        self.mesh_names: set[str] = set()
        self.keys: dict[str | None, str] = {}  # MTL name (None: none) -> scene material key
        self.textures: dict[str, np.ndarray | None] = {}  # scene material key -> decoded map_Kd
        self.kd: dict[str, np.ndarray] = {}  # scene material key -> Kd
        self.mtl: dict[str, MtlMaterial] = {}

    def read(self) -> Scene:
        data = self.path.read_bytes()
        if b"\x00" in data:
            raise UsageError(f"cannot read {self.path}: not a text OBJ file (it holds NUL bytes); pass a Wavefront "
                             ".obj file or re-export it")
        text = data.decode("utf-8", errors="replace")
        self._read_mtllibs(text)
        self._check_statements(text)
        try:
            loaded = trimesh.load(str(self.path), file_type="obj", force="scene", process=False)
        except Exception as exc:  # trimesh raises many types (IndexError for a bad face index, ...)
            msg = " ".join(str(exc).split())[:200] or "no message"
            raise UsageError(f"cannot read {self.path}: trimesh cannot read it as OBJ ({type(exc).__name__}: {msg}); "
                             "check the file or re-export it") from None
        has_normals = re.search(r"^[ \t]*vn[ \t]", text, re.MULTILINE) is not None
        conv = np.eye(4)
        conv[:3, :3] = self.rotation
        elements = {}
        for node in loaded.graph.nodes_geometry:
            matrix, geom_name = loaded.graph[node]
            geom = loaded.geometry[geom_name]
            element = f"object {geom_name!r}"
            if not isinstance(geom, trimesh.Trimesh):
                self.log.warn(element, f"{type(geom).__name__} is not a triangle surface; skipped")
                continue
            world = conv @ np.asarray(matrix, np.float64)
            visual = geom.visual
            material = getattr(visual, "material", None)
            mtl_name = getattr(material, "name", None) if material is not None else None
            key = self._material(mtl_name, element)
            faces = np.asarray(geom.faces, np.int64).reshape(-1, 3)
            if np.linalg.det(world[:3, :3]) < 0:
                faces = faces[:, [0, 2, 1]]
            albedo = self._face_albedo(mtl_name, geom, faces, element)
            normals = transform_normals(world, np.asarray(geom.vertex_normals, np.float64)) if has_normals else None
            name = unique(geom_name, self.mesh_names)
            mesh = build_mesh(name, transform_points(world, geom.vertices), faces, normals, key, self.log, element,
                              face_albedo=albedo)
            if mesh is not None:
                self.scene.meshes.append(mesh)
                elements[name] = element + (f" material {mtl_name!r}" if mtl_name else "")
        self.scene.metadata["mesh_elements"] = elements
        if not self.scene.meshes:
            self.log.warn("the file", "no faces")
        return self.scene

    def _read_mtllibs(self, text: str) -> None:
        for m in re.finditer(r"^[ \t]*mtllib[ \t]+(.+?)[ \t]*$", text, re.MULTILINE):
            names = m.group(1)
            candidates = [names] if (self.path.parent / names).is_file() else names.split()
            for name in candidates:
                file = self.path.parent / name
                if not file.is_file():
                    self.log.warn(f"mtllib {name!r}", "file not found; its materials read as grey "
                                                      f"{DEFAULT_ALBEDO[0]} Lambertian")
                    continue
                parsed = parse_mtl(file.read_bytes().decode("utf-8", errors="replace"), file.parent)
                for mat_name, mat in parsed.items():
                    self.mtl.setdefault(mat_name, mat)

    def _check_statements(self, text: str) -> None:
        """One warning per kind of OBJ statement that is not read."""
        kinds = {"l": "lines (l)", "p": "points (p)", "curv": "curves (curv)", "curv2": "curves (curv2)",
                 "surf": "free-form surfaces (surf)", "cstype": "free-form geometry (cstype)"}
        for key, what in kinds.items():
            if re.search(rf"^[ \t]*{key}[ \t]", text, re.MULTILINE):
                self.log.warn("the file", f"{what} are not surfaces; skipped")
        if re.search(r"^[ \t]*v([ \t]+\S+){6}", text, re.MULTILINE):
            self.log.warn("the file", "vertex colours (v x y z r g b) are not read; the albedo is the MTL's Kd")
        used = set(m.group(1) for m in re.finditer(r"^[ \t]*usemtl[ \t]+(.+?)[ \t]*$", text, re.MULTILINE))
        for name in sorted(used - set(self.mtl)):
            self.log.warn(f"material {name!r}", f"not defined in any mtllib file; read as grey {DEFAULT_ALBEDO[0]} "
                                                "Lambertian")

    # -- materials --

    def _material(self, mtl_name: str | None, element: str) -> str:
        if mtl_name in self.keys:
            return self.keys[mtl_name]
        mat = self.mtl.get(mtl_name) if mtl_name is not None else None
        if mat is None:
            key = unique(DEFAULT_MATERIAL if mtl_name is None else mtl_name, self.material_names)
            if mtl_name is None:
                self.log.warn(element, f"no material; read as grey {DEFAULT_ALBEDO[0]} Lambertian")
            self.scene.materials[key] = Material(key, albedo=DEFAULT_ALBEDO)
            self.keys[mtl_name] = key
            return key
        where = f"material {mat.name!r}"
        st = mat.statements
        notes = []
        texture = self._texture(mat, notes)
        kd = _numbers(st["kd"][1]) if "kd" in st else None
        if "kd" in st and (kd is None or len(kd) not in (1, 3)):
            notes.append(f"Kd {st['kd'][1]!r} is not 1 or 3 numbers (spectral and XYZ colours are not read)")
            kd = None
        if kd is None:
            kd = (1.0, 1.0, 1.0) if texture is not None else DEFAULT_ALBEDO
            if texture is None:
                notes.append(f"no Kd; read as grey {DEFAULT_ALBEDO[0]}")
        kd_rgb = clip_unit(np.resize(np.asarray(kd, np.float64), 3), self.log, where, "Kd")
        ke = _numbers(st["ke"][1]) if "ke" in st else (0.0,)
        if ke is None or len(ke) not in (1, 3):
            notes.append(f"Ke {st['ke'][1]!r} is not 1 or 3 numbers; read as black")
            ke = (0.0,)
        ke_rgb = clip_non_negative(np.resize(np.asarray(ke, np.float64), 3), self.log, where, "Ke")
        albedo = kd_rgb if texture is None else kd_rgb * texture[:, :, :3].reshape(-1, 3).mean(axis=0)
        ignored = [f"{written} {rest}".strip() for key, (written, rest) in st.items()
                   if key not in _READ and key not in _SILENT and not _neutral(key, rest)]
        if ignored:
            notes.append(f"not read: {', '.join(ignored)}; read as an opaque Lambertian surface")
        if notes:
            self.log.warn(where, "; ".join(notes))
        key = unique(mat.name, self.material_names)
        self.scene.materials[key] = Material(key, albedo=tuple(float(c) for c in albedo),
                                             emission=tuple(float(c) for c in ke_rgb))
        self.keys[mtl_name] = key
        self.textures[key] = texture
        self.kd[key] = kd_rgb
        return key

    def _texture(self, mat: MtlMaterial, notes: list[str]) -> np.ndarray | None:
        """The decoded map_Kd image of `mat`, or None (with a note when it cannot be loaded)."""
        if "map_kd" not in mat.statements:
            return None
        rest = mat.statements["map_kd"][1]
        tokens = rest.split()
        file_name = rest
        if tokens and tokens[0].startswith("-"):
            notes.append(f"map_Kd options {' '.join(tokens[:-1])!r} are not supported; ignored")
            file_name = tokens[-1]
        file = mat.folder / file_name
        try:
            with Image.open(file) as image:
                return decoded_texture(image)
        except Exception as exc:  # Pillow raises many types for unreadable images
            notes.append(f"map_Kd {file_name!r} cannot be loaded ({type(exc).__name__}); used Kd alone")
            return None

    def _face_albedo(self, mtl_name: str | None, geom, faces: np.ndarray, element: str) -> np.ndarray | None:
        key = self.keys[mtl_name]
        texture = self.textures.get(key)
        if texture is None:
            return None
        uv = getattr(geom.visual, "uv", None)
        if uv is None or len(uv) != len(geom.vertices):
            self.log.warn(element, f"no texture coordinates (vt) for the map_Kd of material {mtl_name!r}; used the "
                                   "texture's mean")
            return None
        tex = face_texture(texture, np.asarray(uv, np.float64), faces)[:, :3]
        return clip_unit(self.kd[key][None, :] * tex, self.log, element, "albedo").astype(np.float32)


def read_obj(path: Path, log: WarningLog, up_axis: str = "y") -> Scene:
    return ObjReader(path, log, up_axis).read()
