"""Stress axes of the references (Mitsuba): light intensity, units and offset, extreme materials and lights.

Every case is a gi-bench `Scene` converted by `to_mitsuba` and estimated by `estimate_irradiance` (the
reference pipeline), checked against a closed form where one exists and otherwise against the same
scene unstressed. Tolerances come from the estimator's own standard error σ (per point and channel),
so they hold at any sample count. Fixed sample counts (``min_spp = max_spp``) avoid the stopping bias
of the adaptive schedule, except in the analytic light cases (point under a light, tiny emitter, grazing
light), which run the production schedule at a 2 % target (its stopping bias, ≈ −0.07 × target per
docs/references.md, is far below 4 σ). Every run is seeded (`StressContext.seed`): checks are
deterministic. Quick profile: ~15 s for the three axes on 2 cores.

``light_scale`` (light radiance × 10^k, k = −4 … 6)
    * analytic: points on a floor under a one-sided rectangular light; ``E = π L F`` with F the exact
      differential-area-to-rectangle form factor. Pass: ``|E − E_exact| ≤ 4 σ + 1e-6 E_exact`` at every
      point, channel and scale (4 σ: a false alarm has probability ~6e-5 per comparison; 1e-6: float32
      rounding of E).
    * linearity: the same seed at every scale traces the same paths, so ``E_s / s`` must equal ``E_1``
      up to float32 rounding (``max |E_s/s − E_1| / E_1 ≤ 1e-5``, ~100 ulps), ``σ_s / s`` likewise
      (1e-4: σ is a difference of float64 sums of float32 samples), the adaptive schedule's sample
      counts identical, on the analytic scene and on a closed two-room scene with interreflections.
``units_and_offset``
    * the tiny preset's scene 0 written to USD in millimetres, metres and kilometres (geometry and light
      sizes divided by ``metersPerUnit``) and read back by `read_usd`: canonical vertices within 1e-6 of
      the scene's extent, light radiance and area within 1e-6 relative; references at the same query
      points within noise: the fraction of (point, channel) pairs with ``|ΔE| > 4 σ_combined`` at most
      1 % (expected 6e-5 for pure noise; the references share the seed, so the fraction is ~0 unless
      the geometry moved), and the mean over queries per channel within 4 σ_pooled (catches a small
      bias shared by every point, which the per-point rule misses). The stage carries no gi-bench layer
      data, so the reader's generic path (any tool's stage) reads it.
    * the same scene (and its float32 query points) translated by 1e4 m on every axis: references
      within the same rules, and probe rejections not up by more than 1 % of the points. Measured
      by the production path (`query_ground_truth`, world frame) and by the scene-centred conversion
      ``to_mitsuba(..., centre=True)``. FINDING (fixed in gi_bench/render): in the world frame Mitsuba
      offsets spawned rays by ``(1 + max|p|) · 8.9e-5`` ≈ 0.9 m at 1e4 m, so rays skip nearby geometry
      (12 % of queries beyond 4 σ, mean +13 %); the centred frame removes it. The production check
      fails until `gi_bench.render.ground_truth` converts with ``centre=True``.
``extreme_materials_lights``
    * furnace (closed emitting box, albedo a): ``E = π L_e / (1 − a)`` (energy conservation: the
      incident radiance is ``L_e Σ a^k``). a ∈ {0.5, 0.9, 0.99}: per point ``|z| ≤ 5`` (48 points × 3
      channels), pooled ``|mean − E| ≤ 4 σ_pooled + 1e-6 E``. a = 0: the probe estimator cannot divide
      by ρ = 0 and must reject the points as ``black`` (never NaN ground truth); the BSDF-independent
      estimator (``glossy="all"``) gives ``π L_e``. a = 1 with an emitter: E diverges, yet every sample
      is finite because Russian roulette (from depth 5, survival ≤ 0.95) ends each path after ~25
      bounces on average: the check is that the run finishes under `ALBEDO_ONE_SECONDS` with finite
      output (the cap on the suite's run time is ``max_spp`` × that path length, not a timeout).
      FINDING (a known limitation, reported as a FAIL): the survival probability is capped at 0.95, so
      for a ≥ √0.95 ≈ 0.975 in a closed scene a path's weight grows as (a/0.95)^k while it survives
      with 0.95^k, and the samples' variance Σ 0.95^k (a/0.95)^2k is infinite: at a = 0.99 the mean
      is ~6 % low at 1024 spp with per-point |z| ≈ 8 (σ underestimated). Scenes from gi-bench's
      generators (albedo ≤ 0.9) are not affected; a USD scene with near-white closed rooms is.
      a = 1 without an emitter: exactly 0.
    * a tiny bright emitter: the light's area × 1e-4 at the same power (radiance × 1e4); the exact form
      factor, same rule as above.
    * a light at a grazing angle: a vertical rectangular light 2 cm above the floor, seen by floor points
      at elevation angles of ~1–10°; exact polygon form factor (Lambert's contour formula), same rule.
    * a room lit only through a doorway, and a row of four rooms with the light on in one: references
      finite and ≥ 0, σ finite, light reaches the dark rooms (≥ 90 % of their points E > 0), and the mean
      E falls from room to room (no adjacent pair rises by more than 4 σ of the difference).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
import warnings
from collections.abc import Callable, Iterator

import numpy as np

from gi_bench.benchmark.stress.checks import Check, StressContext, check
from gi_bench.generators.indoor import generate_scene
from gi_bench.points import sample_query_points
from gi_bench.render.estimator import REJECT_BLACK, estimate_irradiance
from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth
from gi_bench.render.mitsuba_scene import to_mitsuba
from gi_bench.scene import Light, Material, Mesh, Scene
from gi_bench.usd.reader import read_usd
from gi_bench.usd.writer import SCENE_KEY, build_stage

SCALE_EXPONENTS = tuple(range(-4, 7))  # light radiance × 10^k
Z_MAX = 4.0  # |E − E_exact| ≤ Z_MAX σ + REL_SLACK E_exact
REL_SLACK = 1e-6
LINEARITY_RTOL = 1e-5
STDERR_RTOL = 1e-4
OUTLIER_FRACTION = 0.01  # of (point, channel) pairs beyond Z_MAX σ_combined
GEOMETRY_RTOL = 1e-6
UNITS = (0.001, 1.0, 1000.0)  # metersPerUnit
OFFSET = 1e4  # m
ALBEDO_ONE_SECONDS = 120.0
RR_SURVIVAL_CAP = 0.95  # Mitsuba's path integrator: continue with probability min(max throughput, 0.95)
RR_FINITE_VARIANCE_ALBEDO = math.sqrt(RR_SURVIVAL_CAP)  # a closed scene above it: infinite-variance samples
RR_NOTE = ("KNOWN LIMITATION (Mitsuba's Russian roulette, not fixable in gi-bench without truncation bias or "
           "unbounded paths): survival is capped at 0.95, so in a closed scene of albedo a the path weight grows "
           "by a/0.95 per bounce and the samples' variance is infinite for a >= sqrt(0.95) = 0.975: the mean "
           "converges slowly from below and σ is unreliable. gi-bench's generators cap albedo at 0.9; ")
LIGHT_HALF = (0.5, 0.25)  # m, half extents along x, y of the light over the floor
LIGHT_HEIGHT = 1.0
LIGHT_COLOR = (1.0, 0.5, 0.2)
LIGHT_INTENSITY = 10.0


# --- scene building -----------------------------------------------------------------------------


def _quad(p0, u, v, normal) -> tuple[np.ndarray, np.ndarray]:
    """(vertices [4,3], faces [2,3]) of the parallelogram p0 + [0,1]u + [0,1]v, wound to face `normal`."""
    p0, u, v = (np.asarray(x, np.float64) for x in (p0, u, v))
    verts = np.array([p0, p0 + u, p0 + u + v, p0 + v])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    if np.cross(u, v) @ np.asarray(normal, np.float64) < 0:
        faces = faces[:, ::-1]
    return verts, faces


def _mesh(name: str, quads: list[tuple[np.ndarray, np.ndarray]], material: str) -> Mesh:
    """One flat-shaded mesh of quads (vertices duplicated per quad, normals from the winding)."""
    verts, faces, normals = [], [], []
    for k, (v, f) in enumerate(quads):
        n = np.cross(v[f[0, 1]] - v[f[0, 0]], v[f[0, 2]] - v[f[0, 0]])
        verts.append(v)
        faces.append(f + 4 * k)
        normals.append(np.tile(n / np.linalg.norm(n), (4, 1)))
    return Mesh(name=name, vertices=np.concatenate(verts), faces=np.concatenate(faces),
                normals=np.concatenate(normals), material=material)


def _rect_light(name: str, center, frame: np.ndarray | None = None, width: float = 2 * LIGHT_HALF[0],
                height: float = 2 * LIGHT_HALF[1], intensity: float = LIGHT_INTENSITY, room: int = -1) -> Light:
    """A rect light at `center`; `frame` [3,3] columns = local X, Y, Z (emits along −Z; default: down)."""
    m = np.eye(4)
    if frame is not None:
        m[:3, :3] = frame
    m[:3, 3] = center
    return Light(name=name, kind="rect", transform=m, color=LIGHT_COLOR, intensity=intensity, width=width,
                 height=height, room=room)


def light_over_floor(intensity: float = LIGHT_INTENSITY, area_factor: float = 1.0) -> Scene:
    """A 40 m floor (albedo 0.5) under a one-sided rect light at LIGHT_HEIGHT facing down.

    The light's Mitsuba BSDF is black and the floor cannot see itself, so the floor's irradiance is
    the light's direct light only. `area_factor` scales the area at constant power (radiance / factor).
    """
    s = math.sqrt(area_factor)
    floor = _mesh("floor", [_quad((-20, -20, 0), (40, 0, 0), (0, 40, 0), (0, 0, 1))], "floor")
    light = _rect_light("light", (0, 0, LIGHT_HEIGHT), width=2 * LIGHT_HALF[0] * s, height=2 * LIGHT_HALF[1] * s,
                        intensity=intensity / area_factor)
    return Scene(meshes=[floor], materials={"floor": Material("floor", albedo=(0.5, 0.5, 0.5))}, lights=[light])


def grazing_light_scene() -> tuple[Scene, np.ndarray]:
    """A floor and a vertical rect light (facing −x) 2 cm above it at x = 2; returns (scene, light corners [4,3])."""
    frame = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # local X→+y, Y→+z, Z→+x: emits −x
    width, height, center = 1.0, 0.2, np.array([2.0, 0.0, 0.12])
    floor = _mesh("floor", [_quad((-20, -20, 0), (40, 0, 0), (0, 40, 0), (0, 0, 1))], "floor")
    light = _rect_light("grazing", center, frame, width=width, height=height)
    ex, ey = frame[:, 0] * width / 2, frame[:, 1] * height / 2
    corners = np.array([center - ex - ey, center + ex - ey, center + ex + ey, center - ex + ey])
    return (Scene(meshes=[floor], materials={"floor": Material("floor", albedo=(0.5, 0.5, 0.5))}, lights=[light]),
            corners)


CUBE_FACES = [((0, 0, -1), (0, 0, 1)), ((0, 0, 1), (0, 0, -1)), ((-1, 0, 0), (1, 0, 0)),
              ((1, 0, 0), (-1, 0, 0)), ((0, -1, 0), (0, 1, 0)), ((0, 1, 0), (0, -1, 0))]  # (centre, inward normal)


def _tangents(n) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(n, np.float64)
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = a - n * (a @ n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def furnace_scene(albedo: float, emission: float) -> Scene:
    """The closed box [-1, 1]³ of six inward-facing walls, all of albedo `albedo` emitting `emission`."""
    quads = []
    for c, n in CUBE_FACES:
        u, v = _tangents(n)
        quads.append(_quad(np.asarray(c) - u - v, 2 * u, 2 * v, n))
    mat = Material("wall", albedo=(albedo,) * 3, emission=(emission,) * 3)
    return Scene(meshes=[_mesh("box", quads, "wall")], materials={"wall": mat})


def furnace_points(per_face: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    ps, ns = [], []
    for c, n in CUBE_FACES:
        u, v = _tangents(n)
        s = rng.uniform(-0.9, 0.9, (per_face, 2))
        ps.append(np.asarray(c, float) + s[:, :1] * u + s[:, 1:] * v)
        ns.append(np.tile(np.asarray(n, float), (per_face, 1)))
    return np.concatenate(ps), np.concatenate(ns)


ROOM_W, ROOM_D, ROOM_H, WALL_T = 3.0, 3.0, 2.5, 0.2
DOOR = (1.05, 1.95, 2.0)  # y0, y1, height of the doorway in every shared wall


def row_of_rooms(n_rooms: int, lit: tuple[int, ...], intensity: float = 20.0) -> Scene:
    """`n_rooms` closed box rooms in a row along x, joined by doorways through 0.2 m walls; a ceiling light
    (0.6 m square, 1 cm under the ceiling) in each room of `lit`. The outside is never visible."""
    quads: dict[str, list] = {"floor": [], "ceiling": [], "wall": []}
    y0, y1, dh = DOOR
    lights = []
    for i in range(n_rooms):
        x0 = i * (ROOM_W + WALL_T)
        x1 = x0 + ROOM_W
        quads["floor"].append(_quad((x0, 0, 0), (ROOM_W, 0, 0), (0, ROOM_D, 0), (0, 0, 1)))
        quads["ceiling"].append(_quad((x0, 0, ROOM_H), (ROOM_W, 0, 0), (0, ROOM_D, 0), (0, 0, -1)))
        quads["wall"].append(_quad((x0, 0, 0), (ROOM_W, 0, 0), (0, 0, ROOM_H), (0, 1, 0)))  # y = 0
        quads["wall"].append(_quad((x0, ROOM_D, 0), (ROOM_W, 0, 0), (0, 0, ROOM_H), (0, -1, 0)))  # y = D
        for x, normal, door in ((x0, (1, 0, 0), i > 0), (x1, (-1, 0, 0), i < n_rooms - 1)):
            if not door:
                quads["wall"].append(_quad((x, 0, 0), (0, ROOM_D, 0), (0, 0, ROOM_H), normal))
                continue
            quads["wall"] += [_quad((x, 0, 0), (0, y0, 0), (0, 0, ROOM_H), normal),
                              _quad((x, y1, 0), (0, ROOM_D - y1, 0), (0, 0, ROOM_H), normal),
                              _quad((x, y0, dh), (0, y1 - y0, 0), (0, 0, ROOM_H - dh), normal)]
        if i < n_rooms - 1:  # the doorway's reveal: floor, lintel and two jambs through the wall
            quads["floor"].append(_quad((x1, y0, 0), (WALL_T, 0, 0), (0, y1 - y0, 0), (0, 0, 1)))
            quads["wall"] += [_quad((x1, y0, dh), (WALL_T, 0, 0), (0, y1 - y0, 0), (0, 0, -1)),
                              _quad((x1, y0, 0), (WALL_T, 0, 0), (0, 0, dh), (0, 1, 0)),
                              _quad((x1, y1, 0), (WALL_T, 0, 0), (0, 0, dh), (0, -1, 0))]
        if i in lit:
            lights.append(_rect_light(f"light_{i}", (x0 + ROOM_W / 2, ROOM_D / 2, ROOM_H - 0.01), width=0.6,
                                      height=0.6, intensity=intensity, room=i))
    materials = {"floor": Material("floor", albedo=(0.6, 0.55, 0.5)),
                 "ceiling": Material("ceiling", albedo=(0.8, 0.8, 0.8)),
                 "wall": Material("wall", albedo=(0.7, 0.7, 0.65))}
    meshes = [_mesh(k, q, k) for k, q in quads.items()]
    return Scene(meshes=meshes, materials=materials, lights=lights)


def room_points(n_rooms: int, per_room: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points, normals, room index) on the floors (half) and ceilings of each room, 10 cm from its walls
    and outside the lights' footprints."""
    ps, ns, rooms = [], [], []
    for i in range(n_rooms):
        x0 = i * (ROOM_W + WALL_T)
        k_floor = per_room // 2
        xy = rng.uniform((x0 + 0.1, 0.1), (x0 + ROOM_W - 0.1, ROOM_D - 0.1), (per_room, 2))
        ceiling = np.arange(per_room) >= k_floor
        under_light = (np.abs(xy[:, 0] - (x0 + ROOM_W / 2)) < 0.4) & (np.abs(xy[:, 1] - ROOM_D / 2) < 0.4)
        xy[ceiling & under_light, 0] += 0.8  # off the light's footprint
        z = np.where(ceiling, ROOM_H, 0.0)
        ps.append(np.column_stack([xy, z]))
        ns.append(np.column_stack([np.zeros((per_room, 2)), np.where(ceiling, -1.0, 1.0)]))
        rooms.append(np.full(per_room, i))
    return np.concatenate(ps), np.concatenate(ns), np.concatenate(rooms)


