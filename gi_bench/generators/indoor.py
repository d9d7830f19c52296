"""Scene assembly: floorplan → shell → furniture → materials → lights, as one pure function.

`generate_scene(preset, seed, index)` depends only on its arguments. Each stage draws from
its own random stream (`STREAMS`), so e.g. changing the furniture library never moves the
walls, and scene `i` never depends on which worker made it or in what order.
"""

from __future__ import annotations

import zlib

import numpy as np

from gi_bench.generators.floorplan import Floorplan, make_floorplan
from gi_bench.generators.geometry import TriSoup, merge_soups
from gi_bench.generators.lights import (
    cct_to_rgb,
    ceiling_panels,
    emissive_strip,
    set_bulb,
)
from gi_bench.generators.materials import (
    PATTERN_DENSITY,
    PATTERNS,
    make_material,
    palette_albedo,
    pattern_colors,
)
from gi_bench.generators.placement import furnish_room
from gi_bench.generators.presets import Preset, get_preset
from gi_bench.generators.structure import build_shell, facing_room
from gi_bench.scene import Light, Material, Mesh, Room, Scene

# Independent random streams of one scene, by purpose. Append only: the position of a name
# is part of the data contract (changing it changes every dataset).
STREAMS: tuple[str, ...] = ("layout", "furniture", "materials", "lights", "scene_points", "query_points",
                            "cameras", "references")

SKY_RADIANCE_RANGE = (20.0, 80.0)  # W·sr⁻¹·m⁻², exterior sky panels (presets with exterior_emitter)


def scene_seed_sequence(preset: str, seed: int, index: int, stream: str = "layout") -> np.random.SeedSequence:
    """The SeedSequence of one purpose of scene `index`: depends on nothing else.

    Streams are independent, so e.g. asking for more query points never changes the
    geometry, and scene `i` never depends on worker count or order.
    """
    if stream not in STREAMS:
        raise ValueError(f"unknown random stream {stream!r}; expected one of {STREAMS}")
    entropy = [zlib.crc32(preset.encode()), int(seed), int(index)]
    return np.random.SeedSequence(entropy, spawn_key=(STREAMS.index(stream),))


def scene_rng(preset: str, seed: int, index: int, stream: str) -> np.random.Generator:
    return np.random.default_rng(scene_seed_sequence(preset, seed, index, stream))


ROOM_KINDS: tuple[str, ...] = ("living", "bedroom", "office", "dining", "hallway")


def _assign_room_kinds(rooms: list[Room], rng: np.random.Generator) -> None:
    """Largest room of a multi-room plan is the living room, tiny ones hallways, the rest drawn."""
    largest = max(rooms, key=lambda r: r.area)
    for r in rooms:
        if r.area < 6.0:
            r.kind = "hallway"
        elif len(rooms) > 1 and r is largest:
            r.kind = "living"
        else:
            r.kind = str(rng.choice(["bedroom", "office", "dining", "living"], p=[0.45, 0.2, 0.15, 0.2]))


def _centroids(mesh: Mesh) -> np.ndarray:
    return mesh.vertices[mesh.faces].astype(np.float64).mean(axis=1)


