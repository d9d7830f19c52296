"""The furniture library: every kind builds clean, closed, gap-free geometry with the right lights."""

import math

import numpy as np
import pytest

from gi_bench.generators.furniture import (
    BULB_MARGIN,
    LAMP_KINDS,
    MATERIAL_CLASSES,
    PIECE_KINDS,
    Piece,
    build_piece,
    transform_piece,
)
from gi_bench.scene import Ball, Box, Cylinder

SEEDS = range(4)
GAP = 0.05  # the contract: facing surfaces touch or are at least 5 cm apart
CEILING = 2.7
# faceting: a primitive's solid is inscribed in its polygon (≥ 12 segments, ≥ 6 stacks), so a
# surface point may lie up to this factor outside it
CYL_LOOSE = 1.0 / math.cos(math.pi / 12)
# mesh radius / solid radius of a coarse sphere (12 segments, 6 stacks), as in geometry.add_sphere
BALL_LOOSE = 1.0 / (math.cos(0.5 * math.hypot(math.pi / 6, 2 * math.pi / 12)) * 0.99)


def _build(kind, seed, density=0.0, ceiling=CEILING):
    return build_piece(kind, np.random.default_rng(seed), density, ceiling)


def _arrays(piece: Piece):
    """Per face: corners [F,3,3], face normal, owning solid (index into piece.solids), exposed."""
    tris, owners, exposed, vnorm = [], [], [], []
    base = 0
    for part in piece.parts:
        v = np.concatenate(part.soup.vertices)
        n = np.concatenate(part.soup.normals)
        f = np.concatenate(part.soup.faces)
        tris.append(v[f])
        vnorm.append(n[f])
        owners.append(part.face_solid + base)
        exposed.append(np.concatenate(part.soup.exposed))
        base += len(part.solids)
    tri = np.concatenate(tris)
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(fn, axis=1)
    fn = fn / np.maximum(2 * area[:, None], 1e-30)
    return tri, fn, area, np.concatenate(owners), np.concatenate(exposed), np.concatenate(vnorm)


def _sample_surface(tri, area, rng, n):
    f = rng.choice(len(tri), size=n, p=area / area.sum())
    w = rng.dirichlet([1.0, 1.0, 1.0], size=n)
    return f, np.einsum("pk,pkd->pd", w, tri[f])


def _inside_any(solids, pts):
    out = np.zeros(len(pts), bool)
    for s in solids:
        out |= s.contains(pts)
    return out


def _loose_contains(s, pts):
    """Inside the solid grown by its faceting tolerance."""
    if isinstance(s, Box):
        return s.contains(pts)
    d = pts - np.asarray(s.center)
    if isinstance(s, Ball):
        return np.einsum("pi,pi->p", d, d) < (s.radius * BALL_LOOSE) ** 2
    r2 = d[:, 0] ** 2 + d[:, 1] ** 2
    ok = (r2 < (s.radius * CYL_LOOSE) ** 2) & (np.abs(d[:, 2]) < s.half_height + 1e-9)
    if s.inner_radius > 0:
        ok &= r2 > (s.inner_radius * math.cos(math.pi / 12)) ** 2
    return ok


def _blocked(piece: Piece, pts):
    """Inside a solid of the piece, or in the floor / the wall behind a wall piece / the ceiling."""
    out = _inside_any(piece.solids, pts) | (pts[:, 2] < 0)
    if piece.against_wall:
        out |= pts[:, 1] < -piece.half_extent[1]
    if piece.kind == "pendant_lamp":
        out |= pts[:, 2] > piece.height
    return out


