"""The furniture library: parametric pieces built only from the primitives of `geometry.py`.

`build_piece(kind, rng, density, ceiling_height)` returns a `Piece` in its local frame: the
footprint is centred on the origin, the piece rests on z = 0 (a pendant lamp hangs from
z = ceiling_height instead) and its back faces −y. `transform_piece` moves it into a room;
`placement.furnish_room` decides where.

A piece is a list of `Part`s (a named group of closed primitives with one material class,
e.g. "top", "leg_0", "books_2") plus the `Solid` of every primitive and, for lamps, unit
lights (colour (1, 1, 1), intensity 1; the lighting stage sets flux and colour).

Geometry rules (the scene.py docstring; they keep point samples and probe rays off hidden faces and slots):

- Every primitive is closed and its solid is in `Piece.solids`, so faces buried in another
  part (a leg's top inside the table top) are found by the solids test. Faces that are
  certainly hidden (resting on the floor, against the wall for wall pieces, buried whole in
  another convex part) are also marked not exposed.
- No thin slots: two surfaces that face each other either touch (books in a row, stacked
  drawers, seat cushions touch exactly) or are at least `GAP` = 5 cm apart. Joints
  interpenetrate by `EMBED` (a few mm) instead of meeting in coplanar faces, and faces of two
  parts that point the same way are never coplanar where they overlap (a set-back of ≥ 1 cm).
- Against-wall pieces (`against_wall`): every solid either reaches the back plane y = −hy
  exactly (it then touches the wall) or stays ≥ 5 cm in front of it.
- Lamps: shades are open tubes held by a hub and three spokes; a floor/table lamp's sphere
  bulb sits in the shade's hollow with ≥ `BULB_MARGIN` to every solid; a pendant's disk
  light sits `DISK_LIGHT_DROP` under the shade's underside (whose faces are then marked not
  exposed) and emits along local −Z (down).
- Spheres are used only where nothing else enters their faceting band: a coarse sphere's
  solid is inscribed well inside its mesh (≈ 0.92 R at the minimal detail), so surface of
  another part inside that band would count as air although the mesh encloses it. Plant
  heads therefore never overlap anything but the stem or branch that runs to their centre.

Randomness: every dimension comes from the `rng` passed in, and no draw depends on
`density`, so the same rng state gives the same furniture at every level of detail; density
only changes tessellation (the triangle count grows monotonically with it).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from gi_bench.generators.geometry import TriSoup, add_box, add_cylinder, add_sphere, exact_cos_sin, ring_segments
from gi_bench.scene import Ball, Box, Cylinder, Light, Solid

MATERIAL_CLASSES: tuple[str, ...] = ("wood", "metal", "fabric", "plastic", "ceramic", "leather", "paper",
                                     "foliage", "lampshade", "rug")

PIECE_KINDS: tuple[str, ...] = ("table", "chair", "desk", "bed", "sofa", "armchair", "coffee_table", "stool",
                                "bookshelf", "cabinet", "wardrobe", "nightstand", "tv_stand", "floor_lamp",
                                "table_lamp", "pendant_lamp", "rug", "plant")
LAMP_KINDS: tuple[str, ...] = ("floor_lamp", "table_lamp", "pendant_lamp")

EMBED = 0.005  # how far a joint interpenetrates, metres
GAP = 0.05  # the smallest air gap allowed between two surfaces facing each other
BULB_MARGIN = 0.015  # sphere bulb to the nearest solid (the contract asks for ≥ 1 cm)
DISK_LIGHT_DROP = 0.005  # a pendant's disk light hangs this far below the shade's underside
RUG_THICKNESS_RANGE = (0.01, 0.02)


@dataclass
class Part:
    """A named group of closed primitives with one material class.

    solids: the solid of each primitive; face_solid: [F] index into `solids` of the
    primitive each triangle belongs to (a triangle lies on the boundary of that solid).
    """

    name: str
    soup: TriSoup
    material_class: str
    solids: list[Solid] = field(default_factory=list)
    face_solid: np.ndarray | None = None


@dataclass
class Support:
    """A flat top a table lamp may stand on: a rectangle at height center[2] (top face)."""

    center: tuple[float, float, float]
    half: tuple[float, float]
    yaw: float = 0.0


@dataclass
class Piece:
    """One piece of furniture.

    half_extent: footprint half sizes along local x, y (before yaw); the footprint bounds
    every vertex. height: top of the piece above its local origin; bottom: lowest point of
    its solids and lights (0 except for pendant lamps). position / yaw: where
    `transform_piece` has put the local origin (world = R(yaw)·local + position).
    support: the top surface a table lamp may stand on (tables, desks, nightstands,
    cabinets), None otherwise. base_half: half sizes (local x, y, about the origin) of the
    primitives that rest on z = 0, e.g. a lamp's base disk.
    """

    kind: str
    parts: list[Part]
    solids: list[Solid]
    lights: list[Light]
    half_extent: tuple[float, float]
    height: float
    against_wall: bool
    support: Support | None = None
    bottom: float = 0.0
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0
    base_half: tuple[float, float] = (0.0, 0.0)

    @property
    def num_triangles(self) -> int:
        return int(sum(p.soup.num_faces for p in self.parts))


# --- construction ------------------------------------------------------------------------------


@dataclass
class _Prim:
    part: str
    shape: str  # "box", "cyl", "ball"
    center: np.ndarray
    size: np.ndarray  # box: full size; cyl: (radius, height, inner); ball: (radius,)
    yaw: float = 0.0
    exposed: dict[str, bool] | None = None
    bottom_exposed: bool = True

    def xy_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        c = self.center[:2]
        if self.shape == "box":
            cs, sn = abs(math.cos(self.yaw)), abs(math.sin(self.yaw))
            hx, hy = self.size[0] / 2, self.size[1] / 2
            ext = np.array([cs * hx + sn * hy, sn * hx + cs * hy])
        else:
            ext = np.array([self.size[0], self.size[0]])
        return c - ext, c + ext

    def z_bounds(self) -> tuple[float, float]:
        if self.shape == "box":
            return self.center[2] - self.size[2] / 2, self.center[2] + self.size[2] / 2
        if self.shape == "cyl":
            return self.center[2] - self.size[1] / 2, self.center[2] + self.size[1] / 2
        return self.center[2] - self.size[0], self.center[2] + self.size[0]


class _Builder:
    """Collects primitives in a provisional frame; `finish` centres and tessellates them."""

    def __init__(self, kind: str, density: float, ceiling_height: float):
        self.kind = kind
        self.density = float(density)
        self.ceiling_height = float(ceiling_height)
        self.prims: list[_Prim] = []
        self.materials: dict[str, str] = {}
        self.lights: list[tuple[str, np.ndarray, float]] = []  # (kind, centre, radius)
        self.support: tuple[float, float, float, float, float] | None = None

    def _part(self, part: str, material: str) -> None:
        if material not in MATERIAL_CLASSES:
            raise ValueError(f"unknown material class {material!r}")
        if self.materials.setdefault(part, material) != material:
            raise ValueError(f"part {part!r} given two material classes")

    def box(self, part: str, material: str, lo, hi, exposed: dict[str, bool] | None = None) -> None:
        """An axis-aligned box from corner `lo` to corner `hi`."""
        lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
        if not np.all(hi - lo > 1e-6):
            raise ValueError(f"{self.kind}: empty box for {part!r}: {lo} .. {hi}")
        self._part(part, material)
        self.prims.append(_Prim(part, "box", (lo + hi) / 2, hi - lo, exposed=exposed))

    def box_yaw(self, part: str, material: str, center, size, yaw: float) -> None:
        self._part(part, material)
        self.prims.append(_Prim(part, "box", np.asarray(center, np.float64), np.asarray(size, np.float64), yaw))

    def cyl(self, part: str, material: str, x: float, y: float, z0: float, z1: float, radius: float,
            inner: float = 0.0, bottom_exposed: bool = True) -> None:
        if z1 - z0 <= 1e-6 or radius <= inner:
            raise ValueError(f"{self.kind}: empty cylinder for {part!r}")
        self._part(part, material)
        self.prims.append(_Prim(part, "cyl", np.array([x, y, (z0 + z1) / 2]), np.array([radius, z1 - z0, inner]),
                                bottom_exposed=bottom_exposed))

    def ball(self, part: str, material: str, center, radius: float) -> None:
        self._part(part, material)
        self.prims.append(_Prim(part, "ball", np.asarray(center, np.float64), np.array([radius])))

    def light(self, kind: str, center, radius: float) -> None:
        self.lights.append((kind, np.asarray(center, np.float64), float(radius)))

    def set_support(self, x0: float, y0: float, x1: float, y1: float, z: float) -> None:
        self.support = (x0, y0, x1, y1, z)

    def finish(self, against_wall: bool, touches_ceiling: bool = False) -> Piece:
        lo = np.min([p.xy_bounds()[0] for p in self.prims], axis=0)
        hi = np.max([p.xy_bounds()[1] for p in self.prims], axis=0)
        shift = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, 0.0])
        half = (float(hi[0] - lo[0]) / 2, float(hi[1] - lo[1]) / 2)
        zs = [p.z_bounds() for p in self.prims]
        z_lo = min(z for z, _ in zs)
        light_lo = [c[2] - (r if k == "sphere" else 0.0) for k, c, r in self.lights]
        bottom = float(min([z_lo, *light_lo]))
        height = float(max(z for _, z in zs))
        if z_lo < -1e-9:
            raise AssertionError(f"{self.kind} reaches below its floor")
        resting = [p.xy_bounds() for p, (z0, _) in zip(self.prims, zs, strict=True) if abs(z0) < 1e-9]
        base_half = (0.0, 0.0)
        if resting:
            base_half = (float(max(max(abs(a[0] + shift[0]), abs(c[0] + shift[0])) for a, c in resting)),
                         float(max(max(abs(a[1] + shift[1]), abs(c[1] + shift[1])) for a, c in resting)))

        parts: list[Part] = []
        for name, material in self.materials.items():
            soup = TriSoup()
            solids: list[Solid] = []
            face_solid: list[np.ndarray] = []
            for p in self.prims:
                if p.part != name:
                    continue
                before = soup.num_faces
                c = p.center + shift
                if p.shape == "box":
                    s = add_box(soup, c, p.size, yaw=p.yaw, density=self.density,
                                exposed=p.exposed if p.exposed is not None else True)
                elif p.shape == "cyl":
                    s = add_cylinder(soup, c, p.size[0], p.size[1], density=self.density,
                                     inner_radius=p.size[2], bottom_exposed=p.bottom_exposed)
                else:
                    s = add_sphere(soup, c, p.size[0], density=self.density)
                face_solid.append(np.full(soup.num_faces - before, len(solids), np.int32))
                solids.append(s)
            parts.append(Part(name, soup, material, solids, np.concatenate(face_solid)))
        all_solids = [s for part in parts for s in part.solids]
        for part in parts:
            _hide_covered_faces(part.soup, all_solids, half[1] if against_wall else None,
                                self.ceiling_height if touches_ceiling else None)

        lights = []
        for k, (kind, c, r) in enumerate(self.lights):
            tr = np.eye(4)
            tr[:3, 3] = c + shift
            name = f"{self.kind}_bulb_{k}"
            lights.append(Light(name, kind, tr, color=(1.0, 1.0, 1.0), intensity=1.0, radius=r))
        support = None
        if self.support is not None:
            x0, y0, x1, y1, z = self.support
            support = Support(((x0 + x1) / 2 + shift[0], (y0 + y1) / 2 + shift[1], z),
                              ((x1 - x0) / 2, (y1 - y0) / 2))
        return Piece(self.kind, parts, all_solids, lights, half, height, against_wall, support, bottom,
                     base_half=base_half)


def _convex(solid: Solid) -> bool:
    return not (isinstance(solid, Cylinder) and solid.inner_radius > 0)


def _hide_covered_faces(soup: TriSoup, solids: list[Solid], back_half: float | None,
                        ceiling: float | None) -> None:
    """Mark faces that face no air: on the floor, on the wall plane, whole inside a convex part."""
    if not soup.faces:
        return
    v = np.concatenate(soup.vertices)
    f = np.concatenate(soup.faces)
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    cen = tri.mean(axis=1)
    hidden = (n[:, 2] < -0.999) & (np.abs(cen[:, 2]) < 1e-9)
    if back_half is not None:
        hidden |= (n[:, 1] < -0.999) & (np.abs(cen[:, 1] + back_half) < 1e-9)
    if ceiling is not None:
        hidden |= (n[:, 2] > 0.999) & (np.abs(cen[:, 2] - ceiling) < 1e-9)
    # a face is buried when its corners (nudged to the inside of the face), 1 mm out along its
    # normal, all lie in one convex solid: then the whole face does
    probe = (tri * (1 - 1e-3) + cen[:, None] * 1e-3 + 1e-3 * n[:, None]).reshape(-1, 3)
    for s in solids:
        if _convex(s):
            hidden |= s.contains(probe).reshape(-1, 3).all(axis=1)
    start = 0
    for k, ex in enumerate(soup.exposed):
        soup.exposed[k] = ex & ~hidden[start:start + len(ex)]
        start += len(ex)


def _u(rng: np.random.Generator, a: float, b: float) -> float:
    return float(rng.uniform(a, b))


# --- shared sub-assemblies ---------------------------------------------------------------------


def _handle(b: _Builder, part: str, x: float, z: float, front_y: float, vertical: bool, length: float) -> None:
    """A bar handle on a front whose face is at y = front_y, protruding 2 cm."""
    w, t = (0.015, length) if vertical else (length, 0.015)
    b.box(part, "metal", (x - w / 2, front_y - EMBED, z - t / 2), (x + w / 2, front_y + 0.02, z + t / 2))


def _casework(b: _Builder, rng: np.random.Generator, w: float, d: float, h: float, *, fronts: str,
              n_fronts: int, slab: bool, base: str, material: str = "wood") -> None:
    """A cabinet body (x ∈ ±w/2, back at y = −d/2) on a plinth or legs, with doors or drawers.

    Its back touches the plane y = −d/2 (the wall); the top (slab or body top) is at z = h.
    """
    hx, hy = w / 2, d / 2
    if base == "legs":
        zb = _u(rng, 0.10, 0.18)
        ls = _u(rng, 0.03, 0.045)
        e_side, e_front = _u(rng, 0.02, 0.03), _u(rng, 0.02, 0.04)
        k = 0
        for sx in (-1, 1):
            x_out = sx * (hx - e_side)
            for front in (False, True):
                y0 = hy - e_front - ls if front else -hy  # back legs stand flush on the wall plane
                b.box(f"leg_{k}", material, (min(x_out, x_out - sx * ls), y0, 0.0),
                      (max(x_out, x_out - sx * ls), y0 + ls, zb + EMBED))
                k += 1
    else:
        zb = _u(rng, 0.06, 0.10)
        b.box("plinth", material, (-hx + 0.02, -hy, 0.0), (hx - 0.02, hy - 0.05, zb + EMBED))
    tt = _u(rng, 0.02, 0.035) if slab else 0.0
    body_top = h - tt
    b.box("body", material, (-hx, -hy, zb), (hx, hy, body_top + (EMBED if slab else 0.0)))
    if slab:
        o = _u(rng, 0.025, 0.035)
        b.box("top", material, (-hx - o, -hy, h - tt), (hx + o, hy + o, h))
        b.set_support(-hx - o + 0.04, -hy + 0.04, hx + o - 0.04, hy + o - 0.04, h)
    else:
        b.set_support(-hx + 0.04, -hy + 0.04, hx - 0.04, hy - 0.04, h)
    # fronts protrude 1.5 cm; under a slab they reach into it, else they stop 1 cm below the top
    f0 = zb + 0.01
    f1 = body_top + 0.003 if slab else body_top - 0.01
    fy1 = hy + 0.015
    x0, x1 = -hx + 0.01, hx - 0.01
    if fronts == "drawers":
        n = max(1, min(n_fronts, int((f1 - f0) / 0.125)))
        zs = np.linspace(f0, f1, n + 1)
        for i in range(n):
            b.box(f"drawer_{i}", material, (x0, hy - EMBED, zs[i]), (x1, fy1, zs[i + 1]))
            _handle(b, "handles", 0.0, (zs[i] + zs[i + 1]) / 2, fy1, False, min(0.12, 0.4 * (x1 - x0)))
    else:
        n = n_fronts
        xs = np.linspace(x0, x1, n + 1)
        door_h = f1 - f0
        length = min(0.4, 0.3 * door_h)
        zc = min(f0 + door_h / 2, 1.05) if door_h > 1.2 else f0 + door_h / 2
        zc = min(zc, f1 - length / 2 - 0.06)
        for i in range(n):
            b.box(f"door_{i}", material, (xs[i], hy - EMBED, f0), (xs[i + 1], fy1, f1))
            if n == 1:
                hxp = xs[1] - 0.05
            elif i % 2 == 0 and i + 1 < n:
                hxp = xs[i + 1] - 0.04
            else:
                hxp = xs[i] + 0.04
            _handle(b, "handles", hxp, zc, fy1, True, length)


def _legs_under(b: _Builder, rng: np.random.Generator, hx: float, hy: float, z_top: float, material: str, *,
                back_inset: float | None = None, round_legs: bool = False) -> tuple[float, float]:
    """Four legs under a rectangle ±hx × ±hy reaching EMBED into whatever sits at z_top.

    Returns (leg size, inset from the edges). `back_inset` overrides the inset at −y.
    """
    ls = _u(rng, 0.04, 0.065)
    e = _u(rng, 0.03, 0.07)
    eb = e if back_inset is None else back_inset
    k = 0
    for sx in (-1, 1):
        for sy in (-1, 1):
            inset_y = eb if sy < 0 else e
            cx = sx * (hx - e - ls / 2)
            cy = sy * (hy - inset_y - ls / 2)
            if round_legs:
                b.cyl(f"leg_{k}", material, cx, cy, 0.0, z_top + EMBED, ls / 2)
            else:
                b.box(f"leg_{k}", material, (cx - ls / 2, cy - ls / 2, 0.0), (cx + ls / 2, cy + ls / 2, z_top + EMBED))
            k += 1
    return ls, e


def _lamp_head(b: _Builder, rng: np.random.Generator, z_shade: float, radius: float, shade_h: float,
               bulb_r: float, stem_r: float) -> float:
    """An open shade tube from z_shade up, held by a hub and three spokes on the stem axis,
    with a sphere bulb in its hollow. Returns the z the stem must reach (bottom of the hub)."""
    thick = _u(rng, 0.013, 0.02)
    inner = radius - thick
    hub_r = stem_r + 0.01
    hub_h = 0.03
    hub_z0 = z_shade + _u(rng, 0.03, 0.06)
    hub_z1 = hub_z0 + hub_h
    bulb_z = hub_z1 + BULB_MARGIN + bulb_r + _u(rng, 0.0, 0.02)
    shade_h = max(shade_h, bulb_z + bulb_r + BULB_MARGIN + 0.02 - z_shade)
    b.cyl("shade", "lampshade", 0.0, 0.0, z_shade, z_shade + shade_h, radius, inner=inner)
    b.cyl("hub", "metal", 0.0, 0.0, hub_z0, hub_z1, hub_r)
    # spokes point at vertices of the shade's polygon, so their ends sit inside the wall
    seg = ring_segments(radius, b.density)
    length = inner + 0.002
    for j in range(3):
        a = 2 * math.pi * round(j * seg / 3) / seg
        b.box_yaw(f"spoke_{j}", "metal", (length / 2 * math.cos(a), length / 2 * math.sin(a), (hub_z0 + hub_z1) / 2),
                  (length, 0.008, 0.008), a)
    b.light("sphere", (0.0, 0.0, bulb_z), bulb_r)
    return hub_z0


# --- the pieces --------------------------------------------------------------------------------


def _table(b: _Builder, rng: np.random.Generator, *, low: bool = False) -> Piece:
    h = _u(rng, 0.35, 0.45) if low else _u(rng, 0.72, 0.78)
    tt = _u(rng, 0.03, 0.05)
    top = rng.choice(["wood", "wood", "plastic"])
    legs = rng.choice(["wood", "metal"])
    if not low and rng.random() < 0.3:  # round pedestal table
        r = _u(rng, 0.4, 0.6)
        foot_r, foot_h = _u(rng, 0.22, 0.3), _u(rng, 0.03, 0.05)
        col_r = _u(rng, 0.04, 0.07)
        b.cyl("top", top, 0.0, 0.0, h - tt, h, r)
        b.cyl("foot", legs, 0.0, 0.0, 0.0, foot_h, foot_r)
        b.cyl("column", legs, 0.0, 0.0, foot_h - EMBED, h - tt + EMBED, col_r)
        s = 0.6 * r
        b.set_support(-s, -s, s, s, h)
        return b.finish(False)
    if low:
        w = _u(rng, 0.8, 1.3)
        d = _u(rng, 0.45, min(0.7, w))
    else:
        w = _u(rng, 0.8, 1.8)
        d = _u(rng, 0.7, min(1.0, w))
    hx, hy = w / 2, d / 2
    round_legs = rng.random() < 0.3
    b.box("top", top, (-hx, -hy, h - tt), (hx, hy, h))
    ls, e = _legs_under(b, rng, hx, hy, h - tt, legs, round_legs=round_legs)
    if not round_legs and rng.random() < 0.5:
        # aprons between the legs, set 1 cm back from the legs' outer faces
        ah, at = _u(rng, 0.06, 0.1), 0.02
        z0, z1 = h - tt - ah, h - tt + EMBED
        ix, iy = hx - e - ls, hy - e - ls  # inner faces of the legs
        for sy in (-1, 1):
            yo = sy * (hy - e - 0.01)
            b.box(f"apron_{'y' if sy > 0 else 'ny'}", legs, (-ix - EMBED, min(yo, yo - sy * at), z0),
                  (ix + EMBED, max(yo, yo - sy * at), z1))
        for sx in (-1, 1):
            xo = sx * (hx - e - 0.01)
            b.box(f"apron_{'x' if sx > 0 else 'nx'}", legs, (min(xo, xo - sx * at), -iy - EMBED, z0),
                  (max(xo, xo - sx * at), iy + EMBED, z1))
    if low and not round_legs and rng.random() < 0.5:
        # a lower shelf whose corners reach into the legs
        sz = _u(rng, 0.08, 0.12)
        ix, iy = hx - e - ls + EMBED, hy - e - ls + EMBED
        b.box("shelf", top, (-ix, -iy, sz), (ix, iy, sz + 0.02))
    b.set_support(-hx + 0.05, -hy + 0.05, hx - 0.05, hy - 0.05, h)
    return b.finish(False)


def _chair(b: _Builder, rng: np.random.Generator) -> Piece:
    sw, sd = _u(rng, 0.40, 0.50), _u(rng, 0.40, 0.50)
    sh, st = _u(rng, 0.43, 0.48), _u(rng, 0.03, 0.05)
    top = _u(rng, 0.82, 1.0)
    ls = _u(rng, 0.03, 0.045)
    e = _u(rng, 0.01, 0.03)
    legs = rng.choice(["wood", "metal"])
    seat = rng.choice(["wood", "fabric", "leather", "plastic"])
    hx, hy = sw / 2, sd / 2
    b.box("seat", seat, (-hx, -hy, sh - st), (hx, hy, sh))
    k = 0
    for sx in (-1, 1):
        x0, x1 = sorted((sx * (hx - e), sx * (hx - e - ls)))
        # back legs continue up as the posts of the backrest
        b.box(f"leg_{k}", legs, (x0, -hy + e, 0.0), (x1, -hy + e + ls, top))
        b.box(f"leg_{k + 1}", legs, (x0, hy - e - ls, 0.0), (x1, hy - e, sh - st + EMBED))
        k += 2
    bt = _u(rng, 0.018, min(0.026, ls - 0.006))
    yc = -hy + e + ls / 2
    z0 = sh + _u(rng, 0.1, 0.2)
    z1 = top - _u(rng, 0.01, 0.05)
    ix = hx - e - ls
    b.box("back", seat if seat != "fabric" else legs, (-ix - EMBED, yc - bt / 2, z0), (ix + EMBED, yc + bt / 2, z1))
    return b.finish(False)


def _stool(b: _Builder, rng: np.random.Generator) -> Piece:
    r = _u(rng, 0.15, 0.2)
    h = _u(rng, 0.45, 0.75)
    st = _u(rng, 0.03, 0.05)
    material = rng.choice(["wood", "metal", "plastic"])
    b.cyl("seat", rng.choice(["wood", "leather", "plastic"]), 0.0, 0.0, h - st, h, r)
    ls = _u(rng, 0.025, 0.035)
    ring = 0.55 * r
    phase = _u(rng, 0.0, math.pi / 2)
    for k in range(4):
        a = phase + k * math.pi / 2
        cx, cy = ring * math.cos(a), ring * math.sin(a)
        b.box(f"leg_{k}", material, (cx - ls / 2, cy - ls / 2, 0.0), (cx + ls / 2, cy + ls / 2, h - st + EMBED))
    return b.finish(False)


def _desk(b: _Builder, rng: np.random.Generator) -> Piece:
    w, d = _u(rng, 1.0, 1.6), _u(rng, 0.55, 0.75)
    h, tt = _u(rng, 0.72, 0.76), _u(rng, 0.025, 0.04)
    material = rng.choice(["wood", "wood", "plastic"])
    hx, hy = w / 2, d / 2
    b.box("top", material, (-hx, -hy, h - tt), (hx, hy, h))
    if rng.random() < 0.5:
        side = 1 if rng.random() < 0.5 else -1
        pw = _u(rng, 0.35, 0.45)
        x0, x1 = sorted((side * (hx - 0.02), side * (hx - 0.02 - pw)))
        y1 = hy - _u(rng, 0.03, 0.05)
        b.box("pedestal", material, (x0, -hy, 0.0), (x1, y1, h - tt + EMBED))
        zd0 = _u(rng, 0.05, 0.08)
        n = int(rng.integers(2, 5))
        zs = np.linspace(zd0, h - tt + 0.003, n + 1)
        for i in range(n):
            b.box(f"drawer_{i}", material, (x0 + 0.01, y1 - EMBED, zs[i]), (x1 - 0.01, y1 + 0.01, zs[i + 1]))
            _handle(b, "handles", (x0 + x1) / 2, (zs[i] + zs[i + 1]) / 2, y1 + 0.01, False, 0.1)
        legs = rng.choice(["wood", "metal"])
        ls = _u(rng, 0.04, 0.06)
        e = _u(rng, 0.02, 0.05)
        lx0, lx1 = sorted((-side * (hx - e), -side * (hx - e - ls)))
        b.box("leg_0", legs, (lx0, hy - e - ls, 0.0), (lx1, hy - e, h - tt + EMBED))
        yb = -hy + _u(rng, 0.05, 0.08)
        b.box("leg_1", legs, (lx0, yb, 0.0), (lx1, yb + ls, h - tt + EMBED))
    else:
        _legs_under(b, rng, hx, hy, h - tt, rng.choice(["wood", "metal"]), back_inset=_u(rng, 0.05, 0.08))
    b.set_support(-hx + 0.05, -hy + 0.05, hx - 0.05, hy - 0.05, h)
    return b.finish(True)


def _bed(b: _Builder, rng: np.random.Generator) -> Piece:
    w = _u(rng, 0.9, 1.0) if rng.random() < 0.4 else _u(rng, 1.4, 1.8)
    length = _u(rng, 1.95, 2.1)
    hx, hy = w / 2, length / 2
    ht, hh = _u(rng, 0.05, 0.08), _u(rng, 0.85, 1.2)
    wood = rng.choice(["wood", "fabric", "leather"])
    extra = _u(rng, 0.02, 0.06)
    b.box("headboard", wood, (-hx - extra, -hy, 0.0), (hx + extra, -hy + ht, hh))
    hb = -hy + ht  # front face of the headboard
    if rng.random() < 0.4:  # frame on legs
        lh, ft = _u(rng, 0.1, 0.2), _u(rng, 0.12, 0.2)
        fz0, fz1 = lh, lh + ft
        ls = _u(rng, 0.05, 0.08)
        k = 0
        for sx in (-1, 1):
            x0, x1 = sorted((sx * (hx - 0.03), sx * (hx - 0.03 - ls)))
            for y0 in (hb + 0.06, hy - 0.03 - ls):
                b.box(f"leg_{k}", wood, (x0, y0, 0.0), (x1, y0 + ls, lh + EMBED))
                k += 1
    else:
        fz0, fz1 = 0.0, _u(rng, 0.25, 0.35)
    b.box("frame", wood, (-hx, hb - 0.01, fz0), (hx, hy, fz1))
    mi, mt = _u(rng, 0.02, 0.05), _u(rng, 0.18, 0.26)
    mx = hx - mi
    mz0, mz1 = fz1 - 0.01, fz1 - 0.01 + mt
    b.box("mattress", "fabric", (-mx, hb - EMBED, mz0), (mx, hy - mi, mz1))
    pd, ph = _u(rng, 0.3, 0.4), _u(rng, 0.1, 0.15)
    py0, pz0 = hb - 0.01, mz1 - 0.015
    if w < 1.2:
        pw = min(_u(rng, 0.5, 0.7), 2 * mx - 0.1)
        b.box("pillow_0", "fabric", (-pw / 2, py0, pz0), (pw / 2, py0 + pd, pz0 + ph))
    else:
        g = _u(rng, 0.06, 0.15)
        pw = min(_u(rng, 0.5, 0.7), (2 * mx - g) / 2 - 0.03)
        b.box("pillow_0", "fabric", (-g / 2 - pw, py0, pz0), (-g / 2, py0 + pd, pz0 + ph))
        b.box("pillow_1", "fabric", (g / 2, py0, pz0), (g / 2 + pw, py0 + pd, pz0 + ph))
    if rng.random() < 0.7:
        bo, bt = _u(rng, 0.01, 0.03), _u(rng, 0.015, 0.03)
        by0 = py0 + pd + _u(rng, 0.08, 0.3)
        b.box("blanket", "fabric", (-mx - bo, by0, mz1 - EMBED), (mx + bo, hy - mi + bo, mz1 + bt))
    return b.finish(True)


def _sofa_like(b: _Builder, rng: np.random.Generator, w: float, seats: int, against_wall: bool) -> Piece:
    d = _u(rng, 0.8, 0.95)
    seat_h, back_top, arm_top = _u(rng, 0.4, 0.46), _u(rng, 0.75, 0.9), _u(rng, 0.55, 0.66)
    aw, bt = _u(rng, 0.12, 0.22), _u(rng, 0.15, 0.25)
    ct = _u(rng, 0.1, 0.16)
    cover = rng.choice(["fabric", "fabric", "leather"])
    hx, hy = w / 2, d / 2
    fh = _u(rng, 0.08, 0.14) if rng.random() < 0.5 else 0.0
    # away from a wall the arms stop 3 cm short of the back, so no two back faces are coplanar
    ar = 0.0 if against_wall else 0.03
    for sx in (-1, 1):
        x0, x1 = sorted((sx * hx, sx * (hx - aw)))
        b.box(f"arm_{0 if sx < 0 else 1}", cover, (x0, -hy + ar, fh), (x1, hy, arm_top))
    ix = hx - aw + 0.01  # inner parts reach 1 cm into the arms
    base_top = seat_h - ct + 0.01
    step = 0.02 if fh > 0 else 0.0  # bottoms a little apart when raised on feet
    b.box("back", cover, (-ix, -hy, fh + step), (ix, -hy + bt, back_top))
    b.box("base", cover, (-ix, -hy + ar + 0.02, fh + 2 * step), (ix, hy - 0.02, base_top))
    xs = np.linspace(-ix + EMBED, ix - EMBED, seats + 1)
    cy0 = -hy + bt - 0.01
    for i in range(seats):
        b.box(f"cushion_{i}", cover, (xs[i], cy0, base_top - 0.01), (xs[i + 1], hy - 0.01, seat_h))
    if rng.random() < 0.5:
        depth = _u(rng, 0.1, 0.16)
        top = back_top + _u(rng, 0.02, 0.06)
        for i in range(seats):
            b.box(f"back_cushion_{i}", cover, (xs[i], cy0, seat_h - 0.01), (xs[i + 1], -hy + bt + depth, top))
    if fh > 0:
        fs = _u(rng, 0.04, 0.06)
        feet = rng.choice(["wood", "metal"])
        k = 0
        for sx in (-1, 1):
            cx = sx * (hx - aw / 2)
            for cy in (-hy + ar + 0.05 + fs / 2, hy - 0.05 - fs / 2):
                b.box(f"foot_{k}", feet, (cx - fs / 2, cy - fs / 2, 0.0), (cx + fs / 2, cy + fs / 2, fh + EMBED))
                k += 1
    return b.finish(against_wall)


def _sofa(b: _Builder, rng: np.random.Generator) -> Piece:
    w = _u(rng, 1.5, 2.4)
    return _sofa_like(b, rng, w, 2 if w < 1.9 else 3, True)


def _armchair(b: _Builder, rng: np.random.Generator) -> Piece:
    return _sofa_like(b, rng, _u(rng, 0.75, 1.0), 1, False)


def _coffee_table(b: _Builder, rng: np.random.Generator) -> Piece:
    return _table(b, rng, low=True)


def _bookshelf(b: _Builder, rng: np.random.Generator) -> Piece:
    w, d = _u(rng, 0.6, 1.2), _u(rng, 0.25, 0.4)
    h = _u(rng, 1.0, max(1.05, min(2.1, b.ceiling_height - 0.3)))
    material = rng.choice(["wood", "wood", "plastic"])
    hx, hy = w / 2, d / 2
    st, bt, ss = _u(rng, 0.018, 0.025), _u(rng, 0.008, 0.015), _u(rng, 0.018, 0.025)
    b.box("side_0", material, (-hx, -hy, 0.0), (-hx + st, hy, h))
    b.box("side_1", material, (hx - st, -hy, 0.0), (hx, hy, h))
    ix = hx - st + 0.004  # boards reach 4 mm into the sides
    top = h - 0.01
    n = max(2, round((top - ss) / _u(rng, 0.25, 0.4)))
    zs = np.linspace(0.0, top - ss, n + 1)
    b.box("back", material, (-ix, -hy, ss / 2), (ix, -hy + bt, top - ss / 2))
    front = hy - 0.01
    for k, z in enumerate(zs):
        # the bottom and top boards run to the wall plane, the others end inside the back panel
        y0 = -hy if k in (0, n) else -hy + bt - 0.004
        b.box(f"shelf_{k}", material, (-ix, y0, z), (ix, front, z + ss))
    inner_x0, inner_x1 = -hx + st, hx - st
    y_back = -hy + bt - 0.003
    max_depth = d - bt - 0.03
    for k in range(n):
        if rng.random() < 0.15:
            continue
        floor = zs[k] + ss
        clear = zs[k + 1] - floor
        _books(b, rng, f"books_{k}", inner_x0, inner_x1, y_back, max_depth, floor - 0.003, clear - GAP)
    return b.finish(True)


def _books(b: _Builder, rng: np.random.Generator, part: str, x_lo: float, x_hi: float, y0: float,
           max_depth: float, z0: float, max_h: float) -> None:
    """Rows of standing books and flat stacks on one shelf, [x_lo, x_hi] between the sides.

    Books in a row touch; rows, stacks and the sides are either touched or ≥ GAP away, and
    the tallest book leaves ≥ GAP under the shelf above. A row's heights and depths rise and
    fall together and never dip in the middle (a short book between two taller ones would be
    a slot as narrow as the book), and a row that starts at a side starts with its tallest.
    """
    if max_h < 0.1 or max_depth < 0.1:
        return
    at_side = rng.random() < 0.5
    x = x_lo if at_side else x_lo + _u(rng, GAP + 0.005, 0.2)
    for _group in range(6):
        if x_hi - x < GAP + 0.02:
            return
        if rng.random() < 0.25:
            # a flat stack, largest at the bottom, with air around it
            count = int(rng.integers(2, 5))
            lengths = np.sort(rng.uniform(0.15, 0.26, count))[::-1]
            depths = np.sort(rng.uniform(0.12, max(0.13, min(0.26, max_depth)), count))[::-1]
            z = z0
            used = 0
            for i in range(count):
                t = _u(rng, 0.02, 0.05)
                if z + t > z0 + max_h or x + lengths[i] > x_hi - GAP - 0.005:
                    break
                b.box(part, "paper", (x, y0, z), (x + lengths[i], y0 + depths[i], z + t))
                z += t
                used += 1
            if used:
                x += float(lengths[0])
        else:
            n = int(rng.integers(3, 16))
            heights = np.sort(rng.uniform(min(0.15, max_h - 0.01), min(0.32, max_h), n))
            depths = np.sort(rng.uniform(min(0.14, max_depth - 0.01), min(0.28, max_depth), n))
            widths = rng.uniform(0.015, 0.05, n)
            order = np.arange(n)[::-1] if at_side else np.concatenate([np.arange(n)[0::2], np.arange(n)[1::2][::-1]])
            for i in order:
                remaining = x_hi - x
                bw = float(widths[i])
                if remaining - bw < GAP + 0.005:
                    bw = remaining - GAP - 0.005  # leave a full gap before the far side
                    if bw < 0.012:
                        break
                b.box(part, "paper", (x, y0, z0), (x + bw, y0 + float(depths[i]), z0 + float(heights[i])))
                x += bw
        at_side = False
        x += _u(rng, GAP + 0.005, 0.25)


def _cabinet(b: _Builder, rng: np.random.Generator) -> Piece:
    w, d, h = _u(rng, 0.6, 1.6), _u(rng, 0.4, 0.6), _u(rng, 0.7, 1.1)
    fronts = "drawers" if rng.random() < 0.4 else "doors"
    n = int(rng.integers(2, 6)) if fronts == "drawers" else (1 if w < 0.7 else int(rng.integers(2, 4)))
    _casework(b, rng, w, d, h, fronts=fronts, n_fronts=n, slab=bool(rng.random() < 0.6),
              base="legs" if rng.random() < 0.4 else "plinth", material=rng.choice(["wood", "wood", "plastic"]))
    return b.finish(True)


def _wardrobe(b: _Builder, rng: np.random.Generator) -> Piece:
    w, d = _u(rng, 0.8, 2.0), _u(rng, 0.55, 0.65)
    h_max = min(2.3, b.ceiling_height - 0.25)
    h = _u(rng, min(1.8, h_max - 0.05), h_max)
    n = 2 if w < 1.3 else int(rng.integers(2, 4))
    _casework(b, rng, w, d, h, fronts="doors", n_fronts=n, slab=bool(rng.random() < 0.5), base="plinth",
              material=rng.choice(["wood", "wood", "plastic"]))
    b.support = None
    return b.finish(True)


def _nightstand(b: _Builder, rng: np.random.Generator) -> Piece:
    w, d, h = _u(rng, 0.4, 0.55), _u(rng, 0.35, 0.45), _u(rng, 0.45, 0.62)
    _casework(b, rng, w, d, h, fronts="drawers", n_fronts=int(rng.integers(1, 3)), slab=True,
              base="legs" if rng.random() < 0.5 else "plinth", material=rng.choice(["wood", "wood", "plastic"]))
    return b.finish(True)


def _tv_stand(b: _Builder, rng: np.random.Generator) -> Piece:
    w, d, h = _u(rng, 1.2, 2.0), _u(rng, 0.4, 0.5), _u(rng, 0.4, 0.6)
    fronts = "drawers" if rng.random() < 0.4 else "doors"
    _casework(b, rng, w, d, h, fronts=fronts, n_fronts=int(rng.integers(1, 3)) if fronts == "drawers" else 2,
              slab=bool(rng.random() < 0.5), base="legs" if rng.random() < 0.4 else "plinth",
              material=rng.choice(["wood", "plastic"]))
    b.support = None  # the TV stands on it
    hy = d / 2
    tv_w = _u(rng, 0.8, min(1.5, w - 0.2))
    tv_h = tv_w * 9 / 16
    tv_t = _u(rng, 0.04, 0.08)
    fw, fd = _u(rng, 0.25, 0.4), _u(rng, 0.15, 0.22)
    ty = -hy + GAP + fd / 2 + _u(rng, 0.005, 0.05)  # foot and screen ≥ 5 cm off the wall
    foot_top = h + 0.02
    b.box("tv_foot", "plastic", (-fw / 2, ty - fd / 2, h - 0.003), (fw / 2, ty + fd / 2, foot_top))
    neck = _u(rng, 0.06, 0.12)
    zs = foot_top + neck
    b.box("tv_neck", "plastic", (-0.03, ty - 0.02, foot_top - 0.003), (0.03, ty + 0.02, zs + 0.01))
    b.box("tv_screen", "plastic", (-tv_w / 2, ty - tv_t / 2, zs), (tv_w / 2, ty + tv_t / 2, zs + tv_h))
    return b.finish(True)


def _floor_lamp(b: _Builder, rng: np.random.Generator) -> Piece:
    base_r, base_h = _u(rng, 0.12, 0.18), _u(rng, 0.02, 0.04)
    stem_r = _u(rng, 0.012, 0.02)
    metal = "metal"
    b.cyl("base", metal, 0.0, 0.0, 0.0, base_h, base_r)
    z_shade = _u(rng, 1.3, 1.55)
    hub_z0 = _lamp_head(b, rng, z_shade, _u(rng, 0.17, 0.24), _u(rng, 0.25, 0.35), _u(rng, 0.03, 0.045), stem_r)
    b.cyl("pole", metal, 0.0, 0.0, base_h - EMBED, hub_z0 + EMBED, stem_r)
    return b.finish(False)


def _table_lamp(b: _Builder, rng: np.random.Generator) -> Piece:
    base_r, base_h = _u(rng, 0.06, 0.1), _u(rng, 0.02, 0.03)
    stem_r = _u(rng, 0.008, 0.013)
    b.cyl("base", rng.choice(["metal", "ceramic", "wood"]), 0.0, 0.0, 0.0, base_h, base_r)
    z_stem0 = base_h - EMBED
    if rng.random() < 0.5:
        # a ceramic vase body on the base (a cylinder: its solid hugs its mesh, unlike a coarse ball)
        vr, vh = _u(rng, 0.04, base_r - 0.01), _u(rng, 0.08, 0.2)
        b.cyl("body", "ceramic", 0.0, 0.0, base_h - EMBED, base_h + vh, vr)
        z_stem0 = base_h + vh - EMBED
    z_shade = max(_u(rng, 0.25, 0.4), z_stem0 + 0.1)
    hub_z0 = _lamp_head(b, rng, z_shade, _u(rng, 0.125, 0.17), _u(rng, 0.15, 0.25), _u(rng, 0.022, 0.032), stem_r)
    b.cyl("stem", "metal", 0.0, 0.0, z_stem0, hub_z0 + EMBED, stem_r)
    return b.finish(False)


def _pendant_lamp(b: _Builder, rng: np.random.Generator) -> Piece:
    top = b.ceiling_height
    canopy_r, canopy_h = _u(rng, 0.05, 0.07), _u(rng, 0.02, 0.03)
    b.cyl("canopy", "metal", 0.0, 0.0, top - canopy_h, top, canopy_r)
    z_shade = max(top - _u(rng, 0.45, 0.9), min(2.0, top - 0.4))
    shade_h = _u(rng, 0.12, 0.25)
    material = rng.choice(["lampshade", "metal"])
    if rng.random() < 0.7:
        r = _u(rng, 0.15, 0.25)
        b.cyl("shade", material, 0.0, 0.0, z_shade, z_shade + shade_h, r, bottom_exposed=False)
        disk_r = 0.85 * r * math.cos(math.pi / 12)
    else:
        s = _u(rng, 0.25, 0.4) / 2
        b.box("shade", material, (-s, -s, z_shade), (s, s, z_shade + shade_h), exposed={"-z": False})
        disk_r = 0.85 * s
    b.cyl("cord", "plastic", 0.0, 0.0, z_shade + shade_h - EMBED, top - canopy_h + EMBED, _u(rng, 0.004, 0.006))
    b.light("disk", (0.0, 0.0, z_shade - DISK_LIGHT_DROP), disk_r)
    return b.finish(False, touches_ceiling=True)


def _rug(b: _Builder, rng: np.random.Generator) -> Piece:
    w = _u(rng, 1.2, 3.0)
    return rug_piece(rng, b.density, w, _u(rng, 0.8, min(2.0, w)))


def rug_piece(rng: np.random.Generator, density: float, width: float, depth: float) -> Piece:
    """A rug of a given size: a thin box resting on the floor (thickness from rng)."""
    b = _Builder("rug", density, 10.0)
    t = _u(rng, *RUG_THICKNESS_RANGE)
    b.box("rug", "rug", (-width / 2, -depth / 2, 0.0), (width / 2, depth / 2, t))
    return b.finish(False)


def _plant(b: _Builder, rng: np.random.Generator) -> Piece:
    """A pot, a stem with a round foliage head, and side branches carrying smaller heads.

    Heads never overlap each other or the pot: a coarse sphere's solid is inscribed well
    inside its mesh, so overlapping spheres would leave buried surface that the solids test
    counts as air. Every head keeps ≥ GAP from the pot, the other heads and the branches it
    does not sit on; a stem or branch runs into its head's centre (a square crease);
    branches leave the stem at heights ≥ GAP apart.
    """
    pr, ph = _u(rng, 0.1, 0.2), _u(rng, 0.2, 0.45)
    b.cyl("pot", "ceramic", 0.0, 0.0, 0.0, ph, pr)
    tree = rng.random() < 0.4
    stem_r = _u(rng, 0.012, 0.022) if tree else _u(rng, 0.01, 0.016)
    r_top = _u(rng, 0.18, 0.3) if tree else _u(rng, 0.1, 0.2)
    z_top = ph + GAP + r_top + (_u(rng, 0.5, 1.1) if tree else _u(rng, 0.15, 0.5))
    b.cyl("stem", "wood", 0.0, 0.0, ph - EMBED, z_top, stem_r)
    heads: list[tuple[np.ndarray, float]] = [(np.array([0.0, 0.0, z_top]), r_top)]
    branches: list[tuple[float, float, float]] = []  # (z, yaw, length), from the stem axis
    w = 0.012
    n_target = int(rng.integers(0, 3)) if tree else int(rng.integers(1, 5))
    for _ in range(10 * n_target):  # bounded tries
        if len(branches) >= n_target:
            break
        r = _u(rng, 0.07, max(0.08, 0.75 * r_top))
        length = r + GAP + stem_r + _u(rng, 0.01, 0.15)
        yaw = _u(rng, 0.0, 2 * math.pi)
        z = _u(rng, ph + GAP + 0.02, z_top - 0.05)
        c = np.array([length * math.cos(yaw), length * math.sin(yaw), z])
        if _branch_fits(c, r, z, yaw, length, heads, branches, ph, pr, w):
            heads.append((c, r))
            branches.append((z, yaw, length))
    for k, (z, yaw, length) in enumerate(branches):
        b.box_yaw(f"branch_{k}", "wood", (length / 2 * math.cos(yaw), length / 2 * math.sin(yaw), z),
                  (length, w, w), yaw)
    for c, r in heads:
        b.ball("foliage", "foliage", c, r)
    return b.finish(False)


def _segment_distance(p: np.ndarray, z: float, yaw: float, length: float) -> float:
    """Distance from point p to the horizontal segment from (0, 0, z) along yaw for `length`."""
    d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    a = np.array([0.0, 0.0, z])
    t = min(max(float(np.dot(p - a, d)), 0.0), length)
    return float(np.linalg.norm(p - (a + t * d)))


def _branch_fits(c: np.ndarray, r: float, z: float, yaw: float, length: float,
                 heads: list[tuple[np.ndarray, float]], branches: list[tuple[float, float, float]],
                 pot_top: float, pot_r: float, w: float) -> bool:
    if c[2] - r < GAP:
        return False
    rho = math.hypot(c[0], c[1])
    if math.hypot(max(0.0, rho - pot_r), max(0.0, c[2] - pot_top)) < r + GAP:
        return False
    for c2, r2 in heads:
        if float(np.linalg.norm(c - c2)) < r + r2 + GAP:
            return False
        # the new branch passes clear of the other heads (its own head is at its end)
        if _segment_distance(c2, z, yaw, length) < r2 + GAP + w:
            return False
    for z2, yaw2, length2 in branches:
        if abs(z - z2) < GAP + w:
            return False
        if _segment_distance(c, z2, yaw2, length2) < r + GAP + w:
            return False
    return True


_BUILDERS: dict[str, Callable[[_Builder, np.random.Generator], Piece]] = {
    "table": _table,
    "chair": _chair,
    "desk": _desk,
    "bed": _bed,
    "sofa": _sofa,
    "armchair": _armchair,
    "coffee_table": _coffee_table,
    "stool": _stool,
    "bookshelf": _bookshelf,
    "cabinet": _cabinet,
    "wardrobe": _wardrobe,
    "nightstand": _nightstand,
    "tv_stand": _tv_stand,
    "floor_lamp": _floor_lamp,
    "table_lamp": _table_lamp,
    "pendant_lamp": _pendant_lamp,
    "rug": _rug,
    "plant": _plant,
}
assert tuple(_BUILDERS) == PIECE_KINDS


def build_piece(kind: str, rng: np.random.Generator, density: float, ceiling_height: float) -> Piece:
    """A random piece of `kind` in its local frame (see the module docstring).

    ceiling_height: floor-to-ceiling height of the room (pendants hang from it, tall pieces
    stay under it).
    """
    if kind not in _BUILDERS:
        close = difflib.get_close_matches(kind, PIECE_KINDS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"unknown furniture kind {kind!r}{hint}; choose one of: {', '.join(PIECE_KINDS)}")
    return _BUILDERS[kind](_Builder(kind, density, ceiling_height), rng)


# --- moving pieces -----------------------------------------------------------------------------


def _move_solid(s: Solid, rot: np.ndarray, t: np.ndarray, yaw: float) -> Solid:
    c = rot @ np.asarray(s.center, np.float64) + t
    center = (float(c[0]), float(c[1]), float(c[2]))
    if isinstance(s, Box):
        return Box(center=center, half=tuple(s.half), yaw=float(s.yaw + yaw))
    if isinstance(s, Cylinder):
        return Cylinder(center=center, radius=s.radius, half_height=s.half_height, inner_radius=s.inner_radius)
    if isinstance(s, Ball):
        return Ball(center=center, radius=s.radius)
    raise TypeError(f"unknown solid {type(s).__name__}")


def transform_piece(piece: Piece, x: float, y: float, z: float, yaw: float) -> Piece:
    """A copy of `piece` rotated about Z by `yaw` (radians), then moved by (x, y, z)."""
    cs, sn = exact_cos_sin(yaw)
    rot = np.array([[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]])
    t = np.array([x, y, z], np.float64)
    parts = []
    for p in piece.parts:
        soup = TriSoup(vertices=[v @ rot.T + t for v in p.soup.vertices], faces=[f.copy() for f in p.soup.faces],
                       normals=[n @ rot.T for n in p.soup.normals], exposed=[e.copy() for e in p.soup.exposed],
                       count=p.soup.count)
        parts.append(Part(p.name, soup, p.material_class, [_move_solid(s, rot, t, yaw) for s in p.solids],
                          None if p.face_solid is None else p.face_solid.copy()))
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rot, t
    lights = [Light(lt.name, lt.kind, m @ lt.transform, lt.color, lt.intensity, lt.exposure, lt.normalize,
                    lt.width, lt.height, lt.radius, lt.angle, lt.room) for lt in piece.lights]
    support = None
    if piece.support is not None:
        c = rot @ np.asarray(piece.support.center, np.float64) + t
        support = Support((float(c[0]), float(c[1]), float(c[2])), piece.support.half, piece.support.yaw + yaw)
    pos = rot @ np.asarray(piece.position, np.float64) + t
    return Piece(piece.kind, parts, [s for p in parts for s in p.solids], lights, piece.half_extent, piece.height,
                 piece.against_wall, support, piece.bottom, (float(pos[0]), float(pos[1]), float(pos[2])),
                 piece.yaw + yaw, piece.base_half)
