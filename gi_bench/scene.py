"""Backend-free typed scene model: Mesh, Material, Light, Camera, Room, solids, Scene.

Everything here is numpy only; no `pxr`, `mitsuba` or `torch`. Conventions (the data contract of
docs/ARCHITECTURE.md): right-handed, Z up, metres; colours linear Rec.709; radiance in W·sr⁻¹·m⁻².

Geometry rules every producer of a Scene follows:

- A `Mesh` is triangles only. Face winding is counter-clockwise seen from the side the
  surface faces, so the geometric normal of face f is
  ``normalize(cross(v1 - v0, v2 - v0))``. Vertex normals agree with it (same hemisphere).
- Flat-shaded parts duplicate vertices per face group, so vertex normals stay exact.
- ``Mesh.exposed`` marks the faces that face the air of the scene (the generator knows
  which faces are glued to a wall, rest on the floor or face the outside); point samplers
  draw only from exposed faces. ``None`` means all faces are exposed (e.g. read from USD).
- ``Scene.solids`` are the closed volumes that the generator built (walls, slabs, furniture
  parts). A surface point whose offset along its normal lands inside a solid is not in the
  air (it is under a piece, inside a wall, or on a concave edge) and is never sampled.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Rgb = tuple[float, float, float]

LightKind = Literal["rect", "disk", "sphere", "distant", "dome"]
LIGHT_KINDS: tuple[str, ...] = ("rect", "disk", "sphere", "distant", "dome")
# lights at infinity: they have a direction (distant) or a whole sphere of directions (dome), no position
INFINITE_LIGHT_KINDS: tuple[str, ...] = ("distant", "dome")


@dataclass
class Material:
    """A UsdPreviewSurface-like material.

    albedo: diffuse reflectance (linear RGB, each in [0, 1]).
    emission: emitted radiance in W·sr⁻¹·m⁻² (UsdPreviewSurface ``emissiveColor``).
    roughness / metallic: written only when a preset asks for glossy surfaces; ``None``
    means a purely diffuse surface.
    """

    name: str
    albedo: Rgb = (0.5, 0.5, 0.5)
    emission: Rgb = (0.0, 0.0, 0.0)
    roughness: float | None = None
    metallic: float | None = None

    @property
    def is_emissive(self) -> bool:
        return max(self.emission) > 0.0

    @property
    def is_glossy(self) -> bool:
        """Glossy when a roughness below 1 or any metallic is set."""
        rough = self.roughness is not None and self.roughness < 1.0
        metal = self.metallic is not None and self.metallic > 0.0
        return rough or metal


@dataclass
class Mesh:
    """A triangle mesh with one material.

    vertices: [V, 3] float32 world positions (metres).
    faces: [F, 3] int32 vertex indices, CCW seen from the front.
    normals: [V, 3] float32 unit vertex normals.
    face_albedo: optional [F, 3] float32 per-face diffuse albedo that overrides the
        material's constant albedo (spatially varying albedo).
    exposed: optional [F] bool, faces that point samplers may draw from.
    category: semantic class ("wall", "floor", "ceiling", "table", ...).
    room: index of the room the mesh belongs to, -1 when none (e.g. shared walls).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    material: str
    face_albedo: np.ndarray | None = None
    exposed: np.ndarray | None = None
    category: str = "object"
    room: int = -1

    def __post_init__(self) -> None:
        self.vertices = np.ascontiguousarray(self.vertices, dtype=np.float32).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, dtype=np.int32).reshape(-1, 3)
        self.normals = np.ascontiguousarray(self.normals, dtype=np.float32).reshape(-1, 3)
        if self.face_albedo is not None:
            self.face_albedo = np.ascontiguousarray(self.face_albedo, dtype=np.float32).reshape(-1, 3)
        if self.exposed is not None:
            self.exposed = np.ascontiguousarray(self.exposed, dtype=bool).reshape(-1)

    @property
    def num_faces(self) -> int:
        return int(self.faces.shape[0])

    def face_normals(self) -> np.ndarray:
        """[F, 3] float64 unit geometric normals from the winding (zero for degenerate faces)."""
        v = self.vertices.astype(np.float64)
        f = self.faces
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, length, out=np.zeros_like(n), where=length > 0)

    def face_areas(self) -> np.ndarray:
        """[F] float64 triangle areas in m²."""
        v = self.vertices.astype(np.float64)
        f = self.faces
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        return 0.5 * np.linalg.norm(n, axis=1)

    def exposed_mask(self) -> np.ndarray:
        return np.ones(self.num_faces, dtype=bool) if self.exposed is None else self.exposed

    def albedo_per_face(self, material: Material) -> np.ndarray:
        """[F, 3] float32 diffuse albedo of each face."""
        if self.face_albedo is not None:
            return self.face_albedo
        return np.broadcast_to(np.asarray(material.albedo, np.float32), (self.num_faces, 3))


