"""`gi_bench.baselines.train`: schedule, loss going down, exact resume, DDP, the checkpoint's training record.

Most tests run on the synthetic dataset of tests/helpers/datasets.py (real layout, milliseconds to
write); the training record is checked on a real `gi-bench generate --preset tiny` dataset."""

from __future__ import annotations

import csv
import hashlib
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from helpers.datasets import tiny_dataset, write_synthetic_dataset
from helpers.train import LTE_SMALL, assert_same_weights, train_config, weights

from gi_bench.baselines.checkpoint import load_checkpoint, read_checkpoint
from gi_bench.baselines.train import LOG_COLUMNS, TrainConfig, learning_rate, train
from gi_bench.dataset.io import write_scene_points
from gi_bench.errors import UsageError


@pytest.fixture
def data(tmp_path):
    return write_synthetic_dataset(tmp_path / "data", n_train=4, n_val=1, scene_points=256, queries=64)


def test_learning_rate_warms_up_then_decays_to_min_lr():
    c = TrainConfig(data="x", model="constant", out="x", steps=100, lr=1e-3, min_lr=1e-5, warmup_steps=10)
    lrs = [learning_rate(c, k) for k in range(100)]
    assert lrs[0] == pytest.approx(1e-4) and lrs[9] == pytest.approx(1e-3)
    assert all(a < b for a, b in zip(lrs[:10], lrs[1:10], strict=False))  # rising
    assert all(a >= b for a, b in zip(lrs[10:], lrs[11:], strict=False))  # falling
    assert lrs[-1] == pytest.approx(1e-5, rel=0.05) and learning_rate(c, 100) == pytest.approx(1e-5)
    assert TrainConfig(data="x", model="constant", out="x", steps=100).resolved_warmup() == 5


def test_constant_training_lowers_the_loss_and_writes_log_and_checkpoint(data, tmp_path):
    out = tmp_path / "run" / "model.pt"
    result = train(train_config(data, out, steps=40, lr=0.2, val_every=20))
    rows = list(csv.DictReader(result.log_csv.open()))
    assert tuple(rows[0]) == LOG_COLUMNS and [int(r["step"]) for r in rows] == list(range(1, 41))
    first, last = float(rows[0]["train_loss"]), float(rows[-1]["train_loss"])
    assert last < 0.5 * first
    val_rows = [r for r in rows if r["val_loss"]]
    assert [int(r["step"]) for r in val_rows] == [20, 40]
    assert float(val_rows[-1]["val_psnr_log1p"]) > 0
    model, info = load_checkpoint(out)
    assert info.training["steps"] == 40 and info.training["complete"] and info.training["precision"] == "fp32"
    # the trained constant is close to the best constant the baseline computes from the train targets
    best = torch.tensor(info.training["constant_baseline"]["irradiance"])
    assert torch.allclose(model.irradiance(), best, rtol=0.25)
    assert sorted(p.name for p in out.parent.iterdir()) == ["log.csv", "model.pt"]  # no temporaries


@pytest.mark.parametrize("model", ["constant", pytest.param("lte", marks=pytest.mark.slow)])
def test_resume_is_exact(data, tmp_path, model):
    extra = dict(model="lte", preset="tiny", model_overrides=LTE_SMALL, lr=1e-3) if model == "lte" else {}
    straight = tmp_path / "straight" / "model.pt"
    train(train_config(data, straight, **extra))
    parted = tmp_path / "parted" / "model.pt"
    first = train(train_config(data, parted, stop_after=3, **extra))
    assert first.steps_done == 3 and not first.complete
    assert read_checkpoint(parted)["resume"]["step"] == 3
    second = train(train_config(data, parted, resume=True, **extra))
    assert second.steps_done == 6 and second.complete
    assert_same_weights(straight, parted)
    a, b = read_checkpoint(straight)["resume"], read_checkpoint(parted)["resume"]
    for sa, sb in zip(a["optimizer"]["state"].values(), b["optimizer"]["state"].values(), strict=True):
        assert torch.equal(sa["exp_avg"], sb["exp_avg"]) and torch.equal(sa["exp_avg_sq"], sb["exp_avg_sq"])
    logs = [list(csv.DictReader(Path(p).with_name("log.csv").open())) for p in (straight, parted)]
    assert [r["train_loss"] for r in logs[0]] == [r["train_loss"] for r in logs[1]]
    # a different seed gives different weights: the comparison above can fail
    other = tmp_path / "other" / "model.pt"
    train(train_config(data, other, seed=4, **extra))
    assert any(not torch.equal(x, y) for x, y in zip(weights(straight).values(), weights(other).values(), strict=True))


