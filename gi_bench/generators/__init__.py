"""Procedural indoor scenes: floorplan, walls and openings, furniture, materials, lights.

`generate_scene(preset, seed, index)` is the entry point: a pure function of its arguments.
Nothing in this package imports pxr, mitsuba or torch.
"""

from gi_bench.generators.indoor import STREAMS, generate_scene, scene_rng, scene_seed_sequence
from gi_bench.generators.presets import PRESETS, Preset, get_preset

__all__ = ["PRESETS", "STREAMS", "Preset", "generate_scene", "get_preset", "scene_rng", "scene_seed_sequence"]
