"""Furniture placement: which pieces a room gets and where each one stands.

`furnish_room(room, openings, rng, ...)` returns the room's pieces in world coordinates
(`furniture.Piece`, already moved by `transform_piece`). Everything is drawn from the `rng`
passed in, every loop is bounded, and a piece that does not fit is skipped.

How a room is furnished:

- Theme: `Room.kind` picks a mix ("bedroom", "living", "dining", "office", "hallway" and the
  aliases in `ROOM_KIND_THEMES`); any other kind (the floorplan's default "room") gets a
  theme drawn from rng (rooms under 6 m² are hallways). A theme has anchors (a bedroom's
  bed), weights for the rest and caps per kind (`MAX_PER_ROOM`: at most one rug, bed, sofa...).
- Count: round(area · furniture_per_m2) pieces (rounded at random), lamps included, at most
  `max_pieces`. A room gets a lamp with probability `lamp_prob` and, when it has 15 m² or
  more, a second one with probability `lamp_prob / 2`.
- Order: big wall pieces first, then the rug, tables, seats, small pieces, lamps last.
  Companions look for their partners first: nightstands beside the bed on its wall, chairs
  at the sides of tables and in front of desks, a coffee table and the rug in front of the
  sofa, a TV stand on the wall facing it, pendants over tables, plants and floor lamps in
  corners; otherwise they take a random pose.
- Poses: `against_wall` pieces stand with their back exactly on a wall face (yaw a multiple
  of 90°, the back face on the wall plane: contact, not a gap) and ≥ `CLEARANCE` from the
  side walls; other pieces stand ≥ `CLEARANCE` from every wall with a random yaw (half of
  them axis-aligned). Pendants keep `PENDANT_WALL_CLEARANCE` from the walls.
- No overlaps: two pieces whose height ranges come within `CLEARANCE` keep their oriented
  footprints ≥ `CLEARANCE` apart (separating-axis test); a table lamp stands exactly on its
  host's top (the only contact between pieces) and a pendant may hang over low pieces.
- Openings: a door's swing (as wide as the door, as deep as it is wide, on this room's
  side) holds nothing; a window's `WINDOW_DEPTH` strip in front of it holds no piece whose
  top is above sill − `TALL_MARGIN`.
- Rug rule: the rug (a thin box resting on the floor) goes down after the big wall pieces
  and stays ≥ `CLEARANCE` from them. A later piece either stands wholly on the rug (its
  footprint ≥ `CLEARANCE` inside the rug's edge; the piece is raised by the rug's thickness
  and rests exactly on its top) or stays ≥ `CLEARANCE` off it. So nothing straddles the
  rug's edge: no piece floats over the floor and no piece is buried in the rug.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gi_bench.generators.furniture import (
    Piece,
    build_piece,
    rug_piece,
    transform_piece,
)
from gi_bench.generators.geometry import exact_cos_sin
from gi_bench.scene import Opening, Room

CLEARANCE = 0.05  # metres between pieces, and between a piece and a wall it does not touch
_SAFE = 0.005  # placement keeps this much more than CLEARANCE, so float noise never breaks it
WINDOW_DEPTH = 0.6
TALL_MARGIN = 0.05  # a piece is tall for a window when its top is above sill − this
PENDANT_WALL_CLEARANCE = 0.3
POSE_TRIES = 60  # random poses tried per built piece
BUILD_TRIES = 3  # pieces of one kind built (with new dimensions) before the kind is skipped
HOST_KINDS = ("table", "desk", "nightstand", "cabinet")

# theme: (anchors, weights of the other kinds, lamp weights)
THEMES: dict[str, tuple[tuple[str, ...], dict[str, float], dict[str, float]]] = {
    "bedroom": (("bed",), {"nightstand": 3.0, "wardrobe": 2.0, "cabinet": 1.0, "desk": 0.6, "chair": 0.8,
                           "bookshelf": 0.8, "plant": 1.0, "rug": 1.0, "armchair": 0.5},
                {"table_lamp": 3.0, "floor_lamp": 1.0, "pendant_lamp": 1.0}),
    "living": (("sofa",), {"coffee_table": 2.0, "tv_stand": 1.5, "armchair": 1.5, "bookshelf": 1.5, "plant": 1.5,
                           "rug": 1.5, "cabinet": 1.0, "table": 0.4, "stool": 0.3},
               {"floor_lamp": 2.0, "table_lamp": 1.0, "pendant_lamp": 1.0}),
    "dining": (("table",), {"chair": 5.0, "cabinet": 2.0, "plant": 1.0, "bookshelf": 0.5, "rug": 0.6, "stool": 0.5},
               {"pendant_lamp": 3.0, "floor_lamp": 0.5, "table_lamp": 0.5}),
    "office": (("desk",), {"chair": 2.0, "bookshelf": 2.0, "cabinet": 1.5, "plant": 1.0, "table": 0.3,
                           "armchair": 0.5, "rug": 0.5},
               {"table_lamp": 2.0, "floor_lamp": 1.0, "pendant_lamp": 1.0}),
    "hallway": ((), {"cabinet": 2.0, "plant": 2.0, "bookshelf": 1.0, "rug": 1.0, "stool": 0.5, "chair": 0.3},
                {"pendant_lamp": 2.0, "floor_lamp": 1.0}),
}
RANDOM_THEMES: dict[str, float] = {"bedroom": 0.35, "living": 0.3, "dining": 0.15, "office": 0.2}
ROOM_KIND_THEMES: dict[str, str] = {
    "bedroom": "bedroom", "living": "living", "living_room": "living", "lounge": "living",
    "dining": "dining", "kitchen": "dining", "office": "office", "study": "office",
    "hall": "hallway", "hallway": "hallway", "corridor": "hallway", "entrance": "hallway",
}
MAX_PER_ROOM: dict[str, int] = {
    "bed": 1, "sofa": 1, "rug": 1, "tv_stand": 1, "desk": 2, "wardrobe": 2, "coffee_table": 1, "table": 1,
    "nightstand": 2, "armchair": 2, "bookshelf": 3, "cabinet": 3, "plant": 3, "chair": 8, "stool": 3,
    "floor_lamp": 2, "table_lamp": 2, "pendant_lamp": 2,
}
# placement order: wall pieces, the rug, tables, seats, small pieces, lamps
PRIORITY: dict[str, float] = {
    "bed": 0, "wardrobe": 1, "sofa": 1, "bookshelf": 2, "desk": 2, "tv_stand": 2, "cabinet": 3, "rug": 3.5,
    "table": 4, "coffee_table": 5, "nightstand": 5, "armchair": 6, "chair": 7, "stool": 7, "plant": 8,
    "floor_lamp": 9, "table_lamp": 10, "pendant_lamp": 10,
}


# --- 2D geometry ---------------------------------------------------------------------------------


@dataclass
class _Rect:
    """An oriented rectangle: centre, half sizes along its own axes, yaw."""

    cx: float
    cy: float
    hx: float
    hy: float
    yaw: float = 0.0

    def axes(self) -> tuple[tuple[float, float], tuple[float, float]]:
        c, s = exact_cos_sin(self.yaw)
        return (c, s), (-s, c)

    def aabb_half(self) -> tuple[float, float]:
        c, s = exact_cos_sin(self.yaw)
        return abs(c) * self.hx + abs(s) * self.hy, abs(s) * self.hx + abs(c) * self.hy

    def to_local(self, x: float, y: float) -> tuple[float, float]:
        (ux, uy), (vx, vy) = self.axes()
        dx, dy = x - self.cx, y - self.cy
        return dx * ux + dy * uy, dx * vx + dy * vy

    def corners(self) -> list[tuple[float, float]]:
        (ux, uy), (vx, vy) = self.axes()
        return [(self.cx + sx * self.hx * ux + sy * self.hy * vx, self.cy + sx * self.hx * uy + sy * self.hy * vy)
                for sx in (-1, 1) for sy in (-1, 1)]


def _gap(a: _Rect, b: _Rect) -> float:
    """Largest separation of the two rectangles along their four axes (< 0: they overlap).

    A lower bound on their true distance, so `_gap(a, b) >= c` guarantees distance ≥ c.
    """
    dx, dy = b.cx - a.cx, b.cy - a.cy
    (aux, auy), (avx, avy) = a.axes()
    (bux, buy), (bvx, bvy) = b.axes()
    best = -math.inf
    for ux, uy in ((aux, auy), (avx, avy), (bux, buy), (bvx, bvy)):
        ra = a.hx * abs(aux * ux + auy * uy) + a.hy * abs(avx * ux + avy * uy)
        rb = b.hx * abs(bux * ux + buy * uy) + b.hy * abs(bvx * ux + bvy * uy)
        best = max(best, abs(dx * ux + dy * uy) - ra - rb)
    return best


def _inside(inner: _Rect, outer: _Rect, inset: float) -> bool:
    """All of `inner` lies in `outer` shrunk by `inset`."""
    for x, y in inner.corners():
        u, v = outer.to_local(x, y)
        if abs(u) > outer.hx - inset or abs(v) > outer.hy - inset:
            return False
    return True


# --- the room ------------------------------------------------------------------------------------


@dataclass
class _Zone:
    rect: _Rect
    sill: float | None  # None: keep everything out (a door swing); else only tall pieces


@dataclass
class _Placed:
    piece: Piece  # in world coordinates
    rect: _Rect
    z0: float
    z1: float
    wall: int | None = None  # index into _walls() for wall pieces
    along: float = 0.0  # position along that wall
    host: int | None = None  # index of the piece a table lamp stands on


def _walls(room: Room) -> list[tuple[float, float, float, float]]:
    """Per wall: (yaw that turns a piece's back to it, plane coordinate, along lo, along hi).

    0: y = y0, 1: x = x1, 2: y = y1, 3: x = x0.
    """
    return [(0.0, room.y0, room.x0, room.x1), (math.pi / 2, room.x1, room.y0, room.y1),
            (math.pi, room.y1, room.x0, room.x1), (-math.pi / 2, room.x0, room.y0, room.y1)]


def _wall_center(room: Room, wall: int, along: float, depth_half: float) -> tuple[float, float]:
    if wall == 0:
        return along, room.y0 + depth_half
    if wall == 1:
        return room.x1 - depth_half, along
    if wall == 2:
        return along, room.y1 - depth_half
    return room.x0 + depth_half, along


def opening_zones(room: Room, openings: list[Opening]) -> list[_Zone]:
    """Door swings and window fronts of the openings in this room's walls."""
    zones = []
    sides = [(1, room.y0, +1), (0, room.x1, -1), (1, room.y1, -1), (0, room.x0, +1)]
    for o in openings:
        if o.rooms and room.index not in o.rooms:
            continue
        lo, hi = np.asarray(o.lo, np.float64), np.asarray(o.hi, np.float64)
        for axis, coord, inward in sides:
            if not (lo[axis] - 1e-6 <= coord <= hi[axis] + 1e-6):
                continue
            other = 1 - axis
            r_lo = room.x0 if other == 0 else room.y0
            r_hi = room.x1 if other == 0 else room.y1
            a0, a1 = max(lo[other], r_lo), min(hi[other], r_hi)
            if a1 - a0 <= 1e-6:
                continue
            depth = (a1 - a0) if o.kind == "door" else WINDOW_DEPTH
            span = (room.y1 - room.y0) if axis == 1 else (room.x1 - room.x0)
            depth = min(depth, span)
            d_mid = coord + inward * depth / 2
            if axis == 1:
                rect = _Rect((a0 + a1) / 2, d_mid, (a1 - a0) / 2, depth / 2)
            else:
                rect = _Rect(d_mid, (a0 + a1) / 2, depth / 2, (a1 - a0) / 2)
            zones.append(_Zone(rect, None if o.kind == "door" else float(lo[2])))
            break
    return zones


class _Layout:
    def __init__(self, room: Room, zones: list[_Zone]):
        self.room = room
        self.zones = zones
        self.placed: list[_Placed] = []
        self.rug: _Placed | None = None

    def fits(self, piece: Piece, rect: _Rect, z_base: float, *, wall: int | None = None,
             host: int | None = None) -> float | None:
        """The z the piece stands at when the pose is free (a rug may raise it), else None."""
        room = self.room
        c = CLEARANCE + _SAFE
        wall_c = PENDANT_WALL_CLEARANCE if piece.kind == "pendant_lamp" else c
        ex, ey = rect.aabb_half()
        need = [wall_c] * 4  # -x, +x, -y, +y
        if wall is not None:
            need[{0: 2, 1: 1, 2: 3, 3: 0}[wall]] = 0.0
        if (rect.cx - ex < room.x0 + need[0] - 1e-9 or rect.cx + ex > room.x1 - need[1] + 1e-9
                or rect.cy - ey < room.y0 + need[2] - 1e-9 or rect.cy + ey > room.y1 - need[3] + 1e-9):
            return None
        floor_piece = host is None and piece.kind not in ("pendant_lamp", "rug")
        if floor_piece and self.rug is not None:
            if not piece.against_wall and _inside(rect, self.rug.rect, c):
                z_base = self.rug.z1  # stands on the rug's top
            elif _gap(rect, self.rug.rect) < c:
                return None
        z0, z1 = z_base + piece.bottom, z_base + piece.height
        if piece.kind != "pendant_lamp" and z1 > room.ceiling_z - c:
            return None
        for zone in self.zones:
            if zone.sill is not None and z1 <= zone.sill - TALL_MARGIN:
                continue
            if _gap(rect, zone.rect) < c:
                return None
        for k, other in enumerate(self.placed):
            if k == host:
                continue
            if z0 < other.z1 + c and other.z0 < z1 + c and _gap(rect, other.rect) < c:
                return None
        return z_base

    def add(self, piece: Piece, rect: _Rect, z_base: float, **info) -> _Placed:
        world = transform_piece(piece, rect.cx, rect.cy, z_base, rect.yaw)
        placed = _Placed(world, rect, z_base + piece.bottom, z_base + piece.height, **info)
        if piece.kind == "rug":
            self.rug = placed
        else:
            self.placed.append(placed)
        return placed


# --- poses ---------------------------------------------------------------------------------------


def _wall_pose(layout: _Layout, piece: Piece, rng: np.random.Generator, wall: int | None = None,
               along: float | None = None) -> tuple[_Rect, int, float] | None:
    hx, hy = piece.half_extent
    walls = _walls(layout.room)
    c = CLEARANCE + _SAFE
    if wall is None:
        lengths = np.array([max(0.0, w[3] - w[2] - 2 * (hx + c)) for w in walls])
        if lengths.sum() <= 0:
            return None
        wall = int(rng.choice(4, p=lengths / lengths.sum()))
    yaw, _, a_lo, a_hi = walls[wall]
    lo, hi = a_lo + c + hx, a_hi - c - hx
    if hi < lo:
        return None
    if along is None:
        along = float(rng.uniform(lo, hi))
    cx, cy = _wall_center(layout.room, wall, along, hy)
    return _Rect(cx, cy, hx, hy, yaw), wall, along


def _free_pose(layout: _Layout, piece: Piece, rng: np.random.Generator, wall_c: float) -> _Rect | None:
    room = layout.room
    yaw = float(rng.integers(4)) * math.pi / 2 if rng.random() < 0.5 else float(rng.uniform(0.0, 2 * math.pi))
    rect = _Rect(0.0, 0.0, piece.half_extent[0], piece.half_extent[1], yaw)
    ex, ey = rect.aabb_half()
    x_lo, x_hi = room.x0 + wall_c + ex, room.x1 - wall_c - ex
    y_lo, y_hi = room.y0 + wall_c + ey, room.y1 - wall_c - ey
    if x_hi < x_lo or y_hi < y_lo:
        return None
    rect.cx, rect.cy = float(rng.uniform(x_lo, x_hi)), float(rng.uniform(y_lo, y_hi))
    return rect


def _offset(host: _Rect, u: float, v: float) -> tuple[float, float]:
    (ux, uy), (vx, vy) = host.axes()
    return host.cx + u * ux + v * vx, host.cy + u * uy + v * vy


def _slots(layout: _Layout, kind: str, piece: Piece, rng: np.random.Generator) -> list:
    """Preferred poses next to partners: _Rect, or ("wall", wall, along) for wall pieces."""
    hx, hy = piece.half_extent
    out: list = []
    c = CLEARANCE + _SAFE
    for other in layout.placed:
        o, r = other.piece.kind, other.rect
        if kind == "nightstand" and o == "bed" and other.wall is not None:
            g = c + float(rng.uniform(0.0, 0.08))
            for side in (-1, 1):
                # along the wall, beside the bed (the wall's along axis is the bed's local x, signs aside)
                out.append(("wall", other.wall, other.along + side * (r.hx + g + hx)))
        elif kind == "chair" and o in ("table", "desk"):
            g = c + float(rng.uniform(0.0, 0.12))
            sides = [(0.0, 1.0)] if o == "desk" else [(0.0, 1.0), (0.0, -1.0), (1.0, 0.0), (-1.0, 0.0)]
            for su, sv in sides:
                span = 2 * (r.hx if sv else r.hy)
                n = max(1, int(span / 0.6)) if sv else (1 if span >= 0.5 else 0)
                for i in range(n):
                    t = (i + 0.5) / n * span - span / 2
                    if sv:
                        u, v = t, sv * (r.hy + g + hy)
                        yaw = r.yaw + (math.pi if sv > 0 else 0.0)
                    else:
                        u, v = su * (r.hx + g + hy), t
                        yaw = r.yaw + (math.pi / 2 if su > 0 else -math.pi / 2)
                    x, y = _offset(r, u, v)
                    out.append(_Rect(x, y, hx, hy, yaw))
        elif kind in ("coffee_table", "rug") and o == "sofa":
            g = float(rng.uniform(0.3, 0.5)) if kind == "coffee_table" else float(rng.uniform(0.06, 0.3))
            x, y = _offset(r, 0.0, r.hy + g + hy)
            out.append(_Rect(x, y, hx, hy, r.yaw))
        elif kind == "rug" and o == "bed":
            x, y = _offset(r, 0.0, r.hy + float(rng.uniform(0.06, 0.2)) + hy)
            out.append(_Rect(x, y, hx, hy, r.yaw))
        elif kind == "tv_stand" and o == "sofa" and other.wall is not None:
            out.append(("wall", (other.wall + 2) % 4, other.along))
        elif kind == "pendant_lamp" and o in ("table", "coffee_table"):
            out.append(_Rect(r.cx, r.cy, hx, hy, float(rng.uniform(0.0, 2 * math.pi))))
    room = layout.room
    mid = ((room.x0 + room.x1) / 2, (room.y0 + room.y1) / 2)
    if kind in ("rug", "table", "pendant_lamp"):
        if kind == "table" and layout.rug is not None:
            mid = (layout.rug.rect.cx, layout.rug.rect.cy)
        out.append(_Rect(mid[0], mid[1], hx, hy, float(rng.integers(2)) * math.pi / 2))
    if kind in ("plant", "floor_lamp"):
        r = max(hx, hy)
        for sx, sy in ((0, 0), (1, 0), (0, 1), (1, 1)):
            d = c + r + float(rng.uniform(0.0, 0.1))
            x = room.x0 + d if sx == 0 else room.x1 - d
            y = room.y0 + d if sy == 0 else room.y1 - d
            out.append(_Rect(x, y, hx, hy, float(rng.uniform(0.0, 2 * math.pi))))
    order = rng.permutation(len(out))
    return [out[int(i)] for i in order]


def _place(layout: _Layout, kind: str, piece: Piece, rng: np.random.Generator) -> bool:
    """Try the partner slots, then random poses; add the piece at the first free one."""
    slots = _slots(layout, kind, piece, rng)
    wall_c = PENDANT_WALL_CLEARANCE if kind == "pendant_lamp" else CLEARANCE + _SAFE
    for attempt in range(len(slots) + POSE_TRIES):
        wall: int | None = None
        along = 0.0
        if attempt < len(slots):
            slot = slots[attempt]
            if isinstance(slot, tuple):
                if not piece.against_wall:
                    continue
                pose = _wall_pose(layout, piece, rng, slot[1], slot[2])
                if pose is None:
                    continue
                rect, wall, along = pose
            else:
                if piece.against_wall:
                    continue
                rect = slot
        elif piece.against_wall:
            pose = _wall_pose(layout, piece, rng)
            if pose is None:
                return False
            rect, wall, along = pose
        else:
            rect = _free_pose(layout, piece, rng, wall_c)
            if rect is None:
                return False
        z = layout.fits(piece, rect, layout.room.floor_z, wall=wall)
        if z is not None:
            layout.add(piece, rect, z, wall=wall, along=along)
            return True
    return False


def _place_on_host(layout: _Layout, piece: Piece, rng: np.random.Generator) -> bool:
    """A table lamp on the top of a placed table, desk, nightstand or cabinet."""
    bx, by = piece.base_half
    hosts = [k for k, p in enumerate(layout.placed) if p.piece.kind in HOST_KINDS and p.piece.support is not None]
    for k in [hosts[int(i)] for i in rng.permutation(len(hosts))]:
        sup = layout.placed[k].piece.support
        assert sup is not None
        top = _Rect(sup.center[0], sup.center[1], sup.half[0], sup.half[1], sup.yaw)
        r = max(bx, by) + 0.01
        if top.hx < r or top.hy < r:
            continue
        for _ in range(12):
            x, y = _offset(top, float(rng.uniform(-1, 1)) * (top.hx - r), float(rng.uniform(-1, 1)) * (top.hy - r))
            rect = _Rect(x, y, piece.half_extent[0], piece.half_extent[1], float(rng.uniform(0.0, 2 * math.pi)))
            z = layout.fits(piece, rect, sup.center[2], host=k)
            if z is not None:
                layout.add(piece, rect, z, host=k)
                return True
    return False


# --- choosing the pieces -------------------------------------------------------------------------


def _theme(room: Room, rng: np.random.Generator) -> str:
    if room.kind in ROOM_KIND_THEMES:
        return ROOM_KIND_THEMES[room.kind]
    if room.area < 6.0:
        return "hallway"
    names = list(RANDOM_THEMES)
    w = np.array([RANDOM_THEMES[n] for n in names])
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def _weighted(weights: dict[str, float], counts: dict[str, int], rng: np.random.Generator) -> str | None:
    names = [k for k, w in weights.items() if w > 0 and counts.get(k, 0) < MAX_PER_ROOM.get(k, 99)]
    if not names:
        return None
    w = np.array([weights[k] for k in names])
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def choose_kinds(room: Room, rng: np.random.Generator, *, furniture_per_m2: float, max_pieces: int,
                 lamp_prob: float) -> list[str]:
    """The kinds a room gets, in placement order."""
    anchors, weights, lamp_weights = THEMES[_theme(room, rng)]
    n = int(math.floor(room.area * furniture_per_m2 + rng.random()))
    n_lamps = int(rng.random() < lamp_prob) + int(room.area >= 15.0 and rng.random() < lamp_prob / 2)
    n_lamps = min(n_lamps, max(0, max_pieces))
    n = max(0, min(n, max_pieces - n_lamps))
    counts: dict[str, int] = {}
    kinds: list[str] = []
    for a in anchors[:n]:
        kinds.append(a)
        counts[a] = counts.get(a, 0) + 1
    while len(kinds) < n:
        k = _weighted(weights, counts, rng)
        if k is None:
            break
        kinds.append(k)
        counts[k] = counts.get(k, 0) + 1
    for _ in range(n_lamps):
        k = _weighted(lamp_weights, counts, rng)
        if k is None:
            break
        kinds.append(k)
        counts[k] = counts.get(k, 0) + 1
    return sorted(kinds, key=lambda k: PRIORITY[k])  # stable: draw order among equals


def furnish_room(room: Room, openings: list[Opening], rng: np.random.Generator, *, furniture_per_m2: float,
                 max_pieces: int, lamp_prob: float, density: float) -> list[Piece]:
    """Pieces for one room, in world coordinates (see the module docstring for the rules).

    openings: the scene's openings (those of other rooms are ignored). Lights get
    `room.index`; the lighting stage sets their colour and flux.
    """
    layout = _Layout(room, opening_zones(room, openings))
    kinds = choose_kinds(room, rng, furniture_per_m2=furniture_per_m2, max_pieces=max_pieces, lamp_prob=lamp_prob)
    width, depth = room.x1 - room.x0, room.y1 - room.y0
    ordered: list[Piece] = []
    for kind in kinds:
        for _ in range(BUILD_TRIES):
            if kind == "rug":
                w = min(3.5, max(0.8, float(rng.uniform(0.35, 0.65)) * width))
                d = min(3.0, max(0.6, float(rng.uniform(0.35, 0.65)) * depth))
                piece = rug_piece(rng, density, w, d)
            else:
                piece = build_piece(kind, rng, density, room.height)
            if kind == "table_lamp":
                ok = _place_on_host(layout, piece, rng)
                if not ok:  # nothing to stand on: a floor lamp instead
                    piece = build_piece("floor_lamp", rng, density, room.height)
                    ok = _place(layout, "floor_lamp", piece, rng)
            else:
                ok = _place(layout, kind, piece, rng)
            if ok:
                ordered.append((layout.rug if kind == "rug" else layout.placed[-1]).piece)
                break
    for p in ordered:
        for lt in p.lights:
            lt.room = room.index
    return ordered