@dataclass
class Light:
    """A UsdLux light in world space.

    The emitted radiance follows the UsdLux specification:
    ``L = intensity · 2^exposure · color``, divided by the light's world-space area when
    ``normalize`` is true. Rect and disk lights lie in their local XY plane, centred on the
    origin, and emit along their local −Z; a rect is ``width`` along local X and ``height``
    along local Y. Sphere lights emit from their whole surface. Distant lights shine along
    their local −Z with angular diameter ``angle`` degrees (``intensity`` then is radiance of
    the sun disk, per the spec). A dome light is the environment at infinity, emitting inward:
    radiance ``L(d) = intensity · 2^exposure · color · texture(d)`` arriving from direction d
    (``normalize`` has no effect: a dome has no area). ``texture`` is None (a constant dome) or a
    latitude-longitude image [H, W, 3] float32 (linear) in the OpenEXR convention, in the light's
    local frame: pixel column x has longitude π·(1 − 2(x + ½)/W), row y latitude
    π·(½ − (y + ½)/H); direction (cos lat · sin lon, sin lat, cos lat · cos lon), so the top
    pole is local +Y and the image centre looks along local +Z (the UsdLux DomeLight rule).
    ``texture_file`` names the file it came from (provenance only).

    transform: [4, 4] float64 local-to-world, rigid (rotation and translation only; a dome's
    translation is irrelevant).
    """

    name: str
    kind: LightKind
    transform: np.ndarray = field(default_factory=lambda: np.eye(4))
    color: Rgb = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    exposure: float = 0.0
    normalize: bool = False
    width: float = 1.0
    height: float = 1.0
    radius: float = 0.5
    angle: float = 0.53
    room: int = -1
    texture: np.ndarray | None = field(default=None, repr=False)
    texture_file: str = ""

    def __post_init__(self) -> None:
        if self.kind not in LIGHT_KINDS:
            raise ValueError(f"unknown light kind {self.kind!r}; expected one of {LIGHT_KINDS}")
        self.transform = np.asarray(self.transform, dtype=np.float64).reshape(4, 4)
        if self.texture is not None:
            if self.kind != "dome":
                raise ValueError(f"only dome lights carry a texture, not {self.kind!r} light {self.name!r}")
            self.texture = np.ascontiguousarray(self.texture, dtype=np.float32)
            if self.texture.ndim != 3 or self.texture.shape[2] != 3 or min(self.texture.shape[:2]) < 1:
                raise ValueError(f"a dome texture is [H, W, 3], got {self.texture.shape}")

    @property
    def is_infinite(self) -> bool:
        """A light at infinity (distant, dome): no position, no area."""
        return self.kind in INFINITE_LIGHT_KINDS

    def area(self) -> float:
        """World-space emitting area in m² (0 for distant lights)."""
        if self.kind == "rect":
            return float(self.width * self.height)
        if self.kind == "disk":
            return float(np.pi * self.radius**2)
        if self.kind == "sphere":
            return float(4.0 * np.pi * self.radius**2)
        return 0.0

    def radiance(self) -> np.ndarray:
        """[3] float64 emitted radiance in W·sr⁻¹·m⁻² per the UsdLux rule above."""
        value = self.intensity * 2.0**self.exposure * np.asarray(self.color, dtype=np.float64)
        if self.normalize and not self.is_infinite and self.area() > 0:
            value = value / self.area()
        return value

    def irradiance(self) -> np.ndarray:
        """[3] irradiance (W·m⁻²) a distant light delivers to a surface facing it.

        UsdLux: a normalized distant light's intensity·2^exposure·color *is* that irradiance;
        otherwise it is the radiance of a disk of angular diameter `angle`, whose solid angle
        is 2π(1 − cos(angle/2)).
        """
        if self.kind != "distant":
            raise ValueError(f"irradiance() is defined for distant lights, not {self.kind!r}")
        value = self.intensity * 2.0**self.exposure * np.asarray(self.color, dtype=np.float64)
        if self.normalize:
            return value
        half = np.radians(self.angle) / 2.0
        return value * 2.0 * np.pi * (1.0 - np.cos(half))

    @property
    def position(self) -> np.ndarray:
        return self.transform[:3, 3].copy()

    @property
    def direction(self) -> np.ndarray:
        """World direction of emission (local −Z) for rect, disk and distant lights."""
        d = -self.transform[:3, 2]
        return d / np.linalg.norm(d)


