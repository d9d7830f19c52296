"""Furniture placement: pieces inside the room, apart, against walls, clear of doors and windows."""

import functools
import math
import time

import numpy as np
import pytest
from scipy.spatial import cKDTree

from gi_bench.generators.placement import CLEARANCE, HOST_KINDS, MAX_PER_ROOM, WINDOW_DEPTH, furnish_room
from gi_bench.scene import Box, Cylinder, Opening, Room

N_ROOMS = 40
TOL = 1e-9
LOOSE = 1.0 / (math.cos(math.pi / 12) * math.cos(math.pi / 6))  # faceted curved meshes vs their solids


def _openings(room: Room, rng) -> list[Opening]:
    """Doors and windows cut through 0.2 m walls around the room, plus one of another room."""
    t = 0.2
    out = []
    walls = [("y", room.y0, -1, room.x0, room.x1), ("x", room.x1, +1, room.y0, room.y1),
             ("y", room.y1, +1, room.x0, room.x1), ("x", room.x0, -1, room.y0, room.y1)]
    for axis, at, outward, lo, hi in walls:
        r = rng.random()
        if r < 0.35:
            kind, width, z0, z1 = "door", rng.uniform(0.8, 1.0), room.floor_z, room.floor_z + rng.uniform(2.0, 2.15)
        elif r < 0.75:
            kind, width = "window", rng.uniform(0.6, 1.8)
            z0 = room.floor_z + rng.uniform(0.7, 1.0)
            z1 = min(room.ceiling_z - 0.2, z0 + rng.uniform(0.8, 1.4))
        else:
            continue
        if hi - lo < width + 0.4:
            continue
        a = rng.uniform(lo + 0.2, hi - 0.2 - width)
        t0, t1 = sorted((at, at + outward * t))
        if axis == "y":
            out.append(Opening(kind, (a, t0, z0), (a + width, t1, z1), (room.index,)))
        else:
            out.append(Opening(kind, (t0, a, z0), (t1, a + width, z1), (room.index,)))
    # a door of two other rooms far away must not matter
    out.append(Opening("door", (room.x1 + 5, room.y0, 0.0), (room.x1 + 5.2, room.y0 + 0.9, 2.0), (7, 8)))
    return out


def _room(seed: int) -> tuple[Room, list[Opening]]:
    rng = np.random.default_rng(1000 + seed)
    w, d = rng.uniform(2.5, 6.5, 2)
    x0, y0 = rng.uniform(-5, 5, 2)
    floor = float(rng.choice([0.0, 3.1]))
    room = Room(seed % 3, x0, y0, x0 + w, y0 + d, floor, floor + rng.uniform(2.4, 3.2))
    return room, _openings(room, rng)


@functools.cache
def _furnished(seed: int, density: float = 0.0):
    room, openings = _room(seed)
    pieces = furnish_room(room, openings, np.random.default_rng(seed), furniture_per_m2=0.35, max_pieces=12,
                          lamp_prob=0.8, density=density)
    return room, openings, pieces


def _vertices(piece):
    return np.concatenate([np.concatenate(p.soup.vertices) for p in piece.parts])


def _inside_any(solids, pts):
    out = np.zeros(len(pts), bool)
    for s in solids:
        out |= s.contains(pts)
    return out


def _interior_samples(s, rng, n=24):
    """Points strictly inside a solid."""
    if isinstance(s, Box):
        local = rng.uniform(-1, 1, (n, 3)) * np.asarray(s.half) * 0.999
        c, sn = math.cos(s.yaw), math.sin(s.yaw)
        x = c * local[:, 0] - sn * local[:, 1]
        y = sn * local[:, 0] + c * local[:, 1]
        return np.stack([x, y, local[:, 2]], 1) + np.asarray(s.center)
    if isinstance(s, Cylinder):
        r = np.sqrt(rng.uniform(s.inner_radius**2, s.radius**2, n)) * 0.999
        r = np.maximum(r, s.inner_radius * 1.001)
        a = rng.uniform(0, 2 * np.pi, n)
        z = rng.uniform(-1, 1, n) * s.half_height * 0.999
        return np.stack([r * np.cos(a), r * np.sin(a), z], 1) + np.asarray(s.center)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d * (s.radius * 0.999 * rng.random((n, 1)) ** (1 / 3)) + np.asarray(s.center)


