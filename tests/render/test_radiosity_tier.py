"""Multi-bounce tier of the estimator: a coloured closed box against an independent finite-element radiosity solution.

The box (2 × 1.5 × 1.25 m, every wall a different colour, a rectangular light set into the ceiling) is Lambertian
and convex, so radiosity with exact point-to-polygon form factors (tests/helpers/radiosity.py) converges to the
exact answer as the patches shrink. Two patch sizes bound its discretization error; the probe-ray estimator must
agree with the finer solution within 4 of its own standard errors plus that bound, at points on every wall where
from a fifth to all of the irradiance (per channel; the ceiling sees the light edge-on) arrives after two or more
bounces.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.analytic import rect_form_factor
from helpers.mitsuba_scenes import rect, tangent_frame
from helpers.radiosity import box_walls, form_factors, irradiance, patches, point_to_polygon, solve

from gi_bench.render.backend import load_mitsuba
from gi_bench.render.estimator import estimate_irradiance

mi, _dr, _INFO = load_mitsuba()

SIZE = (2.0, 1.5, 1.25)
ALBEDO = {"floor": (0.6, 0.55, 0.5), "ceiling": (0.8, 0.8, 0.8), "y0": (0.7, 0.25, 0.2), "y1": (0.2, 0.65, 0.25),
          "x0": (0.5, 0.5, 0.7), "x1": (0.75, 0.7, 0.6)}
LIGHT_X, LIGHT_Y = (0.75, 1.25), (0.5, 1.0)  # the light in the ceiling plane (on both patch grids)
LIGHT_RADIANCE = (6.0, 5.0, 4.0)
PATCH_SIZES = (0.25, 0.125)  # metres: the two discretizations


def _radiosity_light():
    X, Y, _ = SIZE  # the ceiling wall runs u along Y and v along X (box_walls)
    return ("ceiling", (LIGHT_Y[0] / Y, LIGHT_Y[1] / Y), (LIGHT_X[0] / X, LIGHT_X[1] / X), LIGHT_RADIANCE)


def _rect_between(lo, hi, normal, albedo, radiance=None) -> dict:
    """`rect` of the axis-aligned rectangle with corners lo, hi (one coordinate equal), facing `normal`."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    u, v, _ = tangent_frame(normal)
    d = hi - lo
    return rect((lo + hi) / 2, normal, abs(d @ u) / 2, abs(d @ v) / 2, albedo, radiance)


def _mitsuba_box():
    X, Y, Z = SIZE
    (x0, x1), (y0, y1) = LIGHT_X, LIGHT_Y
    d = {"type": "scene"}
    for w in box_walls(SIZE, ALBEDO):
        if w.name == "ceiling":
            continue
        o = np.asarray(w.origin, float)
        d[w.name] = _rect_between(o, o + np.asarray(w.u) + np.asarray(w.v), w.normal, w.albedo)
    down = (0, 0, -1)
    ring = [((0, 0), (x0, Y)), ((x1, 0), (X, Y)), ((x0, 0), (x1, y0)), ((x0, y1), (x1, Y))]
    for k, ((a, b), (c, e)) in enumerate(ring):
        d[f"ceiling{k}"] = _rect_between((a, b, Z), (c, e, Z), down, ALBEDO["ceiling"])
    d["light"] = _rect_between((x0, y0, Z), (x1, y1, Z), down, 0.0, LIGHT_RADIANCE)  # lights do not reflect
    return mi.load_dict(d)


def _query_points(per_wall: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """Points on every wall (the ceiling outside the light), kept 15 % of each extent away from the edges."""
    ps, ns = [], []
    for w in box_walls(SIZE, ALBEDO):
        o, u, v = (np.asarray(a, float) for a in (w.origin, w.u, w.v))
        k = 0
        while k < per_wall:
            s, t = rng.uniform(0.15, 0.85, 2)
            p = o + s * u + t * v
            if w.name == "ceiling" and LIGHT_X[0] - 0.1 < p[0] < LIGHT_X[1] + 0.1 \
                    and LIGHT_Y[0] - 0.1 < p[1] < LIGHT_Y[1] + 0.1:
                continue
            ps.append(p)
            ns.append(w.normal)
            k += 1
    return np.array(ps), np.array(ns)


# --- the reference itself ------------------------------------------------------------------------


def test_point_to_polygon_matches_the_closed_form():
    poly = np.array([[[-0.5, -0.25, 1.0], [0.5, -0.25, 1.0], [0.5, 0.25, 1.0], [-0.5, 0.25, 1.0]]])
    for px, py in [(0.0, 0.0), (0.3, 0.1), (0.8, 0.0), (5.0, 3.0)]:
        f = point_to_polygon(np.array([[px, py, 0.0]]), np.array([[0.0, 0.0, 1.0]]), poly)[0, 0]
        assert f == pytest.approx(rect_form_factor(px, py, -0.5, 0.5, -0.25, 0.25, 1.0), rel=1e-10)


def test_form_factors_close_and_a_furnace_box_is_exact():
    """Every row of F sums to 1 in the closed box; with every wall emitting Le at albedo a, E = π Le / (1 − a)."""
    walls = box_walls(SIZE, {k: (0.5, 0.5, 0.5) for k in ALBEDO})
    p = patches(walls, PATCH_SIZES[0], None, order=2)
    p.exitance[:] = math.pi  # Le = 1 everywhere, and every patch reflects
    f = form_factors(p)
    assert np.allclose(f.sum(axis=1), 1.0, atol=1e-9)
    pts, nrm = _query_points(2, np.random.default_rng(3))
    e = irradiance(p, solve(p), pts, nrm)
    assert np.allclose(e, math.pi / (1 - 0.5), rtol=1e-9)


# --- the estimator against it --------------------------------------------------------------------


@pytest.mark.slow
def test_coloured_box_matches_finite_element_radiosity():
    pts, nrm = _query_points(4, np.random.default_rng(0))
    light = _radiosity_light()
    walls = box_walls(SIZE, ALBEDO)
    solutions = []
    for h in PATCH_SIZES:
        p = patches(walls, h, light, order=2)
        solutions.append(irradiance(p, solve(p), pts, nrm))
    coarse, fine = solutions
    discretization = np.abs(fine - coarse)  # first order: bounds the fine solution's own error
    direct = irradiance(p, solve(p, bounces=0), pts, nrm)

    est = estimate_irradiance(_mitsuba_box(), pts, nrm, target_rel_error=0.004, min_spp=1024, max_spp=1 << 17,
                              seed=11)
    assert est.valid.all(), est.reject_counts()
    tolerance = 4 * est.stderr + discretization
    worst = np.abs(est.irradiance - fine) / tolerance
    assert worst.max() <= 1.0, (worst.max(), est.irradiance[np.argmax(worst.max(axis=1))])
    # the test has power: a 3 % bias, or forgetting the bounces after the first, would fail it
    assert (tolerance / fine).max() < 0.03
    assert (np.abs(direct - fine) > tolerance).all()
    assert ((fine - direct) / fine).min() > 0.2  # at least a fifth of every channel at every point is indirect
