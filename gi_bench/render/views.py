"""View rasters: cameras in a scene, one query point per pixel with its ground truth, images.

`place_cameras(scene, k, rng)` puts k pinhole cameras inside rooms at eye height, clear of
every solid and wall, looking slightly down at the far part of the room or a placed piece.

`render_view(converted, camera, width, height, ...)` returns a `ViewResult`:

- **raster**: one primary ray through the centre of every pixel (pinhole; ``Camera.fov_deg``
  is the vertical field of view; ``px`` counts columns from the left, ``py`` rows from the
  top; pixel (px, py) looks through film point ((px + 0.5) / W, (py + 0.5) / H)). Every hit
  is classified (`PIXEL_CLASSES`): a hit on the front face of a scene surface is a
  query candidate ``[x y z nx ny nz albedo_r albedo_g albedo_b]`` (the hit position, the
  geometric normal of the face, the face's diffuse albedo: its diffuse colour on a glossy
  surface too), computed in float64 from the scene's
  own triangles and rounded to float32 once, so the rows are the same bits on every machine
  (Mitsuba only proposes the triangles: `exact_primary_hits`); misses,
  UsdLux light prims (they reflect nothing: not query points) and back faces are not; nor are
  non-Lambertian (glossy) surfaces with ``lambertian_only`` (class ``non_lambertian``).
- **ground truth**: `estimate_irradiance` on the candidates (the same estimators and
  settings as the scene's query points: probe rays on Lambertian surfaces, the
  BSDF-independent gather estimator on the others). Candidates it rejects (occluded, back-facing, black,
  missed) are dropped from the queries and counted, as in `gi_bench.render.ground_truth`.
- **images** ([H, W, C] float32): ``beauty`` = ``albedo · E / π + emission`` at query pixels
  and ``emission`` elsewhere, where ``emission`` is the radiance the primary ray sees on the
  hit surface (emissive meshes and the front of light prims; one-sided, as in Mitsuba). The
  shading is exact for Lambertian surfaces (``Lo = Le + ρ/π · E``); on a glossy surface it is
  the diffuse term only (the same shading a model's predicted irradiance gets; the
  conventional image below shows the full BSDF); pixels of other classes
  carry only their emission (rejected candidates on black faces are thereby exact; occluded
  ones, which need a surface within 0.5 mm, are rare and counted). AOVs from the same primary
  hits (no second renderer pass): ``albedo``, ``normal`` (geometric, from the winding;
  it points away from the camera on back faces), ``position``, ``depth`` (distance along the
  primary ray, in metres), ``emission``, ``irradiance`` and ``stderr`` (query pixels), and
  ``spp`` and ``pixel_class`` (codes of `PIXEL_CLASSES`). Pixels without a value hold 0.
- **conventional image**: ``mi.render`` of the same camera (``perspective`` sensor,
  ``fov_axis = "y"``, box pixel filter so a pixel is its area average, ``path`` integrator
  with ``max_depth = -1``, ``independent`` sampler) at ``pt_spp``, with its wall time (after a
  sync). A fresh sensor is built per call, so `mi.render`'s side effect on the sensor's sample
  count never leaks into later calls.

The raster queries, ground truth and images stay arrays in the `ViewResult`; writing them into a
scene folder is the pipeline's job (`gi_bench.pipeline.views.write_view`).
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gi_bench.render.backend import load_mitsuba
from gi_bench.render.emitters import DEFAULT_EMITTER_SAMPLING, selection_weights
from gi_bench.render.estimator import REJECT_REASONS, aligned_f32, estimate_irradiance
from gi_bench.render.mitsuba_scene import MitsubaScene, to_mitsuba
from gi_bench.scene import Ball, Box, Camera, Cylinder, Room, Scene

PIXEL_CLASSES: tuple[str, ...] = ("miss", "query", "light", "back_face", "rejected", "non_lambertian")
PIXEL_MISS, PIXEL_QUERY, PIXEL_LIGHT, PIXEL_BACK_FACE, PIXEL_REJECTED, PIXEL_NON_LAMBERTIAN = range(6)

# camera placement (metres, degrees)
EYE_HEIGHT = (1.5, 1.7)
SOLID_CLEARANCE = 0.3
WALL_CLEARANCE = 0.3
CEILING_CLEARANCE = 0.25
FOV_RANGE = (55.0, 75.0)
PITCH_RANGE = (6.0, 20.0)  # degrees below the horizon
MIN_TARGET_DISTANCE = 1.0
FREE_VIEW_DISTANCE = 0.8  # the first metres of the view axis must be in the air
CAMERA_SEPARATION = 0.75  # preferred distance between two cameras of one scene
ATTEMPTS_PER_ROOM = 300
ACROSS_ANGLE = 40.0  # degrees: a far-room target lies this close to the direction of the room centre

PT_MAX_DEPTH = -1
_VIEW_ID_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


# --- camera placement ---------------------------------------------------------------------------


def _scene_label(scene: Scene) -> str:
    md = scene.metadata or {}
    if {"preset", "seed", "index"} <= md.keys():
        return f"scene {md['preset']}/{md['seed']}/{md['index']}"
    return f"scene {md['name']!r}" if "name" in md else "the scene"


def _solid_distance(solid: Any, p: np.ndarray) -> np.ndarray:
    """[N] signed distance (negative inside; a lower bound outside for tubes) of points [N, 3]."""
    p = np.asarray(p, np.float64)
    if isinstance(solid, Box):
        c, s = math.cos(-solid.yaw), math.sin(-solid.yaw)
        d = p - np.asarray(solid.center, np.float64)
        local = np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], d[:, 2]], axis=1)
        q = np.abs(local) - np.asarray(solid.half, np.float64)
        return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    if isinstance(solid, Cylinder):
        d = p - np.asarray(solid.center, np.float64)
        r = np.hypot(d[:, 0], d[:, 1])
        q = np.stack([r - solid.radius, np.abs(d[:, 2]) - solid.half_height], axis=1)
        outer = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
        return np.maximum(outer, solid.inner_radius - r) if solid.inner_radius > 0 else outer
    if isinstance(solid, Ball):
        return np.linalg.norm(p - np.asarray(solid.center, np.float64), axis=1) - solid.radius
    # an unknown solid kind: probe its `contains` on a shell of directions (inside -> -1)
    dirs = _SHELL_DIRECTIONS
    near = np.zeros(len(p), bool)
    for radius in (0.0, 0.5 * SOLID_CLEARANCE, SOLID_CLEARANCE):
        pts = p[:, None, :] + radius * dirs[None, :, :]
        near |= np.asarray(solid.contains(pts.reshape(-1, 3))).reshape(len(p), -1).any(axis=1)
    return np.where(near, -1.0, np.inf)


def _fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = k * math.pi * (3.0 - math.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


_SHELL_DIRECTIONS = _fibonacci_sphere(64)


def _clearance(scene: Scene, p: np.ndarray) -> np.ndarray:
    """[N] distance from points [N, 3] to the nearest solid or light prim (negative: inside)."""
    p = np.atleast_2d(np.asarray(p, np.float64))
    best = np.full(len(p), np.inf)
    for solid in scene.solids:
        best = np.minimum(best, _solid_distance(solid, p))
    for light in scene.lights:
        if light.is_infinite:
            continue
        extent = math.hypot(light.width, light.height) / 2 if light.kind == "rect" else light.radius
        best = np.minimum(best, np.linalg.norm(p - light.position, axis=1) - extent)
    return best


def _inside_any_solid(scene: Scene, p: np.ndarray) -> np.ndarray:
    p = np.atleast_2d(np.asarray(p, np.float64))
    out = np.zeros(len(p), bool)
    for solid in scene.solids:
        out |= np.asarray(solid.contains(p), bool)
    return out


def _content_targets(scene: Scene, room: Room) -> np.ndarray:
    """[K, 3] centres of the solids standing in `room` (furniture parts), for cameras to look at."""
    out = []
    for solid in scene.solids:
        if not hasattr(solid, "aabb"):
            continue
        lo, hi = solid.aabb()
        c = 0.5 * (lo + hi)
        inside = room.x0 < c[0] < room.x1 and room.y0 < c[1] < room.y1
        if inside and room.floor_z < c[2] < room.floor_z + 2.0 and (hi - lo)[:2].max() < 0.8 * max(
                room.x1 - room.x0, room.y1 - room.y0):
            out.append(c)
    return np.asarray(out, np.float64).reshape(-1, 3)


def _try_camera(scene: Scene, room: Room, pieces: np.ndarray, rng: np.random.Generator, others: list[np.ndarray],
                separation: float) -> tuple[np.ndarray, np.ndarray] | None:
    """One random attempt: (position, target) or None."""
    x0, x1 = room.x0 + WALL_CLEARANCE, room.x1 - WALL_CLEARANCE
    y0, y1 = room.y0 + WALL_CLEARANCE, room.y1 - WALL_CLEARANCE
    z_hi = min(room.floor_z + EYE_HEIGHT[1], room.ceiling_z - CEILING_CLEARANCE)
    z_lo = room.floor_z + EYE_HEIGHT[0]
    if x1 <= x0 or y1 <= y0 or z_hi < z_lo:
        return None
    pos = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(z_lo, z_hi)])
    targets_far = np.stack([rng.uniform(x0, x1, 24), rng.uniform(y0, y1, 24)], axis=1)
    use_piece = rng.random() < 0.5
    pitch = math.radians(rng.uniform(*PITCH_RANGE))
    if any(np.linalg.norm(pos - o) < separation for o in others):
        return None
    if _clearance(scene, pos[None])[0] < SOLID_CLEARANCE:
        return None
    # where to look: a piece of furniture, else the far part of the room
    if use_piece and len(pieces):
        dist = np.hypot(*(pieces[:, :2] - pos[:2]).T)
        ok = np.flatnonzero(dist >= MIN_TARGET_DISTANCE + 0.5)
        look_xy = pieces[ok[int(rng.integers(len(ok)))], :2] if len(ok) else None
    else:
        look_xy = None
    if look_xy is None:
        # across the room: far candidates within ACROSS_ANGLE of the direction to the room centre
        dist = np.hypot(*(targets_far - pos[:2]).T)
        to_centre = np.array([0.5 * (room.x0 + room.x1), 0.5 * (room.y0 + room.y1)]) - pos[:2]
        good = dist >= 0.7 * dist.max()
        if np.linalg.norm(to_centre) > 0.5:
            cos = (targets_far - pos[:2]) @ to_centre / np.maximum(dist * np.linalg.norm(to_centre), 1e-9)
            good &= cos > math.cos(math.radians(ACROSS_ANGLE))
        if not good.any():
            return None
        look_xy = targets_far[np.flatnonzero(good)[0]]
    dx, dy = float(look_xy[0] - pos[0]), float(look_xy[1] - pos[1])
    horizontal = math.sqrt(dx * dx + dy * dy)  # not hypot/tan of libm: the camera's bits are the same everywhere
    if horizontal < MIN_TARGET_DISTANCE:
        return None
    target = np.array([look_xy[0], look_xy[1], pos[2] - horizontal * portable_tan(pitch)])
    target[2] = max(target[2], room.floor_z + 0.1)
    axis = (target - pos) / np.linalg.norm(target - pos)
    steps = pos + np.linspace(0.05, FREE_VIEW_DISTANCE, 16)[:, None] * axis
    if _inside_any_solid(scene, steps).any():
        return None
    return pos, target


def place_cameras(scene: Scene, k: int, rng: np.random.Generator, converted=None) -> list[Camera]:
    """k cameras inside the scene's rooms (rules: module docstring), a pure function of rng.

    A scene without rooms (third-party USD) gets `place_cameras_without_rooms` instead,
    which needs the scene's `MitsubaScene` (`converted`; made here when not given).

    Rooms with lights on are used first, round-robin from the largest; a room where no valid
    spot is found in `ATTEMPTS_PER_ROOM` draws is skipped. Every camera is at eye height
    (`EYE_HEIGHT` above the floor, below the ceiling by `CEILING_CLEARANCE`), at least
    `WALL_CLEARANCE` from the room's walls and `SOLID_CLEARANCE` from every solid and light
    prim, with its first `FREE_VIEW_DISTANCE` metres of view in the air, pitched
    `PITCH_RANGE` degrees down, fov drawn from `FOV_RANGE`. Raises ValueError naming the
    scene when no room has a valid spot.
    """
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    if k == 0:
        return []
    if not scene.rooms:
        return place_cameras_without_rooms(scene, k, rng, converted)
    lit = sorted((r for r in scene.rooms if r.lights_on), key=lambda r: (-r.area, r.index))
    dark = sorted((r for r in scene.rooms if not r.lights_on), key=lambda r: (-r.area, r.index))
    order = lit + dark
    dead: set[int] = set()
    cameras: list[Camera] = []
    placed: list[np.ndarray] = []
    pieces: dict[int, np.ndarray] = {}
    next_room = 0
    while len(cameras) < k:
        live = [r for r in order if r.index not in dead]
        live_lit = [r for r in live if r.lights_on]
        pool = live_lit or live
        if not pool:
            raise ValueError(f"{_scene_label(scene)}: no valid camera spot in any room (eye height "
                             f"{EYE_HEIGHT[0]}-{EYE_HEIGHT[1]} m, {SOLID_CLEARANCE} m clear of solids and walls)")
        room = pool[next_room % len(pool)]
        if room.index not in pieces:
            pieces[room.index] = _content_targets(scene, room)
        found = None
        for attempt in range(ATTEMPTS_PER_ROOM):
            separation = CAMERA_SEPARATION if attempt < ATTEMPTS_PER_ROOM // 2 else 0.0
            found = _try_camera(scene, room, pieces[room.index], rng, placed, separation)
            if found is not None:
                break
        if found is None:
            dead.add(room.index)
            continue
        pos, target = found
        fov = float(rng.uniform(*FOV_RANGE))
        cameras.append(Camera(name=f"camera_{len(cameras)}", position=tuple(float(v) for v in pos),
                              target=tuple(float(v) for v in target), up=(0.0, 0.0, 1.0), fov_deg=fov,
                              room=room.index))
        placed.append(pos)
        next_room += 1
    return cameras


# --- camera placement without rooms (third-party scenes) ----------------------------------------

ORBIT_FOV = 50.0  # degrees, vertical
ORBIT_ELEVATION = (15.0, 35.0)  # degrees above the horizon
ORBIT_MARGIN = 1.15  # the bounding sphere fills 1 / margin of the vertical field of view
MIN_CONTENT_FRACTION = 0.05  # of a coarse raster's pixels that must see the front of scene surfaces
INTERIOR_CONTENT_FRACTION = 0.5
AIR_RAYS = 64
COARSE = (32, 24)
ATTEMPTS_WITHOUT_ROOMS = 24


def _content_fraction(converted, camera: Camera) -> float:
    """Fraction of a coarse raster of `camera` that sees the front of a scene surface (not a light
    prim; glossy surfaces count: they are content, though they give no query pixels)."""
    dirs = pixel_directions(camera, *COARSE)
    hits = _primary_hits(converted, np.asarray(camera.position, np.float64), dirs)
    is_light = np.array([g.kind == "light" for g in converted.groups] + [False], bool)[hits.group]
    facing = np.einsum("ij,ij->i", hits.n, dirs) < 0.0
    return float((hits.valid & facing & ~is_light).mean())


def _in_open_air(converted, p: np.ndarray, clearance: float) -> bool:
    """No surface within `clearance` of p, and no ray from p meets the back of a surface
    (which it would inside a closed solid or behind a one-sided wall)."""
    dirs = _SHELL_AIR
    hits = _primary_hits(converted, p, dirs)
    facing = np.einsum("ij,ij->i", hits.n, dirs) < 0.0
    return bool(not (hits.valid & ~facing).any() and not (hits.valid & (hits.t < clearance)).any())


_SHELL_AIR = _fibonacci_sphere(AIR_RAYS)


def place_cameras_without_rooms(scene: Scene, k: int, rng: np.random.Generator, converted=None) -> list[Camera]:
    """k cameras for a scene that has no rooms (e.g. a third-party USD asset), from rng.

    First around the scene: on a sphere about the centre of the bounds, outside the
    bounding sphere (so never inside geometry), at `ORBIT_ELEVATION` above the horizon,
    evenly spread in azimuth (with jitter), looking at the centre with a `ORBIT_FOV`
    vertical field of view wide enough to frame the whole bounding sphere. A camera is
    kept when at least `MIN_CONTENT_FRACTION` of a coarse raster sees the front of a scene
    surface (not a light prim). A scene seen only from behind from outside (an interior authored with
    inward-facing walls) gets cameras inside instead: random points in the bounds that are
    in open air (`AIR_RAYS` rays see only front faces, none nearer than 2 % of the scene's
    size) looking horizontally-ish in a random direction, kept when at least
    `INTERIOR_CONTENT_FRACTION` of the coarse raster sees such surfaces. Raises
    ValueError naming the scene when neither works.
    """
    if k <= 0:
        return []
    if converted is None:
        from gi_bench.render.mitsuba_scene import needs_centring, to_mitsuba

        converted = to_mitsuba(scene, allow_dark=True, centre=needs_centring(scene))
    lo, hi = (np.asarray(b, np.float64) for b in scene.bounds())
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
    distance = ORBIT_MARGIN * radius / math.sin(math.radians(ORBIT_FOV) / 2)
    cameras: list[Camera] = []
    for i in range(k):
        found = None
        for _ in range(ATTEMPTS_WITHOUT_ROOMS):
            az = 2 * math.pi * (i + rng.uniform(0.0, 1.0)) / k
            el = math.radians(rng.uniform(*ORBIT_ELEVATION))
            offset = distance * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
            cam = Camera(name=f"camera_{i}", position=tuple(float(v) for v in centre + offset),
                         target=tuple(float(v) for v in centre), up=(0.0, 0.0, 1.0), fov_deg=ORBIT_FOV)
            if _content_fraction(converted, cam) >= MIN_CONTENT_FRACTION:
                found = cam
                break
        if found is None:
            break
        cameras.append(found)
    if len(cameras) == k:
        return cameras

    # inside: the exterior shows no content (or too little of it)
    cameras = []
    clearance = 0.02 * 2 * radius
    size = hi - lo
    for i in range(k):
        found = None
        for _ in range(ATTEMPTS_PER_ROOM):
            pos = lo + size * rng.uniform(0.1, 0.9, 3)
            az = rng.uniform(0.0, 2 * math.pi)
            pitch = math.radians(rng.uniform(*PITCH_RANGE))
            look = np.array([math.cos(pitch) * math.cos(az), math.cos(pitch) * math.sin(az), -math.sin(pitch)])
            fov = float(rng.uniform(*FOV_RANGE))
            if any(np.linalg.norm(pos - np.asarray(c.position)) < CAMERA_SEPARATION * radius / 4 for c in cameras):
                continue
            if not _in_open_air(converted, pos, clearance):
                continue
            cam = Camera(name=f"camera_{i}", position=tuple(float(v) for v in pos),
                         target=tuple(float(v) for v in pos + look), up=(0.0, 0.0, 1.0), fov_deg=fov)
            if _content_fraction(converted, cam) >= INTERIOR_CONTENT_FRACTION:
                found = cam
                break
        if found is None:
            raise ValueError(f"{_scene_label(scene)} has no rooms, and no camera around it or inside it sees "
                             f"enough of the front of its surfaces ({100 * MIN_CONTENT_FRACTION:.0f} % of the "
                             f"view from outside, {100 * INTERIOR_CONTENT_FRACTION:.0f} % from inside)")
        cameras.append(found)
    return cameras


# --- rays ---------------------------------------------------------------------------------------
#
# Everything that decides a view raster's query rows is computed from IEEE-754 +, −, ×, ÷ and
# sqrt in float64 alone (each correctly rounded, so the same bits on every machine): no libm
# transcendental (tan, hypot differ in the last bit between CPUs and C libraries), no BLAS
# (np.linalg.norm of a vector calls a CPU-specific dot kernel), no einsum, and no value of
# Mitsuba's float32 JIT arithmetic (it follows the host's instruction set).


def portable_tan(x: float) -> float:
    """tan(x) for |x| < π/2 from +, −, ×, ÷ alone (the Taylor series of sin and cos to 30 terms,
    in Horner form), so every IEEE-754 machine gives the same bits; within 1e-15 (relative) of
    tan for |x| <= 1.3 (camera pitches and half fields of view)."""
    x = float(x)
    x2 = x * x
    s = c = 1.0
    for k in range(30, 0, -1):
        s = 1.0 - x2 / float((2 * k) * (2 * k + 1)) * s
        c = 1.0 - x2 / float((2 * k - 1) * (2 * k)) * c
    return x * s / c


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[...] float64 dot products of [..., 3] arrays, summed x, y, z in that order."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _length3(a: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot3(a, a))


def camera_frame(camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) unit vectors of a camera; ValueError when degenerate."""
    pos = np.asarray(camera.position, np.float64)
    fwd = np.asarray(camera.target, np.float64) - pos
    up = np.asarray(camera.up, np.float64)
    if not (np.isfinite(pos).all() and np.isfinite(fwd).all() and np.isfinite(up).all()):
        raise ValueError(f"camera {camera.name!r} has non-finite position, target or up")
    if _length3(fwd) < 1e-9:
        raise ValueError(f"camera {camera.name!r}: target equals position")
    fwd = fwd / _length3(fwd)
    right = _cross3(fwd, up)
    if _length3(right) < 1e-6:
        raise ValueError(f"camera {camera.name!r}: up vector is parallel to the view direction")
    right = right / _length3(right)
    return fwd, right, _cross3(right, fwd)


