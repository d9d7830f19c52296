"""Floorplans: an outline (rectangle or L) cut into rooms by recursive axis-aligned splits.

Produces `Floorplan`: room cells in wall-centreline coordinates, snapped to the preset's grid,
the ceiling height and wall thickness, and the openings (doors between adjacent rooms chosen
so every room is reachable — a random spanning tree plus extra connections — and windows on
exterior walls). Walls are built from this by `structure.py`.

Coordinates: a cell is [x0, x1] × [y0, y1] between wall centre lines; a room's interior is
its cell shrunk by half the wall thickness on every side.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gi_bench.generators.presets import Preset
from gi_bench.scene import Opening, Room

DOOR_WIDTH_RANGE = (0.8, 1.0)
DOOR_HEIGHT_RANGE = (2.0, 2.15)
WINDOW_SILL_RANGE = (0.7, 1.0)
# clearance between an opening and the inner corner of a room, metres
OPENING_MARGIN = 0.2


@dataclass(frozen=True)
class Cell:
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def depth(self) -> float:
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        return self.width * self.depth


@dataclass(frozen=True)
class SharedEdge:
    """The part of a wall centre line that two cells (or a cell and the outside) share.

    axis "x": the edge runs along x at y = `at`, over [lo, hi]; axis "y": along y at x = `at`.
    `rooms` holds one index for an exterior edge, two for an interior one.
    """

    axis: str
    at: float
    lo: float
    hi: float
    rooms: tuple[int, ...]

    @property
    def length(self) -> float:
        return self.hi - self.lo


@dataclass
class Floorplan:
    cells: list[Cell]
    ceiling_height: float
    wall_thickness: float
    edges: list[SharedEdge] = field(default_factory=list)
    openings: list[Opening] = field(default_factory=list)
    outline: str = "rect"

    def rooms(self) -> list[Room]:
        h = self.wall_thickness / 2
        return [
            Room(index=i, x0=c.x0 + h, y0=c.y0 + h, x1=c.x1 - h, y1=c.y1 - h, floor_z=0.0,
                 ceiling_z=self.ceiling_height)
            for i, c in enumerate(self.cells)
        ]


def _snap(value: float, grid: float) -> float:
    return round(value / grid) * grid


def _grid_between(lo: float, hi: float, grid: float, rng: np.random.Generator) -> float | None:
    """A random multiple of `grid` in [lo, hi], or None when there is none."""
    k0, k1 = math.ceil(lo / grid - 1e-9), math.floor(hi / grid + 1e-9)
    if k1 < k0:
        return None
    return float(int(rng.integers(k0, k1 + 1)) * grid)


def _outline(preset: Preset, n_rooms: int, rng: np.random.Generator) -> tuple[list[Cell], str]:
    """A rectangle, or an L made of two rectangles, with about the target total area."""
    g = preset.grid
    area = float(sum(rng.uniform(*preset.room_area_range) for _ in range(n_rooms)))
    aspect = float(rng.uniform(1.0, 1.8))
    # centre-line size that leaves the minimum interior width at the thickest wall, on the grid
    min_side = math.ceil((preset.min_room_width + preset.wall_thickness_range[1]) / g - 1e-9) * g
    w = max(min_side, _snap(math.sqrt(area * aspect), g))
    d = max(min_side, _snap(area / w, g))
    if rng.random() < preset.l_shape_prob and n_rooms >= 2:
        # chop a corner: the L keeps a full-width bar and a narrower wing, each a valid room
        w_l = max(_snap(w * 1.25, g), 2 * min_side)
        d_l = max(_snap(d * 1.25, g), 2 * min_side)
        for _ in range(8):
            bar = _grid_between(min_side, d_l - min_side, g, rng)
            wing = _grid_between(min_side, w_l - min_side, g, rng)
            if bar is None or wing is None:
                break
            flip_x = rng.random() < 0.5
            bar_cell = Cell(0.0, 0.0, w_l, bar)
            wing_cell = Cell(w_l - wing, bar, w_l, d_l) if flip_x else Cell(0.0, bar, wing, d_l)
            if all(max(c.width, c.depth) / min(c.width, c.depth) <= preset.max_aspect for c in (bar_cell, wing_cell)):
                return [bar_cell, wing_cell], "L"
    return [Cell(0.0, 0.0, w, d)], "rect"


def _try_split(cell: Cell, preset: Preset, thickness: float, rng: np.random.Generator) -> tuple[Cell, Cell] | None:
    """Split a cell across its longer side at a grid line so both halves stay valid rooms."""
    g = preset.grid
    min_w = preset.min_room_width + thickness  # centre-line width for the interior minimum
    along_x = cell.width >= cell.depth
    length = cell.width if along_x else cell.depth
    other = cell.depth if along_x else cell.width
    lo = cell.x0 if along_x else cell.y0
    candidates = []
    k = math.ceil(min_w / g - 1e-9)
    while k * g <= length - min_w + 1e-9:
        a, b = k * g, length - k * g
        # both halves: wide enough, and not too elongated
        if max(a, other) / min(a, other) <= preset.max_aspect and max(b, other) / min(b, other) <= preset.max_aspect:
            candidates.append(lo + k * g)
        k += 1
    if not candidates:
        return None
    cut = float(candidates[int(rng.integers(len(candidates)))])
    if along_x:
        return Cell(cell.x0, cell.y0, cut, cell.y1), Cell(cut, cell.y0, cell.x1, cell.y1)
    return Cell(cell.x0, cell.y0, cell.x1, cut), Cell(cell.x0, cut, cell.x1, cell.y1)


def _edges(cells: list[Cell]) -> list[SharedEdge]:
    """Every wall centre-line piece with the rooms on either side (exterior: one room)."""
    out: list[SharedEdge] = []
    eps = 1e-6
    for axis in ("x", "y"):
        # sides of cells lying on lines of constant y (axis "x") or constant x (axis "y")
        sides: list[tuple[float, float, float, int]] = []
        for i, c in enumerate(cells):
            if axis == "x":
                sides += [(c.y0, c.x0, c.x1, i), (c.y1, c.x0, c.x1, i)]
            else:
                sides += [(c.x0, c.y0, c.y1, i), (c.x1, c.y0, c.y1, i)]
        lines = sorted({round(s[0], 6) for s in sides})
        for at in lines:
            on = [s for s in sides if abs(s[0] - at) < eps]
            cuts = sorted({v for s in on for v in (s[1], s[2])})
            for lo, hi in zip(cuts[:-1], cuts[1:], strict=False):
                mid = 0.5 * (lo + hi)
                rooms = tuple(sorted({s[3] for s in on if s[1] - eps < mid < s[2] + eps}))
                if rooms:
                    out.append(SharedEdge(axis, float(at), float(lo), float(hi), rooms))
    return _merge_collinear(out)


def _merge_collinear(edges: list[SharedEdge]) -> list[SharedEdge]:
    edges = sorted(edges, key=lambda e: (e.axis, e.at, e.rooms, e.lo))
    merged: list[SharedEdge] = []
    for e in edges:
        last = merged[-1] if merged else None
        if last and (last.axis, last.at, last.rooms) == (e.axis, e.at, e.rooms) and abs(last.hi - e.lo) < 1e-6:
            merged[-1] = SharedEdge(e.axis, e.at, last.lo, e.hi, e.rooms)
        else:
            merged.append(e)
    return merged


def _opening_box(edge: SharedEdge, center: float, width: float, z0: float, z1: float,
                 thickness: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    # the hole goes through the full wall thickness
    a, b = center - width / 2, center + width / 2
    t = thickness / 2
    if edge.axis == "x":
        return (a, edge.at - t, z0), (b, edge.at + t, z1)
    return (edge.at - t, a, z0), (edge.at + t, b, z1)


def _place_on_edge(edge: SharedEdge, width: float, thickness: float, rng: np.random.Generator) -> float | None:
    lo = edge.lo + thickness / 2 + OPENING_MARGIN + width / 2
    hi = edge.hi - thickness / 2 - OPENING_MARGIN - width / 2
    if hi < lo - 1e-9:
        return None
    return float(rng.uniform(lo, max(lo, hi)))


def _doors(plan: Floorplan, preset: Preset, rng: np.random.Generator) -> list[Opening] | None:
    """Doors on interior edges: a random spanning tree of the adjacency graph plus extras."""
    n = len(plan.cells)
    t = plan.wall_thickness
    min_len = t + 2 * OPENING_MARGIN + DOOR_WIDTH_RANGE[0]
    interior = [e for e in plan.edges if len(e.rooms) == 2 and e.length >= min_len + 1e-6]
    order = rng.permutation(len(interior))
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    chosen: list[SharedEdge] = []
    rest: list[SharedEdge] = []
    for k in order:
        e = interior[int(k)]
        a, b = find(e.rooms[0]), find(e.rooms[1])
        if a != b:
            parent[a] = b
            chosen.append(e)
        else:
            rest.append(e)
    # two interior edges may join the same pair of rooms; one door per pair is enough
    pairs = {e.rooms for e in chosen}
    for e in rest:
        if e.rooms not in pairs and rng.random() < preset.extra_door_prob:
            chosen.append(e)
            pairs.add(e.rooms)
    if len({find(i) for i in range(n)}) != 1:
        return None  # some room only touches the others along walls too short for a door
    doors = []
    for e in chosen:
        usable = e.length - t - 2 * OPENING_MARGIN
        width = float(rng.uniform(DOOR_WIDTH_RANGE[0], max(DOOR_WIDTH_RANGE[0], min(DOOR_WIDTH_RANGE[1], usable))))
        center = _place_on_edge(e, width, t, rng)
        assert center is not None  # guaranteed by min_len and the width bound
        height = float(min(rng.uniform(*DOOR_HEIGHT_RANGE), plan.ceiling_height - 0.25))
        lo, hi = _opening_box(e, center, width, 0.0, height, t)
        doors.append(Opening("door", lo, hi, e.rooms))
    return doors


def _windows(plan: Floorplan, preset: Preset, rng: np.random.Generator) -> list[Opening]:
    t = plan.wall_thickness
    windows = []
    for e in plan.edges:
        if len(e.rooms) != 1 or rng.random() >= preset.window_prob:
            continue
        usable = e.length - t - 2 * OPENING_MARGIN
        if usable < 0.6:
            continue
        width = float(rng.uniform(0.6, min(2.2, usable)))
        center = _place_on_edge(e, width, t, rng)
        if center is None:
            continue
        sill = float(rng.uniform(*WINDOW_SILL_RANGE))
        top = float(rng.uniform(max(sill + 0.6, 1.9), max(sill + 0.7, plan.ceiling_height - 0.25)))
        top = min(top, plan.ceiling_height - 0.2)
        lo, hi = _opening_box(e, center, width, sill, top, t)
        windows.append(Opening("window", lo, hi, e.rooms))
    return windows


def make_floorplan(preset: Preset, rng: np.random.Generator) -> Floorplan:
    """A floorplan with between preset.min_rooms and preset.max_rooms rooms (as many as fit).

    Layouts whose rooms cannot all be joined by doors are drawn again (same stream).
    """
    for _ in range(100):
        plan = _draw_floorplan(preset, rng)
        doors = _doors(plan, preset, rng)
        if doors is not None:
            plan.openings = doors + _windows(plan, preset, rng)
            return plan
    raise RuntimeError(f"preset {preset.name!r} yields no connected floorplan; check its room bounds")


def _draw_floorplan(preset: Preset, rng: np.random.Generator) -> Floorplan:
    n_rooms = int(rng.integers(preset.min_rooms, preset.max_rooms + 1))
    thickness = float(_snap(rng.uniform(*preset.wall_thickness_range), 0.05))
    height = float(np.round(rng.uniform(*preset.ceiling_height_range), 2))
    cells, outline = _outline(preset, n_rooms, rng)
    # recursive splits: always split the largest cell that can be split
    while len(cells) < n_rooms:
        order = sorted(range(len(cells)), key=lambda i: -cells[i].area)
        for i in order:
            halves = _try_split(cells[i], preset, thickness, rng)
            if halves is not None:
                cells[i:i + 1] = list(halves)
                break
        else:
            break
    plan = Floorplan(cells=cells, ceiling_height=height, wall_thickness=thickness, outline=outline)
    plan.edges = _edges(cells)
    return plan