def scaled_lights(scene: Scene, factor: float) -> Scene:
    """The scene with every light's intensity and every emissive material's emission × factor."""
    lights = [dataclasses.replace(lt, intensity=lt.intensity * factor) for lt in scene.lights]
    materials = {k: dataclasses.replace(m, emission=tuple(float(e) * factor for e in m.emission))
                 for k, m in scene.materials.items()}
    return dataclasses.replace(scene, lights=lights, materials=materials)


def translated(scene: Scene, offset) -> Scene:
    """The scene moved by `offset` (m): float32 vertices, as a Scene stores them, so precision is lost."""
    d = np.asarray(offset, np.float64)
    meshes = [dataclasses.replace(m, vertices=(m.vertices.astype(np.float64) + d).astype(np.float32))
              for m in scene.meshes]
    lights = []
    for lt in scene.lights:
        m = lt.transform.copy()
        if not lt.is_infinite:
            m[:3, 3] += d
        lights.append(dataclasses.replace(lt, transform=m))
    return dataclasses.replace(scene, meshes=meshes, lights=lights)


def in_units(scene: Scene, meters_per_unit: float) -> Scene:
    """The scene's geometry expressed in units of `meters_per_unit` (what a stage in those units holds)."""
    k = 1.0 / meters_per_unit
    meshes = [dataclasses.replace(m, vertices=(m.vertices.astype(np.float64) * k).astype(np.float32))
              for m in scene.meshes]
    lights = []
    for lt in scene.lights:
        m = lt.transform.copy()
        m[:3, 3] *= k
        lights.append(dataclasses.replace(lt, transform=m, width=lt.width * k, height=lt.height * k,
                                          radius=lt.radius * k))
    return dataclasses.replace(scene, meshes=meshes, lights=lights, solids=[], rooms=[], openings=[])