def pixel_directions(camera: Camera, width: int, height: int) -> np.ndarray:
    """[H·W, 3] float64 unit directions through the pixel centres, row-major from the top-left
    (the same bits on every machine: see the comment above)."""
    if not 0.0 < camera.fov_deg < 180.0:
        raise ValueError(f"camera {camera.name!r}: fov_deg must be in (0, 180), got {camera.fov_deg}")
    fwd, right, up = camera_frame(camera)
    half = portable_tan(math.radians(camera.fov_deg) / 2.0)
    py, px = np.mgrid[0:height, 0:width].astype(np.float64)
    x = ((px + 0.5) / width * 2.0 - 1.0) * half * (width / height)
    y = (1.0 - (py + 0.5) / height * 2.0) * half
    d = fwd + x[..., None] * right + y[..., None] * up
    d = d / _length3(d)[..., None]
    return d.reshape(-1, 3)


@dataclass
class _Hits:
    valid: np.ndarray  # [N] bool
    t: np.ndarray  # [N]
    p: np.ndarray  # [N, 3]
    n: np.ndarray  # [N, 3] geometric normal
    albedo: np.ndarray  # [N, 3]
    emission: np.ndarray  # [N, 3]
    group: np.ndarray  # [N] int, index into MitsubaScene.groups (-1 miss)
    lambertian: np.ndarray  # [N] bool
    prim: np.ndarray | None = None  # [N] int, the triangle of the group (Mitsuba's prim_index; -1 miss)


