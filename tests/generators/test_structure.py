"""Walls, floors and ceilings: closed solids, open rooms and doorways, exposure masks."""

import numpy as np
import pytest

from gi_bench.generators.floorplan import make_floorplan
from gi_bench.generators.presets import get_preset
from gi_bench.generators.structure import build_shell, facing_room


def _shell(seed, name="mega", density=0.0):
    plan = make_floorplan(get_preset(name), np.random.default_rng(seed))
    shell = build_shell(plan, density, [density] * len(plan.cells), density)
    return plan, shell


def _inside_any(solids, pts):
    out = np.zeros(len(pts), bool)
    for s in solids:
        out |= s.contains(pts)
    return out


def _surface_points(mesh, rng, per_face=4):
    f = np.repeat(np.arange(mesh.num_faces), per_face)
    w = rng.dirichlet([1, 1, 1], size=len(f))
    tri = mesh.vertices[mesh.faces[f]].astype(np.float64)
    return f, np.einsum("pk,pkd->pd", w, tri)


@pytest.mark.parametrize("seed", range(5))
def test_rooms_and_doorways_are_open_and_walls_are_closed(seed):
    plan, shell = _shell(seed)
    rng = np.random.default_rng(seed)
    for r in plan.rooms():
        pts = rng.uniform([r.x0 + 1e-3, r.y0 + 1e-3, 1e-3], [r.x1 - 1e-3, r.y1 - 1e-3, r.ceiling_z - 1e-3], (2000, 3))
        assert not _inside_any(shell.solids, pts).any(), "a solid intrudes into a room"
    for o in plan.openings:
        lo, hi = np.asarray(o.lo), np.asarray(o.hi)
        pts = rng.uniform(lo + 1e-3, hi - 1e-3, (500, 3))
        assert not _inside_any(shell.solids, pts).any(), f"{o.kind} hole is blocked"
    # every wall triangle lies on the boundary of the wall solids: just behind it is solid
    walls = shell.walls.to_mesh("walls", "m", "wall")
    f, p = _surface_points(walls, rng)
    n = walls.face_normals()[f]
    assert _inside_any(shell.solids, p - 1e-3 * n).all()


@pytest.mark.parametrize("seed", range(5))
def test_exposed_faces_face_rooms_and_outside_faces_do_not(seed):
    plan, shell = _shell(seed, density=2.0)
    rooms = plan.rooms()
    walls = shell.walls.to_mesh("walls", "m", "wall")
    owner = facing_room(walls.vertices, walls.faces, rooms, plan.openings)
    cen = walls.vertices[walls.faces].mean(axis=1) + 0.01 * walls.face_normals()
    x0 = min(c.x0 for c in plan.cells) - plan.wall_thickness / 2
    x1 = max(c.x1 for c in plan.cells) + plan.wall_thickness / 2
    outer = (np.abs(cen[:, 0] - x0) < 0.02) | (np.abs(cen[:, 0] - x1) < 0.02)
    assert outer.any()
    assert (owner[outer] < 0).all(), "the building's outside faces must not be exposed"
    top = cen[:, 2] > plan.ceiling_height
    assert (owner[top] < 0).all()
    # faces looking into a room are assigned to that room
    for r in rooms:
        into = (owner == r.index)
        assert into.any()
    assert (owner >= 0).mean() > 0.2


def test_tessellation_grows_with_detail():
    _, coarse = _shell(3, density=0.0)
    _, fine = _shell(3, density=10.0)
    assert fine.walls.num_faces > 20 * coarse.walls.num_faces
