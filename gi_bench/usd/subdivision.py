"""Uniform refinement of subdivision surfaces: Catmull–Clark, Loop and bilinear, with creases.

`refine` turns a control cage's topology into the topology of its level-k refinement plus the
sparse linear maps (stencils) that carry data from the cage to the refined mesh: per-vertex data
(points, ``vertex`` primvars) through the scheme's smooth rules, ``varying`` data through the
linear (bilinear) rules, face-varying data linearly inside each face, and ``uniform`` data by
each refined face's cage face (`Refinement.parent`). One refinement serves the points and every
primvar of a mesh, and every mesh of the same topology (instances).

The rules are the standard ones, as OpenSubdiv applies them with USD's defaults:

- Catmull–Clark (any polygons; every refined face is a quad): face point = the face's
  centroid; edge point = (v0 + v1 + f0 + f1) / 4 on a smooth edge, the midpoint on a sharp
  one; vertex point = ((n - 2) v + Σ neighbours / n + Σ face points / n) / n for a smooth
  vertex of valence n. Triangles follow the same rules (``triangleSubdivisionRule =
  catmullClark``).
- Loop (triangles; each splits into four): edge point = 3/8 (v0 + v1) + 1/8 (the two opposite
  vertices); vertex point = (1 - n β) v + β Σ neighbours, β = (5/8 - (3/8 + cos(2π/n)/4)²) / n
  (Loop's weights). Non-triangles are fan-triangulated first.
- Bilinear (every refined face is a quad): centroids, midpoints, vertices kept.
- Sharpness: an edge is sharp when it is a boundary edge, a non-manifold edge (more than two
  faces) or an authored crease of sharpness >= 1; below 1 its edge point blends the smooth
  and sharp rules by the sharpness. A vertex with two sharp edges follows the crease rule
  (6 v + a + b) / 8 (a, b: the far ends of those edges), one with more, or an authored corner,
  stays put. Authored sharpness drops by 1 per level (OpenSubdiv's uniform crease method;
  10 and above is infinitely sharp), and a vertex whose rule changes from one level to the
  next blends the two rules by the mean of the sharpness values that reach 0 (OpenSubdiv's
  fractional weight).
- Boundaries (``interpolateBoundary``): ``edgeAndCorner`` (USD's default) makes boundary edges
  sharp and a boundary vertex of a single face a sharp corner; ``edgeOnly`` makes the edges
  sharp only.

Refined faces keep the orientation (winding) of their cage face. Face-varying data is
interpolated linearly inside each face, which is what OpenSubdiv's
``faceVaryingLinearInterpolation`` rules give for data without shared indices; indexed
face-varying data with smooth interpolation is approximated (the reader warns).

Each level multiplies the number of faces by about 4 (a Catmull–Clark cage of P polygons with
C corners has C quads after one level, 4^(k-1) C after k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

SCHEMES: tuple[str, ...] = ("catmullClark", "loop", "bilinear")
BOUNDARY_RULES: tuple[str, ...] = ("edgeAndCorner", "edgeOnly")
# Level of `gi_bench.usd.read_usd` unless told otherwise: 16x the faces of the cage, close to
# the limit surface (positions off by about 1/16 of the cage's distance to it) at a cost a
# scene of a few thousand cage faces per object bears. 0 reads the control cage.
DEFAULT_SUBDIVISION_LEVEL = 2
MAX_SUBDIVISION_LEVEL = 6  # 4096x the faces of the cage
INFINITELY_SHARP = 10.0  # OpenSubdiv's Sdc::Crease::SHARPNESS_INFINITE

_SMOOTH, _CREASE, _CORNER = 0, 1, 2


@dataclass(frozen=True)
class Refinement:
    """A cage's topology refined to some level, and the maps of cage data onto it."""

    counts: np.ndarray         # [F'] int64 vertices of each refined face (4, or 3 for Loop)
    fvi: np.ndarray            # [C'] int64 face-vertex indices into the refined points
    parent: np.ndarray         # [F'] int64 cage face of each refined face
    # the maps of one level each, applied in order (cheaper than their product):
    vertex: tuple[sparse.csr_matrix, ...]   # [V_k+1, V_k] smooth rules (points, vertex primvars)
    varying: tuple[sparse.csr_matrix, ...]  # [V_k+1, V_k] linear rules (varying primvars)
    corner: tuple[sparse.csr_matrix, ...]   # [C_k+1, C_k] face-varying data, linear inside each face
    num_points: int
    cage_points: int
    cage_faces: int
    cage_corners: int

    def points(self, points: np.ndarray) -> np.ndarray:
        """[V', 3] refined positions (float64 arithmetic, the input's dtype back)."""
        return _apply(self.vertex, points).astype(np.asarray(points).dtype)

    def primvar(self, values: np.ndarray, interpolation: str) -> np.ndarray:
        """Cage values of a primvar of this `interpolation` -> the refined mesh's values (float64)."""
        if interpolation == "vertex":
            return _apply(self.vertex, values)
        if interpolation == "varying":
            return _apply(self.varying, values)
        if interpolation == "faceVarying":
            return _apply(self.corner, values)
        values = np.asarray(values, np.float64)
        if interpolation == "uniform":
            return values[self.parent]
        return values  # constant


