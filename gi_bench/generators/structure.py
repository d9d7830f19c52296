"""Walls, floors and ceilings of a floorplan as closed solids of real thickness.

Walls: every wall centre line is one run of boxes (t thick, floor to ceiling) that reaches
half a thickness past its ends, so corners and T-junctions are closed; doors and windows cut
the run into side pieces, lintels and sills. Floors and ceilings: one slab per room cell.

Which faces face the air ("exposed") is decided geometrically: a triangle is exposed when a
point just in front of it lies in a room's interior or in an opening's hole. The outside of
the building, wall tops and slab undersides are therefore never sampled (no light path from
a room reaches them when the exterior is dark).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from gi_bench.generators.floorplan import Floorplan
from gi_bench.generators.geometry import TriSoup, add_box
from gi_bench.scene import Box, Opening, Room

SLAB_THICKNESS = 0.12
# barycentric probes used to decide whether a triangle faces the air
_PROBES = np.array([[1 / 3, 1 / 3, 1 / 3], [0.7, 0.15, 0.15], [0.15, 0.7, 0.15], [0.15, 0.15, 0.7]])


@dataclass
class Shell:
    """The building shell: wall, floor and ceiling geometry with their solids."""

    walls: TriSoup = field(default_factory=TriSoup)
    floors: list[TriSoup] = field(default_factory=list)  # one per room
    ceilings: list[TriSoup] = field(default_factory=list)
    solids: list[Box] = field(default_factory=list)


def _air_boxes(rooms: list[Room], openings: list[Opening]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lo = [(r.x0, r.y0, r.floor_z) for r in rooms] + [o.lo for o in openings]
    hi = [(r.x1, r.y1, r.ceiling_z) for r in rooms] + [o.hi for o in openings]
    owner = [r.index for r in rooms] + [o.rooms[0] for o in openings]
    return np.asarray(lo, np.float64), np.asarray(hi, np.float64), np.asarray(owner, np.int64)


def facing_room(soup_vertices: np.ndarray, faces: np.ndarray, rooms: list[Room],
                openings: list[Opening], offset: float = 0.01) -> np.ndarray:
    """[F] int: the room (or opening's first room) each triangle faces, −1 for none.

    A triangle faces a region when any of a few probe points, moved `offset` along the
    face normal, lies inside the region's box.
    """
    v = soup_vertices.astype(np.float64)
    tri = v[faces]  # [F, 3, 3]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    lo, hi, owner = _air_boxes(rooms, openings)
    result = np.full(len(faces), -1, np.int64)
    for probe in _PROBES:
        p = np.einsum("k,fkd->fd", probe, tri) + offset * n
        undecided = result < 0
        if not undecided.any():
            break
        inside = np.all((p[undecided, None, :] > lo[None]) & (p[undecided, None, :] < hi[None]), axis=2)
        hit = inside.any(axis=1)
        idx = np.flatnonzero(undecided)[hit]
        result[idx] = owner[inside[hit].argmax(axis=1)]
    return result


def _wall_runs(plan: Floorplan) -> list[tuple[str, float, float, float]]:
    """Maximal collinear runs (axis, at, lo, hi) of wall centre line."""
    runs: list[tuple[str, float, float, float]] = []
    keyed = sorted(plan.edges, key=lambda e: (e.axis, e.at, e.lo))
    for e in keyed:
        if runs and runs[-1][0] == e.axis and abs(runs[-1][1] - e.at) < 1e-6 and abs(runs[-1][3] - e.lo) < 1e-6:
            runs[-1] = (e.axis, e.at, runs[-1][2], e.hi)
        else:
            runs.append((e.axis, e.at, e.lo, e.hi))
    return runs


def _box_along(soup: TriSoup, axis: str, at: float, a: float, b: float, z0: float, z1: float,
               t: float, density: float) -> Box:
    if axis == "x":
        return add_box(soup, ((a + b) / 2, at, (z0 + z1) / 2), (b - a, t, z1 - z0), density=density)
    return add_box(soup, (at, (a + b) / 2, (z0 + z1) / 2), (t, b - a, z1 - z0), density=density)


def build_shell(plan: Floorplan, wall_density: float, floor_density: list[float],
                ceiling_density: float) -> Shell:
    """Geometry and solids of walls, floor slabs and ceiling slabs.

    Exposure masks are not set here (see `facing_room`); the caller decides them once the
    rooms and openings are known.
    """
    shell = Shell()
    t = plan.wall_thickness
    height = plan.ceiling_height
    for axis, at, lo, hi in _wall_runs(plan):
        start, end = lo - t / 2, hi + t / 2
        holes = []
        for o in plan.openings:
            across = 1 if axis == "x" else 0
            along = 0 if axis == "x" else 1
            centre = 0.5 * (o.lo[across] + o.hi[across])
            if abs(centre - at) < 1e-6 and o.lo[along] >= start - 1e-6 and o.hi[along] <= end + 1e-6:
                holes.append((o.lo[along], o.hi[along], o.lo[2], o.hi[2]))
        holes.sort()
        cursor = start
        for a, b, z0, z1 in holes:
            if a > cursor + 1e-6:
                shell.solids.append(_box_along(shell.walls, axis, at, cursor, a, 0.0, height, t, wall_density))
            if z0 > 1e-6:  # sill under a window
                shell.solids.append(_box_along(shell.walls, axis, at, a, b, 0.0, z0, t, wall_density))
            if z1 < height - 1e-6:  # lintel
                shell.solids.append(_box_along(shell.walls, axis, at, a, b, z1, height, t, wall_density))
            cursor = b
        if end > cursor + 1e-6:
            shell.solids.append(_box_along(shell.walls, axis, at, cursor, end, 0.0, height, t, wall_density))
    for i, c in enumerate(plan.cells):
        floor = TriSoup()
        size = (c.width, c.depth, SLAB_THICKNESS)
        centre = ((c.x0 + c.x1) / 2, (c.y0 + c.y1) / 2)
        shell.solids.append(add_box(floor, (*centre, -SLAB_THICKNESS / 2), size, density=floor_density[i]))
        shell.floors.append(floor)
        ceiling = TriSoup()
        shell.solids.append(add_box(ceiling, (*centre, height + SLAB_THICKNESS / 2), size, density=ceiling_density))
        shell.ceilings.append(ceiling)
    return shell
