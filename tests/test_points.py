"""Tests of gi_bench.points: area-uniform sampling, the in-air rule, channels, determinism."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy import stats

from gi_bench import points as gp
from gi_bench.dataset.schema import QUERY_CHANNEL_COLUMNS, SCENE_POINT_COLUMNS
from gi_bench.generators.geometry import BOX_SIDES, TriSoup, add_box, add_cylinder, add_quad, add_sphere
from gi_bench.points import EDGE_OFFSET, in_air, sample_query_points, sample_scene_points
from gi_bench.scene import Ball, Box, Cylinder, Light, Material, Scene

E = EDGE_OFFSET
ROOM = (4.0, 3.0, 2.5)  # interior x, y, z extents; the air box is [0, X] x [0, Y] x [0, Z]
P_MIN = 1e-3


def _only(*sides: str) -> dict[str, bool]:
    return {s: s in sides for s in BOX_SIDES}


def _translate(x: float, y: float, z: float, rot: np.ndarray | None = None) -> np.ndarray:
    m = np.eye(4)
    if rot is not None:
        m[:3, :3] = rot
    m[:3, 3] = (x, y, z)
    return m


def _add(scene: Scene, name: str, material: str, build, category: str = "object",
         face_albedo=None) -> int:
    soup = TriSoup()
    solid = build(soup)
    if solid is not None:
        scene.solids.append(solid)
    mesh = soup.to_mesh(name, material, category)
    if face_albedo is not None:
        mesh.face_albedo = np.asarray(face_albedo(mesh.num_faces), np.float32)
    scene.meshes.append(mesh)
    return len(scene.meshes) - 1


def room_scene() -> tuple[Scene, dict[str, int]]:
    """A closed room with a crate on the floor, a stool, a cabinet against the east wall,
    a floating emissive lamp box and rect, disk and sphere lights."""
    X, Y, Z = ROOM
    t = 0.2
    sc = Scene()
    sc.materials.update({
        "floor": Material("floor", (0.6, 0.5, 0.4)),
        "wall": Material("wall", (0.8, 0.8, 0.75)),
        "crate": Material("crate", (0.3, 0.3, 0.3)),
        "stool": Material("stool", (0.2, 0.4, 0.6)),
        "cabinet": Material("cabinet", (0.5, 0.2, 0.1)),
        "lamp": Material("lamp", (0.9, 0.9, 0.9), emission=(3.0, 2.5, 2.0)),
    })
    ids: dict[str, int] = {}
    ids["floor"] = _add(sc, "floor", "floor", lambda s: add_box(
        s, (X / 2, Y / 2, -t / 2), (X + 2 * t, Y + 2 * t, t), exposed=_only("+z")), "floor")
    ids["ceiling"] = _add(sc, "ceiling", "wall", lambda s: add_box(
        s, (X / 2, Y / 2, Z + t / 2), (X + 2 * t, Y + 2 * t, t), exposed=_only("-z")), "ceiling")
    # walls: outer faces are not exposed; faces against the slabs or other walls are left
    # exposed on purpose so that the in-air test has to reject them
    ids["wall_s"] = _add(sc, "wall_s", "wall", lambda s: add_box(
        s, (X / 2, -t / 2, Z / 2), (X + 2 * t, t, Z), exposed={"-y": False, "-x": False, "+x": False}), "wall")
    ids["wall_n"] = _add(sc, "wall_n", "wall", lambda s: add_box(
        s, (X / 2, Y + t / 2, Z / 2), (X + 2 * t, t, Z), exposed={"+y": False, "-x": False, "+x": False}), "wall")
    ids["wall_w"] = _add(sc, "wall_w", "wall", lambda s: add_box(
        s, (-t / 2, Y / 2, Z / 2), (t, Y, Z), exposed={"-x": False}), "wall")
    ids["wall_e"] = _add(sc, "wall_e", "wall", lambda s: add_box(
        s, (X + t / 2, Y / 2, Z / 2), (t, Y, Z), exposed={"+x": False}), "wall")
    albedo_rng = np.random.default_rng(99)
    ids["crate"] = _add(sc, "crate", "crate", lambda s: add_box(s, (1.0, 1.0, 0.25), (0.8, 0.6, 0.5), density=5),
                        face_albedo=lambda f: albedo_rng.uniform(0.05, 0.95, (f, 3)))
    ids["stool"] = _add(sc, "stool", "stool", lambda s: add_cylinder(s, (3.0, 0.8, 0.4), 0.3, 0.8))
    # touches the east wall with its +x face (x = 4.0) and rests on the floor
    ids["cabinet"] = _add(sc, "cabinet", "cabinet", lambda s: add_box(s, (3.75, 2.2, 0.3), (0.5, 0.6, 0.6)))
    ids["lamp"] = _add(sc, "lamp", "lamp", lambda s: add_box(s, (2.0, 2.4, 1.5), (0.3, 0.3, 0.3)))
    sc.lights = [
        Light("rect", "rect", _translate(2.0, 1.5, Z - 0.01), intensity=8.0, width=1.0, height=0.5),
        Light("disk", "disk", _translate(1.0, 2.2, 2.0), intensity=5.0, color=(1.0, 0.8, 0.6), radius=0.25),
        Light("sphere", "sphere", _translate(3.0, 2.5, 1.6), intensity=40.0, normalize=True, radius=0.12),
        Light("sun", "distant", _translate(0, 0, 10), intensity=100.0),
    ]
    return sc, ids


@pytest.fixture(scope="module")
def room():
    return room_scene()


@pytest.fixture(scope="module")
def room_points(room):
    sc, _ = room
    return sample_scene_points(sc, 20_000, np.random.default_rng(1))


@pytest.fixture(scope="module")
def room_queries(room):
    sc, _ = room
    return sample_query_points(sc, 20_000, np.random.default_rng(2))


# --- helpers -----------------------------------------------------------------------------------


def locate_faces(mesh, pts: np.ndarray, nrm: np.ndarray, tol: float = 1e-4) -> np.ndarray:
    """Index of the face of `mesh` each point lies on (normal must match), -1 if none."""
    v = mesh.vertices.astype(np.float64)
    f = mesh.faces
    v0, v1, v2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    fn = mesh.face_normals()
    out = np.full(len(pts), -1, np.int64)
    e1, e2 = v1 - v0, v2 - v0
    d00 = np.einsum("ij,ij->i", e1, e1)
    d01 = np.einsum("ij,ij->i", e1, e2)
    d11 = np.einsum("ij,ij->i", e2, e2)
    den = d00 * d11 - d01**2
    for start in range(0, len(pts), 2000):
        p = pts[start:start + 2000].astype(np.float64)
        n = nrm[start:start + 2000].astype(np.float64)
        w = p[:, None, :] - v0[None]
        plane = np.abs(np.einsum("pfi,fi->pf", w, fn)) < tol
        facing = n @ fn.T > 0.999
        d20 = np.einsum("pfi,fi->pf", w, e1)
        d21 = np.einsum("pfi,fi->pf", w, e2)
        b1 = (d11 * d20 - d01 * d21) / den
        b2 = (d00 * d21 - d01 * d20) / den
        b0 = 1 - b1 - b2
        worst = np.minimum(np.minimum(b0, b1), b2)
        score = np.where(plane & facing & (worst > -tol), worst, -np.inf)
        best = np.argmax(score, axis=1)
        found = np.isfinite(score[np.arange(len(p)), best])
        out[start:start + 2000] = np.where(found, best, -1)
    return out


def inside_any(solids, pts: np.ndarray) -> np.ndarray:
    hit = np.zeros(len(pts), bool)
    for s in solids:
        hit |= s.contains(pts)
    return hit


def reference_in_air(solids, pts: np.ndarray, nrm: np.ndarray) -> np.ndarray:
    """Brute force over all solids with their own contains(); frame from the documented rule."""
    p = np.asarray(pts, np.float64)
    n = np.asarray(nrm, np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    axis = np.eye(3)[np.argmin(np.abs(n), axis=1)]
    t1 = axis - np.sum(axis * n, axis=1, keepdims=True) * n
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    ok = np.ones(len(p), bool)
    for probe in (p + E * n, p + E * n + E * t1, p + E * n - E * t1, p + E * n + E * t2, p + E * n - E * t2):
        ok &= ~inside_any(solids, probe)
    return ok


def reference_samples(scene: Scene, count: int, rng: np.random.Generator, lights: bool = True):
    """Area-uniform points by a different method: multinomial face counts, reflected
    barycentrics, rejection-sampled disks, normalized Gaussian spheres."""
    items = []  # (area, source, sampler)
    for mi, mesh in enumerate(scene.meshes):
        areas = np.where(mesh.exposed_mask(), mesh.face_areas(), 0.0)
        items.append((areas.sum(), mi, ("mesh", mesh, areas)))
    if lights:
        for li, lt in enumerate(scene.lights):
            if lt.kind != "distant":
                items.append((lt.area(), -(1 + li), ("light", lt, None)))
    total = sum(a for a, _, _ in items)
    per_item = rng.multinomial(count, [a / total for a, _, _ in items])
    pts, nrm, src = [], [], []
    for (_, source, (kind, obj, areas)), k in zip(items, per_item, strict=True):
        if k == 0:
            continue
        if kind == "mesh":
            per_face = rng.multinomial(k, areas / areas.sum())
            face = np.repeat(np.arange(len(areas)), per_face)
            a, b = rng.random(k), rng.random(k)
            flip = a + b > 1
            a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
            v = obj.vertices.astype(np.float64)[obj.faces[face]]
            p = v[:, 0] + a[:, None] * (v[:, 1] - v[:, 0]) + b[:, None] * (v[:, 2] - v[:, 0])
            n = obj.face_normals()[face]
        else:
            m = obj.transform
            if obj.kind == "sphere":
                d = rng.normal(size=(k, 3))
                n = d / np.linalg.norm(d, axis=1, keepdims=True)
                p = m[:3, 3] + obj.radius * n
            else:
                if obj.kind == "rect":
                    lx = rng.uniform(-obj.width / 2, obj.width / 2, k)
                    ly = rng.uniform(-obj.height / 2, obj.height / 2, k)
                else:
                    xy = rng.uniform(-obj.radius, obj.radius, (4 * k + 100, 2))
                    xy = xy[np.hypot(xy[:, 0], xy[:, 1]) < obj.radius][:k]
                    lx, ly = xy[:, 0], xy[:, 1]
                p = m[:3, 3] + lx[:, None] * m[:3, 0] + ly[:, None] * m[:3, 1]
                n = np.broadcast_to(-m[:3, 2], p.shape)
        pts.append(p)
        nrm.append(n)
        src.append(np.full(k, source))
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(src)


def chisquare_p(observed: np.ndarray, weights: np.ndarray) -> float:
    observed = np.asarray(observed, np.float64)
    expected = observed.sum() * np.asarray(weights, np.float64) / np.sum(weights)
    return float(stats.chisquare(observed, expected).pvalue)


# --- area uniformity ---------------------------------------------------------------------------


def test_counts_per_face_proportional_to_area():
    sc = Scene(materials={"m": Material("m")})
    for i, (c, size) in enumerate([((0, 0, 0), (0.5, 1.0, 2.0)), ((3, 0, 0), (1.0, 1.0, 1.0)),
                                   ((0, 3, 0), (0.2, 0.3, 0.4)), ((3, 3, 0), (1.5, 0.7, 0.3))]):
        _add(sc, f"box{i}", "m", lambda s, c=c, size=size: add_box(s, c, size))
    ps = sample_scene_points(sc, 20_000, np.random.default_rng(5))
    assert ps.rejected == 0
    counts, areas = [], []
    for mi, mesh in enumerate(sc.meshes):
        sel = ps.source == mi
        face = locate_faces(mesh, ps.values[sel, :3], ps.values[sel, 3:6])
        assert (face >= 0).all()
        counts.append(np.bincount(face, minlength=mesh.num_faces))
        areas.append(mesh.face_areas())
    assert chisquare_p(np.concatenate(counts), np.concatenate(areas)) > P_MIN


def test_positions_uniform_within_one_face():
    sc = Scene(materials={"m": Material("m")})
    _add(sc, "quad", "m", lambda s: add_quad(s, (0, 0, 0), (2.0, 0, 0), (0, 1.0, 0)))  # no solid
    ps = sample_query_points(sc, 20_000, np.random.default_rng(6))
    xy = ps.values[:, :2]
    assert (xy >= 0).all() and (xy[:, 0] <= 2).all() and (xy[:, 1] <= 1).all()
    hist, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=(10, 10), range=((0, 2), (0, 1)))
    assert chisquare_p(hist.ravel(), np.ones(100)) > P_MIN
    # a biased sampler (e.g. barycentric without the square root) must be caught
    biased = np.sqrt(np.random.default_rng(0).random(20_000))
    hist_b, _ = np.histogram(biased, bins=10, range=(0, 1))
    assert chisquare_p(hist_b, np.ones(10)) < P_MIN


def _lights_only_scene() -> Scene:
    tilt = np.array([[1.0, 0, 0], [0, np.cos(0.7), -np.sin(0.7)], [0, np.sin(0.7), np.cos(0.7)]])
    return Scene(lights=[
        Light("rect", "rect", _translate(0, 0, 3), width=2.0, height=0.5, intensity=4.0),
        Light("tilted", "rect", _translate(5, 0, 3, tilt), width=1.0, height=1.0, intensity=2.0,
              normalize=True),
        Light("disk", "disk", _translate(0, 5, 3), radius=0.6, intensity=3.0),
        Light("sphere", "sphere", _translate(5, 5, 3), radius=0.3, intensity=1.0, color=(1, 0.5, 0.25)),
        Light("sun", "distant", intensity=10.0),
    ])


def test_light_surfaces_proportional_to_area_and_on_the_surface():
    sc = _lights_only_scene()
    ps = sample_scene_points(sc, 20_000, np.random.default_rng(7))
    assert (ps.source < 0).all() and not (ps.source == -5).any()  # no points on the distant light
    counts = np.bincount(-1 - ps.source, minlength=4)[:4]
    assert chisquare_p(counts, [lt.area() for lt in sc.lights[:4]]) > P_MIN
    p, n = ps.values[:, :3].astype(np.float64), ps.values[:, 3:6].astype(np.float64)
    for li, lt in enumerate(sc.lights[:4]):
        sel = ps.source == -(1 + li)
        m = lt.transform
        local = (p[sel] - m[:3, 3]) @ m[:3, :3]  # world -> local for a rotation
        assert np.allclose(ps.values[sel, 9:12], lt.radiance(), rtol=1e-6)
        assert np.allclose(ps.values[sel, 6:9], 0.0)
        if lt.kind == "sphere":
            assert np.allclose(np.linalg.norm(local, axis=1), lt.radius, atol=1e-5)
            assert np.allclose(n[sel], local / lt.radius, atol=1e-5)
            hist, _ = np.histogram(local[:, 2], bins=10, range=(-lt.radius, lt.radius))
            assert chisquare_p(hist, np.ones(10)) > P_MIN  # Archimedes: z uniform on a sphere
            continue
        assert np.allclose(local[:, 2], 0.0, atol=1e-5)
        assert np.allclose(n[sel], -m[:3, 2], atol=1e-6)
        if lt.kind == "rect":
            assert (np.abs(local[:, 0]) <= lt.width / 2 + 1e-5).all()
            assert (np.abs(local[:, 1]) <= lt.height / 2 + 1e-5).all()
            hist, _, _ = np.histogram2d(local[:, 0], local[:, 1], bins=5,
                                        range=((-lt.width / 2, lt.width / 2), (-lt.height / 2, lt.height / 2)))
        else:
            r2 = (local[:, 0] ** 2 + local[:, 1] ** 2) / lt.radius**2
            assert (r2 <= 1 + 1e-5).all()
            hist, _ = np.histogram(r2, bins=10, range=(0, 1))  # r² is uniform on a disk
        assert chisquare_p(hist.ravel(), np.ones(hist.size)) > P_MIN


def test_per_surface_counts_proportional_to_valid_area(room, room_points):
    sc, ids = room
    ps = room_points
    ref_p, ref_n, ref_src = reference_samples(sc, 120_000, np.random.default_rng(11))
    valid = reference_in_air(sc.solids, ref_p, ref_n)
    sources = np.arange(-len(sc.lights), len(sc.meshes))
    table = np.array([[np.sum(ps.source == s) for s in sources],
                      [np.sum(ref_src[valid] == s) for s in sources]])
    table = table[:, table.sum(axis=0) > 0]
    assert stats.chi2_contingency(table).pvalue > P_MIN
    # the rejected fraction estimates the invalid fraction of the exposed area
    invalid = 1 - valid.mean()
    assert 0.05 < invalid < 0.5
    se = np.sqrt(invalid * (1 - invalid) * (1 / ps.drawn + 1 / len(valid)))
    assert abs(ps.rejected / ps.drawn - invalid) < 5 * se
    assert ps.drawn == len(ps) + ps.rejected


# --- orientation and exclusions ----------------------------------------------------------------


def test_normals_unit_facing_the_air_and_equal_to_face_normals(room, room_points):
    sc, ids = room
    v = room_points.values
    p, n = v[:, :3].astype(np.float64), v[:, 3:6].astype(np.float64)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)
    q = p + 0.01 * n
    assert ((q > 0) & (q < np.array(ROOM))).all()
    assert not inside_any(sc.solids, q).any()
    for mi, mesh in enumerate(sc.meshes):
        sel = np.flatnonzero(room_points.source == mi)
        if sel.size == 0:
            continue
        face = locate_faces(mesh, p[sel], n[sel])
        assert (face >= 0).all(), mesh.name
        assert np.allclose(n[sel], mesh.face_normals()[face], atol=1e-6)
    for li, lt in enumerate(sc.lights):
        sel = room_points.source == -(1 + li)
        if lt.kind == "sphere":
            assert np.allclose(n[sel], (p[sel] - lt.position) / lt.radius, atol=1e-4)
        elif lt.kind == "distant":
            assert not sel.any()
        else:
            assert sel.sum() > 20
            assert np.allclose(n[sel], [0, 0, -1])


def test_exclusions(room, room_points, room_queries):
    sc, ids = room
    X, Y, Z = ROOM
    for ps in (room_points, room_queries):
        v = ps.values
        p, n, src = v[:, :3].astype(np.float64), v[:, 3:6].astype(np.float64), ps.source
        # nothing inside a solid (a hair above the surface) and nothing on an outer face
        assert not inside_any(sc.solids, p + 1e-4 * n).any()
        tol = 1e-5
        assert ((p > -tol) & (p < np.array(ROOM) + tol)).all()
        floor = p[src == ids["floor"]]
        assert len(floor) > 1000
        # not under the crate (x 0.6..1.4, y 0.7..1.3) nor in its edge band, likewise the
        # stool (r 0.3 at (3, 0.8)) and the cabinet (x 3.5..4, y 1.9..2.5)
        fx, fy = floor[:, 0], floor[:, 1]
        assert not ((fx > 0.6 - E) & (fx < 1.4 + E) & (fy > 0.7 - E) & (fy < 1.3 + E)).any()
        assert not (np.hypot(fx - 3.0, fy - 0.8) < 0.29).any()
        assert not ((fx > 3.5 - E) & (fy > 1.9 - E) & (fy < 2.5 + E)).any()
        # concave edges: floor near walls, walls near floor/ceiling/each other
        margin = E - 1e-6
        assert not ((fx < margin) | (fx > X - margin) | (fy < margin) | (fy > Y - margin)).any()
        walls = np.isin(src, [ids[k] for k in ("wall_s", "wall_n", "wall_w", "wall_e")])
        wp = p[walls]
        assert len(wp) > 1000
        assert not ((wp[:, 2] < margin) | (wp[:, 2] > Z - margin)).any()
        on_ns = np.isin(src[walls], [ids["wall_s"], ids["wall_n"]])
        assert not ((wp[on_ns, 0] < margin) | (wp[on_ns, 0] > X - margin)).any()
        assert not ((wp[~on_ns, 1] < margin) | (wp[~on_ns, 1] > Y - margin)).any()
        # the band is narrow: floor points just beyond it exist
        near_wall = np.minimum(np.minimum(fx, X - fx), np.minimum(fy, Y - fy))
        assert np.sum((near_wall >= E) & (near_wall < 0.02)) > 10
        # crate: no bottom face, no side points within the band above the floor
        crate = src == ids["crate"]
        assert crate.sum() > 100
        assert not (n[crate, 2] < -0.5).any()
        assert not ((np.abs(n[crate, 2]) < 0.5) & (p[crate, 2] < margin)).any()
        stool = src == ids["stool"]
        assert not (n[stool, 2] < -0.5).any() and not (p[stool, 2] < margin).any()
        # cabinet: not its face against the east wall, nor its bottom
        cab = src == ids["cabinet"]
        assert cab.sum() > 50
        assert not (n[cab, 0] > 0.5).any() and not (n[cab, 2] < -0.5).any()
        # no slab faces other than the room-facing ones, no wall tops/bottoms
        assert np.allclose(n[src == ids["floor"]], [0, 0, 1])
        assert np.allclose(n[src == ids["ceiling"]], [0, 0, -1])
        assert not (np.abs(n[walls, 2]) > 0.5).any()
    # query points never on light surfaces
    q = room_queries
    assert (q.source >= 0).all()
    qp = q.values[:, :3].astype(np.float64)
    on_rect = ((np.abs(qp[:, 2] - (Z - 0.01)) < 1e-4) & (np.abs(qp[:, 0] - 2.0) <= 0.5)
               & (np.abs(qp[:, 1] - 1.5) <= 0.25))
    on_disk = (np.abs(qp[:, 2] - 2.0) < 1e-4) & (np.hypot(qp[:, 0] - 1.0, qp[:, 1] - 2.2) <= 0.25)
    on_sphere = np.abs(np.linalg.norm(qp - [3.0, 2.5, 1.6], axis=1) - 0.12) < 1e-4
    assert not (on_rect | on_disk | on_sphere).any()
    assert np.sum(room_points.source < 0) > 50


def test_in_air_rule_on_hand_picked_points(room):
    sc, _ = room
    up = [0.0, 0.0, 1.0]
    cases = [
        ((2.0, 1.5, 0.0), up, True),            # open floor
        ((0.001, 1.5, 0.0), up, False),         # floor 1 mm from the west wall
        ((0.003, 1.5, 0.0), up, True),          # 3 mm: outside the band
        ((1.0, 1.0, 0.0), up, False),           # under the crate
        ((1.401, 1.0, 0.0), up, False),         # 1 mm beside the crate
        ((1.403, 1.0, 0.0), up, True),
        ((1.0, 1.0, 0.5), up, True),            # crate top, incl. near its convex edge
        ((1.399, 1.0, 0.5), up, True),
        ((4.0, 2.2, 0.3), (1.0, 0.0, 0.0), False),   # cabinet face against the wall
        ((-0.1, 1.5, 2.5), up, False),          # wall top against the ceiling
        ((-0.2, 1.5, 1.0), (-1.0, 0.0, 0.0), True),  # outer face: in the void, only `exposed` hides it
    ]
    pts = np.array([c[0] for c in cases])
    nrm = np.array([c[1] for c in cases])
    expected = np.array([c[2] for c in cases])
    assert (in_air(sc, pts, nrm) == expected).all()
    assert (reference_in_air(sc.solids, pts, nrm) == expected).all()
    assert in_air(Scene(), pts, nrm).all()  # no solids: nothing is rejected


@dataclass
class _Slab:
    """A solid type the fast path does not know: in_air must fall back to contains()."""

    z0: float
    z1: float

    def aabb(self):
        return np.array([-1.0, -1.0, self.z0]), np.array([1.0, 1.0, self.z1])

    def contains(self, pts):
        pts = np.asarray(pts, np.float64)
        return (np.abs(pts[:, 0]) < 1) & (np.abs(pts[:, 1]) < 1) & (pts[:, 2] > self.z0) & (pts[:, 2] < self.z1)


def test_in_air_grid_matches_brute_force():
    rng = np.random.default_rng(3)
    solids = []
    for _ in range(150):
        c = tuple(rng.uniform(-3, 3, 3))
        kind = rng.integers(4)
        if kind == 0:
            solids.append(Box(c, tuple(rng.uniform(0.01, 0.8, 3)), yaw=float(rng.uniform(0, np.pi))))
        elif kind == 1:
            solids.append(Box(c, tuple(rng.uniform(0.01, 0.8, 3))))
        elif kind == 2:
            r = float(rng.uniform(0.05, 0.5))
            solids.append(Cylinder(c, r, float(rng.uniform(0.05, 0.5)), inner_radius=float(rng.choice([0, r / 2]))))
        else:
            solids.append(Ball(c, float(rng.uniform(0.05, 0.5))))
    solids.append(_Slab(-0.05, 0.05))
    sc = Scene(solids=solids)
    # random points plus points right on solid surfaces, where the probes straddle boundaries
    pts = [rng.uniform(-3.5, 3.5, (20_000, 3))]
    for s in solids[:120]:
        lo, hi = s.aabb()
        pts.append(np.clip(rng.normal((lo + hi) / 2, (hi - lo) / 2 + E, (40, 3)), -4, 4))
    pts = np.concatenate(pts)
    nrm = rng.normal(size=pts.shape)
    axis = rng.random(len(pts)) < 0.5  # half of the normals axis-aligned
    nrm[axis] = np.eye(3)[rng.integers(3, size=axis.sum())] * rng.choice([-1, 1], (axis.sum(), 1))
    got = in_air(sc, pts, nrm)
    want = reference_in_air(solids, pts, nrm)
    assert 0.05 < (~want).mean() < 0.95
    assert (got == want).all()


# --- channels ----------------------------------------------------------------------------------


def test_albedo_and_emission_channels(room, room_points, room_queries):
    sc, ids = room
    assert room_points.values.shape == (20_000, len(SCENE_POINT_COLUMNS))
    assert room_queries.values.shape == (20_000, len(QUERY_CHANNEL_COLUMNS))
    for ps in (room_points, room_queries):
        assert ps.values.dtype == np.float32 and ps.source.dtype == np.int32
        assert np.isfinite(ps.values).all()
        v = ps.values
        for mi, mesh in enumerate(sc.meshes):
            sel = np.flatnonzero(ps.source == mi)
            mat = sc.materials[mesh.material]
            if mesh.face_albedo is not None:
                face = locate_faces(mesh, v[sel, :3], v[sel, 3:6])
                assert (face >= 0).all()
                assert np.array_equal(v[sel, 6:9], mesh.face_albedo[face])
                assert len(np.unique(v[sel, 6])) > 20  # the pattern really varies
            else:
                assert np.array_equal(v[sel, 6:9], np.broadcast_to(np.float32(mat.albedo), (sel.size, 3)))
            if v.shape[1] == 12:
                assert np.array_equal(v[sel, 9:12], np.broadcast_to(np.float32(mat.emission), (sel.size, 3)))
    v = room_points.values
    assert (room_points.source == ids["lamp"]).sum() > 10
    assert (v[room_points.source == ids["lamp"], 9:12] > 0).all()
    for li, lt in enumerate(sc.lights):
        sel = room_points.source == -(1 + li)
        assert np.array_equal(v[sel, 6:9], np.zeros((sel.sum(), 3), np.float32))
        assert np.array_equal(v[sel, 9:12], np.broadcast_to(lt.radiance().astype(np.float32), (sel.sum(), 3)))
    lamp = room_queries.source == ids["lamp"]
    assert lamp.sum() > 10  # emissive meshes receive query points


# --- determinism, counts, edge cases -----------------------------------------------------------


def test_determinism(room):
    sc, _ = room
    for fn in (sample_scene_points, sample_query_points):
        a = fn(sc, 3000, np.random.default_rng(42))
        b = fn(sc, 3000, np.random.default_rng(42))
        c = fn(sc, 3000, np.random.default_rng(43))
        assert np.array_equal(a.values, b.values) and np.array_equal(a.source, b.source)
        assert (a.drawn, a.rejected) == (b.drawn, b.rejected)
        assert not np.array_equal(a.values, c.values)


def test_many_batches_give_exact_counts(room, monkeypatch):
    sc, _ = room
    monkeypatch.setattr(gp, "CHUNK", 997)
    a = sample_query_points(sc, 10_001, np.random.default_rng(8))
    b = sample_query_points(sc, 10_001, np.random.default_rng(8))
    assert a.values.shape == (10_001, 9) and a.source.shape == (10_001,)
    assert np.array_equal(a.values, b.values)
    assert a.drawn == 10_001 + a.rejected and a.rejected > 0
    assert not inside_any(sc.solids, a.values[:, :3].astype(np.float64) + 1e-4 * a.values[:, 3:6]).any()


def test_zero_points(room):
    sc, _ = room
    s = sample_scene_points(sc, 0, np.random.default_rng(0))
    q = sample_query_points(sc, 0, np.random.default_rng(0))
    assert s.values.shape == (0, 12) and q.values.shape == (0, 9)
    assert s.values.dtype == np.float32 and s.source.shape == (0,)
    assert s.drawn == 0 and s.rejected == 0


def test_no_exposed_area_raises():
    sc = Scene(materials={"m": Material("m")})
    _add(sc, "hidden", "m", lambda s: add_box(s, (0, 0, 0), (1, 1, 1), exposed=False))
    with pytest.raises(ValueError, match="no exposed surface area"):
        sample_scene_points(sc, 10, np.random.default_rng(0))
    with pytest.raises(ValueError, match="no exposed surface area"):
        sample_query_points(Scene(), 10, np.random.default_rng(0))
    with pytest.raises(ValueError, match="no exposed surface area"):  # lights get no query points
        sample_query_points(_lights_only_scene(), 10, np.random.default_rng(0))


def test_hopeless_scene_raises():
    sc = Scene(materials={"m": Material("m")}, metadata={"scene_id": "buried"})
    _add(sc, "buried", "m", lambda s: add_sphere(s, (0, 0, 0), 0.5))
    sc.solids.append(Box((0, 0, 0), (2.0, 2.0, 2.0)))  # the whole sphere is inside a block
    with pytest.raises(ValueError, match="'buried'.*in the air"):
        sample_query_points(sc, 100, np.random.default_rng(0))


def test_bad_arguments():
    sc, _ = room_scene()
    with pytest.raises(TypeError):
        sample_scene_points(sc, 10, np.random.RandomState(0))  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        sample_query_points(sc, -1, np.random.default_rng(0))


def test_scene_without_solids(room):
    sc, ids = room
    bare = Scene(meshes=sc.meshes, materials=sc.materials, lights=sc.lights)
    ps = sample_scene_points(bare, 5000, np.random.default_rng(4))
    assert ps.rejected == 0 and ps.drawn == 5000
    # only the exposed mask filters: the floor under the crate now gets points
    floor = ps.values[ps.source == ids["floor"], :2]
    under = (floor[:, 0] > 0.6) & (floor[:, 0] < 1.4) & (floor[:, 1] > 0.7) & (floor[:, 1] < 1.3)
    assert under.any()
