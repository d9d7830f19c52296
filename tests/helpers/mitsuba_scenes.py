"""Scenes built directly with ``mi.load_dict`` for the estimator tests: one-sided rectangles, the furnace box, a
rectangular light over a floor, and the closed 2 m room (coloured walls, a floating cube, a ceiling light), Lambertian
or glossy; plus points on their surfaces."""

from __future__ import annotations

import numpy as np

from gi_bench.render.backend import load_mitsuba

mi, _dr, _INFO = load_mitsuba()
T = mi.ScalarTransform4f


def tangent_frame(normal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, n): unit tangents with u × v = n."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    axis = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = axis - n * (axis @ n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u), n


def rgb(value) -> list[float]:
    """A Mitsuba rgb value (3 floats) from a scalar or 3 values."""
    return [float(x) for x in np.broadcast_to(value, 3)]


def rect(center, normal, half_u: float, half_v: float, albedo, radiance=None) -> dict:
    """One-sided rectangle facing `normal` with half extents along the tangents of `tangent_frame`."""
    u, v, n = tangent_frame(normal)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = u * half_u, v * half_v, n, center
    d = {"type": "rectangle", "to_world": T(m.tolist()),
         "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": rgb(albedo)}}}
    if radiance is not None:
        d["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": rgb(radiance)}}
    return d


def rect_points(center, normal, half_u: float, half_v: float, k: int, rng, margin: float = 0.1):
    """k uniform points (and their normals) on `rect(center, normal, half_u, half_v)`, kept a fraction `margin` of
    the half extents away from its edges."""
    u, v, n = tangent_frame(normal)
    s = rng.uniform(-1 + margin, 1 - margin, (k, 2))
    p = np.asarray(center, float) + s[:, :1] * half_u * u + s[:, 1:] * half_v * v
    return p, np.tile(n, (k, 1))


CUBE_FACES = [((0, 0, -1), (0, 0, 1)), ((0, 0, 1), (0, 0, -1)), ((-1, 0, 0), (1, 0, 0)),
              ((1, 0, 0), (-1, 0, 0)), ((0, -1, 0), (0, 1, 0)), ((0, 1, 0), (0, -1, 0))]


def furnace(albedo: float, radiance: float = 1.0):
    """[-1, 1]³ box of six inward-facing rectangles, all emitting `radiance` with `albedo`."""
    return mi.load_dict({"type": "scene", **{f"wall{i}": rect(c, n, 1, 1, albedo, radiance)
                                              for i, (c, n) in enumerate(CUBE_FACES)}})


def furnace_points(k_per_face: int, rng):
    ps, ns = zip(*(rect_points(c, n, 1, 1, k_per_face, rng) for c, n in CUBE_FACES), strict=True)
    return np.concatenate(ps), np.concatenate(ns)


LIGHT_HALF = (0.5, 0.25)  # half extents along x, y of the light in the form-factor scene
LIGHT_HEIGHT = 1.0
LIGHT_L = np.array([10.0, 5.0, 2.0])


def light_over_floor(radiance=LIGHT_L):
    """A one-sided rectangular light at z = LIGHT_HEIGHT facing down (black BSDF) over a big floor."""
    light = rect((0, 0, LIGHT_HEIGHT), (0, 0, -1), 1, 1, 0.0, radiance)
    u, v, n = tangent_frame((0, 0, -1))  # place the x/y half extents on the world axes
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = (LIGHT_HALF[0], 0, 0), (0, -LIGHT_HALF[1], 0), n, (0, 0, LIGHT_HEIGHT)
    light["to_world"] = T(m.tolist())
    return mi.load_dict({"type": "scene", "light": light, "floor": rect((0, 0, 0), (0, 0, 1), 20, 20, 0.5)})


ROOM = 2.0  # the closed room's side (m)
ROOM_WALLS = {  # name: (center, inward normal, albedo)
    "floor": ((1, 1, 0), (0, 0, 1), (0.6, 0.6, 0.6)),
    "ceiling": ((1, 1, 2), (0, 0, -1), (0.7, 0.7, 0.7)),
    "left": ((0, 1, 1), (1, 0, 0), (0.7, 0.2, 0.2)),
    "right": ((2, 1, 1), (-1, 0, 0), (0.2, 0.7, 0.2)),
    "back": ((1, 2, 1), (0, -1, 0), (0.5, 0.5, 0.6)),
    "front": ((1, 0, 1), (0, 1, 0), (0.5, 0.5, 0.5)),
}
ROOM_LIGHT_HALF = 0.3
BLOCK = ((1.3, 0.7, 0.5), 0.25)  # center, half size of a floating cube


def room(light_radiance: float = 8.0, with_light: bool = True, glossy: bool = False):
    """Closed 2 m box room, coloured walls, a floating cube, a ceiling light 1 cm below the ceiling.

    glossy: every wall and the cube glossy (walls principled, roughness 0.3, the left and back ones 0.3 metallic;
    the cube a rough conductor, alpha 0.2), the light then listed first (the glossy tests' scene, shape for shape).
    """
    d = {"type": "scene"}
    light = rect((1, 1, 1.99), (0, 0, -1), ROOM_LIGHT_HALF, ROOM_LIGHT_HALF, 0.0, light_radiance)
    if with_light and glossy:
        d["light"] = light
    for name, (c, n, a) in ROOM_WALLS.items():
        d[name] = rect(c, n, 1, 1, a)
        if glossy:
            d[name]["bsdf"] = {"type": "principled", "base_color": {"type": "rgb", "value": list(a)},
                               "roughness": 0.3, "metallic": 0.3 if name in ("left", "back") else 0.0}
    if with_light and not glossy:
        d["light"] = light
    (cx, cy, cz), h = BLOCK
    bsdf = ({"type": "roughconductor", "alpha": 0.2} if glossy else
            {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.4, 0.5, 0.7]}})
    d["block"] = {"type": "cube", "to_world": T().translate([cx, cy, cz]) @ T().scale(h), "bsdf": bsdf}
    return mi.load_dict(d)


def room_points(k: int, rng):
    """k points on the floor (outside the cube's footprint), walls and ceiling (outside the light's)."""
    ps, ns = [], []
    (cx, cy, _), h = BLOCK
    while sum(len(p) for p in ps) < k:
        name = rng.choice(list(ROOM_WALLS))
        c, n, _ = ROOM_WALLS[name]
        p, nn = rect_points(c, n, 1, 1, 1, rng, margin=0.05)
        if name == "floor" and abs(p[0, 0] - cx) < h + 0.05 and abs(p[0, 1] - cy) < h + 0.05:
            continue
        if name == "ceiling" and max(abs(p[0, 0] - 1), abs(p[0, 1] - 1)) < ROOM_LIGHT_HALF + 0.05:
            continue
        ps.append(p)
        ns.append(nn)
    return np.concatenate(ps), np.concatenate(ns)