def _apply(steps: tuple[sparse.csr_matrix, ...], values: np.ndarray) -> np.ndarray:
    out = np.asarray(values, np.float64)
    for m in steps:
        out = m @ out
    return np.asarray(out)


def refine(counts: np.ndarray, fvi: np.ndarray, num_points: int, scheme: str, level: int, *,
           face_mask: np.ndarray | None = None, boundary: str = "edgeAndCorner",
           creases: tuple[np.ndarray, np.ndarray] | None = None,
           corners: tuple[np.ndarray, np.ndarray] | None = None) -> Refinement:
    """Refine a polygon cage ``level`` times with ``scheme`` (see the module docstring for the rules).

    counts [F] and fvi [C] are the cage's faces (USD's faceVertexCounts/faceVertexIndices) over
    ``num_points`` vertices; ``face_mask`` [F] leaves faces out of the topology (as are those with fewer than 3
    vertices or a `degenerate_faces` edge);
    ``creases`` = (edges [K, 2] vertex pairs, sharpness [K]) and ``corners`` = (vertex indices
    [K], sharpness [K]) are the authored sharpness. Stencil columns, ``parent`` and the corner map
    index the full cage, masked faces included.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"unknown subdivision scheme {scheme!r}; expected one of {SCHEMES}")
    if boundary not in BOUNDARY_RULES:
        raise ValueError(f"unknown boundary rule {boundary!r}; expected one of {BOUNDARY_RULES}")
    if level < 0:
        raise ValueError(f"level must be >= 0, got {level}")
    counts = np.asarray(counts, np.int64)
    fvi = np.asarray(fvi, np.int64)
    nv = int(num_points)
    cage_faces, cage_corners = len(counts), len(fvi)
    offsets = np.zeros(len(counts), np.int64)
    if len(counts) > 1:
        np.cumsum(counts[:-1], out=offsets[1:])
    mask = (counts >= 3) & ~degenerate_faces(counts, fvi)
    if face_mask is not None:
        mask &= np.asarray(face_mask, bool)
    kept = np.nonzero(mask)[0]
    kept_corners = np.nonzero(np.repeat(mask, counts))[0]
    parent = kept
    counts_k, fvi_k = counts[kept], fvi[kept_corners]
    corner_map = _selection(kept_corners, cage_corners)
    if scheme == "loop" and np.any(counts_k != 3):
        tri_corners, tri_face = _fan(counts_k)
        tri_corners = tri_corners.reshape(-1)
        fvi_k = fvi_k[tri_corners]
        counts_k = np.full(len(tri_face), 3, np.int64)
        parent = parent[tri_face]
        corner_map = _selection(tri_corners, len(kept_corners)) @ corner_map

    edge_sharp = _crease_table(creases, nv)
    vertex_sharp = np.zeros(nv)
    if corners is not None and len(corners[0]):
        idx = np.asarray(corners[0], np.int64)
        ok = (idx >= 0) & (idx < nv)
        np.maximum.at(vertex_sharp, idx[ok], np.asarray(corners[1], np.float64)[ok])

    vertex: list[sparse.csr_matrix] = []
    varying: list[sparse.csr_matrix] = []
    corner: list[sparse.csr_matrix] = [corner_map.tocsr()]
    for _ in range(level):
        step = _Step(counts_k, fvi_k, nv, scheme, boundary, edge_sharp, vertex_sharp)
        for maps, m in ((vertex, step.vertex), (varying, step.varying), (corner, step.corner)):
            m = m.tocsr()
            m.eliminate_zeros()
            maps.append(m)
        parent = parent[step.parent]
        counts_k, fvi_k, nv = step.counts, step.fvi, step.num_points
        edge_sharp, vertex_sharp = step.child_edge_sharp, step.child_vertex_sharp
    return Refinement(counts=counts_k, fvi=fvi_k, parent=parent, vertex=tuple(vertex), varying=tuple(varying),
                      corner=tuple(corner), num_points=nv, cage_points=int(num_points), cage_faces=cage_faces,
                      cage_corners=cage_corners)


def degenerate_faces(counts: np.ndarray, fvi: np.ndarray) -> np.ndarray:
    """[F] bool: faces with an edge from a vertex to itself (the same index at two consecutive corners)."""
    counts = np.asarray(counts, np.int64)
    fvi = np.asarray(fvi, np.int64)
    offsets = np.zeros(len(counts), np.int64)
    if len(counts) > 1:
        np.cumsum(counts[:-1], out=offsets[1:])
    face = np.repeat(np.arange(len(counts)), counts)
    local = np.arange(len(fvi)) - offsets[face]
    nxt = np.where(local == counts[face] - 1, offsets[face], np.arange(len(fvi)) + 1)
    return np.bincount(face, weights=fvi == fvi[nxt], minlength=len(counts)) > 0


def vertex_normals(points: np.ndarray, counts: np.ndarray, fvi: np.ndarray) -> np.ndarray:
    """[V, 3] float32 unit normals: the sum of the vector areas of each vertex's polygons (winding order).

    A vertex of no polygon, or of polygons of zero area, gets a zero normal.
    """
    p = np.asarray(points, np.float64)
    counts = np.asarray(counts, np.int64)
    fvi = np.asarray(fvi, np.int64)
    if len(counts) and np.all(counts == 4):  # a refined Catmull-Clark mesh: the diagonals' cross product
        q = p[fvi.reshape(-1, 4)]
        area = np.cross(q[:, 2] - q[:, 0], q[:, 3] - q[:, 1])
    else:
        corners, face = _fan(counts)
        tri = fvi[corners]
        cross = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
        area = np.stack([np.bincount(face, weights=cross[:, c], minlength=len(counts)) for c in range(3)], axis=1)
    corner_area = np.repeat(area, counts, axis=0)
    acc = np.stack([np.bincount(fvi, weights=corner_area[:, c], minlength=len(p)) for c in range(3)], axis=1)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.divide(acc, length, out=np.zeros_like(acc), where=length > 0).astype(np.float32)


# --- one level ---------------------------------------------------------------------------------


def _selection(rows_to_cols: np.ndarray, num_cols: int) -> sparse.csr_matrix:
    n = len(rows_to_cols)
    return sparse.csr_matrix((np.ones(n), (np.arange(n), rows_to_cols)), shape=(n, num_cols))


def _fan(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fan triangles (v0, vk, vk+1) of polygons: corner indices [T, 3] and the polygon of each [T]."""
    counts = np.asarray(counts, np.int64)
    offsets = np.zeros(len(counts), np.int64)
    if len(counts) > 1:
        np.cumsum(counts[:-1], out=offsets[1:])
    ntri = np.maximum(counts - 2, 0)
    face = np.repeat(np.arange(len(counts)), ntri)
    k = np.arange(int(ntri.sum()), dtype=np.int64) - np.repeat(np.cumsum(ntri) - ntri, ntri) + 1
    base = offsets[face]
    return np.stack([base, base + k, base + k + 1], axis=1), face