def _shell_meshes(plan: Floorplan, rooms: list[Room], preset: Preset, rng: np.random.Generator,
                  scene: Scene) -> None:
    """Walls (one mesh, per-face paint of the room each face looks into), floors, ceilings."""
    glossy = preset.glossy
    wall_paint = [palette_albedo("wall", rng) for _ in rooms]
    wall_pattern = [PATTERNS[int(rng.integers(len(PATTERNS)))] if rng.random() < preset.pattern_prob else None
                    for _ in rooms]
    floor_mats = [make_material(f"floor_{r.index}", "floor", rng, glossy) for r in rooms]
    floor_pattern = [PATTERNS[int(rng.integers(len(PATTERNS)))] if rng.random() < preset.pattern_prob else None
                     for _ in rooms]
    ceiling_mat = make_material("ceiling", "ceiling", rng, False)
    wall_density = max(preset.detail, PATTERN_DENSITY if any(wall_pattern) else 0.0)
    floor_density = [max(preset.detail, PATTERN_DENSITY if p else 0.0) for p in floor_pattern]
    shell = build_shell(plan, wall_density, floor_density, preset.detail)
    scene.solids.extend(shell.solids)

    walls = shell.walls.to_mesh("walls", "wall_paint", "wall")
    owner = facing_room(walls.vertices, walls.faces, rooms, scene.openings)
    walls.exposed = owner >= 0
    face_albedo = np.empty((walls.num_faces, 3), np.float32)
    cent = _centroids(walls)
    for r in rooms:
        sel = owner == r.index
        if wall_pattern[r.index]:
            face_albedo[sel] = pattern_colors(wall_pattern[r.index], cent[sel], np.asarray(wall_paint[r.index]), rng)
        else:
            face_albedo[sel] = wall_paint[r.index]
    face_albedo[owner < 0] = wall_paint[0]  # hidden faces: any valid colour
    walls.face_albedo = face_albedo
    scene.materials["wall_paint"] = Material("wall_paint", tuple(float(c) for c in np.mean(wall_paint, axis=0)))
    scene.meshes.append(walls)

    for r in rooms:
        floor = shell.floors[r.index].to_mesh(f"floor_{r.index}", floor_mats[r.index].name, "floor", r.index)
        floor.exposed = facing_room(floor.vertices, floor.faces, rooms, scene.openings) >= 0
        if floor_pattern[r.index]:
            floor.face_albedo = pattern_colors(floor_pattern[r.index], _centroids(floor),
                                               np.asarray(floor_mats[r.index].albedo), rng)
        scene.materials[floor_mats[r.index].name] = floor_mats[r.index]
        scene.meshes.append(floor)
        ceiling = shell.ceilings[r.index].to_mesh(f"ceiling_{r.index}", ceiling_mat.name, "ceiling", r.index)
        ceiling.exposed = facing_room(ceiling.vertices, ceiling.faces, rooms, scene.openings) >= 0
        scene.meshes.append(ceiling)
    scene.materials[ceiling_mat.name] = ceiling_mat


def _furnish(rooms: list[Room], preset: Preset, rng_furniture: np.random.Generator,
             rng_materials: np.random.Generator, scene: Scene
             ) -> tuple[dict[int, list[Light]], dict[int, list[tuple[float, float, float]]]]:
    """Place furniture; returns the (unit) lamp bulbs per room for the lighting stage and
    the (x, y, radius) discs of pendant lamps that ceiling panels must keep clear of."""
    bulbs: dict[int, list[Light]] = {}
    pendants: dict[int, list[tuple[float, float, float]]] = {}
    for r in rooms:
        pieces = furnish_room(r, scene.openings, rng_furniture, furniture_per_m2=preset.furniture_per_m2,
                              max_pieces=preset.max_furniture_per_room, lamp_prob=preset.lamp_prob,
                              density=preset.detail)
        for k, piece in enumerate(pieces):
            scene.solids.extend(piece.solids)
            by_class: dict[str, list[TriSoup]] = {}
            for part in piece.parts:
                by_class.setdefault(part.material_class, []).append(part.soup)
            for cls in sorted(by_class):
                name = f"room{r.index}_{piece.kind}{k}_{cls}"
                mat = make_material(name, cls, rng_materials, preset.glossy)
                scene.materials[name] = mat
                mesh = merge_soups(by_class[cls]).to_mesh(name, name, piece.kind, r.index)
                scene.meshes.append(mesh)
            for j, bulb in enumerate(piece.lights):
                bulb.name = f"room{r.index}_{piece.kind}{k}_bulb{j}"
                bulbs.setdefault(r.index, []).append(bulb)
            if piece.kind == "pendant_lamp":
                x0, y0, _ = np.min([s.aabb()[0] for s in piece.solids], axis=0)
                x1, y1, _ = np.max([s.aabb()[1] for s in piece.solids], axis=0)
                pendants.setdefault(r.index, []).append(((x0 + x1) / 2, (y0 + y1) / 2,
                                                         0.5 * float(np.hypot(x1 - x0, y1 - y0))))
    return bulbs, pendants