def _primary_hits(converted, origin: np.ndarray, dirs: np.ndarray, near: float = 0.0,
                  far: float = math.inf) -> _Hits:
    """The first hits of rays origin + t·dirs with near <= t <= far (opaque values: one kernel for every
    camera and clipping range)."""
    mi, dr, _ = load_mitsuba()
    scene = converted.mi_scene

    def vec(cls, a):
        return cls(*(mi.Float(aligned_f32(a[:, k])) for k in range(3)))

    frame = np.asarray(getattr(converted, "origin", np.zeros(3)), np.float64)  # a scene-centred conversion's origin
    local = np.asarray(origin, np.float64) - frame
    o = mi.Point3f(*(dr.opaque(mi.Float, float(v)) for v in local))  # opaque: one kernel for all cameras
    d = vec(mi.Vector3f, dirs)
    near_o = dr.opaque(mi.Float, float(near))
    ray = mi.Ray3f(o + near_o * d, d)  # o + 0·d is o exactly: unclipped cameras trace as before
    ray.maxt = dr.opaque(mi.Float, float(far - near) if math.isfinite(far) else float("inf"))
    si = scene.ray_intersect(ray)
    valid = si.is_valid()
    bsdf = si.bsdf()
    albedo = bsdf.eval_diffuse_reflectance(si, valid)
    emission = si.emitter(scene).eval(si, valid)
    group = converted.group_index(si)
    flags = bsdf.flags()
    out = [valid, si.t, si.p, si.n, albedo, emission, group, flags, si.prim_index]
    dr.eval(*out)

    def comp(v):
        return np.stack([np.asarray(v[k].numpy(), np.float64) for k in range(3)], axis=1)

    valid_np = np.asarray(valid.numpy(), bool)
    lobes = np.asarray(flags.numpy()).astype(np.int64) & int(mi.BSDFFlags.All)
    hits = _Hits(valid=valid_np, t=np.asarray(si.t.numpy(), np.float64) + near, p=comp(si.p) + frame, n=comp(si.n),
                 albedo=comp(albedo), emission=comp(emission), group=np.asarray(group.numpy(), np.int64),
                 lambertian=lobes == int(mi.BSDFFlags.DiffuseReflection),
                 prim=np.where(valid_np, np.asarray(si.prim_index.numpy()).astype(np.int64), -1))
    for a in (hits.t, hits.p, hits.n, hits.albedo):
        a[~valid_np] = 0.0
    hits.emission[~np.isfinite(hits.emission)] = 0.0
    return hits


