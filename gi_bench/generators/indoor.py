"""Scene assembly (placeholder: one box room; the full generator replaces this)."""

from __future__ import annotations

import zlib

import numpy as np

from gi_bench.generators.geometry import TriSoup, add_box
from gi_bench.generators.presets import Preset, get_preset
from gi_bench.scene import Light, Material, Room, Scene


# Independent random streams of one scene, by purpose. Append only: the position of a name
# is part of the data contract (changing it changes every dataset).
STREAMS: tuple[str, ...] = ("layout", "furniture", "materials", "lights", "scene_points", "query_points",
                            "cameras")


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


def generate_scene(preset: str | Preset, seed: int, index: int) -> Scene:
    p = get_preset(preset) if isinstance(preset, str) else preset
    rng = np.random.default_rng(scene_seed_sequence(p.name, seed, index))
    w, d, h = 4.0, float(rng.uniform(3, 5)), 2.6
    scene = Scene(rooms=[Room(0, 0.0, 0.0, w, d, 0.0, h)])
    soup = TriSoup()
    t = 0.2
    scene.solids.append(add_box(soup, (w / 2, d / 2, -t / 2), (w + 2 * t, d + 2 * t, t)))
    scene.meshes.append(soup.to_mesh("floor", "floor", "floor", 0))
    scene.materials["floor"] = Material("floor", (0.5, 0.4, 0.3))
    tr = np.eye(4)
    tr[:3, 3] = (w / 2, d / 2, h - 0.01)
    scene.lights.append(Light("light_0", "rect", tr, intensity=10.0, width=1.0, height=0.5))
    scene.metadata = {"preset": p.name, "seed": int(seed), "index": int(index)}
    return scene
