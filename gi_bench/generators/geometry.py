"""Primitive triangle geometry (boxes, cylinders, spheres, quads) with a detail knob.

Every primitive returns flat-shaded or smooth triangles that follow the winding rule of
`gi_bench.scene` (CCW from the front, vertex normals in the same hemisphere as the face
normal) and, where it is closed, the `Solid` that describes its volume.

``density`` is the geometric-detail knob: flat sides are tessellated into a grid of about
``density`` cells per metre (at least one), curved surfaces get more segments as it grows.
Tessellation adds triangles without changing the surface, so presets can scale triangle
counts (the `mega` preset) and per-face albedo patterns have faces to vary over.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gi_bench.scene import Ball, Box, Cylinder, Mesh

# Box sides in a fixed order; names are used to choose which sides are exposed.
BOX_SIDES = ("-x", "+x", "-y", "+y", "-z", "+z")


@dataclass
class TriSoup:
    """Triangles in construction: positions [V,3], faces [F,3], normals [V,3], exposed [F]."""

    vertices: list[np.ndarray] = field(default_factory=list)
    faces: list[np.ndarray] = field(default_factory=list)
    normals: list[np.ndarray] = field(default_factory=list)
    exposed: list[np.ndarray] = field(default_factory=list)
    count: int = 0

    def add(self, v: np.ndarray, f: np.ndarray, n: np.ndarray, exposed: bool | np.ndarray = True) -> None:
        self.vertices.append(np.asarray(v, np.float64))
        self.faces.append(np.asarray(f, np.int64) + self.count)
        self.normals.append(np.asarray(n, np.float64))
        ex = np.broadcast_to(np.asarray(exposed, bool), (len(f),)).copy()
        self.exposed.append(ex)
        self.count += len(v)

    @property
    def num_faces(self) -> int:
        return int(sum(len(f) for f in self.faces))

    def to_mesh(self, name: str, material: str, category: str, room: int = -1,
                face_albedo: np.ndarray | None = None) -> Mesh:
        if not self.faces:
            raise ValueError(f"mesh {name!r} has no triangles")
        return Mesh(
            name=name,
            vertices=np.concatenate(self.vertices),
            faces=np.concatenate(self.faces),
            normals=np.concatenate(self.normals),
            material=material,
            face_albedo=face_albedo,
            exposed=np.concatenate(self.exposed),
            category=category,
            room=room,
        )


def merge_soups(soups: list[TriSoup]) -> TriSoup:
    """One soup holding the triangles of all `soups`, in order."""
    out = TriSoup()
    for soup in soups:
        start = 0
        for v, f, n, e in zip(soup.vertices, soup.faces, soup.normals, soup.exposed, strict=True):
            out.add(v, f - start, n, e)
            start += len(v)
    return out


def _segments(extent: float, density: float) -> int:
    return max(1, int(math.ceil(extent * density - 1e-9)))


def grid_quad(origin: np.ndarray, u: np.ndarray, v: np.ndarray, nu: int, nv: int
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A flat parallelogram origin + s·u + t·v (s, t in [0, 1]) as an nu×nv grid.

    The front side (normal direction) is cross(u, v).
    """
    s = np.linspace(0.0, 1.0, nu + 1)
    t = np.linspace(0.0, 1.0, nv + 1)
    ss, tt = np.meshgrid(s, t, indexing="ij")
    verts = origin[None] + ss.reshape(-1, 1) * u[None] + tt.reshape(-1, 1) * v[None]
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a = idx[:-1, :-1].ravel()
    b = idx[1:, :-1].ravel()
    c = idx[1:, 1:].ravel()
    d = idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    normal = np.cross(u, v)
    normal = normal / np.linalg.norm(normal)
    normals = np.broadcast_to(normal, verts.shape).copy()
    return verts, faces, normals


def exact_cos_sin(yaw: float) -> tuple[float, float]:
    """cos and sin of `yaw`, exact at multiples of 90° so wall-aligned pieces stay exactly aligned."""
    q = yaw / (math.pi / 2)
    k = round(q)
    if abs(q - k) < 1e-12:
        return [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)][k % 4]
    return math.cos(yaw), math.sin(yaw)


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def add_box(soup: TriSoup, center, size, yaw: float = 0.0, density: float = 0.0,
            exposed: dict[str, bool] | bool = True) -> Box:
    """A closed box of full ``size`` (x, y, z before yaw) centred at ``center``.

    ``exposed`` may name sides ("-z" is the bottom) that face no air. Returns its solid.
    """
    c = np.asarray(center, np.float64)
    h = 0.5 * np.asarray(size, np.float64)
    rot = _rot_z(yaw)
    ex = rot[:, 0] * h[0]
    ey = rot[:, 1] * h[1]
    ez = rot[:, 2] * h[2]
    sides = {
        # side: (origin, u, v); cross(u, v) points outward
        "-x": (c - ex - ey - ez, 2 * ez, 2 * ey),
        "+x": (c + ex - ey - ez, 2 * ey, 2 * ez),
        "-y": (c - ex - ey - ez, 2 * ex, 2 * ez),
        "+y": (c - ex + ey - ez, 2 * ez, 2 * ex),
        "-z": (c - ex - ey - ez, 2 * ey, 2 * ex),
        "+z": (c - ex - ey + ez, 2 * ex, 2 * ey),
    }
    for name in BOX_SIDES:
        origin, u, v = sides[name]
        nu = _segments(float(np.linalg.norm(u)), density)
        nv = _segments(float(np.linalg.norm(v)), density)
        verts, faces, normals = grid_quad(origin, u, v, nu, nv)
        side_exposed = exposed if isinstance(exposed, bool) else exposed.get(name, True)
        soup.add(verts, faces, normals, side_exposed)
    return Box(center=tuple(c), half=tuple(h), yaw=float(yaw))


