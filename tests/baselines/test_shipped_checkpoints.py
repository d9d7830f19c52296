"""The reference checkpoints shipped in checkpoints/: self-describing, honest, usable.

Each was trained by `gi-bench train` (the command is in its metadata) on a `small` dataset; these
tests rebuild each model with no user code, compare its recorded validation score with the recorded
best-constant baseline (as the README states it), that the record names the data and the run, and that it
predicts finite, non-negative irradiance on a scene it never saw.
"""

from __future__ import annotations

from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from gi_bench.baselines.checkpoint import load_checkpoint  # noqa: E402
from gi_bench.benchmark.scaling import synthetic_scene  # noqa: E402

ROOT = Path(__file__).resolve().parents[2] / "checkpoints"
SHIPPED = {"lte-tiny": "lte", "renderformer-tiny": "renderformer"}
# Whether the checkpoint's recorded validation score beats the best constant (README, "Shipped checkpoints").
# Both do, on the val scene (and on the test scene: README).
BEATS_CONSTANT = {"lte-tiny": True, "renderformer-tiny": True}


@pytest.mark.parametrize("folder", sorted(SHIPPED))
def test_shipped_checkpoint_is_self_describing_and_scored_against_the_constant(folder):
    path = ROOT / folder / "model.pt"
    assert path.is_file(), f"{path} is missing"
    assert path.stat().st_size < 10 * 2**20  # a few MB: released without optimizer state
    model, info = load_checkpoint(path)
    assert info.model_name == SHIPPED[folder] and info.resume is None
    rec = info.training
    assert rec["complete"] and rec["steps"] == rec["target_steps"] > 0
    assert rec["command"].startswith("gi-bench train ") and f"--model {SHIPPED[folder]}" in rec["command"]
    assert rec["dataset"]["preset"] == "small" and len(rec["dataset"]["manifest_sha256"]) == 64
    assert 0 < rec["wall_s"] <= 3600  # trained on a CPU within an hour
    val, const = rec["val"], rec["constant_baseline"]
    assert val["scenes"] == const["scenes"] >= 1 and val["queries"] == const["queries"] > 0
    beats = val["loss"] < const["loss"] and val["psnr_log1p"] > const["psnr_log1p"]
    assert beats == BEATS_CONSTANT[folder], (val, const)
    assert (ROOT / folder / "log.csv").is_file()

    torch.manual_seed(0)
    scene, query = synthetic_scene(3000, 500, seed=5)
    with torch.no_grad():
        out = model(scene, query)
    assert out.shape == (500, 3) and out.dtype == torch.float32
    assert torch.isfinite(out).all() and (out >= 0).all()
