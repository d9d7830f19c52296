"""Lights of a scene in physical units: ceiling panels, lamp bulbs, emissive strips.

Units (docs/ARCHITECTURE.md, "The data contract"): radiance in W·sr⁻¹·m⁻² ("nits" in RGB). Each light is given a radiant
flux Φ in watts (of visible light, not electrical power) and a colour from its correlated
colour temperature (CCT, 2700–6500 K, through colour-science: Planckian locus by Kang 2002 →
CIE XYZ → linear Rec.709, scaled to luminance Y = 1 so colour never changes brightness). A
Lambertian emitter of area A and flux Φ has radiance L = Φ / (π·A), written as the UsdLux
`intensity` with `exposure` 0, `normalize` false and `color` the CCT colour:

- ceiling panel (RectLight, one-sided, facing down): L = Φ / (π·w·h)
- sphere bulb (SphereLight): L = Φ / (π·4πr²)
- disk under a pendant shade (DiskLight, facing down): L = Φ / (π·πr²)
- emissive strip (mesh with UsdPreviewSurface emissiveColor): L = Φ / (π·A_visible)
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np

from gi_bench.generators.geometry import TriSoup, add_box
from gi_bench.scene import Box, Light, Room

PANEL_FLUX_W = (15.0, 60.0)  # radiant flux per ceiling panel
BULB_FLUX_W = (4.0, 15.0)
STRIP_FLUX_PER_M_W = (3.0, 10.0)
HOUSING_DEPTH = 0.03
HOUSING_RIM = 0.02
LIGHT_GAP = 5e-4  # the rect light sits this far below its housing


@functools.lru_cache(maxsize=4096)
def _cct_rgb_cached(cct_k: int) -> tuple[float, float, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # importing colour-science switches numpy's global print options to legacy 1.13;
        # put them back so nothing else in the process changes behaviour
        options = np.get_printoptions()
        import colour

        np.set_printoptions(**options)

        xy = colour.temperature.CCT_to_xy_Kang2002(float(cct_k))
        xyz = colour.xy_to_XYZ(xy)
        rgb = colour.XYZ_to_RGB(xyz, "sRGB", apply_cctf_encoding=False)
    rgb = np.maximum(np.asarray(rgb, np.float64), 0.0)
    y = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
    return tuple(float(c) for c in rgb / y)


def cct_to_rgb(cct: float) -> tuple[float, float, float]:
    """Linear Rec.709 colour of a blackbody-like source at `cct` kelvin, luminance 1.

    CCTs are rounded to whole kelvin (a cache key); valid for 1667–25000 K.
    """
    if not 1667.0 <= cct <= 25000.0:
        raise ValueError(f"CCT {cct} K outside 1667–25000 K")
    return _cct_rgb_cached(int(round(cct)))


def lambertian_radiance(flux_w: float, area_m2: float) -> float:
    """Radiance L (W·sr⁻¹·m⁻²) of a one-sided Lambertian emitter: L = Φ / (π·A)."""
    return flux_w / (math.pi * area_m2)


def ceiling_panels(room: Room, rng: np.random.Generator, lights_per_m2: float, cct: float,
                   avoid_xy: list[tuple[float, float, float]], density: float,
                   name_prefix: str) -> tuple[list[Light], TriSoup, list[Box]]:
    """Rect panels under the ceiling on a regular grid, each in a shallow housing box.

    avoid_xy: (x, y, radius) discs to keep panels away from (pendant lamps); a blocked grid
    spot moves to the nearest free spot, or is dropped when there is none (the list may then
    be empty: the room is lit by its pendants). The housing's bottom face sits behind the
    light and is marked not exposed.
    """
    count = max(1, int(round(room.area * lights_per_m2)))
    nx = max(1, int(round(math.sqrt(count * (room.x1 - room.x0) / (room.y1 - room.y0)))))
    ny = max(1, int(math.ceil(count / nx)))
    w = float(rng.uniform(0.3, 1.0))
    h = float(rng.uniform(0.3, min(1.0, w * 1.5)))
    # a panel may not be larger than its grid cell
    w = min(w, 0.6 * (room.x1 - room.x0) / nx)
    h = min(h, 0.6 * (room.y1 - room.y0) / ny)
    color = cct_to_rgb(cct)
    lights: list[Light] = []
    housing = TriSoup()
    solids: list[Box] = []
    span_x, span_y = room.x1 - room.x0, room.y1 - room.y0

    def free(x: float, y: float, taken: list[tuple[float, float]]) -> bool:
        if any(math.hypot(x - ax, y - ay) < r + 0.5 * math.hypot(w, h) + 0.1 for ax, ay, r in avoid_xy):
            return False
        return all(abs(x - tx) > w + 0.1 or abs(y - ty) > h + 0.1 for tx, ty in taken)

    # fallback spots when a grid spot is blocked (by a pendant lamp): a finer grid, nearest first
    fine = [(room.x0 + (a + 0.5) * span_x / 6, room.y0 + (b + 0.5) * span_y / 6) for a in range(6) for b in range(6)]
    taken: list[tuple[float, float]] = []
    for i in range(nx):
        for j in range(ny):
            if len(taken) >= count:
                break
            x = room.x0 + (i + 0.5) * span_x / nx
            y = room.y0 + (j + 0.5) * span_y / ny
            if not free(x, y, taken):
                spots = sorted(fine, key=lambda q, x=x, y=y: math.hypot(q[0] - x, q[1] - y))
                spot = next((q for q in spots if free(q[0], q[1], taken)
                             and room.x0 + w / 2 + HOUSING_RIM < q[0] < room.x1 - w / 2 - HOUSING_RIM
                             and room.y0 + h / 2 + HOUSING_RIM < q[1] < room.y1 - h / 2 - HOUSING_RIM), None)
                if spot is None:
                    continue  # no room for this panel; the pendant lamps light the room
                x, y = spot
            taken.append((x, y))
            flux = float(rng.uniform(*PANEL_FLUX_W))
            z_bottom = room.ceiling_z - HOUSING_DEPTH
            solids.append(add_box(housing, (x, y, room.ceiling_z - HOUSING_DEPTH / 2),
                                  (w + 2 * HOUSING_RIM, h + 2 * HOUSING_RIM, HOUSING_DEPTH),
                                  density=density, exposed={"-z": False, "+z": False}))
            tr = np.eye(4)
            tr[:3, 3] = (x, y, z_bottom - LIGHT_GAP)
            lights.append(Light(name=f"{name_prefix}_panel_{len(lights)}", kind="rect", transform=tr,
                                color=color, intensity=lambertian_radiance(flux, w * h), width=w,
                                height=h, room=room.index))
    return lights, housing, solids


def set_bulb(light: Light, rng: np.random.Generator, cct: float, room: int) -> Light:
    """Give a lamp's unit bulb (from the furniture library) its flux and colour."""
    flux = float(rng.uniform(*BULB_FLUX_W))
    light.color = cct_to_rgb(cct)
    light.intensity = lambertian_radiance(flux, light.area())
    light.exposure = 0.0
    light.normalize = False
    light.room = room
    return light


