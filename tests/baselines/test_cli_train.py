"""`gi-bench train` and `gi-bench export` through `gi_bench.cli.main`: the happy path on a real tiny dataset,
and every bad input as one line on stderr, exit code 2, nothing written."""

from __future__ import annotations

import pytest
from helpers.datasets import tiny_dataset, write_synthetic_dataset

from gi_bench.baselines.checkpoint import read_checkpoint, save_checkpoint
from gi_bench.baselines.constant import ConstantIrradiance
from gi_bench.baselines.export import load_model_file
from gi_bench.cli import main

FAST = ["--steps", "4", "--queries-per-scene", "32", "--val-every", "2", "--val-queries", "64",
        "--scenes-per-step", "2", "--device", "cpu"]


def _files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*"))


@pytest.mark.slow
def test_train_then_export_on_a_real_tiny_dataset(tmp_path_factory, tmp_path, capsys):
    root = tiny_dataset(tmp_path_factory)
    out = tmp_path / "run" / "model.pt"
    argv = ["train", "--data", str(root), "--model", "constant", "--out", str(out), *FAST]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "trained constant for 4 steps (complete)" in printed and "best constant" in printed
    record = read_checkpoint(out)["training"]
    assert record["command"] == "gi-bench " + " ".join(argv)
    assert record["steps"] == 4 and record["val"]["scenes"] == 1
    assert (out.parent / "log.csv").is_file()
    assert main(["export", str(out), "--out", str(tmp_path / "model.pt2")]) == 0
    assert "exported constant as torch.export" in capsys.readouterr().out
    assert load_model_file(tmp_path / "model.pt2").metadata["training"]["steps"] == 4


@pytest.fixture
def data(tmp_path):
    return write_synthetic_dataset(tmp_path / "data", n_train=2, n_val=1)


def _refused(argv, capsys, match, folder):
    before = _files(folder)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("gi-bench: error: ") and err.count("\n") == 1, err
    assert match in err, err
    assert _files(folder) == before  # nothing written
    return err


def test_bad_train_input_is_one_line_exit_2_nothing_written(data, tmp_path, capsys):
    work = tmp_path / "work"
    work.mkdir()
    out = str(work / "model.pt")
    _refused(["train", "--data", str(tmp_path / "missing"), "--model", "constant", "--out", out, *FAST],
             capsys, "does not exist", tmp_path)
    no_gt = write_synthetic_dataset(tmp_path / "nogt", n_train=2, ground_truth="none")
    _refused(["train", "--data", str(no_gt), "--model", "constant", "--out", out, *FAST], capsys,
             "has no ground truth", tmp_path)
    _refused(["train", "--data", str(data), "--model", "ltee", "--out", out, *FAST], capsys,
             "unknown model 'ltee' (did you mean 'lte'?)", tmp_path)
    _refused(["train", "--data", str(data), "--model", "lte", "--preset", "tinny", "--out", out, *FAST], capsys,
             "unknown preset 'tinny'", tmp_path)
    _refused(["train", "--data", str(data), "--model", "constant", "--out", out, "--resume", *FAST], capsys,
             "nothing to resume", tmp_path)
    (work / "model.pt").write_bytes(b"old")
    _refused(["train", "--data", str(data), "--model", "constant", "--out", out, *FAST], capsys,
             "already exists; pass --resume", tmp_path)
    _refused(["train", "--data", str(data), "--model", "constant", "--out", out, "--resume", *FAST], capsys,
             "not a readable gi-bench checkpoint", tmp_path)
    # a released file (no resume state) cannot be resumed either
    save_checkpoint(work / "model.pt", ConstantIrradiance())
    _refused(["train", "--data", str(data), "--model", "constant", "--out", out, "--resume", *FAST], capsys,
             "holds no resume state", tmp_path)


def test_bad_export_input_is_one_line_exit_2_nothing_written(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00" * 64)
    _refused(["export", str(bad), "--out", str(tmp_path / "m.pt2")], capsys, "not a readable gi-bench checkpoint",
             tmp_path)
    _refused(["export", str(tmp_path / "none.pt"), "--out", str(tmp_path / "m.pt2")], capsys, "does not exist",
             tmp_path)
    good = save_checkpoint(tmp_path / "good.pt", ConstantIrradiance())
    (tmp_path / "taken.pt2").write_bytes(b"keep")
    _refused(["export", str(good), "--out", str(tmp_path / "taken.pt2")], capsys, "--overwrite", tmp_path)
    assert (tmp_path / "taken.pt2").read_bytes() == b"keep"