def _crease_table(creases: tuple[np.ndarray, np.ndarray] | None, nv: int) -> tuple[np.ndarray, np.ndarray]:
    """Authored edge sharpness as (sorted edge keys lo * nv + hi, sharpness)."""
    if creases is None or len(creases[0]) == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    edges = np.asarray(creases[0], np.int64).reshape(-1, 2)
    sharp = np.asarray(creases[1], np.float64).reshape(-1)
    ok = (edges >= 0).all(axis=1) & (edges < nv).all(axis=1) & (edges[:, 0] != edges[:, 1]) & (sharp > 0)
    edges, sharp = edges[ok], sharp[ok]
    keys = edges.min(axis=1) * nv + edges.max(axis=1)
    order = np.argsort(keys, kind="stable")
    keys, sharp = keys[order], sharp[order]
    uniq, first = np.unique(keys, return_index=True)
    return uniq, np.maximum.reduceat(sharp, first) if len(sharp) else sharp


def _decrement(sharp: np.ndarray) -> np.ndarray:
    return np.where(sharp >= INFINITELY_SHARP, sharp, np.maximum(sharp - 1.0, 0.0))


def _adjacency(ev: np.ndarray, nv: int) -> sparse.csr_matrix:
    """[V, V] 1 where one of the edges ``ev`` [E, 2] joins two vertices."""
    rows = np.concatenate([ev[:, 0], ev[:, 1]])
    cols = np.concatenate([ev[:, 1], ev[:, 0]])
    return sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(nv, nv))


