"""Scene -> an in-memory Mitsuba 3 scene (`to_mitsuba`), grouped to keep instance counts small.

`to_mitsuba(scene)` returns a `MitsubaScene`: the loaded ``mi.Scene``, the shape groups it
is made of (with a map from every Mitsuba triangle back to its source mesh and face), and
conversion statistics. Nothing touches the disk: meshes are ``mi.Mesh`` objects whose
buffers are filled from numpy.

Grouping (the number of BSDF and emitter instances drives Dr.Jit kernel size and recompiles,
see docs/references.md):

- **diffuse**: every non-emissive mesh whose material is not glossy is merged into ONE mesh
  with a per-face attribute ``face_color`` (``Mesh.face_albedo`` or the material's albedo)
  and ONE ``diffuse`` BSDF whose reflectance is a ``mesh_attribute`` texture.
- **glossy**: every non-emissive mesh with a glossy material (`Material.is_glossy`: roughness
  below 1 or metallic above 0) is merged into ONE mesh with ONE ``principled`` BSDF whose
  ``base_color``, ``roughness`` and ``metallic`` are all ``mesh_attribute`` textures
  (``face_color``, ``face_roughness``, ``face_metallic``). Mitsuba 3.9's principled BSDF
  accepts mesh-attribute textures for all three (checked: it evaluates identically to
  constant-valued instances), so the instance count does not grow with the number of
  distinct (roughness, metallic) pairs either. A glossy material without roughness gets the
  UsdPreviewSurface default 0.5, without metallic 0. A material with roughness >= 1 and no
  metallic is not glossy and goes to the diffuse group.
- **emissive**: meshes whose material emits are grouped by identical emitted radiance; each
  group is one mesh with an ``area`` emitter of that radiance and the shared diffuse (or
  principled, for glossy emissive materials) BSDF: emissive surfaces also reflect.
- **lights** (UsdLux) become triangle meshes (`light_mesh`: analytic shapes would bake their
  transform into the kernel and recompile it for every scene); the text below describes the
  frames they follow. rect -> ``rectangle`` (Mitsuba's local [-1, 1]² in XY with normal +Z)
  scaled to width × height and turned 180° about local X so that the emitting side faces the
  light's local −Z; disk -> ``disk`` likewise; sphere -> ``sphere`` of ``radius``, emitting
  outward. Each gets an ``area`` emitter of radiance `Light.radiance()` and one shared black
  ``diffuse`` BSDF (light prims do not reflect light). Area emitters are one-sided: black
  from behind. A light of zero radiance keeps its (black, occluding) surface, matching
  `gi_bench.points` where its surface is still there, but gets no emitter. Distant ->
  ``directional`` emitter with ``irradiance = Light.irradiance()`` along local −Z. Dome ->
  ``constant`` emitter of `Light.radiance()`, or ``envmap`` of the texture times it with
  ``to_world`` the dome's rotation (Mitsuba's envmap follows the same OpenEXR lat-long
  convention; tier tests in tests/render/test_dome_light.py). Mitsuba holds one environment:
  a second dome is skipped (warned).

Shading normals: meshes are built WITHOUT vertex normals by default, so Mitsuba shades with
the geometric (face) normal from the winding. That is exact for our flat-shaded parts (which
duplicate vertices per side) and it is what `gi_bench.points` uses as the query normal, so a
probe ray's hit normal, its shading frame and the query normal all agree, also on curved parts
(cylinders, spheres) whose vertex normals are smooth and on meshes read from USD whose normals
may be arbitrary. ``to_mitsuba(scene, vertex_normals=True)`` passes `Mesh.normals` instead.

Degenerate input: faces with an out-of-range vertex index or a non-finite vertex are dropped
with a warning naming the mesh; faces of area < `MIN_FACE_AREA` (1e-12 m², computed in float64)
are dropped with a per-mesh count. A scene with nothing that emits raises `UsageError` unless
``allow_dark=True``.

Far from the origin (regression: stress axis ``units_and_offset``, "scene far from the
origin"): Mitsuba offsets every spawned ray by ``(1 + max|p|) · 8.9e-5`` along the normal, so
at 1e4 m a ray starts ~0.9 m off its surface and skips whatever is nearer (measured on the tiny
preset's scene 0 moved by (1e4, 1e4, 5e3) m: 12 % of the queries off by > 4 σ, mean +13 %).
``to_mitsuba(scene, centre=True)`` renders in a scene-centred frame instead: every vertex is
translated by −`MitsubaScene.origin` (the bounds' centre rounded to whole metres, subtracted in
float64), and `estimate_irradiance` given the `MitsubaScene` (not its ``mi_scene``) moves the
query points the same way (`MitsubaScene.to_local`). The default stays ``centre=False`` (world
frame), because callers that pass ``converted.mi_scene`` with world coordinates (their own camera
rays too) would otherwise miss the geometry; such a conversion of a scene farther than
`FAR_FROM_ORIGIN` from the origin warns with the fix.
"""

