"""perf/leaderboard_v1.py: evaluate, trade-off and leaderboard in one command, on the official v1 test split only
(here on a `tiny` dataset with --any-split, and its refusal without)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.datasets import tiny_dataset

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "perf" / "leaderboard_v1.py"


def _run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True,
                          timeout=900, cwd=REPO)


def test_refuses_a_dataset_that_is_not_the_v1_test_split(tmp_path_factory, tmp_path):
    data = tiny_dataset(tmp_path_factory)
    r = _run("--data", data, "--work", tmp_path / "w", "--out", tmp_path / "o", "constant=constant")
    assert r.returncode != 0 and "is not the v1 test split" in r.stderr and not (tmp_path / "o").exists()
    r = _run("--data", data, "--work", tmp_path / "w", "--out", tmp_path / "o", "--any-split", "constant")
    assert r.returncode != 0 and "is not NAME=MODEL" in r.stderr


@pytest.mark.slow
def test_builds_results_tradeoff_and_page(tmp_path_factory, tmp_path):
    data = tiny_dataset(tmp_path_factory)
    out = tmp_path / "out"
    r = _run("--data", data, "--work", tmp_path / "w", "--out", out, "--any-split", "--max-spp", "4",
             "constant=constant", f"lte-tiny={REPO / 'checkpoints' / 'lte-tiny' / 'model.pt'}")
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    names = sorted(p.name for p in (out / "results").iterdir())
    assert names == ["constant.json", "lte-tiny.json"]
    doc = json.loads((out / "results" / "lte-tiny.json").read_text())
    assert doc["dataset"]["split"] == "test" and "psnr_tonemapped" in doc["metrics"]["mean"]
    assert (out / "tradeoff" / "tradeoff.csv").is_file()
    page = (out / "site" / "index.html").read_text()
    assert "lte-tiny" in page and "constant" in page
