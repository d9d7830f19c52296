"""An independent finite-element radiosity solution of a closed, convex, Lambertian box: the reference of the
multi-bounce tier of the estimator tests.

Every wall of the box [0, X] × [0, Y] × [0, Z] is cut into square-ish patches of constant radiosity (RGB). In a
convex enclosure every patch sees every other one whole, so the form factors need no visibility: the factor from a
point to a polygon is Lambert's exact contour formula, and a patch-to-patch factor is that formula averaged over the
receiving patch by Gauss-Legendre quadrature. The radiosity equation ``B = E + ρ F B`` (E: emitted exitance π·Le of
the light patches, which do not reflect) is solved directly, and the irradiance at a query point is the exact gather
``E(x) = Σ_j F(x → j) B_j``. Two patch sizes bound the discretization error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Wall:
    """An inward-facing wall: the rectangle origin + [0, 1]·u + [0, 1]·v, whose normal cross(u, v) points inside."""

    name: str
    origin: tuple[float, float, float]
    u: tuple[float, float, float]
    v: tuple[float, float, float]
    albedo: tuple[float, float, float]

    @property
    def normal(self) -> np.ndarray:
        n = np.cross(self.u, self.v)
        return n / np.linalg.norm(n)


def box_walls(size: tuple[float, float, float], albedo: dict[str, tuple[float, float, float]]) -> list[Wall]:
    """The six inward-facing walls of the box [0, X] × [0, Y] × [0, Z] (albedo by wall name)."""
    X, Y, Z = size
    return [
        Wall("floor", (0, 0, 0), (X, 0, 0), (0, Y, 0), albedo["floor"]),
        Wall("ceiling", (0, 0, Z), (0, Y, 0), (X, 0, 0), albedo["ceiling"]),
        Wall("y0", (0, 0, 0), (0, 0, Z), (X, 0, 0), albedo["y0"]),
        Wall("y1", (0, Y, 0), (X, 0, 0), (0, 0, Z), albedo["y1"]),
        Wall("x0", (0, 0, 0), (0, Y, 0), (0, 0, Z), albedo["x0"]),
        Wall("x1", (X, 0, 0), (0, 0, Z), (0, Y, 0), albedo["x1"]),
    ]


@dataclass
class Patches:
    corners: np.ndarray  # [P, 4, 3] counter-clockwise seen from inside (the side the normal points to)
    normal: np.ndarray  # [P, 3]
    wall: np.ndarray  # [P] index of the wall
    albedo: np.ndarray  # [P, 3]
    exitance: np.ndarray  # [P, 3] emitted exitance π·Le (light patches), else 0
    quadrature: np.ndarray  # [P, Q, 3] quadrature points on each patch
    weights: np.ndarray  # [Q] quadrature weights (sum 1)


def _cells(length: float, h: float) -> np.ndarray:
    n = max(1, round(length / h))
    return np.linspace(0.0, 1.0, n + 1)


def patches(walls: list[Wall], h: float, light: tuple[str, tuple[float, float], tuple[float, float], tuple] | None,
            order: int = 3) -> Patches:
    """Cut each wall into cells of about h × h. `light`: (wall name, (s0, s1), (t0, t1), radiance RGB): the cells
    of that wall inside [s0, s1] × [t0, t1] (fractions along u and v; they must fall on cell boundaries) emit
    `radiance` and reflect nothing."""
    g, w = np.polynomial.legendre.leggauss(order)
    g = (g + 1) / 2
    w = np.outer(w, w).ravel() / 4
    corners, normals, wall_ids, albedo, exitance, quad = [], [], [], [], [], []
    for k, wall in enumerate(walls):
        o, u, v = (np.asarray(a, float) for a in (wall.origin, wall.u, wall.v))
        su, sv = _cells(np.linalg.norm(u), h), _cells(np.linalg.norm(v), h)
        for a0, a1 in zip(su[:-1], su[1:], strict=True):
            for b0, b1 in zip(sv[:-1], sv[1:], strict=True):
                c = [o + a0 * u + b0 * v, o + a1 * u + b0 * v, o + a1 * u + b1 * v, o + a0 * u + b1 * v]
                corners.append(c)
                normals.append(wall.normal)
                wall_ids.append(k)
                lit = (light is not None and light[0] == wall.name and light[1][0] - 1e-9 <= a0
                       and a1 <= light[1][1] + 1e-9 and light[2][0] - 1e-9 <= b0 and b1 <= light[2][1] + 1e-9)
                albedo.append((0.0, 0.0, 0.0) if lit else wall.albedo)
                exitance.append(np.pi * np.asarray(light[3], float) if lit else np.zeros(3))
                s, t = a0 + (a1 - a0) * g, b0 + (b1 - b0) * g
                quad.append([o + si * u + ti * v for si in s for ti in t])
    return Patches(np.array(corners), np.array(normals), np.array(wall_ids), np.array(albedo, float),
                   np.array(exitance), np.array(quad), w)


def point_to_polygon(points: np.ndarray, normals: np.ndarray, polygons: np.ndarray) -> np.ndarray:
    """[M, P] exact form factors from differential areas (points [M, 3] facing normals [M, 3]) to whole convex
    polygons [P, V, 3] in front of them (Lambert: F = 1/(2π) Σ_edges γ_e n · (r_e × r_e+1)/|r_e × r_e+1|)."""
    r = polygons[None, :, :, :] - points[:, None, None, :]  # [M, P, V, 3]
    r /= np.linalg.norm(r, axis=-1, keepdims=True)
    r1 = np.roll(r, -1, axis=2)
    cross = np.cross(r, r1)
    norm = np.linalg.norm(cross, axis=-1)
    gamma = np.arctan2(norm, np.sum(r * r1, axis=-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        term = np.where(norm > 1e-15, gamma * np.einsum("mpvk,mk->mpv", cross, normals) / norm, 0.0)
    return np.abs(term.sum(axis=-1)) / (2 * np.pi)


def form_factors(p: Patches, chunk: int = 64) -> np.ndarray:
    """[P, P] patch-to-patch form factors (receiving patch averaged by quadrature; 0 within one wall)."""
    n, q = p.quadrature.shape[:2]
    out = np.zeros((n, n))
    for start in range(0, n, chunk):
        rows = slice(start, min(n, start + chunk))
        pts = p.quadrature[rows].reshape(-1, 3)
        nrm = np.repeat(p.normal[rows], q, axis=0)
        f = point_to_polygon(pts, nrm, p.corners).reshape(-1, q, n)
        out[rows] = np.einsum("rqp,q->rp", f, p.weights)
    out[p.wall[:, None] == p.wall[None, :]] = 0.0  # coplanar: no exchange
    return out


def solve(p: Patches, bounces: int | None = None) -> np.ndarray:
    """[P, 3] radiosity B = E + ρ F B (exactly, or truncated after `bounces` reflections)."""
    f = form_factors(p)
    b = np.zeros_like(p.exitance)
    for c in range(3):
        if bounces is None:
            b[:, c] = np.linalg.solve(np.eye(len(f)) - p.albedo[:, c:c + 1] * f, p.exitance[:, c])
        else:
            term = p.exitance[:, c].copy()
            b[:, c] = term
            for _ in range(bounces):
                term = p.albedo[:, c] * (f @ term)
                b[:, c] += term
    return b


def irradiance(p: Patches, radiosity: np.ndarray, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """[M, 3] irradiance at points on the walls: the exact gather of the piecewise-constant radiosity (W/m²)."""
    f = point_to_polygon(np.asarray(points, float), np.asarray(normals, float), p.corners)
    own = np.abs(np.einsum("mk,pk->mp", normals, p.normal) - 1.0) < 1e-9
    own &= np.abs(np.einsum("mpk,pk->mp", p.corners[None, :, 0, :] - points[:, None, :], p.normal)) < 1e-9
    f[own] = 0.0  # the point's own wall
    return f @ radiosity