def _surface_samples(piece, rng, n=1500):
    tris = np.concatenate([np.concatenate(p.soup.vertices)[np.concatenate(p.soup.faces)] for p in piece.parts])
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    f = rng.choice(len(tris), size=n, p=area / area.sum())
    w = rng.dirichlet([1, 1, 1], size=n)
    return np.concatenate([np.einsum("pk,pkd->pd", w, tris[f]), tris.reshape(-1, 3)])


def _rect_gap(c1, h1, yaw1, c2, h2, yaw2):
    """Separating-axis gap of two oriented rectangles (< 0 when they overlap)."""
    def axes(yaw):
        return [np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])]
    a1, a2 = axes(yaw1), axes(yaw2)
    d = np.asarray(c2) - np.asarray(c1)
    best = -np.inf
    for ax in a1 + a2:
        r1 = h1[0] * abs(a1[0] @ ax) + h1[1] * abs(a1[1] @ ax)
        r2 = h2[0] * abs(a2[0] @ ax) + h2[1] * abs(a2[1] @ ax)
        best = max(best, abs(d @ ax) - r1 - r2)
    return best


def _solid_gap_to_rect(s, lo, hi):
    """2D distance from a solid's footprint to the axis-aligned rectangle [lo, hi] (< 0: overlap)."""
    centre, half = (np.asarray(lo) + np.asarray(hi)) / 2, (np.asarray(hi) - np.asarray(lo)) / 2
    if isinstance(s, Box):
        return _rect_gap(s.center[:2], s.half[:2], s.yaw, centre, half, 0.0)
    r = s.radius * LOOSE
    q = np.abs(np.asarray(s.center[:2]) - centre) - half
    outside = np.linalg.norm(np.maximum(q, 0.0))
    return (outside if outside > 0 else float(q.max())) - r


def _zones(room, openings, kind):
    """(lo, hi, sill) of door swings / window fronts on this room's side, from the openings' boxes."""
    out = []
    for o in openings:
        if o.kind != kind or room.index not in o.rooms:
            continue
        lo, hi = np.asarray(o.lo), np.asarray(o.hi)
        width = max(hi[0] - lo[0], hi[1] - lo[1])  # walls here are thinner than any opening
        depth = width if kind == "door" else WINDOW_DEPTH
        if abs(hi[1] - room.y0) < 1e-9:
            z = ((lo[0], room.y0), (hi[0], room.y0 + depth))
        elif abs(lo[1] - room.y1) < 1e-9:
            z = ((lo[0], room.y1 - depth), (hi[0], room.y1))
        elif abs(hi[0] - room.x0) < 1e-9:
            z = ((room.x0, lo[1]), (room.x0 + depth, hi[1]))
        else:
            assert abs(lo[0] - room.x1) < 1e-9
            z = ((room.x1 - depth, lo[1]), (room.x1, hi[1]))
        out.append((z[0], z[1], lo[2]))
    return out


def _rests_on(piece, pieces):
    """The piece a lamp stands on (or the rug under a piece), else None."""
    bottom = min(s.aabb()[0][2] for s in piece.solids)
    for other in pieces:
        if other is piece:
            continue
        if piece.kind == "table_lamp" and other.support is not None and abs(other.support.center[2] - bottom) < TOL:
            return other
        if other.kind == "rug" and abs(max(s.aabb()[1][2] for s in other.solids) - bottom) < TOL:
            return other
    return None


SEEDS = list(range(N_ROOMS))


def test_rooms_get_furniture():
    counts = [len(_furnished(s)[2]) for s in SEEDS]
    assert np.mean(counts) > 3 and max(counts) >= 7
    kinds = {p.kind for s in SEEDS for p in _furnished(s)[2]}
    for k in ("bed", "sofa", "table", "chair", "rug", "table_lamp", "pendant_lamp", "floor_lamp", "nightstand"):
        assert k in kinds, f"no {k} in {N_ROOMS} rooms"