def add_quad(soup: TriSoup, origin, u, v, density: float = 0.0, exposed: bool = True) -> None:
    """A one-sided flat quad facing cross(u, v)."""
    o, uu, vv = (np.asarray(a, np.float64) for a in (origin, u, v))
    verts, faces, normals = grid_quad(o, uu, vv, _segments(float(np.linalg.norm(uu)), density),
                                      _segments(float(np.linalg.norm(vv)), density))
    soup.add(verts, faces, normals, exposed)


def ring_segments(radius: float, density: float) -> int:
    # 12 segments minimum; grows with the detail knob and the circumference
    return max(12, int(math.ceil(2 * math.pi * radius * max(density, 1.0) * 2)))


def add_cylinder(soup: TriSoup, center, radius: float, height: float, density: float = 0.0,
                 inner_radius: float = 0.0, bottom_exposed: bool = True) -> Cylinder:
    """A closed Z-aligned cylinder (a tube when ``inner_radius`` > 0) centred at ``center``.

    Sides are smooth-shaded, caps flat. Returns its solid.
    """
    c = np.asarray(center, np.float64)
    seg = ring_segments(radius, density)
    rings = _segments(height, density)
    ang = np.linspace(0.0, 2 * math.pi, seg, endpoint=False)
    z = np.linspace(-height / 2, height / 2, rings + 1)

    def side(r: float, outward: bool) -> None:
        aa, zz = np.meshgrid(ang, z, indexing="ij")  # [seg, rings+1]
        verts = np.stack([c[0] + r * np.cos(aa), c[1] + r * np.sin(aa), c[2] + zz], -1).reshape(-1, 3)
        nrm = np.stack([np.cos(aa), np.sin(aa), np.zeros_like(aa)], -1).reshape(-1, 3)
        idx = np.arange(seg * (rings + 1)).reshape(seg, rings + 1)
        nxt = np.roll(idx, -1, axis=0)
        a, b = idx[:, :-1].ravel(), nxt[:, :-1].ravel()
        cc, d = nxt[:, 1:].ravel(), idx[:, 1:].ravel()
        faces = np.concatenate([np.stack([a, b, cc], 1), np.stack([a, cc, d], 1)])
        if not outward:
            faces = faces[:, ::-1]
            nrm = -nrm
        soup.add(verts, faces, nrm, True)

    def cap(zc: float, up: bool, exposed: bool) -> None:
        ring_o = np.stack([c[0] + radius * np.cos(ang), c[1] + radius * np.sin(ang), np.full(seg, zc)], -1)
        if inner_radius > 0:
            ring_i = np.stack([c[0] + inner_radius * np.cos(ang), c[1] + inner_radius * np.sin(ang),
                               np.full(seg, zc)], -1)
            verts = np.concatenate([ring_o, ring_i])
            i = np.arange(seg)
            j = (i + 1) % seg
            faces = np.concatenate([np.stack([i, j, seg + j], 1), np.stack([i, seg + j, seg + i], 1)])
        else:
            verts = np.concatenate([ring_o, [[c[0], c[1], zc]]])
            i = np.arange(seg)
            faces = np.stack([i, (i + 1) % seg, np.full(seg, seg)], 1)
        if not up:
            faces = faces[:, ::-1]
        nrm = np.broadcast_to([0.0, 0.0, 1.0 if up else -1.0], verts.shape).copy()
        soup.add(verts, faces, nrm, exposed)

    side(radius, True)
    if inner_radius > 0:
        side(inner_radius, False)
    cap(c[2] + height / 2, True, True)
    cap(c[2] - height / 2, False, bottom_exposed)
    # the solid is the polygon's inscribed cylinder, so every facet point lies on or outside it
    inscribed = radius * math.cos(math.pi / seg) * (1.0 - 1e-6)
    return Cylinder(center=tuple(c), radius=float(inscribed), half_height=float(height / 2),
                    inner_radius=float(inner_radius))


def add_sphere(soup: TriSoup, center, radius: float, density: float = 0.0) -> Ball:
    """A smooth UV sphere. Returns its solid."""
    c = np.asarray(center, np.float64)
    seg = ring_segments(radius, density)
    stacks = max(6, seg // 2)
    theta = np.linspace(0.0, math.pi, stacks + 1)
    phi = np.linspace(0.0, 2 * math.pi, seg, endpoint=False)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    nrm = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], -1).reshape(-1, 3)
    verts = c + radius * nrm
    idx = np.arange((stacks + 1) * seg).reshape(stacks + 1, seg)
    nxt = np.roll(idx, -1, axis=1)
    a, b = idx[:-1].ravel(), idx[1:].ravel()
    cc, d = nxt[1:].ravel(), nxt[:-1].ravel()
    faces = np.concatenate([np.stack([a, b, cc], 1), np.stack([a, cc, d], 1)])
    # drop the degenerate triangles at the poles
    v = verts[faces]
    area = np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    faces = faces[area > 1e-12]
    soup.add(verts, faces, nrm, True)
    # a triangle's closest point to the centre is at most half a cell diagonal (in angle) from
    # its vertices; 1 % margin covers the flat-cell approximation
    half_diagonal = 0.5 * math.hypot(math.pi / stacks, 2 * math.pi / seg)
    inscribed = radius * math.cos(half_diagonal) * 0.99
    return Ball(center=tuple(c), radius=float(inscribed))
