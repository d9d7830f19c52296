"""Scene points (12 channels) and query points (9 channels): area-uniform surface samples.

`sample_scene_points(scene, n, rng)` returns ``n`` points ``x y z nx ny nz albedo_r albedo_g
albedo_b emission_r emission_g emission_b`` drawn uniformly by area over

- the exposed faces (`Mesh.exposed_mask()`) of every mesh, emission = the material's
  emission (0 for non-emissive materials), albedo = `Mesh.face_albedo` when present, else
  the material's albedo;
- the emitting surfaces of the UsdLux lights: a rect light is ``width × height`` in its
  local XY plane, a disk light of ``radius`` lies in its local XY plane, both with normal
  local −Z mapped by `Light.transform`; a sphere light is its whole surface with the
  outward normal. Albedo 0, emission = `Light.radiance()` (also for a light whose radiance
  is 0: its surface is still there). Distant lights have no surface.

`sample_query_points(scene, m, rng)` returns ``m`` points with the first 9 channels, drawn
the same way from the mesh faces only: UsdLux lights reflect nothing, so they get no query
points; emissive meshes do.

The normal of a point is the geometric normal of its face from the winding rule of
`gi_bench.scene` (``normalize(cross(v1 - v0, v2 - v0))``), unit length. Faces of zero
area are never drawn. Output arrays are float32, finite, columns in the order of
`gi_bench.dataset.schema`.

Validity ("in air")
-------------------
Exposed faces can still touch other geometry: the floor under a cabinet, a box side pressed
against a wall, a face inside a wall. Points there see (almost) nothing and wreck relative
metrics (a near-zero reference makes any relative error huge), and a point exactly on a
concave edge loses half of its gather rays. So a candidate ``p`` with unit normal ``n`` is
kept iff none of the five probes

    p + e·n,   p + e·n ± e·t1,   p + e·n ± e·t2        (e = EDGE_OFFSET = 2 mm)

lies strictly inside any solid of `Scene.solids`. ``t1, t2`` is an orthonormal tangent
frame: ``t1`` is the world axis least aligned with ``n`` (first of x, y, z on ties) made
orthogonal to ``n``, ``t2 = n × t1``. For axis-aligned normals the tangents are world axes;
for vertical walls and cylinder sides ``t1`` is world Z.

This rejects points inside walls, under a piece resting on the floor, on coincident or
touching faces, and points within a band of width ``e`` of a concave edge (a floor point
closer than 2 mm to a wall, a wall point closer than 2 mm to the floor). The band is exactly
``e`` wide for edges along a tangent axis and between ``e/√2`` and ``e`` for other edge
directions. Points in the open, including near convex edges (table tops), are kept.
Light surfaces are tested the same way. A scene without solids (e.g. one read from someone
else's USD) is filtered by the exposed mask only.

Sampling loop
-------------
Candidates are drawn in batches (sized from the acceptance rate observed so far), the valid
ones are kept in draw order until exactly ``n`` are collected, so the output is a pure
function of the scene and the generator's state. ``PointSet.drawn`` counts candidates up to
the one that gave the ``n``-th point and ``rejected`` those among them that failed the
validity test (``drawn == n + rejected``), so ``rejected / drawn`` estimates the fraction of
exposed area that is not in the air. If fewer than 0.1 % of at least 20,000 candidates are
valid, the scene is broken (its exposed faces lie inside solids) and ValueError is raised.

Speed: faces are chosen by cumulative area and a binary search over sorted uniforms, the
triangle is sampled with the square-root barycentric map, and the solid test bins candidates
into a uniform 3D grid so each solid is tested only against the candidates in the cells its
(padded) bounding box overlaps. Candidates are processed in chunks of `CHUNK` to bound
memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gi_bench.scene import Ball, Box, Cylinder, Light, Scene

EDGE_OFFSET: float = 2e-3  # metres

CHUNK = 1 << 17  # candidates per batch; bounds the temporaries to about 80 MB
MIN_ACCEPTANCE = 1e-3  # below this fraction of valid candidates the scene is broken
MIN_DRAWN_FOR_VERDICT = 20_000

SCENE_POINT_CHANNELS = 12
QUERY_POINT_CHANNELS = 9

# The grid of the solid test has at most this many cells (so cell ids fit in uint16 and
# the per-chunk sort is a radix sort).
_MAX_GRID_CELLS = 65_535


@dataclass
class PointSet:
    """Sampled points.

    values: [n, C] float32, C = 12 (scene points) or 9 (query points), schema column order.
    drawn: candidates drawn up to the one that gave the last point.
    rejected: candidates among them rejected by the validity test (drawn = n + rejected).
    source: [n] int32, index into ``scene.meshes``, or ``-(1 + light index)`` for points on
        the surface of ``scene.lights[light index]``.
    """

    values: np.ndarray
    drawn: int
    rejected: int
    source: np.ndarray

    def __len__(self) -> int:
        return int(self.values.shape[0])


# --- tangent frames and the solid test --------------------------------------------------------


def _tangent_frame(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[P, 3] unit normals -> (t1, t2) [P, 3] float64, see the module docstring."""
    n = np.asarray(normals, np.float64)
    rows = np.arange(n.shape[0])
    axis = np.argmin(np.abs(n), axis=1)
    t1 = n * (-n[rows, axis])[:, None]
    t1[rows, axis] += 1.0
    length = np.linalg.norm(t1, axis=1, keepdims=True)
    t1 = np.divide(t1, length, out=np.zeros_like(t1), where=length > 0)
    t2 = np.cross(n, t1)
    return t1, t2


