"""Tests of gi_bench.dataset.exr: bit-exact multi-layer round trip, channel names, atomic writes,
bad files, foreign EXRs and the PNG preview's fixed tone map."""

from __future__ import annotations

import os

import numpy as np
import OpenEXR
import pytest
from PIL import Image

from gi_bench.dataset import exr
from gi_bench.dataset.exr import read_exr, tone_map, write_exr, write_png_preview
from gi_bench.errors import UsageError

H, W = 5, 7


def _layers(rng: np.random.Generator, uv: bool = False) -> dict[str, np.ndarray]:
    def f(*shape):
        return rng.normal(size=shape).astype(np.float32) * 10.0

    beauty = f(H, W, 3)
    beauty[0, 0] = [np.nan, np.inf, -np.inf]
    beauty[0, 1] = [np.float32(1e-42), -0.0, np.finfo(np.float32).max]  # denormal, negative zero, max
    return {
        "beauty": beauty,
        "albedo": rng.random((H, W, 3), dtype=np.float32),
        "normal": f(H, W, 3),
        "position": f(H, W, 3),
        "depth": f(H, W),
        "irradiance": f(H, W, 3),
        "stderr": f(H, W, 3),
        "mask": (rng.random((H, W)) < 0.5).astype(np.float32),
        **({"uv": f(H, W, 2)} if uv else {}),
    }


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, np.float32).view(np.uint32)


def test_round_trip_is_bit_exact(tmp_path):
    layers = _layers(np.random.default_rng(0), uv=True)
    path = write_exr(tmp_path / "view.exr", layers, channels={"uv": ("U", "V")})
    back = read_exr(path)
    assert list(back) == list(layers)
    for name, a in layers.items():
        assert back[name].dtype == np.float32
        assert back[name].shape == a.shape, name
        np.testing.assert_array_equal(_bits(back[name]), _bits(a), err_msg=name)


def test_channel_names_visible_to_openexr(tmp_path):
    layers = _layers(np.random.default_rng(1), uv=True)
    path = write_exr(tmp_path / "view.exr", layers, channels={"uv": ("U", "V")})
    with OpenEXR.File(str(path), separate_channels=True) as f:
        chans = f.channels()
        expected = {"R", "G", "B", "albedo.R", "albedo.G", "albedo.B", "normal.X", "normal.Y", "normal.Z",
                    "position.X", "position.Y", "position.Z", "depth.Z", "irradiance.R", "irradiance.G",
                    "irradiance.B", "stderr.R", "stderr.G", "stderr.B", "mask.V", "uv.U", "uv.V"}
        assert set(chans) == expected
        assert all(ch.type() == OpenEXR.FLOAT for ch in chans.values())
        np.testing.assert_array_equal(_bits(chans["normal.Y"].pixels), _bits(layers["normal"][:, :, 1]))
        np.testing.assert_array_equal(_bits(chans["depth.Z"].pixels), _bits(layers["depth"]))
        np.testing.assert_array_equal(_bits(chans["G"].pixels), _bits(layers["beauty"][:, :, 1]))


def test_foreign_exr_is_grouped_by_layer(tmp_path):
    rng = np.random.default_rng(2)
    chans = {name: rng.random((H, W), dtype=np.float32)
             for name in ("B", "G", "R", "normal.Z", "normal.X", "normal.Y", "depth.Z", "aov.b", "aov.a")}
    source = {k: v.copy() for k, v in chans.items()}
    path = tmp_path / "foreign.exr"
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, source).write(str(path))
    back = read_exr(path)
    assert set(back) == {"beauty", "normal", "depth", "aov"}
    np.testing.assert_array_equal(back["beauty"], np.stack([chans["R"], chans["G"], chans["B"]], -1))
    np.testing.assert_array_equal(back["normal"], np.stack([chans[f"normal.{c}"] for c in "XYZ"], -1))
    np.testing.assert_array_equal(back["aov"], np.stack([chans["aov.a"], chans["aov.b"]], -1))
    assert back["depth"].shape == (H, W, 1)


