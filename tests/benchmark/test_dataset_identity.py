"""One benchmark on every machine: a submission names its dataset by ``inputs_sha256`` (the inputs a model sees),
so it validates and scores against any copy with those inputs, e.g. one regenerated on another machine whose
references (and so manifest.json) differ within their error bars; a copy whose inputs differ is refused in one
line; submissions without ``inputs_sha256`` still need the very manifest they name.

The copies are the frozen dataset of test_score.py (format 1.1, made on an Intel Xeon, written before
``inputs_sha256`` existed: its manifest gets it computed on read) with one file rewritten and the manifest rebuilt
with the new file hash, as the generator builds it (`Manifest`, which computes ``inputs_sha256``)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers.cli import gi

from gi_bench.benchmark.score import ScoreConfig, score_submission
from gi_bench.benchmark.submission import validate_submission
from gi_bench.dataset.io import read_ground_truth, write_ground_truth
from gi_bench.dataset.manifest import INPUT_FILE_NAMES, Manifest, inputs_sha256
from gi_bench.errors import UsageError
from gi_bench.files import sha256_file

FROZEN = Path(__file__).resolve().parent / "data" / "frozen"
SID = "val_1000000"


def _copy(tmp_path: Path, name: str, edit) -> Path:
    """A copy of the frozen dataset with `edit(scene_folder)` applied and its manifest rebuilt."""
    root = tmp_path / name
    shutil.copytree(FROZEN / "dataset", root)
    edit(root / "scenes" / SID)
    old = Manifest.load(root / "manifest.json")
    files = dict(old.files)
    for p in (root / "scenes" / SID).rglob("*"):
        if p.is_file():
            files[p.relative_to(root).as_posix()] = sha256_file(p)
    rebuilt = dataclasses.replace(old, files=dict(sorted(files.items())), inputs_sha256=None,
                                  split_inputs_sha256={})
    (root / "manifest.json").write_text(rebuilt.to_json(), encoding="utf-8")
    return root


def _other_references(folder: Path) -> None:
    """What a regeneration on another machine changes: the references (here the surface queries', by up to 0.2 %;
    the view rows' would change with the view's EXR, which scoring reads, so they are left alone)."""
    gt = read_ground_truth(folder / "ground_truth.parquet")
    view = pq.read_table(folder / "queries.parquet", columns=["query_id", "view_id"]).to_pydict()
    surface = np.isin(gt["query_id"], np.asarray(view["query_id"])[np.asarray(view["view_id"]) < 0])
    factor = 1.0 + 0.002 * np.cos(7.0 * gt["query_id"].astype(np.float64))[:, None] * surface[:, None]
    write_ground_truth(folder / "ground_truth.parquet", gt["query_id"], (gt["irradiance"] * factor).astype(np.float32),
                       gt["stderr"], gt["spp"])


def _one_position_bit(folder: Path) -> None:
    """What made every machine's dataset another one: one view row's x off by one float32 ulp."""
    table = pq.read_table(folder / "queries.parquet")
    x = table.column("x").to_numpy().copy()
    row = int(np.flatnonzero(table.column("view_id").to_numpy() >= 0)[0])
    x[row] = np.nextafter(x[row], np.float32(np.inf))
    pq.write_table(table.set_column(table.schema.get_field_index("x"), "x", pa.array(x, pa.float32())),
                   folder / "queries.parquet")


def _submission(tmp_path: Path, with_inputs: bool = True) -> Path:
    """The frozen submission as gi-bench evaluate now writes it: naming its split's inputs_sha256 beside
    manifest_sha256."""
    sub = tmp_path / ("sub" if with_inputs else "old_sub")
    shutil.copytree(FROZEN / "submission", sub)
    doc = json.loads((sub / "submission.json").read_text())
    assert doc["dataset"]["manifest_sha256"] == sha256_file(FROZEN / "dataset" / "manifest.json")
    if with_inputs:
        manifest = Manifest.load(FROZEN / "dataset" / "manifest.json")
        doc["dataset"]["inputs_sha256"] = manifest.split_inputs_sha256[doc["dataset"]["split"]]
    (sub / "submission.json").write_text(json.dumps(doc, indent=1))
    return sub


def test_an_old_manifest_gets_its_inputs_sha256_on_read_from_its_file_hashes():
    raw = json.loads((FROZEN / "dataset" / "manifest.json").read_text())
    assert "inputs_sha256" not in raw  # written before it existed
    manifest = Manifest.load(FROZEN / "dataset" / "manifest.json")
    inputs = {rel: digest for rel, digest in raw["files"].items() if rel.rsplit("/", 1)[-1] in INPUT_FILE_NAMES}
    assert len(inputs) == 3 * raw["num_scenes"]
    # sha256sum's lines, sorted by path, hashed: what docs/data-format.md tells a reader to run
    text = "".join(f"{inputs[rel]}  {rel}\n" for rel in sorted(inputs))
    assert manifest.inputs_sha256 == hashlib.sha256(text.encode()).hexdigest() == inputs_sha256(raw["files"],
                                                                                               raw["splits"])
    assert manifest.validate() == []
    # a manifest whose stored value contradicts its hashes is not valid
    bad = dataclasses.replace(manifest, inputs_sha256="0" * 64)
    assert any("inputs_sha256" in p for p in bad.validate())
    # per split: the same recipe over that split's scenes alone (what a submission for the split names)
    assert set(manifest.split_inputs_sha256) == {s for s, ids in raw["splits"].items() if ids}
    for split, ids in raw["splits"].items():
        lines = "".join(f"{inputs[rel]}  {rel}\n" for rel in sorted(inputs) if rel.split("/")[1] in ids)
        assert manifest.split_inputs_sha256[split] == hashlib.sha256(lines.encode()).hexdigest()
    bad = dataclasses.replace(manifest, split_inputs_sha256={"val": "0" * 64})
    assert any("split_inputs_sha256" in p for p in bad.validate())


def test_a_submission_made_on_one_copy_validates_and_scores_on_a_copy_with_other_references(tmp_path):
    other = _copy(tmp_path, "regenerated", _other_references)
    assert sha256_file(other / "manifest.json") != sha256_file(FROZEN / "dataset" / "manifest.json")
    assert Manifest.load(other / "manifest.json").inputs_sha256 == Manifest.load(
        FROZEN / "dataset" / "manifest.json").inputs_sha256
    sub = _submission(tmp_path)
    assert validate_submission(sub, FROZEN / "dataset") == []
    assert validate_submission(sub, other) == []
    r = gi("validate", sub, "--data", other)
    assert r.returncode == 0 and "OK" in r.stdout, r.stderr
    here = score_submission(ScoreConfig(sub, FROZEN / "dataset", tmp_path / "here.json", images=False)).results
    there = score_submission(ScoreConfig(sub, other, tmp_path / "there.json", images=False)).results
    # results name the copy they were scored on and the inputs every copy shares
    assert there["dataset"]["manifest_sha256"] == sha256_file(other / "manifest.json")
    assert here["dataset"]["inputs_sha256"] == there["dataset"]["inputs_sha256"] \
        == json.loads((sub / "submission.json").read_text())["dataset"]["inputs_sha256"]
    a, b = here["metrics"]["mean"]["relmse"], there["metrics"]["mean"]["relmse"]
    assert a != b and abs(a - b) < 0.05 * a  # other references: other (close) scores


def test_a_copy_whose_inputs_differ_is_refused_in_one_line(tmp_path):
    alien = _copy(tmp_path, "alien", _one_position_bit)
    sub = _submission(tmp_path)
    problems = validate_submission(sub, alien)
    assert [p.code for p in problems] == ["dataset_identity"]
    assert "dataset.inputs_sha256" in problems[0].message and "predict on this dataset" in problems[0].message
    r = gi("score", sub, "--data", alien, "--out", tmp_path / "r.json")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "dataset_identity" in r.stderr
    assert not (tmp_path / "r.json").exists()


def test_a_submission_without_inputs_sha256_needs_the_manifest_it_names(tmp_path):
    old = _submission(tmp_path, with_inputs=False)
    assert validate_submission(old, FROZEN / "dataset") == []  # the frozen submission itself stays valid
    other = _copy(tmp_path, "regenerated", _other_references)
    problems = validate_submission(old, other)
    assert [p.code for p in problems] == ["dataset_identity"]
    assert "dataset.manifest_sha256" in problems[0].message and "inputs_sha256" in problems[0].message
    with pytest.raises(UsageError, match="dataset_identity"):
        score_submission(ScoreConfig(old, other, tmp_path / "r.json", images=False))
