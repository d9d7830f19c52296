"""`gi-bench evaluate`: the built-in anchors score what they must, checkpoints and programs run, chunking and
resuming do not change a prediction, and bad input is one line with exit code 2 and nothing written."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from helpers.cli import gi

from gi_bench.benchmark.evaluate import EvaluateConfig, run_evaluate
from gi_bench.benchmark.submission import validate_results_document, validate_submission
from gi_bench.errors import UsageError

ROOT = Path(__file__).resolve().parents[2]
LTE = ROOT / "checkpoints" / "lte-tiny" / "model.pt"


def evaluate(model, data, out, **kw):
    return run_evaluate(EvaluateConfig(model=str(model), data=data, out=out, progress=False, **kw))


def predictions(sub: Path) -> dict[tuple[str, int], np.ndarray]:
    t = pq.read_table(sub / "predictions.parquet").to_pydict()
    irr = np.stack([t["irradiance_r"], t["irradiance_g"], t["irradiance_b"]], 1)
    return {(s, q): irr[i] for i, (s, q) in enumerate(zip(t["scene_id"], t["query_id"], strict=True))}


def test_oracle_scores_perfectly_and_everything_it_writes_is_valid(tiny_data, tmp_path):
    report = evaluate("oracle", tiny_data, tmp_path / "sub")
    sub = tmp_path / "sub"
    assert validate_submission(sub, tiny_data) == []
    results = json.loads((sub / "results.json").read_text())
    assert validate_results_document(results) == []
    mean = results["metrics"]["mean"]
    for name in ("relmse", "smape", "log_l1", "log_rmse", "hdr_flip"):
        assert mean[name] == 0.0, name
    assert mean["ssim_tonemapped"] == 1.0
    for sid, scores in results["metrics"]["per_scene"].items():
        assert scores["psnr_log1p"] == "inf", sid  # a scene's query PSNR keeps its true value
        assert scores["psnr_tonemapped"] == 100.0, sid  # a scene's view value is the capped mean over its views
    assert mean["psnr_log1p"] == 100.0  # the documented cap of infinite PSNRs in a mean
    floors = results["noise_floors"]["mean"]
    assert floors["relmse"] > 0 and math.isfinite(floors["psnr_log1p"])
    assert not (sub / ".partial").exists()
    assert report.results is not None and "oracle" in report.table
    for views in results["images"].values():
        for files in views.values():
            for rel in files.values():
                assert (sub / rel).is_file() and (sub / rel).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_constant_scores_the_value_computed_from_the_references_directly(tiny_data, tmp_path):
    from gi_bench.dataset.io import read_ground_truth, read_query_table

    c = 0.7
    evaluate("constant", tiny_data, tmp_path / "sub", constant_value=c, images=False)
    results = json.loads((tmp_path / "sub" / "results.json").read_text())
    manifest = json.loads((tiny_data / "manifest.json").read_text())
    want = []
    for sid in manifest["splits"]["val"]:
        table = read_query_table(tiny_data / "scenes" / sid / "queries.parquet")
        gt = read_ground_truth(tiny_data / "scenes" / sid / "ground_truth.parquet")
        by_id = dict(zip(gt["query_id"].tolist(), gt["irradiance"].astype(np.float64), strict=True))
        g = np.array([by_id[q] for q in table.query_id[table.surface].tolist()])
        value = float(np.mean((np.float32(c) - g) ** 2 / (g ** 2 + 0.01)))
        assert results["metrics"]["per_scene"][sid]["relmse"] == pytest.approx(value, rel=1e-9)
        want.append(value)
    assert results["metrics"]["mean"]["relmse"] == pytest.approx(float(np.mean(want)), rel=1e-9)
    sub = json.loads((tmp_path / "sub" / "submission.json").read_text())
    assert sub["model"] == {"name": "constant", "version": "0.7", "parameters": 0,
                            "description": sub["model"]["description"]}


def test_results_carry_bootstrap_intervals_over_the_scenes(tiny_data, tmp_path):
    """Two scenes (the tiny train split): a resample is scene a, b, or both with probability 1/4, 1/4, 1/2, so the
    2.5 % and 97.5 % quantiles of 2000 resampled means are the two per-scene values themselves."""
    report = evaluate("constant", tiny_data, tmp_path / "sub", split="train", constant_value=0.7, images=False)
    results = json.loads((tmp_path / "sub" / "results.json").read_text())
    assert validate_results_document(results) == []
    assert results["bootstrap"] == {"method": "percentile", "resamples": 2000, "seed": 0, "level": 0.95,
                                    "unit": "scene"}
    for block in ("metrics", "noise_floors"):
        per_scene, ci = results[block]["per_scene"], results[block]["ci95"]
        assert len(per_scene) == 2 and ci.keys() == results[block]["mean"].keys()
        for name, (lo, hi) in ci.items():
            values = sorted(min(max(float(s[name]), -100.0), 100.0) for s in per_scene.values())  # dB capped
            assert [lo, hi] == pytest.approx(values, rel=1e-12), f"{block}/{name}"
    scores, floors = results["metrics"]["per_scene"], results["noise_floors"]["per_scene"]
    for sid in scores:
        assert scores[sid]["relmse_corrected"] == pytest.approx(scores[sid]["relmse"] - floors[sid]["relmse"])
    assert "relmse_corrected" not in results["noise_floors"]["mean"]
    assert results["metric_info"]["relmse_corrected"] == {
        "higher_is_better": False, "unit": "1", "kind": "query",
        "description": results["metric_info"]["relmse_corrected"]["description"]}
    lo, hi = results["metrics"]["ci95"]["relmse"]
    assert f"{results['metrics']['mean']['relmse']:.4g} [{lo:.3g}, {hi:.3g}]" in report.table


def test_checkpoint_predictions_match_the_model_and_do_not_depend_on_the_chunk_size(tiny_data, tmp_path):
    from gi_bench.baselines.checkpoint import load_checkpoint
    from gi_bench.dataset.io import read_query_table, read_scene_points

    torch.set_num_threads(1)
    evaluate(LTE, tiny_data, tmp_path / "a", split="test", score=False)
    evaluate(LTE, tiny_data, tmp_path / "b", split="test", score=False, batch_queries=1000)
    a, b = predictions(tmp_path / "a"), predictions(tmp_path / "b")
    assert a.keys() == b.keys()
    keys = sorted(a)
    np.testing.assert_allclose(np.array([a[k] for k in keys]), np.array([b[k] for k in keys]), rtol=1e-5, atol=1e-6)

    model, _ = load_checkpoint(LTE)
    sid = keys[0][0]
    table = read_query_table(tiny_data / "scenes" / sid / "queries.parquet")
    points = torch.from_numpy(read_scene_points(tiny_data / "scenes" / sid / "scene_points.parquet"))
    with torch.no_grad():
        direct = model(points, torch.from_numpy(table.values)).numpy()
    got = np.array([a[(sid, int(q))] for q in table.query_id])
    np.testing.assert_allclose(got, direct, rtol=1e-4, atol=1e-5)

    sub = json.loads((tmp_path / "a" / "submission.json").read_text())
    timing = sub["timings"]["scenes"][sid]
    assert timing["encoder_s"] > 0 and timing["decoder_s"] > 0 and timing["peak_memory_bytes"] > 0
    assert timing["queries"] == len(table.query_id)
    views = timing["views"]
    assert sum(v["queries"] for v in views.values()) == int((table.view_id >= 0).sum())
    assert sum(v["decoder_s"] for v in views.values()) < timing["decoder_s"]
    assert sub["model"]["parameters"] == sum(p.numel() for p in model.parameters())
    assert sub["training_data"]["dataset_name"] == "gi-bench/small"


def test_an_exported_program_runs_with_its_time_counted_as_decoder_time(tiny_data, tmp_path):
    from gi_bench.baselines.checkpoint import save_checkpoint
    from gi_bench.baselines.export import export_model
    from gi_bench.baselines.registry import build_model

    model = build_model("constant")
    with torch.no_grad():
        model.raw.fill_(0.3)
    save_checkpoint(tmp_path / "c.pt", model, "constant")
    export_model(tmp_path / "c.pt", tmp_path / "c.pt2")
    evaluate(tmp_path / "c.pt2", tiny_data, tmp_path / "sub", images=False)
    sub = json.loads((tmp_path / "sub" / "submission.json").read_text())
    assert sub["timings"]["total"]["encoder_s"] == 0.0 and sub["timings"]["total"]["decoder_s"] > 0
    assert "cannot be timed apart" in sub["notes"]
    values = np.array(list(predictions(tmp_path / "sub").values()))
    expected = float(torch.nn.functional.softplus(torch.tensor(0.3)))
    np.testing.assert_allclose(values, expected, rtol=1e-6)


def test_a_crash_midway_resumes_after_the_last_finished_scene(tiny_data, tmp_path, monkeypatch):
    import gi_bench.benchmark.evaluate as ev

    calls = []
    real = ev.run_scene

    def crash_on_second(runner, scene, device, batch):
        calls.append(scene.scene_id)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(runner, scene, device, batch)

    monkeypatch.setattr(ev, "run_scene", crash_on_second)
    with pytest.raises(KeyboardInterrupt):
        evaluate("constant", tiny_data, tmp_path / "sub", split="train", score=False)
    assert not (tmp_path / "sub" / "submission.json").exists()
    assert not (tmp_path / "sub" / "predictions.parquet").exists()
    monkeypatch.setattr(ev, "run_scene", real)
    with pytest.raises(UsageError, match="unfinished evaluation of another model"):
        evaluate("constant", tiny_data, tmp_path / "sub", split="train", score=False, constant_value=2.0)
    report = evaluate("constant", tiny_data, tmp_path / "sub", split="train", score=False)
    assert report.resumed == 1 and report.scenes == 2
    evaluate("constant", tiny_data, tmp_path / "fresh", split="train", score=False)
    assert predictions(tmp_path / "sub").keys() == predictions(tmp_path / "fresh").keys()
    with pytest.raises(UsageError, match="already holds a finished submission"):
        evaluate("constant", tiny_data, tmp_path / "sub", split="train", score=False)
    evaluate("constant", tiny_data, tmp_path / "sub", split="train", score=False, overwrite=True)


class _Broken(torch.nn.Module):
    def __init__(self, mode: str):
        super().__init__()
        self.mode = mode

    def forward(self, scene_points, query_points):
        m = query_points.shape[0]
        if self.mode == "nan":
            return torch.full((m, 3), float("nan"))
        return torch.zeros(m, 2)


@pytest.mark.parametrize("mode, message", [("nan", "NaN/Inf"), ("shape", "not \\[")])
def test_a_model_with_bad_outputs_is_refused_with_one_line_and_nothing_written(tiny_data, tmp_path, mode, message):
    path = tmp_path / f"{mode}.pt"
    torch.jit.script(_Broken(mode)).save(str(path))
    result = gi("evaluate", path, "--data", tiny_data, "--out", tmp_path / "sub")
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines[-1].startswith("gi-bench: error:") and "Traceback" not in result.stderr
    import re

    assert re.search(message, lines[-1]), lines[-1]
    assert not (tmp_path / "sub" / "submission.json").exists()
    assert not (tmp_path / "sub" / "predictions.parquet").exists()


def test_bad_model_files_and_datasets_are_one_line_errors(tiny_data, tmp_path):
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a model at all")
    manifest = json.loads((tiny_data / "manifest.json").read_text())
    no_test = tmp_path / "no-test"
    no_test.mkdir()
    manifest["splits"]["test"] = []
    (no_test / "manifest.json").write_text(json.dumps(manifest))
    cases = [
        (["evaluate", tmp_path / "missing.pt", "--data", tiny_data], "does not exist"),
        (["evaluate", corrupt, "--data", tiny_data], "not a model file"),
        (["evaluate", "constant", "--data", tmp_path / "nowhere"], "does not exist"),
        (["evaluate", "constant", "--data", no_test, "--split", "test"], "has no test scenes"),
        (["evaluate", "constant", "--data", tiny_data, "--device", "cuda"] if not torch.cuda.is_available() else
         (["evaluate", "constant", "--data", tiny_data, "--device", "tpu"]), "cuda|device"),
    ]
    import re

    for k, (args, pattern) in enumerate(cases):
        out = tmp_path / f"out{k}"
        result = gi(*args, "--out", out)
        assert result.returncode == 2, (args, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("gi-bench: error:"), result.stderr
        assert re.search(pattern, lines[0]), lines[0]
        assert not (out / "submission.json").exists()


def test_a_published_split_gets_a_submission_but_no_scores(tiny_data, tmp_path):
    from gi_bench.dataset.publish import publish_dataset

    public = tmp_path / "public"
    publish_dataset(tiny_data, public)
    report = evaluate("constant", public, tmp_path / "sub", split="test")
    assert report.results is None and not (tmp_path / "sub" / "results.json").exists()
    assert validate_submission(tmp_path / "sub", public) == []
    with pytest.raises(UsageError, match="no ground truth"):
        evaluate("oracle", public, tmp_path / "oracle", split="test")
    # the real references then score it
    from gi_bench.benchmark.score import ScoreConfig, score_submission
    from gi_bench.dataset.manifest import Manifest
    from gi_bench.files import sha256_file

    # the published copy has the inputs (and so the inputs_sha256) of the original, which the submission names
    doc = json.loads((tmp_path / "sub" / "submission.json").read_text())
    assert doc["dataset"]["inputs_sha256"] == Manifest.load(tiny_data / "manifest.json").split_inputs_sha256["test"]
    assert doc["dataset"]["manifest_sha256"] != sha256_file(tiny_data / "manifest.json")
    results = score_submission(ScoreConfig(tmp_path / "sub", tiny_data, tmp_path / "r.json", images=False)).results
    assert results["dataset"]["manifest_sha256"] == sha256_file(tiny_data / "manifest.json")
    # a submission naming only the published manifest (as before inputs_sha256) is for another dataset
    del doc["dataset"]["inputs_sha256"]
    (tmp_path / "sub" / "submission.json").write_text(json.dumps(doc))
    with pytest.raises(UsageError, match="not a valid submission"):  # another dataset's manifest
        score_submission(ScoreConfig(tmp_path / "sub", tiny_data, tmp_path / "r2.json"))