def test_resume_refuses_changed_settings_and_foreign_checkpoints(data, tmp_path):
    out = tmp_path / "model.pt"
    train(train_config(data, out, stop_after=2))
    with pytest.raises(UsageError, match="trained with lr="):
        train(train_config(data, out, resume=True, lr=0.01))
    with pytest.raises(UsageError, match="checkpoint of model 'constant'"):
        train(train_config(data, out, resume=True, model="lte", preset="tiny"))
    other = write_synthetic_dataset(tmp_path / "other", n_train=4, seed=9)
    with pytest.raises(UsageError, match="another dataset"):
        train(train_config(other, out, resume=True))


def test_model_refusing_the_data_is_a_usage_error(tmp_path):
    bad = write_synthetic_dataset(tmp_path / "bad", n_train=1, scene_points=64, queries=8)
    values = np.full((64, 12), np.nan, np.float32)  # every scene point non-finite
    write_scene_points(bad / "scenes" / "train_0000000" / "scene_points.parquet", values)
    with pytest.raises(UsageError, match="scene train_0000000 does not fit the model"):
        train(train_config(bad, tmp_path / "m.pt", model="lte", preset="tiny", model_overrides=LTE_SMALL, steps=1,
                           val_every=0, scenes_per_step=1))
    assert not (tmp_path / "m.pt").exists()


def test_progress_bar_goes_to_stderr(data, tmp_path, capsys):
    train(train_config(data, tmp_path / "m.pt", progress=True))
    err = capsys.readouterr().err
    assert "6/6" in err and "best constant irradiance" in err


@pytest.mark.slow
@pytest.mark.parametrize("model", ["constant", "lte"])
def test_ddp_two_processes(data, tmp_path, model):
    """torchrun --nproc_per_node 2 (gloo): each rank takes one of the step's two scenes and rank 0 writes the
    checkpoint. For the deterministic constant model the weights equal a one-process run's up to float
    summation order; LTE (random serialization-order shuffles, seeded per rank) must just train to the end."""
    extra = dict(model="lte", preset="tiny", model_overrides=LTE_SMALL, lr=1e-3) if model == "lte" else {}
    single = tmp_path / "single" / "model.pt"
    train(train_config(data, single, steps=3, **extra))
    out = tmp_path / "ddp" / "model.pt"
    args = ["--preset", "tiny", *[a for k, v in LTE_SMALL.items() for a in ("--config", f"{k}={v}".replace(" ", ""))]
            ] if model == "lte" else []
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "gi_bench.cli", "train", "--data", str(data), "--model", model, *args, "--out", str(out),
           "--steps", "3", "--lr", str(extra.get("lr", 0.05)), "--scenes-per-step", "2", "--queries-per-scene", "16",
           "--val-every", "3", "--val-queries", "32", "--checkpoint-every", "2", "--log-every", "1", "--seed", "3",
           "--device", "cpu"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.count(f"trained {model} for 3 steps") == 1  # rank 0 only reports
    _, info = load_checkpoint(out)
    assert info.training["world_size"] == 2 and info.training["steps"] == 3
    a, b = weights(single), weights(out)
    assert a.keys() == b.keys()
    for k in a:
        assert bool(torch.isfinite(b[k]).all()), k
        if model == "constant":
            assert torch.allclose(a[k], b[k], rtol=1e-5, atol=1e-7), k
    assert sorted(p.name for p in out.parent.iterdir()) == ["log.csv", "model.pt"]


@pytest.mark.slow
def test_training_record_on_a_real_tiny_dataset(tmp_path_factory, tmp_path):
    root = tiny_dataset(tmp_path_factory)
    out = tmp_path / "model.pt"
    result = train(train_config(root, out, steps=4, val_every=2, command="gi-bench train --data X", device="cpu"))
    record = read_checkpoint(out)["training"]
    assert record["command"] == "gi-bench train --data X"
    ds = record["dataset"]
    assert Path(ds["path"]) == root.absolute() and ds["preset"] == "tiny" and ds["seed"] == 0
    assert ds["manifest_sha256"] == hashlib.sha256((root / "manifest.json").read_bytes()).hexdigest()
    assert record["steps"] == 4 and record["complete"] and record["wall_s"] > 0
    assert record["device"] == "cpu" and record["precision"] == "fp32"
    for key in ("val", "constant_baseline"):
        scores = record[key]
        assert math.isfinite(scores["loss"]) and math.isfinite(scores["psnr_log1p"]) and scores["scenes"] == 1
    assert record["val"] == result.val
    assert len(record["constant_baseline"]["irradiance"]) == 3