from __future__ import annotations

import re
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from gi_bench.errors import UsageError
from gi_bench.render.backend import BackendInfo, load_mitsuba
from gi_bench.scene import Light, Material, Mesh, Scene

MIN_FACE_AREA = 1e-12  # m²; smaller faces are dropped as degenerate
FAR_FROM_ORIGIN = 1e3  # m; a world-frame conversion of a scene reaching farther warns (module docstring)
FACE_COLOR = "face_color"
FACE_ROUGHNESS = "face_roughness"
FACE_METALLIC = "face_metallic"
DEFAULT_ROUGHNESS = 0.5  # UsdPreviewSurface fallback
DEFAULT_METALLIC = 0.0

GroupKind = Literal["diffuse", "glossy", "emissive", "light"]


class ConversionWarning(UserWarning):
    """Input that `to_mitsuba` repaired (dropped faces, clipped albedo, ...)."""


@dataclass
class ShapeGroup:
    """One Mitsuba shape and where its triangles came from.

    kind: "diffuse" / "glossy" (merged non-emissive meshes), "emissive" (merged meshes of one
        emitted radiance) or "light" (a UsdLux rect/disk/sphere light's shape).
    emission: [3] float64 emitted radiance of the shape's front side (0 when it emits nothing).
    source_mesh, source_face: [F] int32, for every triangle of a merged mesh, the index into
        `Scene.meshes` and the face index in that mesh (None for light shapes).
    light: index into `Scene.lights` for a light shape, else None.
    vertices, faces: the shape's triangles in WORLD coordinates as the scene holds them ([V, 3]
        float32 mesh vertices, float64 for light shapes; [F, 3] vertex indices, row = Mitsuba's
        ``prim_index``), before any centring and before Mitsuba's float32 copy: what exact
        float64 hit computations use (`gi_bench.render.views`).
    face_albedo: [F, 3] float32 per-face diffuse albedo given to Mitsuba (``face_color``), or None
        for light shapes (black).
    """

    name: str
    kind: GroupKind
    shape: Any
    emission: np.ndarray
    source_mesh: np.ndarray | None = None
    source_face: np.ndarray | None = None
    light: int | None = None
    vertices: np.ndarray | None = field(default=None, repr=False)
    faces: np.ndarray | None = field(default=None, repr=False)
    face_albedo: np.ndarray | None = field(default=None, repr=False)

    @property
    def num_faces(self) -> int:
        return 0 if self.source_face is None else int(self.source_face.shape[0])