def test_write_is_atomic(tmp_path, monkeypatch):
    layers = _layers(np.random.default_rng(3))
    path = write_exr(tmp_path / "view.exr", layers)
    assert sorted(os.listdir(tmp_path)) == ["view.exr"]  # no temporary left behind
    before = path.read_bytes()

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(exr.os, "replace", fail)
    with pytest.raises(UsageError, match="cannot write EXR"):
        write_exr(path, {"beauty": np.zeros((H, W, 3), np.float32)})
    assert sorted(os.listdir(tmp_path)) == ["view.exr"]
    assert path.read_bytes() == before  # the old file is untouched


def test_write_into_missing_folder_is_usage_error(tmp_path):
    with pytest.raises(UsageError, match="cannot write EXR"):
        write_exr(tmp_path / "no" / "such" / "view.exr", {"beauty": np.zeros((2, 2, 3), np.float32)})


@pytest.mark.parametrize("layers, message", [
    ({}, "at least one layer"),
    ({"beauty": np.zeros((4, 4, 3)), "depth": np.zeros((4, 5))}, "4×5"),
    ({"beauty": np.zeros(4)}, "must be"),
    ({"odd": np.zeros((4, 4, 5))}, "name them"),
    ({"": np.zeros((4, 4))}, "bad layer name"),
])
def test_malformed_layers_are_rejected(tmp_path, layers, message):
    with pytest.raises(ValueError, match=message):
        write_exr(tmp_path / "x.exr", layers)
    assert not list(tmp_path.iterdir())


def test_bad_files_are_one_line_usage_errors(tmp_path):
    good = write_exr(tmp_path / "good.exr", _layers(np.random.default_rng(4)))
    garbage = tmp_path / "garbage.exr"
    garbage.write_bytes(b"not an exr file at all" * 10)
    truncated = tmp_path / "truncated.exr"
    truncated.write_bytes(good.read_bytes()[:120])
    empty = tmp_path / "empty.exr"
    empty.write_bytes(b"")
    for bad in (tmp_path / "missing.exr", garbage, truncated, empty, tmp_path):
        with pytest.raises(UsageError) as info:
            read_exr(bad)
        assert "\n" not in str(info.value) and str(bad) in str(info.value)


def test_tone_map_is_the_documented_curve():
    y99 = 4.0
    img = np.full((10, 10, 3), y99, np.float64)  # uniform grey: its 99th-percentile luminance is y99
    img[0, 0] = [np.nan, -1.0, np.inf]
    img[0, 1] = 0.5 * y99
    img[0, 2] = 0.001 * y99
    out, k = tone_map(img)
    assert k == pytest.approx(1.0 / y99)
    assert out.dtype == np.uint8 and out.shape == (10, 10, 3)
    assert (out[5, 5] == 255).all()
    assert (out[0, 0] == 0).all()  # non-finite and negative -> 0
    assert (out[0, 1] == round(255 * (1.055 * 0.5 ** (1 / 2.4) - 0.055))).all()
    assert (out[0, 2] == round(255 * 12.92 * 0.001)).all()
    black, k0 = tone_map(np.zeros((3, 3, 3)))
    assert k0 == 1.0 and (black == 0).all()
    same, k2 = tone_map(img * 7.0, exposure=0.25 / 7.0)
    assert k2 == pytest.approx(0.25 / 7.0) and np.array_equal(same, out)


def test_png_preview(tmp_path):
    rng = np.random.default_rng(5)
    img = rng.gamma(2.0, size=(12, 20, 3)).astype(np.float32)
    path = tmp_path / "view.png"
    k = write_png_preview(path, img)
    assert sorted(os.listdir(tmp_path)) == ["view.png"]
    with Image.open(path) as im:
        assert im.format == "PNG" and im.mode == "RGB" and im.size == (20, 12)
        np.testing.assert_array_equal(np.asarray(im), tone_map(img)[0])
    assert k == pytest.approx(1.0 / np.percentile(img.astype(np.float64) @ exr.LUMINANCE, 99))