def write_usd_in_units(scene: Scene, path, meters_per_unit: float) -> None:
    """Write `scene` as a USD stage whose geometry is in units of `meters_per_unit` (a stage another tool
    could have written: without gi-bench's own layer data, so the reader's generic path reads it)."""
    from pxr import UsdGeom

    stage = build_stage(in_units(scene, meters_per_unit), {"stress": "units_and_offset"})
    UsdGeom.SetStageMetersPerUnit(stage, meters_per_unit)
    layer = stage.GetRootLayer()
    data = dict(layer.customLayerData)
    data.pop(SCENE_KEY, None)
    layer.customLayerData = data
    if not layer.Export(str(path)):
        raise RuntimeError(f"OpenUSD could not export {path}")


# --- closed forms -------------------------------------------------------------------------------


def _corner_form_factor(a: float, b: float, c: float) -> float:
    """Differential area -> parallel rectangle [0, a] × [0, b] at height c, its corner straight above."""
    if a == 0 or b == 0:
        return 0.0
    aa, bb = a / c, b / c
    ra, rb = math.sqrt(1 + aa * aa), math.sqrt(1 + bb * bb)
    return (aa / ra * math.atan(bb / ra) + bb / rb * math.atan(aa / rb)) / (2 * math.pi)


def rect_form_factor(px: float, py: float, x0: float, x1: float, y0: float, y1: float, h: float) -> float:
    """Up-facing differential area at (px, py, 0) -> parallel rectangle [x0,x1]×[y0,y1] at height h
    (signed sum of four corner rectangles)."""
    def g(x: float, y: float) -> float:
        return math.copysign(1, x) * math.copysign(1, y) * _corner_form_factor(abs(x), abs(y), h)
    x0, x1, y0, y1 = x0 - px, x1 - px, y0 - py, y1 - py
    return g(x1, y1) - g(x0, y1) - g(x1, y0) + g(x0, y0)