@dataclass
class MitsubaScene:
    """A loaded Mitsuba scene plus what is needed to interpret hits on it.

    mi_scene: the ``mi.Scene``.
    groups: the shapes, in a fixed order (diffuse, glossy, emissive groups, lights).
    distant: indices into `Scene.lights` of the lights converted to ``directional`` emitters.
    stats: counts (``shapes``, ``bsdfs``, ``emitters``, ``triangles_in``, ``triangles``,
        ``triangles_dropped`` and its split by reason), ``warnings`` and ``backend``
        (`BackendInfo.to_dict()`). No timings: those are in `convert_seconds`.
    origin: [3] float64 world position of the Mitsuba frame's origin (zeros unless converted
        with ``centre=True``): Mitsuba coordinates are world coordinates − origin.
    """

    mi_scene: Any
    groups: list[ShapeGroup]
    distant: list[int]
    stats: dict
    backend: BackendInfo
    convert_seconds: float = 0.0
    _shape_ids: list[int] = field(default_factory=list, repr=False)
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """World positions [..., 3] -> float64 positions in the Mitsuba scene's frame."""
        return np.asarray(points, np.float64) - self.origin

    def group_index(self, si: Any) -> Any:
        """``mi.Int32`` index into `groups` of the shape each surface interaction hit (-1: none)."""
        mi, dr, _ = load_mitsuba()
        ids = dr.reinterpret_array(mi.UInt32, si.shape)
        out = dr.full(mi.Int32, -1, dr.width(ids))
        for k, sid in enumerate(self._shape_ids):
            out = dr.select(ids == sid, k, out)
        return dr.select(si.is_valid(), out, -1)

    def source_faces(self, group: np.ndarray, prim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mesh, face) [P] int64 indices into `Scene.meshes` for group / primitive indices [P].

        -1 where the group is -1 (no hit) or a light shape.
        """
        group = np.asarray(group, np.int64).reshape(-1)
        prim = np.asarray(prim, np.int64).reshape(-1)
        mesh = np.full(group.shape, -1, np.int64)
        face = np.full(group.shape, -1, np.int64)
        for k, g in enumerate(self.groups):
            if g.source_face is None:
                continue
            sel = (group == k) & (prim >= 0) & (prim < g.num_faces)
            mesh[sel] = g.source_mesh[prim[sel]]
            face[sel] = g.source_face[prim[sel]]
        return mesh, face


# --- input cleaning ----------------------------------------------------------------------------


@dataclass
class _CleanMesh:
    index: int
    mesh: Mesh
    material: Material
    keep: np.ndarray  # [F] bool


def _warn(log: list[str], text: str) -> None:
    log.append(text)
    warnings.warn(text, ConversionWarning, stacklevel=3)


def _clean_faces(mesh: Mesh, counts: dict, log: list[str]) -> np.ndarray:
    """[F] bool of the faces to keep; counts and warns about the others."""
    v, f = mesh.vertices, mesh.faces
    n_vert = v.shape[0]
    keep = np.ones(f.shape[0], dtype=bool)
    if f.shape[0] == 0:
        return keep
    bad_index = ((f < 0) | (f >= n_vert)).any(axis=1)
    if bad_index.any():
        k = int(bad_index.sum())
        counts["bad_index"] += k
        _warn(log, f"mesh {mesh.name!r}: dropped {k} face(s) with a vertex index outside [0, {n_vert})")
        keep &= ~bad_index
    fs = np.where(keep[:, None], f, 0) if not keep.all() else f
    finite_vertex = np.isfinite(v).all(axis=1)
    if not finite_vertex.all():
        bad = ~finite_vertex[fs].all(axis=1) & keep
        k = int(bad.sum())
        if k:
            counts["nonfinite"] += k
            _warn(log, f"mesh {mesh.name!r}: dropped {k} face(s) with non-finite (NaN/Inf) vertex positions")
            keep &= ~bad
        fs = np.where(keep[:, None], fs, 0)
    vd = v.astype(np.float64)
    p0, p1, p2 = vd[fs[:, 0]], vd[fs[:, 1]], vd[fs[:, 2]]
    with np.errstate(invalid="ignore", over="ignore"):
        cr = np.cross(p1 - p0, p2 - p0)
        area2 = np.einsum("ij,ij->i", cr, cr)  # (2·area)²
    small = ~(area2 >= (2.0 * MIN_FACE_AREA) ** 2) & keep
    if small.any():
        k = int(small.sum())
        counts["degenerate"] += k
        _warn(log, f"mesh {mesh.name!r}: dropped {k} degenerate face(s) of area < {MIN_FACE_AREA:g} m²")
        keep &= ~small
    return keep


def _clean_color(values: np.ndarray, what: str, log: list[str]) -> np.ndarray:
    """Clip reflectances to [0, 1] (NaN -> 0), warning once when anything changed."""
    bad = ~np.isfinite(values) | (values < 0.0) | (values > 1.0)
    if bad.any():
        _warn(log, f"{what}: {int(bad.any(axis=-1).sum())} value(s) outside [0, 1] or non-finite clipped")
        values = np.clip(np.nan_to_num(values, nan=0.0, posinf=1.0, neginf=0.0), 0.0, 1.0)
    return values


def _emission_of(material: Material, log: list[str]) -> tuple[float, float, float]:
    e = np.asarray(material.emission, np.float64).reshape(3)
    if not np.isfinite(e).all():
        raise UsageError(f"material {material.name!r} has non-finite emission {tuple(e)}; fix the input scene")
    if (e < 0).any():
        _warn(log, f"material {material.name!r}: negative emission {tuple(e)} clipped to 0")
        e = np.maximum(e, 0.0)
    return (float(e[0]), float(e[1]), float(e[2]))


# --- Mitsuba objects ---------------------------------------------------------------------------


def _safe_id(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]", "_", text)


def _merge(parts: list[_CleanMesh]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Concatenate kept faces: vertices [V,3] f32, faces [F,3] u32, source mesh/face [F] i32."""
    verts, faces, src_mesh, src_face = [], [], [], []
    offset = 0
    for p in parts:
        m = p.mesh
        keep_idx = np.flatnonzero(p.keep) if not p.keep.all() else None
        f = m.faces if keep_idx is None else m.faces[keep_idx]
        verts.append(m.vertices)
        faces.append(f.astype(np.uint32) + np.uint32(offset))
        src_face.append(np.arange(m.num_faces, dtype=np.int32) if keep_idx is None else keep_idx.astype(np.int32))
        src_mesh.append(np.full(f.shape[0], p.index, dtype=np.int32))
        offset += m.vertices.shape[0]
    v = np.concatenate(verts) if len(verts) > 1 else verts[0]
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        # Unreferenced non-finite vertices would still enter the mesh's bounding box.
        v = v.copy()
        v[bad] = v[np.flatnonzero(~bad)[0]] if (~bad).any() else 0.0
    return (v, np.concatenate(faces) if len(faces) > 1 else faces[0],
            np.concatenate(src_mesh), np.concatenate(src_face))


