"""`faces_void`: which query points look only into empty space (nothing at all above their surface).

A point whose normal points out of the scene — a face of a closed room wound the wrong way (its normal
then points through the wall into the void), or the outside of an exterior wall — passes the probe
check (the surface is there, its front faces the normal) and the estimator returns exactly zero for it:
every path leaves the scene. Kept, it would be a black reference that no model can be blamed for
missing, the defect behind the black regions of a published dataset. The check casts `RAYS` rays from
``p + PROBE_OFFSET · n`` over the normal's hemisphere (a fixed Fibonacci pattern, cosine-distributed)
and reports the points for which every ray escapes.

`query_ground_truth` applies it only to points whose estimate is exactly zero in every channel, and
drops those that face the void with reason ``open``. A point lit by a distant light or an environment
has a non-zero estimate and is never tested, so exterior points of a sun-lit scene stay; a truly dark
corner of a closed room hits its walls and stays too (with its legitimate zero).
"""

from __future__ import annotations

import math

import numpy as np

from gi_bench.render.backend import load_mitsuba
from gi_bench.render.estimator import PROBE_OFFSET

RAYS = 32
DROP_OPEN = "open"


def hemisphere_pattern(k: int = RAYS) -> np.ndarray:
    """[k, 3] unit directions about +z: cosine-distributed, Fibonacci-spaced (deterministic)."""
    i = np.arange(k) + 0.5
    r = np.sqrt(i / k)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - r * r))])


def _frames(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t = np.cross(n, a)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return t, np.cross(n, t)


def faces_void(mi_scene, points: np.ndarray, normals: np.ndarray, rays: int = RAYS) -> np.ndarray:
    """[M] bool: every one of `rays` rays from the point's probe origin over its hemisphere hits nothing."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, bool)
    mi, dr, _ = load_mitsuba()
    n = np.asarray(normals, np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    t, b = _frames(n)
    local = hemisphere_pattern(rays)
    d = (local[None, :, 0:1] * t[:, None] + local[None, :, 1:2] * b[:, None] + local[None, :, 2:3] * n[:, None])
    o = np.repeat(p + PROBE_OFFSET * n, rays, axis=0)
    d = d.reshape(-1, 3)

    def vec(cls, a):
        return cls(*(mi.Float(np.ascontiguousarray(a[:, k], np.float32)) for k in range(3)))

    hit = mi_scene.ray_test(mi.Ray3f(vec(mi.Point3f, o), vec(mi.Vector3f, d)))
    dr.eval(hit)
    return ~np.asarray(hit.numpy(), bool).reshape(len(p), rays).any(axis=1)