def _entry_normal(s, q):
    """Outward normal of solid `s` at points `q` just inside it (nearest boundary)."""
    c = np.asarray(s.center)
    if isinstance(s, Ball):
        d = q - c
        return d / np.linalg.norm(d, axis=1, keepdims=True)
    if isinstance(s, Box):
        cs, sn = math.cos(s.yaw), math.sin(s.yaw)
        d = q - c
        local = np.stack([cs * d[:, 0] + sn * d[:, 1], -sn * d[:, 0] + cs * d[:, 1], d[:, 2]], 1)
        slack = np.asarray(s.half) - np.abs(local)
        k = np.argmin(slack, axis=1)
        n_local = np.zeros_like(local)
        n_local[np.arange(len(q)), k] = np.sign(local[np.arange(len(q)), k])
        return np.stack([cs * n_local[:, 0] - sn * n_local[:, 1], sn * n_local[:, 0] + cs * n_local[:, 1],
                         n_local[:, 2]], 1)
    d = q - c
    rho = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    radial = np.stack([d[:, 0] / rho, d[:, 1] / rho, np.zeros(len(q))], 1)
    options = [s.radius - rho, s.half_height - np.abs(d[:, 2])]
    normals = [radial, np.stack([np.zeros(len(q)), np.zeros(len(q)), np.sign(d[:, 2])], 1)]
    if s.inner_radius > 0:
        options.append(rho - s.inner_radius)
        normals.append(-radial)
    k = np.argmin(np.stack(options, 1), axis=1)
    return np.stack(normals, 1)[np.arange(len(q)), k]


def _thin_gap_hits(piece: Piece, rng, n=1500):
    """Exposed air points whose normal ray meets a facing surface within (2 mm, GAP)."""
    tri, fn, area, _, exposed, _ = _arrays(piece)
    keep = exposed & (area > 0)
    f, p = _sample_surface(tri[keep], area[keep], rng, n)
    nrm = fn[keep][f]
    air = ~_blocked(piece, p + 1e-3 * nrm)
    p, nrm = p[air], nrm[air]
    steps = np.arange(0.002, GAP - 0.002, 0.0025)
    q = p[:, None, :] + steps[None, :, None] * nrm[:, None, :]  # [P,S,3]
    flat = q.reshape(-1, 3)
    planes = [(flat[:, 2] < 0, np.array([0.0, 0.0, 1.0]))]
    if piece.against_wall:
        planes.append((flat[:, 1] < -piece.half_extent[1], np.array([0.0, 1.0, 0.0])))
    if piece.kind == "pendant_lamp":
        planes.append((flat[:, 2] > piece.height, np.array([0.0, 0.0, -1.0])))
    first = np.full(len(p), len(steps))
    facing = np.zeros(len(p), bool)
    culprit = np.full(len(p), -1)
    blockers = [(s.contains(flat), s) for s in piece.solids] + planes
    for j, (inside, what) in enumerate(blockers):
        inside = inside.reshape(len(p), len(steps))
        hit = inside.any(axis=1)
        idx = np.where(hit, inside.argmax(axis=1), len(steps))
        better = idx < first
        if not better.any():
            continue
        rows = np.nonzero(better)[0]
        pts = q[rows, idx[rows]]
        m = _entry_normal(what, pts) if not isinstance(what, np.ndarray) else np.broadcast_to(what, pts.shape)
        first[rows] = idx[rows]
        facing[rows] = np.einsum("pi,pi->p", m, nrm[rows]) < -0.5
        culprit[rows] = j
    return p[facing], len(p), nrm[facing], culprit[facing]


@pytest.mark.parametrize("kind", PIECE_KINDS)
def test_every_kind_builds_clean_triangles(kind):
    for seed in SEEDS:
        piece = _build(kind, seed)
        assert piece.kind == kind and piece.parts and piece.solids
        names = [p.name for p in piece.parts]
        assert len(set(names)) == len(names)
        tri, fn, area, owner, _, vnorm = _arrays(piece)
        assert np.isfinite(tri).all() and np.isfinite(vnorm).all()
        assert (area > 1e-12).all(), "degenerate triangle"
        dots = np.einsum("fd,fkd->fk", fn, vnorm)
        assert dots.min() > 0.5, f"{kind}: vertex normals disagree with the winding"
        assert len(piece.solids) == sum(len(p.solids) for p in piece.parts)
        assert owner.max() < len(piece.solids)
        for part in piece.parts:
            assert part.material_class in MATERIAL_CLASSES
            assert len(part.face_solid) == part.soup.num_faces
        v = tri.reshape(-1, 3)
        hx, hy = piece.half_extent
        assert np.abs(v[:, 0]).max() <= hx + 1e-9 and np.abs(v[:, 1]).max() <= hy + 1e-9
        assert hx - np.abs(v[:, 0]).max() < 0.02 and hy - np.abs(v[:, 1]).max() < 0.02, "footprint not tight"
        assert v[:, 2].min() >= piece.bottom - 1e-9 and v[:, 2].max() <= piece.height + 1e-9
        if kind != "pendant_lamp":
            assert abs(v[:, 2].min()) < 1e-9, "must rest on z = 0"
        if piece.against_wall:
            assert np.abs(v[:, 1] + hy).min() < 1e-9, "a wall piece must reach its back plane"