def _face_values(parts: list[_CleanMesh], log: list[str], glossy: bool) -> dict[str, np.ndarray]:
    """Per-face attributes [F, k] float32 of the merged mesh, in merge order."""
    colors, rough, metal = [], [], []
    for p in parts:
        if p.mesh.face_albedo is not None and p.mesh.face_albedo.shape[0] != p.mesh.num_faces:
            raise UsageError(f"mesh {p.mesh.name!r} has face_albedo for {p.mesh.face_albedo.shape[0]} faces but "
                             f"{p.mesh.num_faces} faces; fix the input scene")
        a = p.mesh.albedo_per_face(p.material)
        a = a if p.keep.all() else a[p.keep]
        colors.append(_clean_color(np.asarray(a, np.float32), f"mesh {p.mesh.name!r} albedo", log))
        if glossy:
            r = DEFAULT_ROUGHNESS if p.material.roughness is None else p.material.roughness
            mt = DEFAULT_METALLIC if p.material.metallic is None else p.material.metallic
            n = colors[-1].shape[0]
            rough.append(np.full(n, np.clip(r, 0.0, 1.0), np.float32))
            metal.append(np.full(n, np.clip(mt, 0.0, 1.0), np.float32))
    out = {FACE_COLOR: np.concatenate(colors).reshape(-1, 3)}
    if glossy:
        out[FACE_ROUGHNESS] = np.concatenate(rough).reshape(-1, 1)
        out[FACE_METALLIC] = np.concatenate(metal).reshape(-1, 1)
    return out


def _build_mesh(mi: Any, name: str, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None,
                attributes: dict[str, np.ndarray], bsdf: Any, emitter: Any = None) -> Any:
    props = mi.Properties()
    props["bsdf"] = bsdf
    if emitter is not None:
        props["emitter"] = emitter
    mesh = mi.Mesh(name, int(vertices.shape[0]), int(faces.shape[0]), props,
                   has_vertex_normals=normals is not None, has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, np.float32).reshape(-1))
    params["faces"] = mi.UInt32(np.ascontiguousarray(faces, np.uint32).reshape(-1))
    if normals is not None:
        params["vertex_normals"] = mi.Float(np.ascontiguousarray(normals, np.float32).reshape(-1))
    params.update()
    for key, values in attributes.items():
        mesh.add_attribute(key, int(values.shape[1]), mi.Float(np.ascontiguousarray(values, np.float32).reshape(-1)))
    return mesh