def _light(rooms: list[Room], preset: Preset, bulbs: dict[int, list[Light]],
           pendants: dict[int, list[tuple[float, float, float]]], rng: np.random.Generator, scene: Scene) -> None:
    on = [bool(rng.random() >= preset.lights_off_prob) for _ in rooms]
    if not any(on):  # never a whole scene dark
        on[int(rng.integers(len(rooms)))] = True
    for r, lit in zip(rooms, on, strict=True):
        r.lights_on = lit
        cct = float(rng.uniform(*preset.cct_range))
        lamp_cct = float(rng.uniform(preset.cct_range[0], min(preset.cct_range[1], 3500.0)))
        room_bulbs = bulbs.get(r.index, [])
        panels, housing, solids = ceiling_panels(r, rng, preset.lights_per_m2, cct, pendants.get(r.index, []),
                                                 preset.detail,
                                                 f"room{r.index}")
        scene.solids.extend(solids)
        if housing.num_faces:
            scene.meshes.append(housing.to_mesh(f"room{r.index}_fixtures", "fixture", "light_fixture", r.index))
        bulb_settings = [set_bulb(b, rng, lamp_cct, r.index) for b in room_bulbs]
        if lit:
            scene.lights.extend(panels)
            scene.lights.extend(bulb_settings)
        if rng.random() < preset.strip_prob:
            soup, solid, radiance = emissive_strip(r, rng, preset.detail)
            scene.solids.append(solid)
            name = f"room{r.index}_strip"
            color = np.asarray(cct_to_rgb(cct))
            emission = tuple(float(c) for c in radiance * color) if lit else (0.0, 0.0, 0.0)
            scene.materials[name] = Material(name, palette_albedo("fixture", rng), emission=emission)
            scene.meshes.append(soup.to_mesh(name, name, "light_strip", r.index))
    scene.materials["fixture"] = Material("fixture", palette_albedo("fixture", rng))


def _sky(preset: Preset, rng: np.random.Generator, scene: Scene) -> None:
    """With `exterior_emitter`, a sky panel outside every window, facing in."""
    if not preset.exterior_emitter:
        return
    for k, o in enumerate(o for o in scene.openings if o.kind == "window"):
        lo, hi = np.asarray(o.lo), np.asarray(o.hi)
        centre = 0.5 * (lo + hi)
        room = scene.rooms[o.rooms[0]]
        inside = np.array([(room.x0 + room.x1) / 2, (room.y0 + room.y1) / 2, centre[2]])
        thin = int(np.argmin(hi[:2] - lo[:2]))  # the axis through the wall
        outward = np.zeros(3)
        outward[thin] = np.sign(centre[thin] - inside[thin])
        pos = centre + outward * (0.5 * (hi[thin] - lo[thin]) + 0.5)
        # local −Z must point back in (−outward); local X along the window's width
        z_axis = outward
        x_axis = np.zeros(3)
        x_axis[1 - thin] = 1.0
        y_axis = np.cross(z_axis, x_axis)
        tr = np.eye(4)
        tr[:3, 0], tr[:3, 1], tr[:3, 2], tr[:3, 3] = x_axis, y_axis, z_axis, pos
        width = float(hi[1 - thin] - lo[1 - thin]) + 1.0
        height = float(hi[2] - lo[2]) + 1.0
        scene.lights.append(Light(f"sky_{k}", "rect", tr, color=cct_to_rgb(6500.0),
                                  intensity=float(rng.uniform(*SKY_RADIANCE_RANGE)), width=width,
                                  height=height, room=o.rooms[0]))


def generate_scene(preset: str | Preset, seed: int, index: int) -> Scene:
    """Scene `index` of the dataset (preset, seed): a pure function of the three."""
    p = get_preset(preset) if isinstance(preset, str) else preset
    rng_layout = scene_rng(p.name, seed, index, "layout")
    plan = make_floorplan(p, rng_layout)
    rooms = plan.rooms()
    _assign_room_kinds(rooms, rng_layout)
    scene = Scene(rooms=rooms, openings=list(plan.openings))
    rng_materials = scene_rng(p.name, seed, index, "materials")
    _shell_meshes(plan, rooms, p, rng_materials, scene)
    bulbs, pendants = _furnish(rooms, p, scene_rng(p.name, seed, index, "furniture"), rng_materials, scene)
    rng_lights = scene_rng(p.name, seed, index, "lights")
    _light(rooms, p, bulbs, pendants, rng_lights, scene)
    _sky(p, rng_lights, scene)
    scene.metadata = {
        "preset": p.name,
        "seed": int(seed),
        "index": int(index),
        "outline": plan.outline,
        "ceiling_height": plan.ceiling_height,
        "wall_thickness": plan.wall_thickness,
    }
    return scene

