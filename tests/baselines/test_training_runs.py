"""The training runs on the v1 train split that are committed between parts (checkpoints/*-v1/resume.pt + log.csv):
resumable where another session or machine picks them up, and within the training budget.

A run is trained in parts with `gi-bench train ... --time-limit-s S`, then `--resume` with the same arguments
(docs/models.md); after each part its resumable checkpoint and log are committed. These tests check that what is
committed can be resumed: the file has its optimizer state and step, it was trained on the v1 train split (by its
inputs, the same on every machine that regenerates it), the log in the folder is the log of that state, and the wall
time so far is within the budget of 4 hours of a 2-core machine per model.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from gi_bench.baselines.checkpoint import read_checkpoint  # noqa: E402
from gi_bench.baselines.train import TrainConfig  # noqa: E402
from gi_bench.generators.presets import get_preset  # noqa: E402

ROOT = Path(__file__).resolve().parents[2] / "checkpoints"
RUNS = {"lte-v1": "lte"}  # the runs in progress, committed between parts
BUDGET_S = 4 * 3600


@pytest.mark.parametrize("folder", sorted(RUNS))
def test_committed_run_is_resumable_on_the_v1_train_split(folder):
    path = ROOT / folder / "resume.pt"
    assert path.is_file(), f"{path} is missing"
    assert path.stat().st_size < 16 * 2**20  # small enough to commit: a tiny model with its optimizer moments
    data = read_checkpoint(path)
    assert data["model_name"] == RUNS[folder]
    state, rec = data["resume"], data["training"]
    assert "optimizer" in state and 0 < state["step"] == rec["steps"] <= rec["target_steps"]
    assert rec["command"].startswith("gi-bench train ") and "--time-limit-s" in rec["command"]
    assert rec["dataset"]["preset"] == "v1" and rec["dataset"]["num_scenes"] == get_preset("v1").split_size("train")
    assert len(rec["dataset"]["inputs_sha256"]) == 64
    assert rec["val_dataset"]["preset"] == "v1"
    # the settings a resume must repeat are all recorded (TrainConfig refuses a resume that changes one)
    key = state["weights_key"]
    assert key["model"] == RUNS[folder] and key["steps"] == rec["target_steps"]
    assert set(key) >= {"lr", "scenes_per_step", "queries_per_scene", "seed", "augment"}
    TrainConfig(data="x", model=key["model"], out="x", steps=key["steps"]).validate()
    assert 0 < state["wall_s"] <= BUDGET_S
    # the log beside it is the log of this state: the same rows, up to the checkpoint's step
    rows = list(csv.DictReader((ROOT / folder / "log.csv").open()))
    assert [int(r["step"]) for r in rows] == [r["step"] for r in state["log_rows"]]
    # a row every log_every (10) steps; the first part stopped between rows (since then a part ends with a row)
    assert rows and state["step"] - 10 < int(rows[-1]["step"]) <= state["step"]
    val = [r for r in rows if r["val_loss"]]
    assert val, "no validation row yet"


@pytest.mark.parametrize("folder", sorted(RUNS))
def test_the_part_script_resumes_the_committed_run_with_its_settings(folder, tmp_path):
    """perf/train_v1.sh MODEL SECONDS runs the next part: its command must repeat every setting that decides the
    weights, or the resume is refused. Run with GI_BENCH=echo, it prints the command it would run."""
    import os
    import shlex
    import subprocess

    from gi_bench.cli import build_parser
    from gi_bench.cli.train import from_args

    script = ROOT.parent / "perf" / "train_v1.sh"
    r = subprocess.run(["bash", str(script), RUNS[folder], "1800", "T", "V"], capture_output=True, text=True,
                       env={**os.environ, "GI_BENCH": "echo"}, timeout=60)
    assert r.returncode == 0, r.stderr
    argv = shlex.split(r.stdout)
    assert argv[0] == "train" and "--resume" in argv and argv[argv.index("--time-limit-s") + 1] == "1800"
    args = build_parser().parse_args(argv)
    args.argv = argv
    config = from_args(args)
    state = read_checkpoint(ROOT / folder / "resume.pt")["resume"]
    assert config.weights_key() == {**state["weights_key"], "betas": list(state["weights_key"]["betas"])}
    bad = subprocess.run(["bash", str(script), "nosuchmodel", "10"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "no v1 run is defined" in bad.stderr
