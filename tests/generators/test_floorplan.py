"""Floorplans: room sizes and shapes, tiling, grid snapping, connectivity, openings."""

import itertools
from collections import deque

import numpy as np
import pytest

from gi_bench.generators.floorplan import make_floorplan
from gi_bench.generators.presets import PRESETS, get_preset

SEEDS = range(60)


def _plans(name):
    p = get_preset(name)
    return p, [make_floorplan(p, np.random.default_rng(s)) for s in SEEDS]


@pytest.mark.parametrize("name", list(PRESETS))
def test_rooms_respect_count_width_and_aspect(name):
    p, plans = _plans(name)
    for plan in plans:
        assert p.min_rooms <= len(plan.cells) <= p.max_rooms
        for r in plan.rooms():
            w, d = r.x1 - r.x0, r.y1 - r.y0
            assert min(w, d) >= p.min_room_width - 1e-9
        for c in plan.cells:
            assert max(c.width, c.depth) / min(c.width, c.depth) <= p.max_aspect + 1e-9
            for v in (c.x0, c.y0, c.x1, c.y1):
                assert abs(v / p.grid - round(v / p.grid)) < 1e-9, "cell not snapped to the grid"
        assert p.ceiling_height_range[0] <= plan.ceiling_height <= p.ceiling_height_range[1]
        assert p.wall_thickness_range[0] - 0.05 <= plan.wall_thickness <= p.wall_thickness_range[1] + 0.05


@pytest.mark.parametrize("name", ["small", "mega"])
def test_cells_do_not_overlap_and_outlines_vary(name):
    _, plans = _plans(name)
    for plan in plans:
        for a, b in itertools.combinations(plan.cells, 2):
            ox = min(a.x1, b.x1) - max(a.x0, b.x0)
            oy = min(a.y1, b.y1) - max(a.y0, b.y0)
            assert ox <= 1e-9 or oy <= 1e-9, "two rooms overlap"
    outlines = {plan.outline for plan in plans}
    assert outlines == {"rect", "L"}
    heights = {plan.ceiling_height for plan in plans}
    assert len(heights) > 10, "ceiling heights should vary per scene"


def _reachable(plan):
    adj = {i: set() for i in range(len(plan.cells))}
    for o in plan.openings:
        if o.kind == "door":
            a, b = o.rooms
            adj[a].add(b)
            adj[b].add(a)
    seen, todo = {0}, deque([0])
    while todo:
        for j in adj[todo.popleft()] - seen:
            seen.add(j)
            todo.append(j)
    return seen


@pytest.mark.parametrize("name", ["small", "mega"])
def test_every_room_reachable_through_doors(name):
    _, plans = _plans(name)
    extra = 0
    for plan in plans:
        assert _reachable(plan) == set(range(len(plan.cells)))
        doors = [o for o in plan.openings if o.kind == "door"]
        assert len(doors) >= len(plan.cells) - 1
        extra += len(doors) - (len(plan.cells) - 1)
    assert extra > 0, "extra connections beyond the spanning tree never happen"


@pytest.mark.parametrize("name", ["small", "mega"])
def test_openings_lie_on_the_right_walls(name):
    _, plans = _plans(name)
    for plan in plans:
        for o in plan.openings:
            lo, hi = np.asarray(o.lo), np.asarray(o.hi)
            thin = int(np.argmin(hi[:2] - lo[:2]))
            assert hi[thin] - lo[thin] == pytest.approx(plan.wall_thickness)
            centre_line = 0.5 * (lo[thin] + hi[thin])
            along = 1 - thin
            edges = [e for e in plan.edges if e.rooms == tuple(sorted(o.rooms))
                     and abs(e.at - centre_line) < 1e-6 and (e.axis == "x") == (thin == 1)]
            assert edges, f"{o.kind} is not on a wall of its rooms"
            e = edges[0]
            assert e.lo + plan.wall_thickness / 2 <= lo[along] and hi[along] <= e.hi - plan.wall_thickness / 2
            assert hi[2] < plan.ceiling_height
            if o.kind == "window":
                assert len(o.rooms) == 1 and lo[2] > 0.5
            else:
                assert len(o.rooms) == 2 and lo[2] == 0.0 and hi[2] >= 1.9


def test_floorplan_is_deterministic():
    p = get_preset("mega")
    a = make_floorplan(p, np.random.default_rng(7))
    b = make_floorplan(p, np.random.default_rng(7))
    c = make_floorplan(p, np.random.default_rng(8))
    assert a.cells == b.cells and a.openings == b.openings
    assert a.cells != c.cells
