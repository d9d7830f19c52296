"""Materials: diffuse albedo from class palettes, spatially varying patterns, glossy options.

Every albedo is kept within [ALBEDO_MIN, ALBEDO_MAX] = [0.02, 0.9] per channel: no surface
is perfectly black (it would make irradiance targets meaningless to shade) or brighter than
real paints (albedo near 1 makes light bounce forever and references slow to converge).
Palette colours are linear Rec.709 reflectances.

Patterns (stripes, checkers, smooth noise) are per-face colours evaluated at face
centroids, so a patterned surface needs tessellation (`PATTERN_DENSITY`).
"""

from __future__ import annotations

import numpy as np

from gi_bench.scene import Material

ALBEDO_MIN = 0.02
ALBEDO_MAX = 0.9
PATTERN_DENSITY = 6.0  # cells per metre on patterned surfaces
PATTERNS: tuple[str, ...] = ("stripes", "checkers", "noise")

# Base reflectances per class (linear RGB). Jitter is applied per material.
PALETTES: dict[str, list[tuple[float, float, float]]] = {
    "wall": [(0.80, 0.78, 0.72), (0.70, 0.72, 0.75), (0.62, 0.55, 0.45), (0.45, 0.55, 0.50),
             (0.75, 0.62, 0.55), (0.35, 0.40, 0.55), (0.85, 0.85, 0.85)],
    "floor": [(0.35, 0.22, 0.12), (0.50, 0.36, 0.22), (0.20, 0.14, 0.09), (0.60, 0.58, 0.55),
              (0.25, 0.25, 0.27), (0.55, 0.45, 0.35)],
    "ceiling": [(0.85, 0.85, 0.83), (0.80, 0.80, 0.80), (0.78, 0.76, 0.72)],
    "wood": [(0.45, 0.28, 0.14), (0.30, 0.18, 0.09), (0.62, 0.45, 0.28), (0.18, 0.11, 0.06)],
    "metal": [(0.55, 0.55, 0.56), (0.30, 0.30, 0.32), (0.70, 0.62, 0.45), (0.08, 0.08, 0.08)],
    "fabric": [(0.55, 0.15, 0.12), (0.15, 0.25, 0.45), (0.40, 0.40, 0.38), (0.20, 0.35, 0.20),
               (0.65, 0.55, 0.40), (0.08, 0.08, 0.09)],
    "leather": [(0.25, 0.13, 0.07), (0.08, 0.06, 0.05), (0.45, 0.30, 0.18)],
    "plastic": [(0.80, 0.80, 0.78), (0.10, 0.10, 0.10), (0.70, 0.20, 0.15), (0.20, 0.45, 0.70)],
    "ceramic": [(0.85, 0.84, 0.80), (0.30, 0.45, 0.55), (0.55, 0.30, 0.20)],
    "paper": [(0.80, 0.78, 0.70), (0.60, 0.20, 0.15), (0.20, 0.30, 0.50), (0.30, 0.45, 0.25)],
    "foliage": [(0.08, 0.20, 0.05), (0.12, 0.28, 0.08), (0.18, 0.30, 0.10)],
    "lampshade": [(0.85, 0.80, 0.70), (0.80, 0.80, 0.80), (0.60, 0.50, 0.35)],
    "rug": [(0.50, 0.12, 0.10), (0.18, 0.22, 0.40), (0.55, 0.50, 0.40), (0.25, 0.25, 0.25)],
    "fixture": [(0.85, 0.85, 0.85), (0.75, 0.75, 0.75)],
}

# Classes that become glossy when a preset asks for glossy surfaces: (roughness range, metallic)
GLOSSY_CLASSES: dict[str, tuple[tuple[float, float], float]] = {
    "metal": ((0.15, 0.5), 1.0),
    "ceramic": ((0.05, 0.3), 0.0),
    "plastic": ((0.2, 0.6), 0.0),
    "floor": ((0.3, 0.7), 0.0),
    "leather": ((0.4, 0.7), 0.0),
}


def clamp_albedo(rgb) -> np.ndarray:
    return np.clip(np.asarray(rgb, np.float64), ALBEDO_MIN, ALBEDO_MAX)


def palette_albedo(cls: str, rng: np.random.Generator) -> tuple[float, float, float]:
    """A colour of class `cls` with ±15 % brightness and small hue jitter, clamped."""
    if cls not in PALETTES:
        raise ValueError(f"no palette for material class {cls!r}; known: {sorted(PALETTES)}")
    base = np.asarray(PALETTES[cls][int(rng.integers(len(PALETTES[cls])))])
    rgb = base * rng.uniform(0.85, 1.15) * rng.uniform(0.95, 1.05, size=3)
    return tuple(float(c) for c in clamp_albedo(rgb))


def make_material(name: str, cls: str, rng: np.random.Generator, glossy: bool) -> Material:
    albedo = palette_albedo(cls, rng)
    roughness = metallic = None
    if glossy and cls in GLOSSY_CLASSES and rng.random() < 0.6:
        (r0, r1), metal = GLOSSY_CLASSES[cls]
        roughness = float(rng.uniform(r0, r1))
        metallic = float(metal)
    return Material(name=name, albedo=albedo, roughness=roughness, metallic=metallic)


def pattern_colors(kind: str, centroids: np.ndarray, base: np.ndarray,
                   rng: np.random.Generator) -> np.ndarray:
    """[F, 3] per-face albedo of a pattern over world-space face centroids.

    stripes: two colours alternating along a random in-plane direction;
    checkers: a 3D checkerboard; noise: a smooth sum of random plane waves modulating
    brightness by ±35 %. The parameters come from `rng`; the result is clamped.
    """
    base = np.asarray(base, np.float64)
    c = np.asarray(centroids, np.float64)
    if kind == "stripes":
        second = base * rng.uniform(0.5, 0.8) + rng.uniform(-0.05, 0.05, 3)
        period = rng.uniform(0.15, 0.6)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        phase = np.floor(c @ direction / period).astype(np.int64) % 2
        out = np.where(phase[:, None] == 0, base[None], second[None])
    elif kind == "checkers":
        second = base * rng.uniform(0.3, 0.7)
        period = rng.uniform(0.2, 0.6)
        cells = np.floor(c / period).astype(np.int64).sum(axis=1) % 2
        out = np.where(cells[:, None] == 0, base[None], second[None])
    elif kind == "noise":
        waves = rng.normal(size=(4, 3)) * rng.uniform(2.0, 8.0)
        phases = rng.uniform(0, 2 * np.pi, 4)
        value = np.sin(c @ waves.T + phases).mean(axis=1)  # in [-1, 1]
        out = base[None] * (1.0 + 0.35 * value[:, None])
    else:
        raise ValueError(f"unknown pattern {kind!r}; expected one of {PATTERNS}")
    return clamp_albedo(out).astype(np.float32)