def test_val_data_scores_the_val_split_of_another_folder(tmp_path):
    """The v1 benchmark makes one folder per split: train on one, validate on the other's val split."""
    train_only = write_synthetic_dataset(tmp_path / "train", n_train=3, n_val=0, scene_points=128, queries=48)
    val_only = write_synthetic_dataset(tmp_path / "val", n_train=0, n_val=2, scene_points=128, queries=48, seed=1)
    with pytest.raises(UsageError, match="has no val scenes"):
        train(train_config(train_only, tmp_path / "a" / "model.pt"))
    out = tmp_path / "b" / "model.pt"
    result = train(train_config(train_only, out, steps=8, stop_after=6, val_data=str(val_only)))
    assert result.val["scenes"] == 2 and not result.complete
    _, info = load_checkpoint(out)
    assert info.training["dataset"]["path"] == str(train_only.absolute())
    assert info.training["val_dataset"]["path"] == str(val_only.absolute())
    # the val folder is not among what the weights depend on: a resume may score another copy
    copy = write_synthetic_dataset(tmp_path / "val2", n_train=0, n_val=1, scene_points=128, queries=48, seed=2)
    assert train(train_config(train_only, out, steps=8, val_data=str(copy), resume=True)).steps_done == 8


def test_time_limit_stops_with_a_resumable_checkpoint_and_records_peak_memory(data, tmp_path):
    out = tmp_path / "run" / "model.pt"
    first = train(train_config(data, out, steps=6, time_limit_s=1e-9))
    assert first.steps_done == 1 and not first.complete  # at least one step, then out of time
    assert read_checkpoint(out)["resume"]["step"] == 1
    assert first.training["peak_memory_bytes"] > 0 and "peak memory" in first.summary_line()
    assert train(train_config(data, out, steps=6, resume=True)).complete
    with pytest.raises(UsageError, match="time_limit_s"):
        train(train_config(data, tmp_path / "x.pt", time_limit_s=-1.0))


def test_resume_accepts_the_same_inputs_with_regenerated_references(tmp_path_factory, tmp_path, capsys):
    """A train split regenerated on another machine has the same inputs (split_inputs_sha256) and other Monte Carlo
    references, so another manifest: resume goes on (and says so); other inputs are still refused."""
    import json
    import shutil

    data = tmp_path / "data"
    shutil.copytree(tiny_dataset(tmp_path_factory), data)
    out = tmp_path / "run" / "model.pt"
    train(train_config(data, out, steps=4, stop_after=2))
    manifest = json.loads((data / "manifest.json").read_text())
    assert read_checkpoint(out)["training"]["dataset"]["inputs_sha256"] == manifest["split_inputs_sha256"]["train"]
    (data / "manifest.json").write_text(json.dumps(manifest, indent=3) + "\n")  # other bytes, same inputs
    capsys.readouterr()
    assert train(train_config(data, out, steps=4, resume=True)).complete
    assert "references regenerated on another machine" in capsys.readouterr().err
    manifest["split_inputs_sha256"]["train"] = "0" * 64
    (data / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    with pytest.raises(UsageError, match="trained on another dataset"):
        train(train_config(data, out, steps=4, resume=True))


def test_a_part_stopped_by_the_time_limit_ends_with_a_log_row(data, tmp_path):
    out = tmp_path / "run" / "model.pt"
    train(train_config(data, out, steps=20, log_every=5, checkpoint_every=50, time_limit_s=1e-9))
    rows = list(csv.DictReader(out.with_name("log.csv").open()))
    assert [int(r["step"]) for r in rows] == [1] == [read_checkpoint(out)["resume"]["step"]]


def test_ddp_ranks_stop_together_at_the_time_limit(data, tmp_path):
    """Under torchrun the ranks agree on the step the time limit ends (else one would wait for the other forever)."""
    out = tmp_path / "ddp" / "model.pt"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "gi_bench.cli", "train", "--data", str(data), "--model", "constant", "--out", str(out),
           "--steps", "50", "--scenes-per-step", "2", "--queries-per-scene", "16", "--val-every", "0",
           "--log-every", "1", "--device", "cpu", "--time-limit-s", "1e-9"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.count("trained constant for 1 steps (stopped") == 1
    assert read_checkpoint(out)["resume"]["step"] == 1