def _probe_coordinates(points: np.ndarray, normals: np.ndarray, offset: float):
    """The five probes of each point as three [P, 5] float64 arrays (x, y, z)."""
    p = np.asarray(points, np.float64)
    n = np.asarray(normals, np.float64)
    t1, t2 = _tangent_frame(n)
    centre = p + offset * n
    et1 = offset * t1
    et2 = offset * t2
    out = []
    for k in range(3):
        c = centre[:, k]
        a = et1[:, k]
        b = et2[:, k]
        out.append(np.stack([c, c + a, c - a, c + b, c - b], axis=1))
    return centre, out[0], out[1], out[2]


def _inside(solid, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Strict containment of probe arrays of any shape; the same formulas as `contains()`."""
    kind = type(solid)
    if kind is Box:
        cx, cy, cz = solid.center
        hx, hy, hz = solid.half
        dx = x - cx
        dy = y - cy
        if solid.yaw != 0.0:
            c, s = np.cos(-solid.yaw), np.sin(-solid.yaw)
            dx, dy = c * dx - s * dy, s * dx + c * dy
        inside = np.abs(dx) < hx
        inside &= np.abs(dy) < hy
        inside &= np.abs(z - cz) < hz
        return inside
    if kind is Cylinder:
        cx, cy, cz = solid.center
        dx = x - cx
        dy = y - cy
        r2 = dx * dx + dy * dy
        inside = r2 < solid.radius**2
        inside &= np.abs(z - cz) < solid.half_height
        if solid.inner_radius > 0:
            inside &= r2 > solid.inner_radius**2
        return inside
    if kind is Ball:
        cx, cy, cz = solid.center
        dx = x - cx
        dy = y - cy
        dz = z - cz
        return dx * dx + dy * dy + dz * dz < solid.radius**2
    # any other solid type: its own vectorized contains()
    pts = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    return np.asarray(solid.contains(pts), bool).reshape(x.shape)


def _ranges_to_indices(starts: np.ndarray, stops: np.ndarray) -> np.ndarray:
    """Concatenation of arange(start, stop) for each pair, vectorized."""
    lens = stops - starts
    keep = lens > 0
    starts, lens = starts[keep], lens[keep]
    total = int(lens.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    ends = np.cumsum(lens)
    shift = np.repeat(starts - (ends - lens), lens)
    return np.arange(total, dtype=np.int64) + shift


class _SolidIndex:
    """Uniform 3D grid over the solids' bounds for the in-air test of candidate chunks.

    A candidate is binned by its probe centre ``p + e·n``; its other probes are within
    ``e`` of it, so each solid's box is padded by ``e`` (plus a rounding guard) when the
    cells it must be tested against are listed.
    """

    def __init__(self, solids, offset: float):
        self.solids = list(solids)
        self.offset = float(offset)
        if not self.solids:
            return
        boxes = [s.aabb() for s in self.solids]
        lo = np.array([b[0] for b in boxes], np.float64).reshape(-1, 3)
        hi = np.array([b[1] for b in boxes], np.float64).reshape(-1, 3)
        scale = max(1.0, float(np.abs(np.concatenate([lo, hi])).max()))
        pad = self.offset * (1.0 + 1e-6) + 1e-9 * scale
        lo = lo - pad
        hi = hi + pad
        self.origin = lo.min(axis=0)
        extent = np.maximum(hi.max(axis=0) - self.origin, 1e-6)
        # cubic cells, as many as the cap allows (the count grows with ceil(), so shrink)
        cell = float(np.cbrt(np.prod(extent) / _MAX_GRID_CELLS))
        cell = max(cell, float(extent.max()) / _MAX_GRID_CELLS, 1e-6)
        while True:
            dims = np.maximum(np.ceil(extent / cell).astype(np.int64), 1)
            if int(np.prod(dims)) <= _MAX_GRID_CELLS:
                break
            cell *= 1.05
        self.cell = cell
        self.dims = dims
        self.num_cells = int(np.prod(dims))
        nx, ny, nz = (int(d) for d in dims)
        i0 = np.clip(np.floor((lo - self.origin) / cell).astype(np.int64), 0, dims - 1)
        i1 = np.clip(np.floor((hi - self.origin) / cell).astype(np.int64), 0, dims - 1)
        # each solid's cells as runs of consecutive ids along x: id = (iz * ny + iy) * nx + ix
        self.runs: list[tuple[np.ndarray, np.ndarray]] = []
        for s in range(len(self.solids)):
            iy = np.arange(i0[s, 1], i1[s, 1] + 1)
            iz = np.arange(i0[s, 2], i1[s, 2] + 1)
            base = ((iz[:, None] * ny + iy[None, :]) * nx).ravel()
            self.runs.append((base + i0[s, 0], base + i1[s, 0] + 1))
        self.solid_lo = lo
        self.solid_hi = hi

    def in_air(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """[P] bool for one chunk of float64 points and unit normals."""
        count = points.shape[0]
        ok = np.ones(count, bool)
        if not self.solids or count == 0:
            return ok
        centre, px, py, pz = _probe_coordinates(points, normals, self.offset)
        ijk = np.floor((centre - self.origin) / self.cell)
        in_grid = np.all((ijk >= 0) & (ijk < self.dims), axis=1)
        members = np.flatnonzero(in_grid)
        if members.size == 0:
            return ok
        ijk = ijk[members].astype(np.int64)
        nx, ny = int(self.dims[0]), int(self.dims[1])
        cell_id = ((ijk[:, 2] * ny + ijk[:, 1]) * nx + ijk[:, 0]).astype(np.uint16)
        order = np.argsort(cell_id, kind="stable")
        by_cell = members[order]
        cell_start = np.zeros(self.num_cells + 1, np.int64)
        np.cumsum(np.bincount(cell_id, minlength=self.num_cells), out=cell_start[1:])
        cx, cy, cz = centre[:, 0], centre[:, 1], centre[:, 2]
        for s, solid in enumerate(self.solids):
            run_lo, run_hi = self.runs[s]
            pos = _ranges_to_indices(cell_start[run_lo], cell_start[run_hi])
            if pos.size == 0:
                continue
            cand = by_cell[pos]
            # cheap prefilter: the probe centre must lie in the padded box
            lo, hi = self.solid_lo[s], self.solid_hi[s]
            near = (cx[cand] > lo[0]) & (cx[cand] < hi[0])
            near &= (cy[cand] > lo[1]) & (cy[cand] < hi[1])
            near &= (cz[cand] > lo[2]) & (cz[cand] < hi[2])
            cand = cand[near]
            if cand.size == 0:
                continue
            hit = _inside(solid, px[cand], py[cand], pz[cand]).any(axis=1)
            ok[cand[hit]] = False
        return ok


def in_air(scene: Scene, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """[P] bool: the validity test of the module docstring for points [P, 3], normals [P, 3].

    Normals are normalized first; a scene without solids accepts every point.
    """
    p = np.asarray(points, np.float64).reshape(-1, 3)
    n = np.asarray(normals, np.float64).reshape(-1, 3)
    if p.shape != n.shape:
        raise ValueError(f"points {p.shape} and normals {n.shape} differ in shape")
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    index = _SolidIndex(scene.solids, EDGE_OFFSET)
    out = np.ones(p.shape[0], bool)
    for start in range(0, p.shape[0], CHUNK):
        stop = start + CHUNK
        out[start:stop] = index.in_air(p[start:stop], n[start:stop])
    return out


# --- the surfaces to sample --------------------------------------------------------------------


def _scene_label(scene: Scene) -> str:
    meta = scene.metadata or {}
    for key in ("scene_id", "name"):
        if key in meta:
            return f"scene {meta[key]!r}"
    if "preset" in meta:
        return f"scene (preset {meta['preset']!r}, seed {meta.get('seed')}, index {meta.get('index')})"
    return "scene"


class _Surfaces:
    """Everything that can be sampled: exposed mesh triangles, then light surfaces."""

    def __init__(self, scene: Scene, include_lights: bool):
        verts, tris, tri_mesh, albedo, areas = [], [], [], [], []
        emission = np.zeros((len(scene.meshes), 3), np.float32)
        offset = 0
        for mi, mesh in enumerate(scene.meshes):
            if mesh.material not in scene.materials:
                raise ValueError(f"mesh {mesh.name!r} refers to unknown material {mesh.material!r}")
            material = scene.materials[mesh.material]
            emission[mi] = np.asarray(material.emission, np.float32)
            if mesh.num_faces == 0:
                continue
            if mesh.exposed is not None and mesh.exposed.shape[0] != mesh.num_faces:
                raise ValueError(f"mesh {mesh.name!r}: exposed has {mesh.exposed.shape[0]} entries "
                                 f"for {mesh.num_faces} faces")
            face_area = mesh.face_areas()
            keep = mesh.exposed_mask() & (face_area > 0) & np.isfinite(face_area)
            if not keep.any():
                continue
            verts.append(mesh.vertices.astype(np.float64))
            tris.append(mesh.faces[keep].astype(np.int64) + offset)
            tri_mesh.append(np.full(int(keep.sum()), mi, np.int32))
            albedo.append(np.asarray(mesh.albedo_per_face(material), np.float32)[keep])
            areas.append(face_area[keep])
            offset += mesh.vertices.shape[0]
        self.vertices = np.concatenate(verts) if verts else np.zeros((0, 3))
        self.tris = np.concatenate(tris) if tris else np.zeros((0, 3), np.int64)
        self.tri_mesh = np.concatenate(tri_mesh) if tri_mesh else np.zeros(0, np.int32)
        self.tri_albedo = np.concatenate(albedo) if albedo else np.zeros((0, 3), np.float32)
        self.mesh_emission = emission
        self.num_tris = int(self.tris.shape[0])
        self.lights: list[tuple[int, Light]] = []
        light_areas = []
        if include_lights:
            for li, light in enumerate(scene.lights):
                area = light.area()
                if not light.is_infinite and area > 0 and math.isfinite(area):
                    self.lights.append((li, light))
                    light_areas.append(area)
        all_areas = np.concatenate(areas + [np.asarray(light_areas, np.float64)])
        self.cumulative = np.cumsum(all_areas)
        self.total = float(self.cumulative[-1]) if all_areas.size else 0.0
        if not self.total > 0:
            what = "exposed mesh faces or light surfaces" if include_lights else "exposed mesh faces"
            raise ValueError(
                f"{_scene_label(scene)} has no exposed surface area to sample: none of its "
                f"{len(scene.meshes)} meshes has an exposed face of positive area"
                + (f" and none of its {len(scene.lights)} lights has a surface" if include_lights else "")
                + f" (need {what}; check Mesh.exposed)")

    def draw(self, rng: np.random.Generator, count: int):
        """Candidates in draw order: positions, normals [count, 3] float64, albedo,
        emission [count, 3] float32, source [count] int32."""
        u = rng.random((count, 3))
        # binary search over sorted keys is several times faster (cache-friendly)
        key = u[:, 0] * self.total
        order = np.argsort(key)
        element = np.empty(count, np.int64)
        element[order] = np.searchsorted(self.cumulative, key[order], side="right")
        np.minimum(element, self.cumulative.shape[0] - 1, out=element)

        pos = np.empty((count, 3))
        nrm = np.empty((count, 3))
        albedo = np.zeros((count, 3), np.float32)
        emission = np.zeros((count, 3), np.float32)
        source = np.empty(count, np.int32)

        is_tri = element < self.num_tris
        if is_tri.any():
            sel = np.flatnonzero(is_tri)
            tri = element[sel]
            corners = self.tris[tri]
            v0 = self.vertices[corners[:, 0]]
            e1 = self.vertices[corners[:, 1]] - v0
            e2 = self.vertices[corners[:, 2]] - v0
            r1 = np.sqrt(u[sel, 1])
            b1 = r1 * (1.0 - u[sel, 2])
            b2 = r1 * u[sel, 2]
            pos[sel] = v0 + b1[:, None] * e1 + b2[:, None] * e2
            n = np.cross(e1, e2)
            nrm[sel] = n / np.linalg.norm(n, axis=1, keepdims=True)
            mesh = self.tri_mesh[tri]
            albedo[sel] = self.tri_albedo[tri]
            emission[sel] = self.mesh_emission[mesh]
            source[sel] = mesh
        on_light = np.flatnonzero(~is_tri)
        for k, (li, light) in enumerate(self.lights):
            sel = on_light[element[on_light] == self.num_tris + k]
            if sel.size == 0:
                continue
            p, n = _light_surface(light, u[sel, 1], u[sel, 2])
            pos[sel] = p
            nrm[sel] = n
            emission[sel] = light.radiance().astype(np.float32)
            source[sel] = -(1 + li)
        return pos, nrm, albedo, emission, source


def _light_surface(light: Light, u1: np.ndarray, u2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform points and normals on a light's emitting surface (float64)."""
    m = light.transform
    if light.kind == "sphere":
        z = 1.0 - 2.0 * u1
        r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
        phi = 2.0 * np.pi * u2
        d = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)
        return m[:3, 3] + light.radius * d, d
    if light.kind == "rect":
        lx = (u1 - 0.5) * light.width
        ly = (u2 - 0.5) * light.height
    elif light.kind == "disk":
        r = light.radius * np.sqrt(u1)
        phi = 2.0 * np.pi * u2
        lx, ly = r * np.cos(phi), r * np.sin(phi)
    else:  # pragma: no cover - distant lights are filtered out before
        raise ValueError(f"light {light.name!r} of kind {light.kind!r} has no surface")
    p = m[:3, 3] + lx[:, None] * m[:3, 0] + ly[:, None] * m[:3, 1]
    normal = -m[:3, 2] / np.linalg.norm(m[:3, 2])
    return p, np.broadcast_to(normal, p.shape)


