"""`gi-bench score`: a frozen submission re-scores to its recorded results, invalid submissions are refused naming
the defect, and the noise floors are what a reference-noise-only prediction scores."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers.cli import gi as run_gi

from gi_bench.benchmark.score import ScoreConfig, results_table, score_submission, value_of
from gi_bench.benchmark.submission import validate_results_document, write_predictions
from gi_bench.errors import UsageError

FROZEN = Path(__file__).resolve().parent / "data" / "frozen"


def gi(*args):
    return run_gi(*args, timeout=300)


def _numbers(block: dict, prefix: str = "") -> dict[str, float]:
    out = {}
    for k, v in block.items():
        if isinstance(v, dict):
            out.update(_numbers(v, f"{prefix}{k}/"))
        elif isinstance(v, list):
            out.update(_numbers(dict(enumerate(v)), f"{prefix}{k}/"))
        else:
            out[f"{prefix}{k}"] = value_of(v)
    return out


def test_the_frozen_submission_rescores_to_its_recorded_results(tmp_path):
    recorded = json.loads((FROZEN / "results.json").read_text())
    assert validate_results_document(recorded) == []
    report = score_submission(ScoreConfig(FROZEN / "submission", FROZEN / "dataset", tmp_path / "results.json",
                                          images=False))
    for block in ("metrics", "noise_floors"):
        want, got = _numbers(recorded[block]), _numbers(report.results[block])
        # recorded before the intervals and relmse_corrected existed: those are the only new keys
        added = {k for k in got if k.startswith("ci95/") or (block == "metrics" and "relmse_corrected" in k)}
        assert want.keys() == got.keys() - added, block
        assert len(want) >= 16
        for key, value in want.items():
            assert math.isfinite(value), key
            assert got[key] == pytest.approx(value, rel=1e-6, abs=1e-9), f"{block}/{key}"
        # one scene: no interval (null bounds), for every metric of the block
        assert report.results[block]["ci95"] == {m: [None, None] for m in report.results[block]["mean"]}
    # the new relmse_corrected follows from the recorded numbers: relMSE minus its closed-form floor
    for sid, scores in recorded["metrics"]["per_scene"].items():
        want = scores["relmse"] - recorded["noise_floors"]["per_scene"][sid]["relmse"]
        assert report.results["metrics"]["per_scene"][sid]["relmse_corrected"] == pytest.approx(want, rel=1e-6)
    assert report.results["bootstrap"] == {"method": "percentile", "resamples": 2000, "seed": 0, "level": 0.95,
                                           "unit": "scene"}
    assert report.results["model"] == recorded["model"]


def _copy_frozen(tmp_path: Path) -> tuple[Path, Path]:
    sub = tmp_path / "sub"
    shutil.copytree(FROZEN / "submission", sub)
    return sub, FROZEN / "dataset"


def _rewrite(sub: Path, edit) -> None:
    doc = json.loads((sub / "submission.json").read_text())
    edit(doc)
    (sub / "submission.json").write_text(json.dumps(doc))


@pytest.mark.parametrize("defect, code", [
    ("version", "dataset_version"),
    ("hash", "hash"),
    ("rows", "missing_rows"),
    ("nan", "non_finite"),
    ("schema", "schema"),
])
def test_an_invalid_submission_is_refused_naming_its_defect(tmp_path, defect, code):
    import pyarrow.parquet as pq

    sub, data = _copy_frozen(tmp_path)
    if defect == "version":
        _rewrite(sub, lambda d: d["dataset"].update(format_version="0.9"))
    elif defect == "hash":
        _rewrite(sub, lambda d: d["predictions"].update(sha256="0" * 64))
    elif defect in ("rows", "nan"):
        t = pq.read_table(sub / "predictions.parquet").to_pydict()
        irr = np.stack([t["irradiance_r"], t["irradiance_g"], t["irradiance_b"]], 1)
        keep = slice(0, len(irr) - 5) if defect == "rows" else slice(None)
        if defect == "nan":
            irr[3, 1] = np.nan
            block = None
            import pyarrow as pa

            table = pa.table({"scene_id": t["scene_id"], "query_id": pa.array(t["query_id"], pa.uint32()),
                              **{c: pa.array(irr[:, k], pa.float32()) for k, c in
                                 enumerate(("irradiance_r", "irradiance_g", "irradiance_b"))}})
            pq.write_table(table, sub / "predictions.parquet")
            from gi_bench.files import sha256_file

            block = {"file": "predictions.parquet", "sha256": sha256_file(sub / "predictions.parquet"),
                     "rows": len(irr)}
        else:
            block = write_predictions(sub / "predictions.parquet", t["scene_id"][keep], np.array(t["query_id"])[keep],
                                      irr[keep])
        _rewrite(sub, lambda d: d.update(predictions=block))
    elif defect == "schema":
        _rewrite(sub, lambda d: d["model"].pop("parameters"))
    with pytest.raises(UsageError, match=f"first: {code}:"):
        score_submission(ScoreConfig(sub, data, tmp_path / "r.json", images=False))
    assert not (tmp_path / "r.json").exists()
    result = gi("score", sub, "--data", data, "--out", tmp_path / "r.json")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert code in result.stderr and not (tmp_path / "r.json").exists()


def test_a_prediction_off_by_reference_noise_alone_scores_near_the_noise_floor(tmp_path):
    from gi_bench.dataset.io import read_ground_truth

    sub, data = _copy_frozen(tmp_path)
    sid = "val_1000000"
    gt = read_ground_truth(data / "scenes" / sid / "ground_truth.parquet")
    rng = np.random.default_rng(7)
    noisy = np.maximum(gt["irradiance"] + gt["stderr"] * rng.standard_normal(gt["irradiance"].shape), 0)
    block = write_predictions(sub / "predictions.parquet", sid, gt["query_id"], noisy)
    _rewrite(sub, lambda d: d.update(predictions=block))
    results = score_submission(ScoreConfig(sub, data, tmp_path / "r.json", images=False)).results
    got, floor = results["metrics"]["mean"], results["noise_floors"]["mean"]
    # relMSE: a mean of ~2e4 terms sigma^2 z^2 / (g^2 + eps), whose relative standard error is about
    # sqrt(2 / n_eff); 10 % is several of those even for a heavy-tailed scene.
    assert got["relmse"] == pytest.approx(floor["relmse"], rel=0.10)
    assert got["log_l1"] == pytest.approx(floor["log_l1"], rel=0.10)
    assert got["psnr_log1p"] == pytest.approx(floor["psnr_log1p"], abs=1.0)
    assert got["psnr_tonemapped"] == pytest.approx(floor["psnr_tonemapped"], abs=1.5)
    assert got["hdr_flip"] == pytest.approx(floor["hdr_flip"], rel=0.25)


def test_score_writes_images_atomically_and_refuses_to_replace_without_overwrite(tmp_path):
    out = tmp_path / "r" / "results.json"
    score_submission(ScoreConfig(FROZEN / "submission", FROZEN / "dataset", out))
    doc = json.loads(out.read_text())
    files = [p for v in doc["images"].values() for f in v.values() for p in f.values()]
    assert len(files) == 3 and all((out.parent / p).is_file() for p in files)
    with pytest.raises(UsageError, match="--overwrite"):
        score_submission(ScoreConfig(FROZEN / "submission", FROZEN / "dataset", out))
    first = {p.split("/")[0] for p in files}
    score_submission(ScoreConfig(FROZEN / "submission", FROZEN / "dataset", out, overwrite=True))
    doc = json.loads(out.read_text())
    folders = {p.split("/")[0] for v in doc["images"].values() for f in v.values() for p in f.values()}
    assert len(folders) == 1 and folders != first  # a new folder per scoring, named by results.json
    assert sorted(p.name for p in out.parent.iterdir()) == sorted(["results.json", *folders])


def test_regression_a_killed_scorings_scratch_images_are_removed_by_the_next_scoring(tmp_path):
    out = tmp_path / "r" / "results.json"
    out.parent.mkdir()
    dead = out.parent / ".tmp-images-999999999-deadbeef"  # no such process
    dead.mkdir()
    (dead / "x.png").write_bytes(b"partial")
    score_submission(ScoreConfig(FROZEN / "submission", FROZEN / "dataset", out))
    assert not dead.exists()


def test_the_table_shows_each_mean_with_its_interval_and_floor():
    doc = json.loads((FROZEN / "results.json").read_text())  # recorded before intervals: printed without them
    old = results_table([doc])
    assert "0.04372 (0.01249)" in old and "[" not in old.splitlines()[2]
    doc["metrics"]["ci95"] = {"relmse": [0.03141, 0.05812], "smape": [None, None]}
    doc["metrics"]["mean"]["relmse_corrected"] = 0.03123
    doc["metrics"]["ci95"]["relmse_corrected"] = [0.0201, 0.0433]
    row = results_table([doc]).splitlines()[2]
    assert "0.04372 [0.0314, 0.0581] (0.01249)" in row  # mean [95 % interval] (noise floor)
    assert "0.03123 [0.0201, 0.0433]" in row and "0.03123 [0.0201, 0.0433] (" not in row  # no floor: corrected
    assert "0.1939 (0.08661)" in row  # null bounds (fewer than 2 scenes): no interval
    assert "bootstrap over scenes" in results_table([doc]).splitlines()[-1]
