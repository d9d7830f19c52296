"""Palettes, patterns, CCT colours and light units."""

import math
import subprocess
import sys

import numpy as np
import pytest

from gi_bench.generators.lights import cct_to_rgb, ceiling_panels, lambertian_radiance
from gi_bench.generators.materials import (
    ALBEDO_MAX,
    ALBEDO_MIN,
    PALETTES,
    PATTERNS,
    make_material,
    palette_albedo,
    pattern_colors,
)
from gi_bench.scene import Light, Room


def test_palette_albedo_within_bounds():
    rng = np.random.default_rng(0)
    for cls in PALETTES:
        vals = np.array([palette_albedo(cls, rng) for _ in range(200)])
        assert vals.min() >= ALBEDO_MIN and vals.max() <= ALBEDO_MAX
        assert vals.std(axis=0).max() > 0.005, f"{cls} colours do not vary"
    with pytest.raises(ValueError, match="no palette"):
        palette_albedo("unobtainium", rng)


@pytest.mark.parametrize("kind", PATTERNS)
def test_patterns_vary_and_stay_in_bounds(kind):
    rng = np.random.default_rng(1)
    cen = rng.uniform(0, 4, (5000, 3))
    out = pattern_colors(kind, cen, np.array([0.85, 0.5, 0.05]), rng)
    assert out.shape == (5000, 3) and out.dtype == np.float32
    assert out.min() >= ALBEDO_MIN and out.max() <= ALBEDO_MAX
    assert out.std(axis=0).max() > 0.02


def test_glossy_only_when_asked():
    rng = np.random.default_rng(2)
    assert not any(make_material("m", "metal", rng, False).is_glossy for _ in range(50))
    glossy = [make_material("m", "metal", rng, True) for _ in range(50)]
    assert any(m.is_glossy for m in glossy)
    assert all(m.metallic in (None, 1.0) for m in glossy)


def test_cct_colours():
    warm, cold = np.array(cct_to_rgb(2700)), np.array(cct_to_rgb(6500))
    lum = np.array([0.2126, 0.7152, 0.0722])
    assert warm @ lum == pytest.approx(1.0) and cold @ lum == pytest.approx(1.0)
    assert warm[0] > warm[2] * 3, "2700 K must be clearly warm"
    np.testing.assert_allclose(cold, 1.0, atol=0.05)  # 6500 K is close to the sRGB white point
    with pytest.raises(ValueError):
        cct_to_rgb(500)


def test_lambertian_units_round_trip_through_usdlux_rule():
    # flux Φ over area A: radiance Φ/(πA); integrating L·cosθ over the hemisphere and the area gives Φ back
    flux, w, h = 40.0, 0.6, 0.3
    light = Light("p", "rect", intensity=lambertian_radiance(flux, w * h), width=w, height=h)
    assert light.radiance()[0] * math.pi * w * h == pytest.approx(flux)
    normalized = Light("q", "rect", intensity=3.0, exposure=1.0, normalize=True, width=2.0, height=0.5)
    assert normalized.radiance()[0] == pytest.approx(3.0 * 2.0 / 1.0)


def test_ceiling_panels_face_down_inside_the_room():
    room = Room(0, 0.0, 0.0, 6.0, 4.0, 0.0, 2.7)
    lights, housing, solids = ceiling_panels(room, np.random.default_rng(3), 1 / 6, 3000.0, [], 0.0, "r0")
    assert len(lights) == 4 and len(solids) == 4
    for lt in lights:
        np.testing.assert_allclose(lt.direction, [0, 0, -1])
        x, y, z = lt.position
        assert room.x0 < x - lt.width / 2 and x + lt.width / 2 < room.x1
        assert room.y0 < y - lt.height / 2 and y + lt.height / 2 < room.y1
        assert z < room.ceiling_z and not any(s.contains(lt.position[None])[0] for s in solids)


def test_cct_conversion_leaves_numpy_print_options_alone():
    # regression: importing colour-science set numpy's legacy="1.13" printing process-wide,
    # which changed str(np.float32) and broke the USD reader's float round trip. A fresh
    # process, so the first import really happens.
    code = ("import numpy as np; before = np.get_printoptions(); "
            "from gi_bench.generators.lights import cct_to_rgb; cct_to_rgb(3123.0); "
            "assert np.get_printoptions() == before, np.get_printoptions()")
    subprocess.run([sys.executable, "-c", code], check=True)