def polygon_form_factor(p, n, corners) -> float:
    """Differential area at p (normal n) -> a planar polygon entirely above its tangent plane
    (Lambert's contour formula: F = 1/(2π) Σ_edges angle_i · n · unit(r_i × r_i+1), orientation-free)."""
    r = np.asarray(corners, np.float64) - np.asarray(p, np.float64)
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    total = 0.0
    for i in range(len(r)):
        a, b = r[i], r[(i + 1) % len(r)]
        c = np.cross(a, b)
        total += math.atan2(np.linalg.norm(c), float(a @ b)) * float(np.asarray(n, np.float64) @ c) / np.linalg.norm(c)
    return abs(total) / (2 * math.pi)


# --- measuring ----------------------------------------------------------------------------------


def _finite(*arrays) -> bool:
    return all(bool(np.isfinite(np.asarray(a, np.float64)).all()) for a in arrays)


def analytic_z(irradiance: np.ndarray, stderr: np.ndarray, expected: np.ndarray) -> float:
    """max over points and channels of (|E − E_exact| − REL_SLACK·E_exact) / σ (≤ 0 counts as 0)."""
    excess = np.abs(irradiance.astype(np.float64) - expected) - REL_SLACK * np.abs(expected)
    se = stderr.astype(np.float64)
    z = np.where(excess <= 0, 0.0, np.divide(excess, se, out=np.full_like(excess, np.inf), where=se > 0))
    return float(z.max()) if z.size else 0.0