def _merged_normals(parts: list[_CleanMesh], log: list[str]) -> np.ndarray:
    out = []
    for p in parts:
        n = p.mesh.normals.astype(np.float64)
        if n.shape != p.mesh.vertices.shape:
            raise UsageError(f"mesh {p.mesh.name!r} has {n.shape[0]} normals for {p.mesh.vertices.shape[0]} vertices; "
                             "fix the input scene or convert without vertex normals")
        length = np.linalg.norm(n, axis=1, keepdims=True)
        ok = np.isfinite(length[:, 0]) & (length[:, 0] > 0)
        if not ok.all():
            _warn(log, f"mesh {p.mesh.name!r}: {int((~ok).sum())} zero or non-finite vertex normal(s) set to +Z")
        out.append(np.where(ok[:, None], n / np.where(ok[:, None], length, 1.0), [0.0, 0.0, 1.0]))
    return np.concatenate(out).astype(np.float32)


def _rgb(value: np.ndarray) -> dict:
    return {"type": "rgb", "value": [float(x) for x in np.asarray(value, np.float64).reshape(3)]}


LIGHT_SEGMENTS = 64  # polygon sides of a disk light's mesh; sphere lights use 32 × 16


def light_mesh(light: Light) -> tuple[np.ndarray, np.ndarray]:
    """World-space triangles (vertices [V, 3], faces [F, 3]) of a rect, disk or sphere light.

    Lights become triangle meshes rather than Mitsuba's analytic `rectangle`/`disk`/`sphere`
    shapes because those bake their transform into the compiled kernel: every new light
    position or size would recompile the path tracer, while mesh data are buffers. The faces
    wind counter-clockwise seen from the emitting side (local −Z for rect and disk, outward
    for spheres); disk and sphere meshes are scaled so their area equals `light.area()`
    exactly, so the emitted power is the analytic light's.
    """
    m = np.asarray(light.transform, np.float64)
    if light.kind == "rect":
        w, h = light.width / 2.0, light.height / 2.0
        local = np.array([[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]])
        faces = np.array([[0, 2, 1], [0, 3, 2]])  # CCW seen from −Z
    elif light.kind == "disk":
        n = LIGHT_SEGMENTS
        r = light.radius * np.sqrt(2.0 * np.pi / (n * np.sin(2.0 * np.pi / n)))  # polygon area = πr²
        a = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
        local = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([r * np.cos(a), r * np.sin(a), np.zeros(n)], 1)])
        i = np.arange(n)
        faces = np.stack([np.zeros(n, int), 1 + (i + 1) % n, 1 + i], 1)  # CCW seen from −Z
    else:  # sphere
        seg, stacks = 32, 16
        theta = np.linspace(0.0, np.pi, stacks + 1)
        phi = np.linspace(0.0, 2.0 * np.pi, seg, endpoint=False)
        tt, pp = np.meshgrid(theta, phi, indexing="ij")
        unit = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], -1).reshape(-1, 3)
        idx = np.arange((stacks + 1) * seg).reshape(stacks + 1, seg)
        nxt = np.roll(idx, -1, axis=1)
        quads = [idx[:-1].ravel(), idx[1:].ravel(), nxt[1:].ravel(), nxt[:-1].ravel()]
        faces = np.concatenate([np.stack([quads[0], quads[1], quads[2]], 1),
                                np.stack([quads[0], quads[2], quads[3]], 1)])
        tri = unit[faces]
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        faces = faces[area > 1e-12]
        tri = unit[faces]
        unit_area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        local = unit * light.radius * np.sqrt(4.0 * np.pi / unit_area)
    world = local @ m[:3, :3].T + m[:3, 3]
    return world, faces


