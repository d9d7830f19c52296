"""`--render-device auto|cpu|cuda`: which Mitsuba variant renders the references.

This machine has no GPU, so the CUDA tests here check what a user without one sees (a
one-line error before anything is written); the one test that needs a GPU is skipped where
Dr.Jit finds none and runs on a machine that has one.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from helpers.cli import GI, RENDER_FAST
from helpers.scenes import write_box_room

from gi_bench.render import backend
from gi_bench.render.backend import RenderBackendError, load_mitsuba, set_render_device


def _cuda_usable() -> bool:
    load_mitsuba()  # sets DRJIT_LIBLLVM_PATH, then drjit can be imported
    import drjit as dr

    return bool(dr.has_backend(dr.JitBackend.CUDA))


needs_no_gpu = pytest.mark.skipif("_cuda_usable()", reason="a CUDA device is usable here")


@pytest.fixture
def restore_preference():
    before = backend._preference
    yield
    backend._preference = before


def test_a_loaded_variant_cannot_be_switched(restore_preference):
    _, _, info = load_mitsuba()
    other = "cpu" if info.variant.startswith("cuda") else "cuda"
    same = "cuda" if other == "cpu" else "cpu"
    set_render_device("auto")
    set_render_device(same)  # what is loaded satisfies it: no error
    assert load_mitsuba()[2] is info
    with pytest.raises(RenderBackendError, match=f"already runs the {info.variant} variant.*--render-device {other}"):
        set_render_device(other)
    with pytest.raises(RenderBackendError, match="already runs"):
        load_mitsuba(other)
    with pytest.raises(ValueError, match="auto, cpu, cuda"):
        set_render_device("gpu")
    with pytest.raises(ValueError, match="auto, cpu, cuda"):
        load_mitsuba("llvm")


def render_box_room(tmp_path, device: str):
    """`gi-bench render` of a small box room with --render-device DEVICE: (result, out folder)."""
    usd = write_box_room(tmp_path / "room.usda")
    out = tmp_path / "out"
    r = subprocess.run([*GI, "render", str(usd), "--out", str(out), "--num-queries", "64", *RENDER_FAST,
                        "--render-device", device], capture_output=True, text=True)
    return r, out


@needs_no_gpu
def test_render_cuda_without_a_gpu_is_one_line_and_writes_nothing(tmp_path):
    r, out = render_box_room(tmp_path, "cuda")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--render-device cuda" in lines[0] and "--render-device cpu" in lines[0], r.stderr
    assert not out.exists()


@needs_no_gpu
def test_generate_cuda_without_a_gpu_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "data"
    r = subprocess.run([*GI, "generate", "--out", str(out), "--num-scenes", "1", "--render-device", "cuda"],
                       capture_output=True, text=True)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "no usable CUDA device" in lines[0], r.stderr
    assert not out.exists()
    # without references nothing is rendered, so the device does not matter
    r = subprocess.run([*GI, "generate", "--out", str(out), "--num-scenes", "1", "--render-device", "cuda",
                        "--no-references"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_render_device_cpu_is_recorded(tmp_path):
    r, out = render_box_room(tmp_path, "cpu")
    assert r.returncode == 0, r.stderr
    renderer = json.loads((out / "meta.json").read_text())["references"]["renderer"]
    # content names the device kind only (the same bytes on every machine); run.json names the CPU
    assert renderer["variant"] == "llvm_ad_rgb" and renderer["device"] == "cpu"
    run = json.loads((out / "run.json").read_text())["renderer"]
    assert run["variant"] == "llvm_ad_rgb" and run["device"].startswith("cpu: ")


def test_bad_render_device_is_refused_by_the_parser(tmp_path):
    r = subprocess.run([*GI, "generate", "--out", str(tmp_path / "d"), "--render-device", "gpu"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--render-device" in r.stderr and "cuda" in r.stderr
    assert not (tmp_path / "d").exists()


@pytest.mark.skipif("not _cuda_usable()", reason="needs a CUDA device (none here)")
def test_auto_picks_cuda_where_a_gpu_is_usable():
    code = ("from gi_bench.render.backend import load_mitsuba; i = load_mitsuba()[2]; "
            "print(i.variant, i.device)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    variant, device = r.stdout.split(" ", 1)
    assert variant == "cuda_ad_rgb" and device.startswith("cuda")


def _variant_under(env_value: str) -> subprocess.CompletedProcess:
    code = ("from gi_bench.render.backend import load_mitsuba\n"
            "try:\n    print(load_mitsuba()[2].variant)\n"
            "except Exception as exc:\n    print('error:', exc)\n")
    env = {**os.environ, "GI_BENCH_RENDER_DEVICE": env_value}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)


def test_the_environment_chooses_the_device_of_a_process_that_sets_none():
    assert _variant_under("cpu").stdout.strip() == "llvm_ad_rgb"
    bad = _variant_under("gpu").stdout
    assert "GI_BENCH_RENDER_DEVICE='gpu' is not a render device" in bad and "auto, cpu, cuda" in bad
    if not _cuda_usable():
        assert _variant_under("cuda").stdout.startswith("error:")