def outlier_fraction(a_irr, a_se, b_irr, b_se) -> float:
    """Fraction of (point, channel) pairs with |ΔE| > Z_MAX σ_combined (and > REL_SLACK·E)."""
    d = np.abs(a_irr.astype(np.float64) - b_irr) - REL_SLACK * np.abs(b_irr.astype(np.float64))
    se = np.sqrt(a_se.astype(np.float64) ** 2 + b_se.astype(np.float64) ** 2)
    out = (d > 0) & ~(d <= Z_MAX * se)
    return float(out.mean()) if out.size else 0.0


def pooled_z(a_irr, a_se, b_irr, b_se) -> float:
    """max over channels of |mean_a − mean_b| / σ of that difference (independent per-point errors)."""
    a_irr, b_irr = a_irr.astype(np.float64), b_irr.astype(np.float64)
    se = np.sqrt((a_se.astype(np.float64) ** 2).sum(axis=0) + (b_se.astype(np.float64) ** 2).sum(axis=0)) / len(a_irr)
    return analytic_z(a_irr.mean(axis=0)[None], se[None], b_irr.mean(axis=0)[None])


def _timed(fn: Callable[[], list[Check]]) -> list[Check]:
    t0 = time.perf_counter()
    out = fn()
    dt = time.perf_counter() - t0
    for c in out:
        c.seconds = dt / max(1, len(out))
    return out


def _estimate(scene_or_converted, p, n, spp: int, seed: int, **kw):
    converted = scene_or_converted  # a Scene (converted here), a MitsubaScene or an mi.Scene (passed through)
    if isinstance(converted, Scene):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            converted = to_mitsuba(scene_or_converted, allow_dark=True)
    kw.setdefault("min_spp", spp)
    kw.setdefault("max_spp", spp)
    return estimate_irradiance(converted, p, n, seed=seed, **kw)


def _floor_points(count: int, rng: np.random.Generator, half: float = 1.5) -> np.ndarray:
    xy = rng.uniform(-half, half, (count, 2))
    return np.column_stack([xy, np.zeros(count)])


UP = np.array([0.0, 0.0, 1.0])


def _under_light_expected(p: np.ndarray, area_factor: float = 1.0, intensity: float = LIGHT_INTENSITY) -> np.ndarray:
    s = math.sqrt(area_factor)
    hx, hy = LIGHT_HALF[0] * s, LIGHT_HALF[1] * s
    ff = np.array([rect_form_factor(x, y, -hx, hx, -hy, hy, LIGHT_HEIGHT) for x, y, _ in p])
    radiance = intensity / area_factor * np.asarray(LIGHT_COLOR)
    return math.pi * ff[:, None] * radiance[None, :]


# --- axis: light_scale --------------------------------------------------------------------------


def light_scale(ctx: StressContext) -> Iterator[Check]:
    axis = "light_scale"
    rng = np.random.default_rng(ctx.seed)
    npts = 16 if ctx.quick else 64
    spp_lo, spp_hi = (64, 1024) if ctx.quick else (256, 8192)
    p = _floor_points(npts, rng)
    n = np.tile(UP, (npts, 1))
    base_expected = _under_light_expected(p)
    rooms_pts, rooms_n, _ = room_points(2, 40 if ctx.quick else 200, rng)
    room_spp = 32 if ctx.quick else 128
    ref = None
    ref_room = None
    for k in (0, *[k for k in SCALE_EXPONENTS if k != 0]):
        s = 10.0 ** k
        case = f"scale 1e{k:+d}"

        def one(s=s, case=case) -> list[Check]:
            nonlocal ref, ref_room
            est = _estimate(light_over_floor(LIGHT_INTENSITY * s), p, n, 0, ctx.seed + 1,
                            target_rel_error=0.02, min_spp=spp_lo, max_spp=spp_hi)
            fin = _finite(est.irradiance, est.stderr) and bool(est.valid.all())
            out = [check(axis, case, "reference", "max (|E − E_exact| − 1e-6 E_exact) / σ, point under a rect light",
                         analytic_z(est.irradiance, est.stderr, base_expected * s), Z_MAX, finite=fin,
                         note=f"{npts} points, {int(est.spp.min())}..{int(est.spp.max())} spp")]
            room = _estimate(scaled_lights(row_of_rooms(2, (0,)), s), rooms_pts, rooms_n, room_spp, ctx.seed + 2)
            fin_room = _finite(room.irradiance, room.stderr) and bool(room.valid.all())
            if ref is None:
                ref, ref_room = est, room
                out.append(check(axis, case, "reference", "two-room scene: every reference finite, >= 0", None,
                                 finite=fin_room, passed=fin_room and bool((room.irradiance >= 0).all())))
                return out
            for name, a, b, fa in (("point under a rect light", est, ref, fin), ("two-room scene", room, ref_room,
                                                                                 fin_room)):
                e1 = b.irradiance.astype(np.float64)
                es = a.irradiance.astype(np.float64) / s
                pos = e1 > 0
                zero_ok = bool((a.irradiance[~pos] == 0).all())
                rel = float(np.max(np.abs(es[pos] - e1[pos]) / e1[pos])) if pos.any() else 0.0
                out.append(check(axis, case, "reference", f"max |E_s/s − E_1| / E_1 (same seed), {name}", rel,
                                 LINEARITY_RTOL, finite=fa, passed=fa and zero_ok and rel <= LINEARITY_RTOL,
                                 note="" if zero_ok else "a point black at scale 1 is not black here"))
                se1 = b.stderr.astype(np.float64)
                sp = se1 > 0
                rel_se = float(np.max(np.abs(a.stderr[sp] / s - se1[sp]) / se1[sp])) if sp.any() else 0.0
                same_spp = bool(np.array_equal(a.spp, b.spp))
                out.append(check(axis, case, "reference", f"max |σ_s/s − σ_1| / σ_1 and equal spp, {name}", rel_se,
                                 STDERR_RTOL, finite=fa, passed=fa and same_spp and rel_se <= STDERR_RTOL,
                                 note="" if same_spp else "the adaptive schedule spent different sample counts"))
            return out

        yield from _timed(one)