def _light_to_world(mi: Any, light: Light, log: list[str]) -> Any:
    """Local-to-world of a light's Mitsuba shape (see the module docstring)."""
    m = np.asarray(light.transform, np.float64)
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=1e-4) or np.linalg.det(r) <= 0:
        _warn(log, f"light {light.name!r}: transform is not a rotation + translation; the emitting area "
                   "in Mitsuba may differ from Light.area()")
    if light.kind == "rect":
        # [-1,1]² -> width × height; diag(1, -1, -1) turns the +Z normal to −Z (det stays > 0).
        local = np.diag([light.width / 2.0, -light.height / 2.0, -1.0, 1.0])
    elif light.kind == "disk":
        local = np.diag([light.radius, -light.radius, -1.0, 1.0])
    else:  # sphere
        local = np.diag([light.radius, light.radius, light.radius, 1.0])
    return mi.ScalarTransform4f((m @ local).tolist())


# --- conversion --------------------------------------------------------------------------------


def _dome_emitter(mi: Any, light: Light, log: list[str]) -> Any:
    """A dome light as Mitsuba's ``constant`` emitter, or ``envmap`` for a textured one. Mitsuba's envmap uses
    the OpenEXR latitude-longitude convention of `Light` in its local frame (pole +Y, image centre along +Z;
    checked by the textured-dome tier tests), so its ``to_world`` is the dome's rotation; the light's
    radiance (intensity · 2^exposure · colour) multiplies the texels. None for a black dome (warned)."""
    radiance = light.radiance()
    if not np.isfinite(radiance).all():
        raise UsageError(f"light {light.name!r} has non-finite radiance {tuple(radiance)}; fix the input scene")
    radiance = np.maximum(radiance, 0.0)
    if light.texture is None:
        if float(radiance.max()) <= 0.0:
            _warn(log, f"light {light.name!r}: dome light with zero radiance skipped")
            return None
        return mi.load_dict({"type": "constant", "radiance": _rgb(radiance)})
    texels = np.asarray(light.texture, np.float64) * radiance
    if float(texels.max(initial=0.0)) <= 0.0:
        _warn(log, f"light {light.name!r}: dome light with a black texture skipped")
        return None
    rotation = np.eye(4)
    rotation[:3, :3] = light.transform[:3, :3]
    return mi.load_dict({"type": "envmap", "bitmap": mi.Bitmap(np.ascontiguousarray(texels, np.float32)),
                         "to_world": mi.ScalarTransform4f(rotation.tolist())})


def scene_origin(scene: Scene) -> np.ndarray:
    """[3] float64: the centre of the finite mesh vertices and light positions, rounded to whole metres."""
    pts = [m.vertices for m in scene.meshes if len(m.vertices)]
    pts += [lt.position[None] for lt in scene.lights if not lt.is_infinite]
    if not pts:
        return np.zeros(3)
    allp = np.concatenate([np.asarray(p, np.float64) for p in pts])
    allp = allp[np.isfinite(allp).all(axis=1)]
    if not len(allp):
        return np.zeros(3)
    return np.round(0.5 * (allp.min(axis=0) + allp.max(axis=0))) + 0.0  # + 0.0: no negative zeros


def _reach(scene: Scene) -> float:
    """Largest finite |coordinate| of the mesh vertices and light positions (m)."""
    reach = 0.0
    for m in scene.meshes:
        v = np.abs(m.vertices)
        v = v[np.isfinite(v)]
        if v.size:
            reach = max(reach, float(v.max()))
    for lt in scene.lights:
        if not lt.is_infinite and np.isfinite(lt.position).all():
            reach = max(reach, float(np.abs(lt.position).max()))
    return reach


def needs_centring(scene: Scene) -> bool:
    """Whether `scene` reaches farther than `FAR_FROM_ORIGIN` from the origin, where a world-frame conversion biases
    the references (module docstring): convert it with ``centre=needs_centring(scene)``."""
    return _reach(scene) > FAR_FROM_ORIGIN