@pytest.mark.parametrize("seed", SEEDS)
def test_pieces_stay_inside_the_room(seed):
    room, _, pieces = _furnished(seed)
    for p in pieces:
        v = _vertices(p)
        assert (v[:, 0] >= room.x0 - TOL).all() and (v[:, 0] <= room.x1 + TOL).all(), p.kind
        assert (v[:, 1] >= room.y0 - TOL).all() and (v[:, 1] <= room.y1 + TOL).all(), p.kind
        assert (v[:, 2] >= room.floor_z - TOL).all() and (v[:, 2] <= room.ceiling_z + TOL).all(), p.kind
        for s in p.solids:
            lo, hi = s.aabb()
            assert lo[2] >= room.floor_z - TOL and hi[2] <= room.ceiling_z + TOL
        for lt in p.lights:
            assert room.x0 < lt.position[0] < room.x1 and room.y0 < lt.position[1] < room.y1
            assert lt.room == room.index


@pytest.mark.parametrize("seed", SEEDS)
def test_pieces_do_not_interpenetrate(seed):
    room, _, pieces = _furnished(seed)
    rng = np.random.default_rng(seed)
    for i, p in enumerate(pieces):
        pts = np.concatenate([_interior_samples(s, rng) for s in p.solids])
        for j, q in enumerate(pieces):
            if i != j:
                assert not _inside_any(q.solids, pts).any(), f"{p.kind} inside {q.kind}"


@pytest.mark.parametrize("seed", SEEDS)
def test_pieces_keep_clear_of_each_other_and_the_walls(seed):
    room, _, pieces = _furnished(seed)
    rng = np.random.default_rng(seed)
    samples = [_surface_samples(p, rng) for p in pieces]
    trees = [cKDTree(s) for s in samples]
    for i, p in enumerate(pieces):
        for j in range(i + 1, len(pieces)):
            q = pieces[j]
            if _rests_on(p, pieces) is q or _rests_on(q, pieces) is p:
                continue  # a lamp on its host, a piece on the rug: they touch
            d, _ = trees[j].query(samples[i], k=1)
            assert d.min() >= CLEARANCE - 1e-6, f"{p.kind} and {q.kind} are {d.min():.4f} m apart"
        # a linear function over a triangle is extreme at a corner: vertices give exact wall distances
        v = _vertices(p)
        for dist in (v[:, 0] - room.x0, room.x1 - v[:, 0], v[:, 1] - room.y0, room.y1 - v[:, 1]):
            m = dist.min()
            assert m < TOL or m >= CLEARANCE - 1e-9, f"{p.kind} is {m:.4f} m from a wall"
            if m < TOL:
                assert p.against_wall, f"{p.kind} touches a wall"


@pytest.mark.parametrize("seed", SEEDS)
def test_wall_pieces_have_their_back_on_a_wall(seed):
    room, _, pieces = _furnished(seed)
    for p in pieces:
        if not p.against_wall:
            continue
        q = p.yaw / (math.pi / 2)
        assert abs(q - round(q)) < 1e-9, "wall pieces turn by multiples of 90°"
        back = np.round([math.sin(p.yaw), -math.cos(p.yaw)]).astype(int)  # R(yaw)·(0, −1)
        v = _vertices(p)
        if back[0] == 1:
            gap = room.x1 - v[:, 0].max()
        elif back[0] == -1:
            gap = v[:, 0].min() - room.x0
        elif back[1] == 1:
            gap = room.y1 - v[:, 1].max()
        else:
            gap = v[:, 1].min() - room.y0
        assert abs(gap) < TOL, f"{p.kind}'s back is {gap} m off the wall"


@pytest.mark.parametrize("seed", SEEDS)
def test_door_swings_and_window_fronts_stay_clear(seed):
    room, openings, pieces = _furnished(seed)
    for lo, hi, _ in _zones(room, openings, "door"):
        for p in pieces:
            for s in p.solids:
                assert _solid_gap_to_rect(s, lo, hi) >= -1e-9, f"{p.kind} in a door swing"
    for lo, hi, sill in _zones(room, openings, "window"):
        for p in pieces:
            top = max(s.aabb()[1][2] for s in p.solids)
            if top > sill:
                for s in p.solids:
                    assert _solid_gap_to_rect(s, lo, hi) >= -1e-9, f"tall {p.kind} in front of a window"