def emissive_strip(room: Room, rng: np.random.Generator, density: float) -> tuple[TriSoup, Box, float]:
    """An LED strip along one wall just under the ceiling, touching the wall.

    Returns its triangles, its solid and its emitted radiance (grey; the caller colours it).
    The face against the wall and the top face against the ceiling are hidden by the solids
    test; the radiance spreads the strip's flux over its visible faces.
    """
    side = int(rng.integers(4))
    length = (room.x1 - room.x0) if side < 2 else (room.y1 - room.y0)
    length *= float(rng.uniform(0.5, 0.9))
    depth, thick = 0.04, 0.02
    z = room.ceiling_z - thick / 2
    if side == 0:
        centre, size = ((room.x0 + room.x1) / 2, room.y0 + depth / 2, z), (length, depth, thick)
    elif side == 1:
        centre, size = ((room.x0 + room.x1) / 2, room.y1 - depth / 2, z), (length, depth, thick)
    elif side == 2:
        centre, size = (room.x0 + depth / 2, (room.y0 + room.y1) / 2, z), (depth, length, thick)
    else:
        centre, size = (room.x1 - depth / 2, (room.y0 + room.y1) / 2, z), (depth, length, thick)
    soup = TriSoup()
    solid = add_box(soup, centre, size, density=density)
    visible_area = length * (depth + thick) + 2 * depth * thick  # bottom, front, two ends
    flux = float(rng.uniform(*STRIP_FLUX_PER_M_W)) * length
    return soup, solid, lambertian_radiance(flux, visible_area)