# --- exact raster hits --------------------------------------------------------------------------
#
# A view raster's query rows are inputs of the benchmark, so they must be the same bits on every
# machine; Mitsuba's hit positions and normals are not (its float32 JIT arithmetic follows the
# host's instruction set: on AMD EPYC vs Intel Xeon a quarter of the rows of a tiny view differed
# in the last bit). Mitsuba only proposes which triangles a pixel's ray may hit: the centre ray
# and `HIT_NEIGHBOURS` rays offset by `HIT_NEIGHBOUR_OFFSET` (radians) up, down, left and right.
# The hit is then decided and computed in float64 from the scene's own triangles
# (`ShapeGroup.vertices`, world frame, centring or not): Möller–Trumbore of the centre ray with
# every proposed triangle; the nearest one that contains the ray (barycentric tolerance
# `HIT_EDGE_TOLERANCE`) wins, ties by (group, triangle). Position v0 + u·(v1 − v0) + v·(v2 − v0)
# from the hit's barycentrics (so exact on axis-aligned planes), depth t, geometric normal
# normalize(cross(v1 − v0, v2 − v0)) (the winding rule), facing from the float64 normal, albedo the
# face's own (for Lambertian groups; Mitsuba's report otherwise: images only), emission the group's
# on the front side. A pixel whose centre ray passes within float32 error of an edge may get
# different triangles from Mitsuba on two machines, but both proposals include the triangles on
# both sides of that edge (the neighbour rays straddle it), so the float64 decision is the same:
# only two edges within `HIT_NEIGHBOUR_OFFSET` of one ray, or a triangle smaller than that, can
# still make two machines differ.