def _diag(values: np.ndarray) -> sparse.csr_matrix:
    return sparse.diags(np.asarray(values, np.float64), format="csr")


class _Step:
    """One level of refinement: child topology, stencils and child sharpness."""

    def __init__(self, counts: np.ndarray, fvi: np.ndarray, nv: int, scheme: str, boundary: str,
                 edge_sharp: tuple[np.ndarray, np.ndarray], vertex_sharp: np.ndarray) -> None:
        nf, nc = len(counts), len(fvi)
        offsets = np.zeros(nf, np.int64)
        if nf > 1:
            np.cumsum(counts[:-1], out=offsets[1:])
        face = np.repeat(np.arange(nf), counts)
        local = np.arange(nc) - offsets[face]
        nxt = np.where(local == counts[face] - 1, offsets[face], np.arange(nc) + 1)
        prv = np.where(local == 0, offsets[face] + counts[face] - 1, np.arange(nc) - 1)
        a, b = fvi, fvi[nxt]
        keys = np.minimum(a, b) * nv + np.maximum(a, b)
        ukeys, eoc = np.unique(keys, return_inverse=True)  # edge of each corner (corner -> next corner)
        eoc = eoc.reshape(-1)
        ne = len(ukeys)
        ev = np.stack([ukeys // nv, ukeys % nv], axis=1)
        faces_of_edge = np.bincount(eoc, minlength=ne)

        # sharpness: authored creases, then boundary and non-manifold edges infinitely sharp
        auth = np.zeros(ne)
        ckeys, csharp = edge_sharp
        if len(ckeys):
            pos = np.searchsorted(ckeys, ukeys)
            hit = pos < len(ckeys)
            hit[hit] = ckeys[pos[hit]] == ukeys[hit]
            auth[hit] = csharp[pos[hit]]
        sharp = auth.copy()
        sharp[faces_of_edge != 2] = INFINITELY_SHARP
        vsharp = np.asarray(vertex_sharp, np.float64).copy()
        faces_of_vertex = np.bincount(fvi, minlength=nv)
        on_boundary = np.bincount(ev[faces_of_edge == 1].reshape(-1), minlength=nv) > 0
        if boundary == "edgeAndCorner":
            vsharp[on_boundary & (faces_of_vertex == 1)] = INFINITELY_SHARP
        child_sharp = _decrement(sharp)
        child_vsharp = _decrement(vsharp)

        # EV: [E, V] both end points
        ev_rows = np.repeat(np.arange(ne), 2)
        EV = sparse.csr_matrix((np.ones(2 * ne), (ev_rows, ev.reshape(-1))), shape=(ne, nv))
        midpoint = 0.5 * EV
        valence = np.bincount(ev.reshape(-1), minlength=nv).astype(np.float64)

        # face points (CC, bilinear): centroids
        Wf = sparse.csr_matrix((1.0 / counts[face], (face, fvi)), shape=(nf, nv))

        if scheme == "bilinear":
            edge_pts = midpoint
            vertex_pts = sparse.identity(nv, format="csr")
        else:
            if scheme == "catmullClark":
                EF = sparse.csr_matrix((np.ones(nc), (eoc, face)), shape=(ne, nf))
                smooth_e = 0.25 * EV + 0.25 * (EF @ Wf)
                smooth_v = self._cc_smooth_vertex(fvi, face, nv, valence, faces_of_vertex, ev, Wf)
            else:  # loop: the vertex opposite each corner's edge is the previous corner's
                EO = sparse.csr_matrix((np.full(nc, 0.125), (eoc, fvi[prv])), shape=(ne, nv))
                smooth_e = 0.375 * EV + EO
                smooth_v = self._loop_smooth_vertex(nv, valence, ev)
            # sharpness >= 1: midpoint; in (0, 1): blend
            w_smooth = np.clip(1.0 - sharp, 0.0, 1.0)
            edge_pts = _diag(w_smooth) @ smooth_e + _diag(1.0 - w_smooth) @ midpoint
            vertex_pts = self._vertex_points(nv, ev, sharp, child_sharp, vsharp, child_vsharp, smooth_v)

        if scheme == "loop":
            self.vertex = sparse.vstack([vertex_pts, edge_pts], format="csr")
            self.varying = sparse.vstack([sparse.identity(nv, format="csr"), midpoint], format="csr")
            e_next, e_prev = nv + eoc, nv + eoc[prv]
            corner_tris = np.stack([fvi, e_next, e_prev], axis=1).reshape(nf, 3, 3)
            centre = (nv + eoc).reshape(nf, 1, 3)
            self.fvi = np.concatenate([corner_tris, centre], axis=1).reshape(-1)
            self.counts = np.full(4 * nf, 3, np.int64)
            self.parent = np.repeat(np.arange(nf), 4)
            # face-varying: corner triangles (c, mid(c, next), mid(prev, c)), then the centre
            rows, cols, vals = [], [], []
            c = np.arange(nc)
            child = 12 * (c // 3) + 3 * (c % 3)  # first child corner of corner c's triangle
            centre_row = 12 * (c // 3) + 9 + (c % 3)  # centre corner k sits on edge k (corner k -> next)
            for r, cc, v in ((child, c, 1.0), (child + 1, c, 0.5), (child + 1, nxt, 0.5),
                             (child + 2, prv, 0.5), (child + 2, c, 0.5),
                             (centre_row, c, 0.5), (centre_row, nxt, 0.5)):
                rows.append(r)
                cols.append(cc)
                vals.append(np.full(nc, v))
            self.corner = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                            shape=(4 * nc, nc))
            self.num_points = nv + ne
        else:
            self.vertex = sparse.vstack([vertex_pts, edge_pts, Wf], format="csr")
            self.varying = sparse.vstack([sparse.identity(nv, format="csr"), midpoint, Wf], format="csr")
            self.fvi = np.stack([fvi, nv + eoc, np.full(nc, nv + ne) + face, nv + eoc[prv]], axis=1).reshape(-1)
            self.counts = np.full(nc, 4, np.int64)
            self.parent = face
            c = np.arange(nc)
            rows = [4 * c, 4 * c + 1, 4 * c + 1, 4 * c + 3, 4 * c + 3]
            cols = [c, c, nxt, prv, c]
            vals = [np.ones(nc), np.full(nc, 0.5), np.full(nc, 0.5), np.full(nc, 0.5), np.full(nc, 0.5)]
            # the face-point corner: the mean of all corners of the face
            CF = sparse.csr_matrix((np.ones(nc), (c, face)), shape=(nc, nf))
            FC = sparse.csr_matrix((1.0 / counts[face], (face, c)), shape=(nf, nc))
            mean = (CF @ FC).tocoo()
            rows.append(4 * mean.row.astype(np.int64) + 2)
            cols.append(mean.col.astype(np.int64))
            vals.append(mean.data)
            self.corner = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                            shape=(4 * nc, nc))
            self.num_points = nv + ne + nf

        # child sharpness: each authored crease edge splits into two halves around its edge point
        carried = np.nonzero(_decrement(auth) > 0)[0]
        n_child = self.num_points
        mid_index = nv + carried
        halves = np.concatenate([np.stack([ev[carried, 0], mid_index], 1), np.stack([ev[carried, 1], mid_index], 1)])
        hkeys = halves.min(axis=1) * n_child + halves.max(axis=1)
        hsharp = np.tile(_decrement(auth)[carried], 2)
        order = np.argsort(hkeys)
        self.child_edge_sharp = (hkeys[order], hsharp[order])
        self.child_vertex_sharp = np.concatenate([_decrement(np.asarray(vertex_sharp, np.float64)),
                                                  np.zeros(n_child - nv)])

    @staticmethod
    def _cc_smooth_vertex(fvi, face, nv, valence, faces_of_vertex, ev, Wf) -> sparse.csr_matrix:
        """((n - 2) v + Σ neighbours / n + Σ face points / n_f) / n."""
        n = np.maximum(valence, 1.0)
        nfv = np.maximum(faces_of_vertex.astype(np.float64), 1.0)
        adjacency = _adjacency(ev, nv)
        VF = sparse.csr_matrix((np.ones(len(fvi)), (fvi, face)), shape=(nv, Wf.shape[0]))
        out = (_diag((n - 2.0) / n) + _diag(1.0 / (n * n)) @ adjacency + _diag(1.0 / (n * nfv)) @ (VF @ Wf))
        isolated = valence == 0
        if isolated.any():
            out = _diag(~isolated) @ out + _diag(isolated.astype(np.float64))
        return out.tocsr()

    @staticmethod
    def _loop_smooth_vertex(nv, valence, ev) -> sparse.csr_matrix:
        """(1 - n β) v + β Σ neighbours with Loop's β(n)."""
        n = np.maximum(valence, 1.0)
        cos = np.cos(2.0 * np.pi / n)
        beta = (0.625 - (0.375 + 0.25 * cos) ** 2) / n
        beta[valence == 0] = 0.0
        return (_diag(1.0 - valence * beta) + _diag(beta) @ _adjacency(ev, nv)).tocsr()

    @staticmethod
    def _vertex_points(nv, ev, sharp, child_sharp, vsharp, child_vsharp, smooth_v) -> sparse.csr_matrix:
        """Vertex points by rule (smooth, crease, corner), blended where the rule changes between levels."""

        def crease_matrix(edge_is_sharp: np.ndarray) -> tuple[np.ndarray, sparse.csr_matrix]:
            e = ev[edge_is_sharp]
            count = np.bincount(e.reshape(-1), minlength=nv)
            rows = np.concatenate([e[:, 0], e[:, 1]])
            cols = np.concatenate([e[:, 1], e[:, 0]])
            adj = sparse.csr_matrix((np.full(len(rows), 0.125), (rows, cols)), shape=(nv, nv))
            return count, (_diag(np.full(nv, 0.75)) + adj).tocsr()

        k_parent, crease_parent = crease_matrix(sharp > 0)
        k_child, crease_child = crease_matrix(child_sharp > 0)
        rule_p = np.where((vsharp > 0) | (k_parent > 2), _CORNER, np.where(k_parent == 2, _CREASE, _SMOOTH))
        rule_c = np.where((child_vsharp > 0) | (k_child > 2), _CORNER, np.where(k_child == 2, _CREASE, _SMOOTH))
        # fractional weight: mean parent sharpness of the edges (and the vertex) that reach 0
        trans = (sharp > 0) & (child_sharp <= 0)
        t_sum = np.bincount(ev[trans].reshape(-1), weights=np.repeat(sharp[trans], 2), minlength=nv).astype(np.float64)
        t_cnt = np.bincount(ev[trans].reshape(-1), minlength=nv).astype(np.float64)
        vtrans = (vsharp > 0) & (child_vsharp <= 0)
        t_sum += np.where(vtrans, vsharp, 0.0)
        t_cnt += vtrans
        w = np.minimum(np.divide(t_sum, t_cnt, out=np.zeros(nv), where=t_cnt > 0), 1.0)
        same = rule_p == rule_c
        c_smooth = (rule_p == _SMOOTH) + (~same & (rule_c == _SMOOTH)) * (1.0 - w)
        c_crease_p = ((rule_p == _CREASE) & same) + ((rule_p == _CREASE) & ~same) * w
        c_crease_c = ((rule_p == _CORNER) & (rule_c == _CREASE)) * (1.0 - w)
        c_corner = ((rule_p == _CORNER) & same) + ((rule_p == _CORNER) & ~same) * w
        identity = sparse.identity(nv, format="csr")
        out = (_diag(c_smooth) @ smooth_v + _diag(c_crease_p) @ crease_parent + _diag(c_crease_c) @ crease_child
               + _diag(c_corner) @ identity)
        return out.tocsr()