# --- axis: units_and_offset ---------------------------------------------------------------------


@functools.lru_cache(maxsize=2)
def _tiny_scene(index: int = 0) -> Scene:
    return generate_scene("tiny", 0, index)


def _geometry_error(a: Scene, b: Scene) -> tuple[float, str]:
    """(max vertex / light-position distance / scene extent, or light radiance / area relative error; note)."""
    if len(a.meshes) != len(b.meshes) or len(a.lights) != len(b.lights):
        return math.inf, f"{len(b.meshes)} meshes, {len(b.lights)} lights read for {len(a.meshes)}, {len(a.lights)}"
    lo, hi = a.bounds()
    extent = float(np.max(hi - lo)) or 1.0
    err = 0.0
    for ma, mb in zip(a.meshes, b.meshes, strict=True):
        if ma.vertices.shape != mb.vertices.shape or not np.array_equal(ma.faces, mb.faces):
            return math.inf, f"mesh {ma.name!r}: vertex layout changed"
        err = max(err, float(np.abs(ma.vertices.astype(np.float64) - mb.vertices).max(initial=0.0)) / extent)
    for la, lb in zip(a.lights, b.lights, strict=True):
        err = max(err, float(np.abs(la.position - lb.position).max()) / extent)
        ra, rb = la.radiance(), lb.radiance()
        err = max(err, float(np.max(np.abs(ra - rb) / np.maximum(np.abs(ra), 1e-30))))
        err = max(err, abs(la.area() - lb.area()) / max(la.area(), 1e-30))
    return err, ""


