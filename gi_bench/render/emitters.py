"""Emitter selection weights for the estimator: by emitted power, and by room.

Mitsuba's path tracer picks one emitter per next-event estimate, by default each with equal
probability: a 4 W bulb as often as a 60 W ceiling panel, and a light two rooms away as often as
the one overhead. `estimate_irradiance(emitter_weights=..., point_group=...)` takes positive
per-emitter weights for groups of points; this module makes them.

- ``power``: weight ∝ the emitter's emitted power (luminance): ``π · A · Y(L)`` for a one-sided
  Lambertian area emitter of area ``A`` and radiance ``L``. An emitter without a surface
  (directional, environment) has no finite power; it gets the largest area emitter's weight.
- ``room``: for generated scenes, whose rooms are axis-aligned boxes (`Scene.rooms`), points are
  grouped by the room they lie in; a group weights its own room's lights by power and every other
  light by power × `OTHER_ROOM` (light from another room arrives through doors, and mostly after
  bounces whose own next-event estimates are in this room too). Lights and points without a room
  (shared walls, door reveals, other people's scenes) get the power weights.

Every weight is positive, so the estimate stays unbiased whatever the weights (Mitsuba's MIS uses
the same selection probabilities); only the variance changes. The measured effect of each is in
perf/RESULTS.md and docs/references.md.
"""

from __future__ import annotations

import math

import numpy as np

from gi_bench.render.estimator import LUMINANCE
from gi_bench.render.mitsuba_scene import MitsubaScene
from gi_bench.scene import Scene

EMITTER_SAMPLING = ("uniform", "power", "room")
DEFAULT_EMITTER_SAMPLING = "room"  # measured best (perf/RESULTS.md); "power" where rooms are unknown
OTHER_ROOM = 0.1  # weight factor of a light in another room than the point's (measured: 0.1 beat 0.02)
ROOM_TOLERANCE = 1e-3  # m: a point this far outside a room's interior box still counts as inside it


def emitter_table(converted: MitsubaScene, scene: Scene | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(power [K] float64 W of luminance, room [K] int64, -1 for none) of the K emitters of
    ``converted.mi_scene.emitters()``, in that order. Power is 0 for an emitter without a surface;
    rooms are -1 without `scene` (the `Scene` that was converted)."""
    emitters = converted.mi_scene.emitters()
    power = np.zeros(len(emitters))
    room = np.full(len(emitters), -1, np.int64)
    by_shape = {}
    for g in converted.groups:
        emitter = g.shape.emitter()
        if emitter is not None:
            by_shape[g.name] = g
    for k, emitter in enumerate(emitters):
        shape = emitter.get_shape()
        if shape is None:
            continue
        g = by_shape.get(shape.id())
        if g is None:  # not one of ours: a shape added to the Mitsuba scene by hand
            continue
        area = float(np.asarray(shape.surface_area()).ravel()[0])
        power[k] = math.pi * area * float(np.maximum(g.emission, 0.0) @ LUMINANCE)
        if scene is None:
            continue
        if g.kind == "light" and g.light is not None:
            room[k] = int(scene.lights[g.light].room)
        elif g.source_mesh is not None and len(g.source_mesh):
            rooms = {int(scene.meshes[i].room) for i in np.unique(g.source_mesh)}
            room[k] = rooms.pop() if len(rooms) == 1 else -1
    return power, room


def power_weights(power: np.ndarray) -> np.ndarray:
    """[K] positive weights ∝ power; emitters of power 0 (no surface) get the largest power, and a scene
    where every power is 0 gets uniform weights."""
    power = np.asarray(power, np.float64)
    top = float(power.max()) if power.size else 0.0
    if not top > 0:
        return np.ones(len(power))
    w = np.where(power > 0, power, top)
    return w / top


def point_rooms(scene: Scene | None, points: np.ndarray) -> np.ndarray:
    """[M] index into `Scene.rooms` of the room each world position lies in (its interior box widened by
    `ROOM_TOLERANCE`, floor to ceiling), -1 where none or more than one room holds it."""
    p = np.asarray(points, np.float64)
    out = np.full(len(p), -1, np.int64)
    if scene is None:
        return out
    hits = np.zeros(len(p), np.int64)
    t = ROOM_TOLERANCE
    for k, r in enumerate(scene.rooms):
        inside = ((p[:, 0] >= r.x0 - t) & (p[:, 0] <= r.x1 + t) & (p[:, 1] >= r.y0 - t) & (p[:, 1] <= r.y1 + t)
                  & (p[:, 2] >= r.floor_z - t) & (p[:, 2] <= r.ceiling_z + t))
        out[inside] = k
        hits += inside
    out[hits != 1] = -1
    return out


def selection_weights(mode: str, converted: MitsubaScene, scene: Scene | None,
                      points: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(emitter_weights [G, K], point_group [M]) for `estimate_irradiance` under `mode` (one of
    `EMITTER_SAMPLING`); (None, None) for ``uniform`` (Mitsuba's default). `points` are world positions;
    without `scene` (or a scene without rooms) ``room`` is ``power``."""
    if mode not in EMITTER_SAMPLING:
        raise ValueError(f"emitter sampling must be one of {', '.join(EMITTER_SAMPLING)}, got {mode!r}")
    if mode == "uniform" or not converted.mi_scene.emitters():
        return None, None
    power, light_room = emitter_table(converted, scene)
    base = power_weights(power)
    if mode == "power":
        return base[None], np.zeros(len(points), np.int64)
    rooms = point_rooms(scene, points)
    present = sorted(set(rooms.tolist()) - {-1})
    if not present:
        return base[None], np.zeros(len(points), np.int64)
    table = [base]  # group 0: points without a room
    for r in present:
        own = (light_room == scene.rooms[r].index) | (light_room < 0)
        table.append(np.where(own, base, base * OTHER_ROOM))
    group = np.zeros(len(points), np.int64)
    for g, r in enumerate(present, start=1):
        group[rooms == r] = g
    return np.stack(table), group