def to_mitsuba(scene: Scene, allow_dark: bool = False, vertex_normals: bool = False,
               centre: bool = False) -> MitsubaScene:
    """Build the Mitsuba scene of `scene` in memory (grouping and rules: module docstring).

    allow_dark: accept a scene with no emitter (otherwise `UsageError`).
    vertex_normals: pass `Mesh.normals` as Mitsuba vertex normals (smooth shading) instead of
        shading with the geometric face normals.
    centre: render in a scene-centred frame (`MitsubaScene.origin`, see "Far from the origin"
        in the module docstring); pass the returned `MitsubaScene` itself to `estimate_irradiance`.
    Warnings (also issued as `ConversionWarning`) are listed in ``stats["warnings"]``.
    """
    start = time.perf_counter()
    mi, dr, info = load_mitsuba()
    log: list[str] = []
    counts = {"bad_index": 0, "nonfinite": 0, "degenerate": 0}
    origin = scene_origin(scene) if centre else np.zeros(3)
    shift = bool(origin.any())
    if not centre and (reach := _reach(scene)) > FAR_FROM_ORIGIN:
        _warn(log, f"the scene reaches {reach:.3g} m from the origin, where Mitsuba's ray offsets "
                   f"(~{reach * 8.9e-5:.2g} m) bias the references; convert with centre=True")

    diffuse: list[_CleanMesh] = []
    glossy: list[_CleanMesh] = []
    emissive: dict[tuple[tuple[float, float, float], bool], list[_CleanMesh]] = {}
    for index, mesh in enumerate(scene.meshes):
        if mesh.material not in scene.materials:
            raise UsageError(f"mesh {mesh.name!r} uses material {mesh.material!r}, which the scene does not define")
        material = scene.materials[mesh.material]
        keep = _clean_faces(mesh, counts, log)
        if not keep.any():
            continue
        item = _CleanMesh(index, mesh, material, keep)
        emission = _emission_of(material, log)
        if max(emission) > 0.0:
            emissive.setdefault((emission, material.is_glossy), []).append(item)
        elif material.is_glossy:
            glossy.append(item)
        else:
            diffuse.append(item)

    need_diffuse = bool(diffuse) or any(not g for _, g in emissive)
    need_glossy = bool(glossy) or any(g for _, g in emissive)
    bsdfs: dict[str, Any] = {}
    if need_diffuse:
        bsdfs["diffuse"] = mi.load_dict({"type": "diffuse",
                                         "reflectance": {"type": "mesh_attribute", "name": FACE_COLOR}})
    if need_glossy:
        bsdfs["glossy"] = mi.load_dict({"type": "principled",
                                        "base_color": {"type": "mesh_attribute", "name": FACE_COLOR},
                                        "roughness": {"type": "mesh_attribute", "name": FACE_ROUGHNESS},
                                        "metallic": {"type": "mesh_attribute", "name": FACE_METALLIC}})

    groups: list[ShapeGroup] = []

    def add_merged(name: str, kind: GroupKind, parts: list[_CleanMesh], is_glossy: bool,
                   emission: tuple[float, float, float] | None) -> None:
        v, f, src_mesh, src_face = _merge(parts)
        world = v
        if shift:
            v = v.astype(np.float64) - origin
        attrs = _face_values(parts, log, glossy=is_glossy)
        normals = _merged_normals(parts, log) if vertex_normals else None
        emitter = None if emission is None else mi.load_dict({"type": "area", "radiance": _rgb(emission)})
        shape = _build_mesh(mi, name, v, f, normals, attrs, bsdfs["glossy" if is_glossy else "diffuse"], emitter)
        groups.append(ShapeGroup(name=name, kind=kind, shape=shape,
                                 emission=np.zeros(3) if emission is None else np.asarray(emission, np.float64),
                                 source_mesh=src_mesh, source_face=src_face, vertices=world, faces=f,
                                 face_albedo=np.asarray(attrs[FACE_COLOR], np.float32)))

    if diffuse:
        add_merged("diffuse", "diffuse", diffuse, False, None)
    if glossy:
        add_merged("glossy", "glossy", glossy, True, None)
    for k, ((emission, is_glossy), parts) in enumerate(emissive.items()):
        add_merged(f"emissive_{k}", "emissive", parts, is_glossy, emission)

    distant: list[int] = []
    directional: list[Any] = []
    black = None
    light_emitters = 0
    environment = None  # the one environment emitter Mitsuba allows: the first dome light
    for index, light in enumerate(scene.lights):
        if light.kind == "dome":
            if environment is not None:
                _warn(log, f"light {light.name!r}: a second dome light is not supported (Mitsuba renders one "
                           "environment); skipped")
                continue
            environment = _dome_emitter(mi, light, log)
            continue
        if light.kind == "distant":
            e = light.irradiance()
            if not np.isfinite(e).all():
                raise UsageError(f"light {light.name!r} has non-finite irradiance {tuple(e)}; fix the input scene")
            if float(e.max()) <= 0.0:
                _warn(log, f"light {light.name!r}: distant light with zero irradiance skipped")
                continue
            directional.append(mi.load_dict({"type": "directional", "irradiance": _rgb(np.maximum(e, 0.0)),
                                             "direction": [float(x) for x in light.direction]}))
            distant.append(index)
            continue
        radiance = light.radiance()
        if not np.isfinite(radiance).all():
            raise UsageError(f"light {light.name!r} has non-finite radiance {tuple(radiance)}; fix the input scene")
        size = (light.width, light.height) if light.kind == "rect" else (light.radius,)
        if min(size) <= 0.0 or not np.isfinite(size).all():
            _warn(log, f"light {light.name!r}: {light.kind} light of zero size skipped")
            continue
        if black is None:
            black = mi.load_dict({"type": "diffuse", "reflectance": _rgb(np.zeros(3))})
            bsdfs["light_black"] = black
        radiance = np.maximum(radiance, 0.0)
        name = f"light_{index}_{_safe_id(light.name)}"
        _light_to_world(mi, light, log)  # warns about non-rigid transforms
        vertices, faces = light_mesh(light)
        world = vertices
        if shift:
            vertices = vertices - origin
        emitter = None
        if float(radiance.max()) > 0.0:
            emitter = mi.load_dict({"type": "area", "radiance": _rgb(radiance)})
            light_emitters += 1
        shape = _build_mesh(mi, name, vertices, faces, None, {}, black, emitter)
        shape.set_id(name)
        groups.append(ShapeGroup(name=name, kind="light", shape=shape, emission=radiance, light=index,
                                 vertices=world, faces=np.asarray(faces, np.int64)))

    emitters = (light_emitters + len(directional) + sum(1 for g in groups if g.kind == "emissive")
                + (environment is not None))
    if emitters == 0 and not allow_dark:
        raise UsageError("scene has no emitters (no light with positive radiance and no emissive mesh); "
                         "add a light or pass --allow-dark")

    desc = {"type": "scene"}
    for g in groups:
        desc[g.name] = g.shape
    for k, e in enumerate(directional):
        desc[f"distant_{distant[k]}"] = e
    if environment is not None:
        desc["environment"] = environment
    mi_scene = mi.load_dict(desc)

    tri_in = scene.num_triangles
    tri_out = sum(g.num_faces for g in groups)
    dropped = counts["bad_index"] + counts["nonfinite"] + counts["degenerate"]
    stats = {
        "shapes": len(groups),
        "bsdfs": len(bsdfs),
        "emitters": emitters,
        "emitters_by_kind": {"area_light": light_emitters, "directional": len(directional),
                             "environment": int(environment is not None),
                             "emissive_mesh": emitters - light_emitters - len(directional) - (environment is not None)},
        "groups": {kind: sum(1 for g in groups if g.kind == kind)
                   for kind in ("diffuse", "glossy", "emissive", "light")},
        "triangles_in": tri_in,
        "triangles": tri_out,
        "triangles_dropped": dropped,
        "triangles_dropped_degenerate": counts["degenerate"],
        "triangles_dropped_nonfinite": counts["nonfinite"],
        "triangles_dropped_bad_index": counts["bad_index"],
        "vertex_normals": bool(vertex_normals),
        "origin": [float(x) for x in origin],
        "warnings": log,
        "backend": info.to_dict(),
    }
    shape_ids = [int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(g.shape))[0]) for g in groups]
    return MitsubaScene(mi_scene=mi_scene, groups=groups, distant=distant, stats=stats, backend=info,
                        convert_seconds=time.perf_counter() - start, _shape_ids=shape_ids, origin=origin)