def units_and_offset(ctx: StressContext) -> Iterator[Check]:
    axis = "units_and_offset"
    scene = _tiny_scene(0)
    nq = 300 if ctx.quick else 4000
    spp = 32 if ctx.quick else 256
    q = sample_query_points(scene, nq, np.random.default_rng(ctx.seed)).values
    p, n = q[:, :3].astype(np.float64), q[:, 3:6].astype(np.float64)
    base = _estimate(scene, p, n, spp, ctx.seed + 3)

    def compare(est, case: str, subject: str, what: str, note: str = "") -> list[Check]:
        ok = est.valid & base.valid
        fin = _finite(est.irradiance[ok], est.stderr[ok])
        frac = outlier_fraction(est.irradiance[ok], est.stderr[ok], base.irradiance[ok], base.stderr[ok])
        extra = float(np.mean(base.valid & ~est.valid))
        zp = pooled_z(est.irradiance[ok], est.stderr[ok], base.irradiance[ok], base.stderr[ok])
        return [check(axis, case, subject, f"fraction of (query, channel) with |ΔE| > 4 σ_combined vs {what}", frac,
                      OUTLIER_FRACTION, finite=fin, note=note),
                check(axis, case, subject, f"max over channels of |Δ mean E| / σ_pooled vs {what}", zp, Z_MAX,
                      finite=fin),
                check(axis, case, subject, f"fraction of queries rejected by the probe that are valid in {what}", extra,
                      OUTLIER_FRACTION, note=f"{est.reject_counts()}")]

    for mpu in UNITS:
        case = f"metersPerUnit {mpu:g}"

        def one(mpu=mpu, case=case) -> list[Check]:
            path = ctx.scratch / f"units_{mpu:g}.usdc"
            write_usd_in_units(scene, path, mpu)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                back = read_usd(path)
            err, note = _geometry_error(scene, back)
            out = [check(axis, case, "reader", "max canonical geometry error (vertices / extent, light L and area)",
                         err, GEOMETRY_RTOL, finite=math.isfinite(err), note=note)]
            if math.isfinite(err):
                out += compare(_estimate(back, p, n, spp, ctx.seed + 3), case, "reference", "the metre scene")
            return out

        yield from _timed(one)

    d = np.full(3, OFFSET)
    far = translated(scene, d)
    pf = (p + d).astype(np.float32).astype(np.float64)  # the float32 queries a far scene's queries.parquet holds
    qf = np.column_stack([pf, n]).astype(np.float32)
    case = f"offset {OFFSET:g} m"

    def production() -> list[Check]:
        settings = ReferenceSettings(min_spp=spp, max_spp=spp, seed=ctx.seed + 3, allow_dark=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gt = query_ground_truth(far, qf, settings)
        irr = np.full((nq, 3), np.nan, np.float32)
        se = np.full((nq, 3), np.nan, np.float32)
        irr[gt.keep], se[gt.keep] = gt.irradiance, gt.stderr
        ok = gt.keep & base.valid
        fin = _finite(irr[ok], se[ok])
        frac = outlier_fraction(irr[ok], se[ok], base.irradiance[ok], base.stderr[ok])
        mean_ratio = float(np.nanmean(irr[ok].astype(np.float64)) / np.nanmean(base.irradiance[ok].astype(np.float64)))
        note = f"mean E ratio {mean_ratio:.3f}; {gt.stats['dropped']}"
        zp = pooled_z(irr[ok], se[ok], base.irradiance[ok], base.stderr[ok])
        if frac > OUTLIER_FRACTION or zp > Z_MAX:
            note = ("REGRESSION: query_ground_truth must render a far scene in a scene-centred frame (Mitsuba spawns "
                    "rays ~(1 + |p|)·8.9e-5 m off surfaces, 0.9 m at 1e4 m); " + note)
        extra = float(np.mean(base.valid & ~gt.keep))
        return [check(axis, case, "reference (query_ground_truth)",
                      "fraction of (query, channel) with |ΔE| > 4 σ_combined vs the untranslated scene", frac,
                      OUTLIER_FRACTION, finite=fin, note=note),
                check(axis, case, "reference (query_ground_truth, world frame)",
                      "max over channels of |Δ mean E| / σ_pooled vs the untranslated scene", zp, Z_MAX, finite=fin,
                      note=f"mean E ratio {mean_ratio:.3f}"),
                check(axis, case, "reference (query_ground_truth, world frame)",
                      "fraction of queries rejected by the probe that are valid untranslated", extra, OUTLIER_FRACTION,
                      note=str(gt.stats["dropped"]))]

    def centred() -> list[Check]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            converted = to_mitsuba(far, allow_dark=True, centre=True)
        return compare(_estimate(converted, pf, n, spp, ctx.seed + 3), case, "reference (to_mitsuba centre=True)",
                       "the untranslated scene", note=f"origin {converted.origin.tolist()}")

    yield from _timed(production)
    yield from _timed(centred)


# --- axis: extreme_materials_lights -------------------------------------------------------------


def _pooled_check(axis: str, case: str, est, expected: float, note: str = "") -> list[Check]:
    irr, se = est.irradiance.astype(np.float64), est.stderr.astype(np.float64)
    fin = _finite(irr, se) and bool(est.valid.all())
    per_point = analytic_z(irr, se, np.full_like(irr, expected))
    # pooled over points, per channel (the channels of a grey scene are the same samples: not independent)
    pooled = irr.mean(axis=0)
    pooled_se = np.sqrt((se**2).sum(axis=0)) / len(irr)
    zp = analytic_z(pooled[None], pooled_se[None], np.full((1, 3), expected))
    pooled = float(pooled[1])
    return [check(axis, case, "reference", "max per-point |E − π L_e/(1−a)| / σ", per_point, 5.0, finite=fin,
                  note=note),
            check(axis, case, "reference", "max over channels of pooled |mean E − π L_e/(1−a)| / σ_pooled (energy)",
                  zp, Z_MAX, finite=fin, note=f"mean {pooled:.5g} vs {expected:.5g}")]


def extreme_materials_lights(ctx: StressContext) -> Iterator[Check]:
    axis = "extreme_materials_lights"
    rng = np.random.default_rng(ctx.seed)
    per_face = 8 if ctx.quick else 32
    fp, fn = furnace_points(per_face, rng)
    spp_f = 1024 if ctx.quick else 4096
    le = 1.0

    for albedo in (0.5, 0.9, 0.99):
        def furnace(albedo=albedo) -> list[Check]:
            est = _estimate(furnace_scene(albedo, le), fp, fn, spp_f, ctx.seed + 4)
            note = f"{len(fp)} points × {spp_f} spp"
            if albedo >= RR_FINITE_VARIANCE_ALBEDO:
                note = RR_NOTE + note
            checks = _pooled_check(axis, f"furnace albedo {albedo:g}", est, math.pi * le / (1 - albedo), note=note)
            if albedo >= RR_FINITE_VARIANCE_ALBEDO:
                for c in checks:
                    c.known = "Mitsuba's Russian roulette: infinite-variance samples for albedo >= 0.975"
            return checks
        yield from _timed(furnace)

    def albedo_zero() -> list[Check]:
        scene = furnace_scene(0.0, le)
        prod = _estimate(scene, fp, fn, 32, ctx.seed + 4)
        rejected = bool((prod.reject_reason == REJECT_BLACK).all()) and bool((prod.spp == 0).all())
        out = [check(axis, "furnace albedo 0", "reference (probe estimator)",
                     "points on a black surface are rejected as 'black' (never NaN ground truth)", None,
                     passed=rejected, note=str(prod.reject_counts()))]
        est = _estimate(scene, fp, fn, spp_f // 4, ctx.seed + 4, glossy="all")
        return out + _pooled_check(axis, "furnace albedo 0 (gather estimator)", est, math.pi * le)

    yield from _timed(albedo_zero)

    def albedo_one() -> list[Check]:
        t0 = time.perf_counter()
        est = _estimate(furnace_scene(1.0, le), fp[:12], fn[:12], 32, ctx.seed + 4)
        dt = time.perf_counter() - t0
        fin = _finite(est.irradiance, est.stderr) and bool(est.valid.all())
        out = [check(axis, "furnace albedo 1 with emitter (E diverges)", "reference",
                     "seconds to finish 12 points × 32 spp (Russian roulette ends every path)", dt, ALBEDO_ONE_SECONDS,
                     finite=fin, note=f"mean E {float(np.mean(est.irradiance)):.3g} (finite, meaningless: "
                                      f"π L_e/(1−a) is infinite)")]
        dark = _estimate(furnace_scene(1.0, 0.0), fp[:12], fn[:12], 32, ctx.seed + 4)
        zero = bool(dark.valid.all()) and bool((dark.irradiance == 0).all()) and bool((dark.stderr == 0).all())
        out.append(check(axis, "furnace albedo 1 without emitter", "reference", "max E (exactly 0 expected)",
                         float(np.max(dark.irradiance)) if dark.valid.any() else None, 0.0,
                         finite=_finite(dark.irradiance), passed=zero))
        return out

    yield from _timed(albedo_one)

    npts = 16 if ctx.quick else 64
    spp_lo, spp_hi = (64, 1024) if ctx.quick else (256, 8192)
    p = _floor_points(npts, rng)
    n = np.tile(UP, (npts, 1))

    def tiny_emitter() -> list[Check]:
        est = _estimate(light_over_floor(area_factor=1e-4), p, n, 0, ctx.seed + 5, target_rel_error=0.02,
                        min_spp=spp_lo, max_spp=spp_hi)
        fin = _finite(est.irradiance, est.stderr) and bool(est.valid.all())
        return [check(axis, "tiny bright emitter (area × 1e-4, radiance × 1e4)", "reference",
                      "max (|E − E_exact| − 1e-6 E_exact) / σ", analytic_z(est.irradiance, est.stderr,
                                                                          _under_light_expected(p, 1e-4)),
                      Z_MAX, finite=fin, note=f"{npts} points, {int(est.spp.min())}..{int(est.spp.max())} spp")]

    yield from _timed(tiny_emitter)

    def grazing() -> list[Check]:
        scene, corners = grazing_light_scene()
        xs = np.linspace(-1.0, 1.2, npts)  # elevation of the light's centre seen from the point: ~1.5° .. 8°
        pg = np.column_stack([xs, rng.uniform(-0.3, 0.3, npts), np.zeros(npts)])
        expected = np.array([polygon_form_factor(x, UP, corners) for x in pg])[:, None] * math.pi * (
            LIGHT_INTENSITY * np.asarray(LIGHT_COLOR))[None, :]
        est = _estimate(scene, pg, n, 0, ctx.seed + 6, target_rel_error=0.02, min_spp=spp_lo, max_spp=spp_hi)
        fin = _finite(est.irradiance, est.stderr) and bool(est.valid.all())
        return [check(axis, "light at a grazing angle (vertical light 2 cm above the floor)", "reference",
                      "max (|E − E_exact| − 1e-6 E_exact) / σ", analytic_z(est.irradiance, est.stderr, expected),
                      Z_MAX, finite=fin, note=f"E_exact {expected[:, 1].min():.3g}..{expected[:, 1].max():.3g} W/m²")]

    yield from _timed(grazing)

    per_room = 40 if ctx.quick else 200
    spp_r = 64 if ctx.quick else 512
    for n_rooms, label in ((2, "room lit only through a doorway"), (4, "lights off in 3 of 4 rooms")):
        def rooms(n_rooms=n_rooms, label=label) -> list[Check]:
            pr, nr, which = room_points(n_rooms, per_room, rng)
            est = _estimate(row_of_rooms(n_rooms, (0,)), pr, nr, spp_r, ctx.seed + 7)
            irr, se = est.irradiance.astype(np.float64), est.stderr.astype(np.float64)
            fin = _finite(irr, se) and bool(est.valid.all())
            out = [check(axis, label, "reference", "min E over queries (finite, >= 0 required)",
                         float(irr.min()), None, finite=fin, passed=fin and bool((irr >= 0).all()),
                         note=str(est.reject_counts()) if not est.valid.all() else "")]
            dark = which > 0
            lit_frac = float(np.mean(irr[dark].max(axis=1) > 0))
            out.append(check(axis, label, "reference", "1 − fraction of queries in unlit rooms with E > 0",
                             1.0 - lit_frac, 0.1, finite=fin))
            y = irr @ np.array([0.2126, 0.7152, 0.0722])
            sy = np.sqrt((se**2) @ np.array([0.2126, 0.7152, 0.0722]) ** 2)
            means = [y[which == i].mean() for i in range(n_rooms)]
            ses = [math.sqrt(float((sy[which == i] ** 2).sum())) / int((which == i).sum()) for i in range(n_rooms)]
            rises = sum(means[i + 1] - means[i] > Z_MAX * math.hypot(ses[i], ses[i + 1]) for i in range(n_rooms - 1))
            out.append(check(axis, label, "reference", "adjacent room pairs whose mean E rises away from the light",
                             rises, 0, finite=fin, note="mean Y per room: " + ", ".join(f"{m:.3g}" for m in means)))
            return out

        yield from _timed(rooms)


AXES = {"light_scale": light_scale, "units_and_offset": units_and_offset,
        "extreme_materials_lights": extreme_materials_lights}