@pytest.mark.parametrize("seed", SEEDS)
def test_everything_stands_on_something(seed):
    """Floor, the rug's top, or a host's top: never floating, never sunk."""
    room, _, pieces = _furnished(seed)
    rugs = [p for p in pieces if p.kind == "rug"]
    assert len(rugs) <= 1
    for p in pieces:
        bottom = min(s.aabb()[0][2] for s in p.solids)
        if p.kind == "pendant_lamp":
            top = max(s.aabb()[1][2] for s in p.solids)
            assert abs(top - room.ceiling_z) < TOL, "a pendant hangs from the ceiling"
            assert p.lights and p.lights[0].position[2] < bottom
            continue
        if abs(bottom - room.floor_z) < TOL:
            continue
        host = _rests_on(p, pieces)
        assert host is not None, f"{p.kind} floats {bottom - room.floor_z:.4f} m above the floor"
        v = _vertices(p)
        base = v[np.abs(v[:, 2] - bottom) < 1e-7]
        if host.kind == "rug":
            rug = host.solids[0]
            assert rug.contains(np.c_[base[:, :2], np.full(len(base), rug.center[2])]).all(), (
                f"{p.kind} overhangs the rug's edge")
            # the whole piece is over the rug, so no part of it hangs over the bare floor
            assert rug.contains(np.c_[v[:, :2], np.full(len(v), rug.center[2])]).all()
        else:
            assert p.kind == "table_lamp" and host.kind in HOST_KINDS
            sup = host.support
            c, s = math.cos(-sup.yaw), math.sin(-sup.yaw)
            d = base[:, :2] - np.asarray(sup.center[:2])
            local = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], 1)
            assert (np.abs(local) <= np.asarray(sup.half) + 1e-9).all(), "lamp base off its host's top"


@pytest.mark.parametrize("seed", SEEDS[:20])
def test_lights_are_in_the_air(seed):
    room, _, pieces = _furnished(seed)
    solids = [s for p in pieces for s in p.solids]
    dirs = np.random.default_rng(0).normal(size=(200, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for p in pieces:
        for lt in p.lights:
            pts = lt.position + (lt.radius + 0.01) * dirs if lt.kind == "sphere" else lt.position[None]
            assert not _inside_any(solids, pts).any()


def test_caps_per_kind():
    for s in SEEDS:
        kinds = [p.kind for p in _furnished(s)[2]]
        for k in set(kinds):
            assert kinds.count(k) <= MAX_PER_ROOM.get(k, 99), k


def test_same_seed_same_room_and_density_does_not_move_pieces():
    for s in SEEDS[:6]:
        room, openings, pieces = _furnished(s)
        again = furnish_room(room, openings, np.random.default_rng(s), furniture_per_m2=0.35, max_pieces=12,
                             lamp_prob=0.8, density=0.0)
        assert [p.kind for p in again] == [p.kind for p in pieces]
        for a, b in zip(pieces, again, strict=True):
            np.testing.assert_array_equal(_vertices(a), _vertices(b))
        fine = furnish_room(room, openings, np.random.default_rng(s), furniture_per_m2=0.35, max_pieces=12,
                            lamp_prob=0.8, density=4.0)
        assert [(p.kind, p.position, p.yaw) for p in fine] == [(p.kind, p.position, p.yaw) for p in pieces]
        assert sum(p.num_triangles for p in fine) > sum(p.num_triangles for p in pieces)
    kinds = [[(p.kind, p.position) for p in _furnished(s)[2]] for s in SEEDS[:6]]
    assert len({str(k) for k in kinds}) == 6


def test_impossible_rooms_end_quickly():
    t0 = time.perf_counter()
    for w, d in ((0.3, 0.3), (0.6, 0.6), (1.0, 0.5), (0.8, 8.0)):
        room = Room(0, 0.0, 0.0, w, d, 0.0, 2.5)
        pieces = furnish_room(room, [], np.random.default_rng(1), furniture_per_m2=5.0, max_pieces=12,
                              lamp_prob=1.0, density=0.0)
        wanted = int(w * d * 5.0) + 1
        assert len(pieces) < wanted
        for p in pieces:
            v = _vertices(p)
            assert v[:, 0].min() >= -TOL and v[:, 0].max() <= w + TOL
    assert time.perf_counter() - t0 < 10.0
    room = Room(0, 0.0, 0.0, 5.0, 5.0, 0.0, 2.6)
    assert furnish_room(room, [], np.random.default_rng(0), furniture_per_m2=0.5, max_pieces=0, lamp_prob=1.0,
                        density=0.0) == []