@pytest.mark.parametrize("kind", PIECE_KINDS)
def test_surfaces_lie_on_the_boundary_of_their_solids(kind):
    rng = np.random.default_rng(7)
    for seed in SEEDS:
        piece = _build(kind, seed, density=2.0)
        tri, fn, area, owner, _, _ = _arrays(piece)
        f, p = _sample_surface(tri, area, rng, 3000)
        n = fn[f]
        behind = p - 1e-3 * n
        inside = np.zeros(len(p), bool)
        for s in piece.solids:
            inside |= _loose_contains(s, behind)
        assert inside.all(), f"{kind}: {np.sum(~inside)} surface points are not on a solid"
        front = p + 1e-3 * n
        for k, s in enumerate(piece.solids):
            sel = owner[f] == k
            if sel.any():
                assert not s.contains(front[sel]).any(), f"{kind}: a face points into its own solid"


@pytest.mark.parametrize("kind", PIECE_KINDS)
def test_no_thin_gaps_between_facing_surfaces(kind):
    rng = np.random.default_rng(11)
    for seed in range(8):
        piece = _build(kind, seed)
        bad, total, _, _ = _thin_gap_hits(piece, rng)
        assert total > 100
        assert len(bad) == 0, f"{kind} seed {seed}: thin gaps at {bad[:5]}"


@pytest.mark.parametrize("kind", PIECE_KINDS)
def test_no_coplanar_overlapping_faces(kind):
    """Two boxes of a piece never share a face plane where they overlap (unless it is hidden)."""
    for seed in SEEDS:
        piece = _build(kind, seed)
        boxes = [s for s in piece.solids if isinstance(s, Box) and s.yaw == 0.0]
        for i, a in enumerate(boxes):
            for b in boxes[i + 1:]:
                for axis in range(3):
                    for sign in (-1.0, 1.0):
                        pa = a.center[axis] + sign * a.half[axis]
                        pb = b.center[axis] + sign * b.half[axis]
                        if abs(pa - pb) > 1e-7:
                            continue
                        others = [k for k in range(3) if k != axis]
                        lo = [max(a.center[k] - a.half[k], b.center[k] - b.half[k]) for k in others]
                        hi = [min(a.center[k] + a.half[k], b.center[k] + b.half[k]) for k in others]
                        if min(h - lo_ for lo_, h in zip(lo, hi, strict=True)) <= 1e-6:
                            continue
                        # the shared patch is fine when it faces no air (floor, wall, another part)
                        grid = np.stack(np.meshgrid(*[np.linspace(lo_ + 1e-4, h - 1e-4, 4)
                                                      for lo_, h in zip(lo, hi, strict=True)]), -1).reshape(-1, 2)
                        pts = np.zeros((len(grid), 3))
                        pts[:, others[0]], pts[:, others[1]] = grid[:, 0], grid[:, 1]
                        pts[:, axis] = pa + sign * 1e-3
                        assert _blocked(piece, pts).all(), (
                            f"{kind} seed {seed}: coplanar faces at axis {axis} = {pa:.4f}")


@pytest.mark.parametrize("kind", PIECE_KINDS)
def test_unexposed_faces_are_hidden(kind):
    rng = np.random.default_rng(3)
    piece = _build(kind, 1, density=3.0)
    tri, fn, area, _, exposed, _ = _arrays(piece)
    hidden = ~exposed
    assert hidden.any(), "resting faces must be marked"
    f, p = _sample_surface(tri[hidden], area[hidden], rng, 2000)
    n = fn[hidden][f]
    ok = _blocked(piece, p + 1e-3 * n)
    if kind == "pendant_lamp":  # the shade's underside sits on top of its disk light
        light_z = piece.lights[0].position[2]
        ok |= (n[:, 2] < -0.99) & (p[:, 2] - light_z < 0.02)
    assert ok.all()