# --- the sampling loop -------------------------------------------------------------------------


def _sample(scene: Scene, count: int, rng: np.random.Generator, include_lights: bool,
            channels: int) -> PointSet:
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if isinstance(count, bool) or int(count) != count or count < 0:
        raise ValueError(f"number of points must be a non-negative integer, got {count!r}")
    count = int(count)
    if count == 0:
        return PointSet(np.zeros((0, channels), np.float32), 0, 0, np.zeros(0, np.int32))
    surfaces = _Surfaces(scene, include_lights)
    index = _SolidIndex(scene.solids, EDGE_OFFSET)

    values = np.empty((count, channels), np.float32)
    sources = np.empty(count, np.int32)
    collected = 0
    drawn = 0  # all candidates drawn, for the acceptance estimate
    accepted = 0
    used = 0  # candidates up to the last kept one
    while collected < count:
        remaining = count - collected
        rate = accepted / drawn if drawn else 1.0
        batch = int(math.ceil(remaining / max(rate, MIN_ACCEPTANCE) * 1.1)) + 64
        batch = min(batch, CHUNK)
        pos, nrm, albedo, emission, source = surfaces.draw(rng, batch)
        ok = index.in_air(pos, nrm)
        good = np.flatnonzero(ok)
        drawn += batch
        accepted += int(good.size)
        if good.size >= remaining:
            good = good[:remaining]
            used += int(good[-1]) + 1
        else:
            used += batch
        if good.size:
            rows = slice(collected, collected + int(good.size))
            values[rows, 0:3] = pos[good]
            values[rows, 3:6] = nrm[good]
            values[rows, 6:9] = albedo[good]
            if channels == SCENE_POINT_CHANNELS:
                values[rows, 9:12] = emission[good]
            sources[rows] = source[good]
            collected += int(good.size)
        if collected < count and drawn >= MIN_DRAWN_FOR_VERDICT and accepted < MIN_ACCEPTANCE * drawn:
            raise ValueError(
                f"{_scene_label(scene)}: only {accepted} of {drawn} candidate points on exposed "
                f"surfaces are in the air (< {MIN_ACCEPTANCE:.1%}); the exposed faces lie inside "
                f"or against Scene.solids ({len(scene.solids)} solids) — check Mesh.exposed and "
                f"Scene.solids")
    if not np.isfinite(values).all():
        raise ValueError(f"{_scene_label(scene)}: non-finite vertex, albedo or emission values")
    return PointSet(values, used, used - count, sources)


def sample_scene_points(scene: Scene, n: int, rng: np.random.Generator) -> PointSet:
    """``n`` scene points [n, 12] over exposed mesh faces and light surfaces (module docstring)."""
    return _sample(scene, n, rng, include_lights=True, channels=SCENE_POINT_CHANNELS)


def sample_query_points(scene: Scene, m: int, rng: np.random.Generator) -> PointSet:
    """``m`` query points [m, 9] over exposed mesh faces only (module docstring)."""
    return _sample(scene, m, rng, include_lights=False, channels=QUERY_POINT_CHANNELS)