HIT_NEIGHBOUR_OFFSET = 1e-4  # radians: far beyond float32 error (~1e-6 rad at metres), far below a pixel
HIT_NEIGHBOURS = 4
HIT_EDGE_TOLERANCE = 1e-12  # barycentric: a ray exactly on a shared edge hits at least one side


def _group_triangles(converted, group: np.ndarray, prim: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(v0, v1, v2) [C, 3] float64 world vertices of triangle `prim` of group `group` (arrays [C])."""
    out = np.zeros((3, len(group), 3), np.float64)
    for g in np.unique(group):
        sg = converted.groups[int(g)]
        if sg.vertices is None or sg.faces is None:
            raise ValueError(f"shape group {sg.name!r} carries no triangles; convert the scene with to_mitsuba")
        sel = np.flatnonzero(group == g)
        idx = np.asarray(sg.faces, np.int64)[prim[sel]]
        for k in range(3):
            out[k, sel] = sg.vertices[idx[:, k]]  # float32 -> float64 is exact
    return out[0], out[1], out[2]


def ray_triangle(origin: np.ndarray, d: np.ndarray, v0: np.ndarray, v1: np.ndarray, v2: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Float64 Möller–Trumbore of rays (origin [3] or [C, 3], d [C, 3]) with triangles [C, 3] each:
    (t, u, v, det) [C]; the ray hits where det != 0, t > 0, u, v >= 0 and u + v <= 1."""
    e1, e2 = v1 - v0, v2 - v0
    pv = _cross3(d, e2)
    det = _dot3(e1, pv)
    tv = origin - v0
    qv = _cross3(tv, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        u = _dot3(tv, pv) * inv
        v = _dot3(d, qv) * inv
        t = _dot3(e2, qv) * inv
    return t, u, v, det


def _group_lambertian(converted) -> np.ndarray:
    """[G + 1] bool per shape group (last entry: no hit): its BSDF is purely diffuse reflection."""
    mi, _, _ = load_mitsuba()
    out = []
    for g in converted.groups:
        bsdf = g.shape.bsdf()
        lobes = int(bsdf.flags()) & int(mi.BSDFFlags.All) if bsdf is not None else 0
        out.append(lobes == int(mi.BSDFFlags.DiffuseReflection))
    return np.array(out + [False], bool)


def exact_primary_hits(converted, camera: Camera, width: int, height: int,
                       clip: tuple[float, float | None] | None = None) -> tuple[_Hits, np.ndarray]:
    """(hits, dirs) of the rays through the pixel centres, decided and computed in float64 (comment above).
    clip: (near, far) metres along each ray (far None: none); surfaces outside are not seen."""
    near, far = (0.0, math.inf) if clip is None else (float(clip[0]), math.inf if clip[1] is None else float(clip[1]))
    dirs = pixel_directions(camera, width, height)
    _, right, up = camera_frame(camera)
    m = len(dirs)
    rays = [dirs]
    for axis in (right, up):
        for sign in (1.0, -1.0):
            d = dirs + (sign * HIT_NEIGHBOUR_OFFSET) * axis
            rays.append(d / _length3(d)[:, None])
    k = len(rays)
    origin = np.asarray(camera.position, np.float64)
    traced = _primary_hits(converted, origin, np.concatenate(rays), near, far)
    key = np.where(traced.group >= 0, (traced.group << 32) | traced.prim, -1).reshape(k, m).T  # [M, K]
    # the distinct proposed triangles of each pixel
    skey = np.sort(key, axis=1)
    distinct = skey >= 0
    distinct[:, 1:] &= skey[:, 1:] != skey[:, :-1]
    pix, col = np.nonzero(distinct)
    ckey = skey[pix, col]
    cgroup, cprim = ckey >> 32, ckey & 0xFFFFFFFF
    v0, v1, v2 = _group_triangles(converted, cgroup, cprim)
    t, u, v, det = ray_triangle(origin, dirs[pix], v0, v1, v2)
    tol = HIT_EDGE_TOLERANCE
    inside = (det != 0) & np.isfinite(t) & (t > 0) & (u >= -tol) & (v >= -tol) & (u + v <= 1.0 + tol)
    if clip is not None:
        inside &= (t >= near * (1.0 - 1e-9)) & (t <= far)
    # per pixel: containing candidates first, then the nearest, then the lowest (group, triangle)
    order = np.lexsort((ckey, np.where(inside, t, np.inf), ~inside, pix))
    head = np.ones(len(order), bool)
    head[1:] = pix[order][1:] != pix[order][:-1]
    best = order[head]
    best = best[inside[best]]
    rows = pix[best]

    hits = _Hits(valid=np.zeros(m, bool), t=np.zeros(m), p=np.zeros((m, 3)), n=np.zeros((m, 3)),
                 albedo=np.zeros((m, 3)), emission=np.zeros((m, 3)), group=np.full(m, -1, np.int64),
                 lambertian=np.zeros(m, bool), prim=np.full(m, -1, np.int64))
    if not len(best):
        return hits, dirs
    g, tri = cgroup[best], cprim[best]
    d = dirs[rows]
    nrm = _cross3(v1[best] - v0[best], v2[best] - v0[best])
    nrm = nrm / _length3(nrm)[:, None]
    facing = _dot3(nrm, d) < 0.0
    lambertian = _group_lambertian(converted)
    hits.valid[rows] = True
    hits.t[rows] = t[best]
    # on the triangle by its barycentrics: exact on axis-aligned planes (a floor at z = 0 stays 0, not ±1e-17)
    hits.p[rows] = v0[best] + u[best][:, None] * (v1[best] - v0[best]) + v[best][:, None] * (v2[best] - v0[best])
    hits.n[rows] = nrm
    hits.group[rows] = g
    hits.prim[rows] = tri
    hits.lambertian[rows] = lambertian[g]
    # albedo: the face's own for Lambertian groups; else what Mitsuba reported on a ray that hit that triangle
    first_ray = np.argmax(key[rows] == ckey[best][:, None], axis=1)
    albedo = traced.albedo.reshape(k, m, 3)[first_ray, rows]
    emission = np.zeros((len(rows), 3))
    for gi in np.unique(g):
        sg = converted.groups[int(gi)]
        sel = g == gi
        if sg.face_albedo is not None and sg.kind != "light":
            albedo[sel] = np.asarray(sg.face_albedo, np.float64)[tri[sel]]
        elif sg.kind == "light":
            albedo[sel] = 0.0
        emission[sel & facing] = np.asarray(sg.emission, np.float64)  # one-sided, as Mitsuba's area emitters
    hits.albedo[rows] = albedo
    hits.emission[rows] = emission
    return hits, dirs


# --- the view -----------------------------------------------------------------------------------


@dataclass
class ViewResult:
    """One rendered view (M pixels = height · width; P kept query points, row-major order).

    queries: [P, 9] float32 ``x y z nx ny nz albedo_r albedo_g albedo_b``.
    px, py: [P] uint32 pixel column (from the left) and row (from the top).
    irradiance, stderr: [P, 3] float32 W/m² ground truth and its standard error; spp [P] uint32.
    pixel_class: [H, W] uint8 codes of `PIXEL_CLASSES`.
    layers: [H, W, C] float32 images (module docstring), ``depth`` and ``spp`` are [H, W].
    pt_image: [H, W, 3] float32 ``mi.render`` image (None when pt_spp was 0).
    counts, stats: what the view's JSON records (pixel counts per class, rejects per reason,
    spp statistics, settings, timings in seconds, backend).
    """

    view_id: str
    camera: Camera
    width: int
    height: int
    queries: np.ndarray
    px: np.ndarray
    py: np.ndarray
    irradiance: np.ndarray
    stderr: np.ndarray
    spp: np.ndarray
    pixel_class: np.ndarray
    layers: dict[str, np.ndarray]
    pt_image: np.ndarray | None
    pt_spp: int
    pt_seconds: float
    pt_seed: int = 0
    counts: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    @property
    def hit_mask(self) -> np.ndarray:
        """[H, W] bool: the primary ray hit a surface."""
        return self.pixel_class != PIXEL_MISS

    @property
    def query_mask(self) -> np.ndarray:
        """[H, W] bool: the pixel is one of the P query points (with ground truth)."""
        return self.pixel_class == PIXEL_QUERY

    @property
    def beauty(self) -> np.ndarray:
        return self.layers["beauty"]


def _derived_seed(seed: int, purpose: int) -> int:
    return int(np.random.SeedSequence([seed & 0xFFFFFFFF, seed >> 32, 0x7669657773, purpose])
               .generate_state(1, np.uint32)[0])


def render_path_traced(converted, camera: Camera, width: int, height: int, spp: int, seed: int = 0,
                       clip: tuple[float, float | None] | None = None) -> tuple[np.ndarray, float]:
    """([H, W, 3] float32, wall seconds) of ``mi.render`` (path, max_depth -1, independent, box filter).
    clip: the sensor's (near_clip, far_clip) in metres (far None: Mitsuba's default); else Mitsuba's defaults."""
    mi, dr, _ = load_mitsuba()
    camera_frame(camera)  # validates
    frame = np.asarray(getattr(converted, "origin", np.zeros(3)), np.float64)  # scene-centred conversions
    clipping = {}
    if clip is not None:
        clipping["near_clip"] = max(float(clip[0]), 1e-6)
        if clip[1] is not None:
            clipping["far_clip"] = float(clip[1])
    sensor = mi.load_dict({
        "type": "perspective", "fov": float(camera.fov_deg), "fov_axis": "y", **clipping,
        "to_world": mi.ScalarTransform4f().look_at(origin=[float(v) for v in np.asarray(camera.position) - frame],
                                                   target=[float(v) for v in np.asarray(camera.target) - frame],
                                                   up=[float(v) for v in camera.up]),
        "film": {"type": "hdrfilm", "width": int(width), "height": int(height), "rfilter": {"type": "box"},
                 "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": int(spp)},
    })
    integrator = mi.load_dict({"type": "path", "max_depth": PT_MAX_DEPTH})
    dr.sync_thread()
    start = time.perf_counter()
    image = mi.render(converted.mi_scene, sensor=sensor, integrator=integrator, spp=int(spp), seed=int(seed))
    out = np.array(image, dtype=np.float32)  # reading back syncs
    dr.sync_thread()
    seconds = time.perf_counter() - start
    return np.ascontiguousarray(out[:, :, :3]), seconds


def render_view(scene_or_converted, camera: Camera, width: int, height: int, *, view_id: str,
                target_rel_error: float = 0.02, min_spp: int = 32, max_spp: int = 4096, seed: int = 0,
                pt_spp: int = 64, emitter_sampling: str = DEFAULT_EMITTER_SAMPLING,
                scene: Scene | None = None, lambertian_only: bool = False,
                clip: tuple[float, float | None] | None = None) -> ViewResult:
    """Render one view: raster queries + ground truth, shaded image, AOVs, ``mi.render`` image.

    scene_or_converted: a `Scene` (converted here) or the `MitsubaScene` of `to_mitsuba`
        (convert once and reuse it for all views of a scene).
    target_rel_error, min_spp, max_spp, seed: the estimator's settings (`estimate_irradiance`).
    pt_spp: samples per pixel of the conventional image (0: skip it). Its sampler seed is
        derived from `seed`.
    emitter_sampling, scene: the raster queries' emitter selection (`gi_bench.render.emitters`); ``room``
        needs the `Scene` (given as `scene_or_converted` or as `scene`), else it is ``power``.
    lambertian_only: pixels on non-Lambertian surfaces are not query candidates (class ``non_lambertian``).
    clip: (near, far) clipping range in metres along each primary ray (far None: unbounded), e.g. a USD
        camera's ``clippingRange``: nearer and farther surfaces are not seen (raster and conventional image).
    """
    if not isinstance(view_id, str) or not _VIEW_ID_RE.match(view_id):
        raise ValueError(f"view_id must be a file-name-safe string ([A-Za-z0-9_.-], not starting with '.'), "
                         f"got {view_id!r}")
    if int(width) < 1 or int(height) < 1:
        raise ValueError(f"width and height must be >= 1, got {width}×{height}")
    if pt_spp < 0:
        raise ValueError(f"pt_spp must be >= 0, got {pt_spp}")
    width, height = int(width), int(height)
    if isinstance(scene_or_converted, MitsubaScene):
        converted = scene_or_converted
    else:
        from gi_bench.render.mitsuba_scene import needs_centring

        scene = scene_or_converted
        converted = to_mitsuba(scene_or_converted, centre=needs_centring(scene_or_converted))

    t0 = time.perf_counter()
    hits, dirs = exact_primary_hits(converted, camera, width, height, clip)
    raster_seconds = time.perf_counter() - t0

    m = width * height
    is_light = np.array([g.kind == "light" for g in converted.groups] + [False], bool)[hits.group]
    cls = np.full(m, PIXEL_MISS, np.uint8)
    facing = _dot3(hits.n, dirs) < 0.0
    cls[hits.valid] = PIXEL_QUERY
    if lambertian_only:
        cls[hits.valid & ~hits.lambertian] = PIXEL_NON_LAMBERTIAN
    cls[hits.valid & ~facing] = PIXEL_BACK_FACE
    cls[hits.valid & is_light] = PIXEL_LIGHT
    cand = np.flatnonzero(cls == PIXEL_QUERY)

    est = None
    if len(cand):
        # the estimator sees the rows' float32 values, as for the sampled surface queries
        q_p, q_n = (a[cand].astype(np.float32).astype(np.float64) for a in (hits.p, hits.n))
        weights, group = selection_weights(emitter_sampling, converted, scene, q_p)
        est = estimate_irradiance(converted, q_p, q_n, target_rel_error=target_rel_error,
                                  min_spp=min_spp, max_spp=max_spp, seed=seed, emitter_weights=weights,
                                  point_group=group, glossy="reject" if lambertian_only else "estimate")
    keep_local = np.asarray(est.valid, bool) if est is not None else np.zeros(0, bool)
    cls[cand[~keep_local]] = PIXEL_REJECTED
    kept = cand[keep_local]

    irr = est.irradiance[keep_local].astype(np.float32) if est is not None else np.zeros((0, 3), np.float32)
    err = est.stderr[keep_local].astype(np.float32) if est is not None else np.zeros((0, 3), np.float32)
    spp = est.spp[keep_local].astype(np.uint32) if est is not None else np.zeros(0, np.uint32)
    albedo_q = hits.albedo[kept]
    queries = np.concatenate([hits.p[kept], hits.n[kept], albedo_q], axis=1).astype(np.float32)

    def image(values: np.ndarray, rows: np.ndarray | None = None, channels: int = 3) -> np.ndarray:
        out = np.zeros((m, channels) if channels > 1 else (m,), np.float32)
        if rows is None:
            out[:] = values.reshape(out.shape)
        else:
            out[rows] = values.reshape((len(rows),) + out.shape[1:])
        return out.reshape((height, width, channels) if channels > 1 else (height, width))

    beauty = hits.emission.copy()
    beauty[kept] += albedo_q * irr.astype(np.float64) / math.pi
    layers = {
        "beauty": image(beauty),
        "albedo": image(hits.albedo),
        "normal": image(hits.n),
        "position": image(hits.p),
        "depth": image(hits.t, channels=1),
        "emission": image(hits.emission),
        "irradiance": image(irr, kept),
        "stderr": image(err, kept),
        "spp": image(spp.astype(np.float32), kept, channels=1),
        "pixel_class": image(cls.astype(np.float32), channels=1),
    }

    pt_seed = _derived_seed(seed, 1)
    pt_image, pt_seconds = (render_path_traced(converted, camera, width, height, pt_spp, pt_seed, clip)
                            if pt_spp > 0 else (None, 0.0))

    ys, xs = np.divmod(kept, width)
    reject_reason = est.reject_reason[~keep_local] if est is not None else np.zeros(0, np.uint8)
    rejected = {name: int((reject_reason == code).sum()) for code, name in enumerate(REJECT_REASONS) if code}
    counts = {"pixels": m, "hits": int(hits.valid.sum()),
              **{f"pixels_{name}": int((cls == code).sum()) for code, name in enumerate(PIXEL_CLASSES)},
              "query_candidates": int(len(cand)), "queries": int(len(kept)),
              "queries_gather": int((~hits.lambertian[kept]).sum()), "rejected": rejected}
    rel = np.asarray(est.rel_error[keep_local], np.float64) if est is not None else np.zeros(0)
    stats = {
        "estimator": {"target_rel_error": float(target_rel_error), "min_spp": int(min_spp), "max_spp": int(max_spp),
                      "seed": int(seed)},
        "spp_min": int(spp.min()) if len(spp) else 0,
        "spp_median": float(np.median(spp)) if len(spp) else 0.0,
        "spp_mean": float(spp.mean()) if len(spp) else 0.0,
        "spp_max": int(spp.max()) if len(spp) else 0,
        "paths": int(est.paths) if est is not None else 0,
        "rel_error_median": float(np.median(rel)) if len(rel) else 0.0,
        "rounds": int(est.rounds) if est is not None else 0,
        "seconds": {"raster": raster_seconds, "ground_truth": float(est.seconds) if est is not None else 0.0,
                    "path_traced": pt_seconds},
        "backend": converted.backend.to_dict(),
    }
    return ViewResult(view_id=view_id, camera=camera, width=width, height=height, queries=queries,
                      px=xs.astype(np.uint32), py=ys.astype(np.uint32), irradiance=irr, stderr=err, spp=spp,
                      pixel_class=cls.reshape(height, width), layers=layers, pt_image=pt_image,
                      pt_spp=int(pt_spp), pt_seconds=float(pt_seconds), pt_seed=pt_seed, counts=counts,
                      stats=stats)


# --- analysis helper ----------------------------------------------------------------------------


def interior_mask(result: ViewResult, plane_tolerance: float = 0.01, normal_dot: float = 0.999) -> np.ndarray:
    """[H, W] bool: query pixels whose whole 3×3 neighbourhood is query pixels on the same plane.

    Removes geometric edges (silhouettes, creases, light borders) where a pixel-centre value
    and a pixel-area average differ; the image border is excluded. Same plane: every
    neighbour's normal has dot > `normal_dot` with the pixel's and its position lies within
    `plane_tolerance` metres of the pixel's tangent plane.
    """
    cls = result.pixel_class
    pos = result.layers["position"].astype(np.float64)
    nrm = result.layers["normal"].astype(np.float64)
    h, w = cls.shape
    ok = cls == PIXEL_QUERY
    ok[0, :] = ok[-1, :] = False
    ok[:, 0] = ok[:, -1] = False
    centre_p, centre_n = pos[1:-1, 1:-1], nrm[1:-1, 1:-1]
    inner = ok[1:-1, 1:-1].copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy == 0 and dx == 0:
                continue
            nb = (slice(1 + dy, h - 1 + dy), slice(1 + dx, w - 1 + dx))
            same = cls[nb] == PIXEL_QUERY
            same &= np.einsum("ijk,ijk->ij", nrm[nb], centre_n) > normal_dot
            same &= np.abs(np.einsum("ijk,ijk->ij", pos[nb] - centre_p, centre_n)) < plane_tolerance
            inner = inner & same
    ok[1:-1, 1:-1] = inner
    return ok