@dataclass
class Camera:
    """A pinhole camera: position, look-at target, up vector, vertical field of view (deg)."""

    name: str
    position: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 60.0
    room: int = -1


@dataclass
class Room:
    """An axis-aligned rectangular room: interior bounds (wall faces), floor and ceiling z."""

    index: int
    x0: float
    y0: float
    x1: float
    y1: float
    floor_z: float
    ceiling_z: float
    kind: str = "room"
    lights_on: bool = True

    @property
    def area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    @property
    def height(self) -> float:
        return self.ceiling_z - self.floor_z


@dataclass
class Opening:
    """A door or window cut through a wall: an axis-aligned box of the hole."""

    kind: Literal["door", "window"]
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    rooms: tuple[int, ...]


# --- solids: closed volumes for point validity ------------------------------------------------


def _rotate_z(points: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = points[..., 0], points[..., 1]
    out = points.copy()
    out[..., 0] = c * x - s * y
    out[..., 1] = s * x + c * y
    return out


@dataclass
class Box:
    """A box of half extents ``half`` centred at ``center``, rotated by ``yaw`` about Z."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw: float = 0.0

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.center, np.float64)
        h = np.asarray(self.half, np.float64)
        cs, sn = abs(np.cos(self.yaw)), abs(np.sin(self.yaw))
        ext = np.array([cs * h[0] + sn * h[1], sn * h[0] + cs * h[1], h[2]])
        return c - ext, c + ext

    def contains(self, points: np.ndarray) -> np.ndarray:
        """[P] bool, strictly inside."""
        local = _rotate_z(np.asarray(points, np.float64) - np.asarray(self.center), -self.yaw)
        return np.all(np.abs(local) < np.asarray(self.half), axis=-1)


@dataclass
class Cylinder:
    """A Z-aligned cylinder (or tube when ``inner_radius`` > 0) centred at ``center``."""

    center: tuple[float, float, float]
    radius: float
    half_height: float
    inner_radius: float = 0.0

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.center, np.float64)
        ext = np.array([self.radius, self.radius, self.half_height])
        return c - ext, c + ext

    def contains(self, points: np.ndarray) -> np.ndarray:
        d = np.asarray(points, np.float64) - np.asarray(self.center)
        r2 = d[..., 0] ** 2 + d[..., 1] ** 2
        inside = (r2 < self.radius**2) & (np.abs(d[..., 2]) < self.half_height)
        if self.inner_radius > 0:
            inside &= r2 > self.inner_radius**2
        return inside


@dataclass
class Ball:
    center: tuple[float, float, float]
    radius: float

    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        c = np.asarray(self.center, np.float64)
        return c - self.radius, c + self.radius

    def contains(self, points: np.ndarray) -> np.ndarray:
        d = np.asarray(points, np.float64) - np.asarray(self.center)
        return np.einsum("...i,...i->...", d, d) < self.radius**2


Solid = Box | Cylinder | Ball


@dataclass
class Scene:
    """A whole scene. ``materials`` maps name to Material; meshes refer to them by name."""

    meshes: list[Mesh] = field(default_factory=list)
    materials: dict[str, Material] = field(default_factory=dict)
    lights: list[Light] = field(default_factory=list)
    cameras: list[Camera] = field(default_factory=list)
    rooms: list[Room] = field(default_factory=list)
    openings: list[Opening] = field(default_factory=list)
    solids: list[Solid] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)

    @property
    def num_triangles(self) -> int:
        return int(sum(m.num_faces for m in self.meshes))

    @property
    def any_glossy(self) -> bool:
        used = {m.material for m in self.meshes}
        return any(self.materials[name].is_glossy for name in used if name in self.materials)

    def material_of(self, mesh: Mesh) -> Material:
        return self.materials[mesh.material]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounds of all mesh vertices (and light positions)."""
        pts = [m.vertices for m in self.meshes if len(m.vertices)]
        pts += [lt.position[None].astype(np.float32) for lt in self.lights if not lt.is_infinite]
        if not pts:
            return np.zeros(3), np.zeros(3)
        allp = np.concatenate(pts).astype(np.float64)
        return allp.min(axis=0), allp.max(axis=0)

    def emissive_lights(self) -> list[Light]:
        return [lt for lt in self.lights if float(lt.radiance().max()) > 0.0]

    def copy(self) -> Scene:
        return dataclasses.replace(self)