@pytest.mark.parametrize("kind", PIECE_KINDS)
def test_density_only_adds_triangles(kind):
    counts, extents = [], []
    for density in (0.0, 1.0, 4.0, 12.0, 30.0):
        piece = _build(kind, 5, density)
        counts.append(piece.num_triangles)
        extents.append((piece.half_extent, piece.height, len(piece.solids)))
    assert all(b >= a for a, b in zip(counts, counts[1:], strict=False)), counts
    assert counts[-1] > 3 * counts[0]
    assert all(e == extents[0] for e in extents), "density must not change the dimensions"


@pytest.mark.parametrize("kind", ["floor_lamp", "table_lamp"])
def test_bulbs_float_inside_the_shade_hollow(kind):
    dirs = np.random.default_rng(0).normal(size=(600, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for seed in range(12):
        piece = _build(kind, seed, density=float(seed % 3) * 10)
        assert len(piece.lights) == 1
        bulb = piece.lights[0]
        assert bulb.kind == "sphere" and bulb.color == (1.0, 1.0, 1.0) and bulb.intensity == 1.0
        c, r = bulb.position, bulb.radius
        shell = c + (r + BULB_MARGIN) * dirs  # BULB_MARGIN ≥ 1 cm
        assert not _inside_any(piece.solids, np.vstack([c[None], shell, c + 0.5 * r * dirs])).any()
        shade = [s for s in piece.solids if isinstance(s, Cylinder) and s.inner_radius > 0]
        assert len(shade) == 1
        s = shade[0]
        assert math.hypot(*(c[:2] - np.asarray(s.center[:2]))) + r + 0.01 <= s.inner_radius * math.cos(math.pi / 12)
        assert s.center[2] - s.half_height < c[2] - r - 0.01 and c[2] + r + 0.01 < s.center[2] + s.half_height
    assert BULB_MARGIN >= 0.01


def test_pendant_hangs_from_the_ceiling_with_a_downward_disk():
    for seed in range(12):
        ceiling = 2.4 + 0.1 * seed
        piece = _build("pendant_lamp", seed, ceiling=ceiling)
        top = max(s.aabb()[1][2] for s in piece.solids)
        assert top == pytest.approx(ceiling, abs=1e-12) and piece.height == pytest.approx(ceiling)
        assert len(piece.lights) == 1
        disk = piece.lights[0]
        assert disk.kind == "disk"
        np.testing.assert_allclose(disk.direction, [0.0, 0.0, -1.0], atol=1e-12)
        shade = next(s for p in piece.parts if p.name == "shade" for s in p.solids)
        shade_bottom = shade.aabb()[0][2]
        assert 0.0 < shade_bottom - disk.position[2] <= 0.02
        assert shade_bottom > 1.85
        ang = np.linspace(0, 2 * np.pi, 64)
        for rr in (0.0, 0.5 * disk.radius, disk.radius):
            pts = disk.position + np.stack([rr * np.cos(ang), rr * np.sin(ang), np.zeros_like(ang)], 1)
            assert not _inside_any(piece.solids, pts).any()
            lo, hi = shade.aabb()
            assert (pts[:, :2] > lo[:2]).all() and (pts[:, :2] < hi[:2]).all(), "disk wider than its shade"
        assert piece.bottom <= disk.position[2] + 1e-12


def test_only_lamps_have_lights():
    for kind in PIECE_KINDS:
        piece = _build(kind, 0)
        assert bool(piece.lights) == (kind in LAMP_KINDS)


def test_unknown_kind_has_a_hint():
    with pytest.raises(ValueError, match="did you mean 'table'"):
        _build("tabel", 0)
    with pytest.raises(ValueError, match="unknown furniture kind"):
        _build("spaceship", 0)


def test_same_seed_same_piece():
    for kind in PIECE_KINDS:
        a, b = _build(kind, 9, 2.0), _build(kind, 9, 2.0)
        ta, tb = _arrays(a)[0], _arrays(b)[0]
        np.testing.assert_array_equal(ta, tb)
        other = _arrays(_build(kind, 10, 2.0))[0]
        assert other.shape != ta.shape or not np.array_equal(other, ta), "the seed must matter"


def test_transform_moves_everything_rigidly():
    piece = _build("tv_stand", 2, 1.0)
    lamp = _build("table_lamp", 2)
    for yaw in (0.0, math.pi / 2, math.pi, -math.pi / 2, 0.7):
        moved = transform_piece(piece, 1.5, -2.0, 0.25, yaw)
        cs, sn = math.cos(yaw), math.sin(yaw)
        rot = np.array([[cs, -sn, 0], [sn, cs, 0], [0, 0, 1.0]])
        t = np.array([1.5, -2.0, 0.25])
        for a, b in zip(piece.parts, moved.parts, strict=True):
            np.testing.assert_allclose(np.concatenate(b.soup.vertices), np.concatenate(a.soup.vertices) @ rot.T + t,
                                       atol=1e-12)
            np.testing.assert_allclose(np.concatenate(b.soup.normals), np.concatenate(a.soup.normals) @ rot.T,
                                       atol=1e-12)
            assert b.soup.num_faces == a.soup.num_faces
        pts = np.random.default_rng(1).uniform([-1, -1, 0], [1, 1, 1.5], (4000, 3))
        for s0, s1 in zip(piece.solids, moved.solids, strict=True):
            np.testing.assert_array_equal(s0.contains(pts), s1.contains(pts @ rot.T + t))
            if isinstance(s0, Box):
                assert s1.yaw == pytest.approx(s0.yaw + yaw)
        assert moved.position == pytest.approx((1.5, -2.0, 0.25)) and moved.yaw == pytest.approx(yaw)
        ml = transform_piece(lamp, 1.0, 1.0, 0.7, yaw)
        np.testing.assert_allclose(ml.lights[0].position, rot @ lamp.lights[0].position + [1.0, 1.0, 0.7])
    # wall-aligned turns are exact, so backs stay flush
    moved = transform_piece(piece, 3.0, 0.0, 0.0, math.pi / 2)
    back = max(s.aabb()[1][0] for s in moved.solids)
    assert back == pytest.approx(3.0 + piece.half_extent[1], abs=1e-12)
    assert piece.parts[0].soup.vertices[0] is not moved.parts[0].soup.vertices[0]


def test_triangle_counts_are_modest():
    """The minimal level keeps pieces cheap; detail 30 gives the mega preset its triangles."""
    for kind in PIECE_KINDS:
        low, high = _build(kind, 0, 0.0), _build(kind, 0, 30.0)
        assert low.num_triangles < 3000, kind
        assert high.num_triangles > low.num_triangles


@pytest.mark.parametrize("kind", PIECE_KINDS)
def test_few_points_sit_in_another_parts_faceting_band(kind):
    """A curved solid is inscribed in its mesh; surface of other parts must rarely fall in between."""
    rng = np.random.default_rng(5)
    for seed in SEEDS:
        piece = _build(kind, seed)
        tri, fn, area, owner, exposed, _ = _arrays(piece)
        f, p = _sample_surface(tri[exposed], area[exposed], rng, 4000)
        q = p + 1e-3 * fn[exposed][f]
        own = owner[exposed][f]
        air = ~_blocked(piece, q)
        doubt = np.zeros(len(p), bool)
        for k, s in enumerate(piece.solids):
            if not isinstance(s, Box):
                doubt |= (own != k) & _loose_contains(s, q)
        assert (air & doubt).mean() < 0.01, f"{kind} seed {seed}: {(air & doubt).mean():.3f}"


def test_foliage_heads_keep_apart():
    """Heads neither overlap (a coarse sphere's solid is well inside its mesh) nor nearly touch."""
    for seed in range(60):
        piece = _build("plant", seed)
        balls = [s for s in piece.solids if isinstance(s, Ball)]
        assert balls
        for i, a in enumerate(balls):
            ra = a.radius * BALL_LOOSE  # the mesh's full radius at density 0
            assert a.center[2] - ra >= GAP - 1e-9
            for b in balls[i + 1:]:
                d = np.linalg.norm(np.subtract(a.center, b.center))
                assert d >= ra + b.radius * BALL_LOOSE + GAP - 1e-6, f"seed {seed}: heads {d:.3f} apart"
