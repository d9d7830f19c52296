"""Tests of `gi-bench tradeoff` (gi_bench/benchmark/tradeoff.py) on the real tiny dataset.

The oracle submission (predictions = ground truth) and a constant one are built here with
`write_predictions` and a schema-valid submission.json (checked with `validate_submission`).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gi_bench.benchmark import tradeoff as T
from gi_bench.benchmark.submission import validate_submission, write_predictions
from gi_bench.dataset.io import read_ground_truth, read_query_table
from gi_bench.errors import UsageError
from gi_bench.files import sha256_file

MAX_SPP = 8


def make_submission(folder: Path, data: Path, name: str, irradiance_of, split: str = "val", per_view: bool = True,
                    edit=None) -> Path:
    """A submission folder for `split` whose predictions are irradiance_of(scene_id, query_id, gt) -> [M, 3]."""
    manifest = json.loads((data / "manifest.json").read_text())
    sids, qids, irr, timings = [], [], [], {}
    for sid in manifest["splits"][split]:
        table = read_query_table(data / "scenes" / sid / "queries.parquet")
        gt = read_ground_truth(data / "scenes" / sid / "ground_truth.parquet")
        order = np.argsort(gt["query_id"])
        rows = order[np.searchsorted(gt["query_id"][order], table.query_id)]
        sids += [sid] * len(table.query_id)
        qids.append(table.query_id)
        irr.append(irradiance_of(sid, table.query_id, gt["irradiance"][rows]))
        t = {"encoder_s": 0.01, "decoder_s": 0.02, "peak_memory_bytes": 0, "device": "cpu",
             "queries": int(len(table.query_id))}
        if per_view:
            t["views"] = {f"view_{k:02d}": {"decoder_s": 0.005, "queries": int((table.view_id == k).sum())}
                          for k in np.unique(table.view_id) if k >= 0}
        timings[sid] = t
    folder.mkdir(parents=True)
    pred = write_predictions(folder / "predictions.parquet", sids, np.concatenate(qids), np.concatenate(irr))
    doc = {"schema_version": "1.0", "kind": "gi-bench-submission",
           "model": {"name": name, "version": "1", "parameters": 0},
           "training_data": {"description": "none"},
           "hardware": {"device": "cpu", "name": "test CPU", "memory_bytes": 1 << 30},
           "timings": {"scenes": timings, "total": {"encoder_s": 0.01 * len(timings), "decoder_s": 0.02 * len(timings),
                                                    "peak_memory_bytes": 0}},
           "dataset": {"format_version": manifest["format_version"], "split": split,
                       "manifest_sha256": sha256_file(data / "manifest.json")},
           "predictions": pred}
    if edit is not None:
        edit(doc)
    (folder / "submission.json").write_text(json.dumps(doc))
    return folder


@pytest.fixture(scope="module")
def subs(tiny_data, tmp_path_factory):
    root = tmp_path_factory.mktemp("tradeoff-subs")
    oracle = make_submission(root / "oracle", tiny_data, "oracle", lambda s, q, g: g)
    constant = make_submission(root / "constant", tiny_data, "constant",
                               lambda s, q, g: np.full((len(q), 3), 0.5, np.float32), per_view=False)
    for folder in (oracle, constant):
        assert validate_submission(folder, tiny_data) == []  # the fixture itself is right
    return {"oracle": oracle, "constant": constant, "root": root}


@pytest.fixture(scope="module")
def result(tiny_data, subs, tmp_path_factory):
    out = tmp_path_factory.mktemp("tradeoff-out") / "out"
    report = T.run_tradeoff(T.TradeoffConfig(data=tiny_data, out=out, submissions=(subs["oracle"], subs["constant"]),
                                             max_spp=MAX_SPP, seed=3))
    return report, out


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# --- pure functions -------------------------------------------------------------------------------


def test_equal_error_interpolation_on_a_hand_made_curve():
    # error = 1 / t exactly: a straight line of slope -1 in log-log
    times, errors = [1.0, 2.0, 4.0, 8.0], [1.0, 0.5, 0.25, 0.125]
    t, bound = T.equal_error_time(times, errors, 1 / 3)  # exact answer t = 3
    assert bound is None and t == pytest.approx(3.0, rel=1e-12)
    speed, bound = T.equal_error_speedup(times, errors, model_time=0.5, model_error=1 / 3)
    assert bound is None and speed == pytest.approx(6.0, rel=1e-12)
    e, bound = T.equal_time_error(times, errors, 6.0)
    assert bound is None and e == pytest.approx(1 / 6, rel=1e-12)
    # outside PT's range: bounds
    assert T.equal_error_time(times, errors, 0.01) == (8.0, "lower")
    assert T.equal_error_time(times, errors, 0.0) == (8.0, "lower")
    assert T.equal_error_time(times, errors, 5.0) == (1.0, "upper")
    assert T.equal_time_error(times, errors, 0.1) == (1.0, "lower")
    assert T.equal_time_error(times, errors, 100.0) == (0.125, "upper")


def test_monotone_curve_uses_the_running_minimum_over_time():
    # noisy PT: 2 spp worse than 1 spp, points out of time order
    ts, es = T.monotone_curve([2.0, 1.0, 4.0], [1.2, 1.0, 0.5])
    assert ts == [1.0, 2.0, 4.0] and es == [1.0, 1.0, 0.5]
    # error 0.75 is reached between t=2 and t=4 on the envelope, not between 1 and 2
    t, bound = T.equal_error_time([1.0, 2.0, 4.0], [1.0, 1.2, 0.5], 0.75)
    assert bound is None and 2.0 < t < 4.0
    assert t == pytest.approx(math.exp(math.log(2) + math.log(1 / 0.75) / math.log(2) * math.log(2)), rel=1e-12)


def test_spp_settings_and_budget():
    assert T.spp_settings(8) == [1, 2, 4, 8]
    assert T.spp_settings(6) == [1, 2, 4, 6]
    assert T.spp_settings(1) == [1]
    assert T.budget_spp(174.07) == 256 and T.budget_spp(256) == 256 and T.budget_spp(0.3) == 1


def test_module_top_level_imports_only_the_stdlib_and_errors():
    import ast

    tree = ast.parse(Path(T.__file__).read_text())
    top = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    names = {a.name.split(".")[0] for n in top if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in top if isinstance(n, ast.ImportFrom)}
    assert names <= {"__future__", "argparse", "csv", "io", "json", "math", "os", "platform", "statistics",
                     "dataclasses", "pathlib", "typing", "gi_bench.errors"}, names


# --- the whole run on the tiny val split ----------------------------------------------------------


def test_outputs_columns_and_row_counts(result, tiny_data):
    report, out = result
    assert sorted(p.name for p in out.iterdir()) == sorted(T.OUTPUT_FILES)
    views = read_csv(out / T.VIEWS_CSV)
    assert list(views[0]) == list(T.VIEW_COLUMNS)
    n_views = report.summary["views"]
    assert n_views >= 1
    assert len(views) == n_views * (len(T.spp_settings(MAX_SPP)) + 2)  # PT settings + 2 models
    table = read_csv(out / T.TABLE_CSV)
    assert list(table[0]) == list(T.TABLE_COLUMNS)
    assert [r["spp"] for r in table if r["kind"] == "path_tracing"] == ["1", "2", "4", "8"]
    assert [r["method"] for r in table if r["kind"] == "model"] == ["oracle", "constant"]
    # time_s aggregated = sum over views, errors = mean
    for r in table:
        mine = [v for v in views if v["method"] == r["method"] and v["spp"] == r["spp"]]
        assert float(r["time_s"]) == pytest.approx(sum(float(v["time_s"]) for v in mine))
        assert float(r["relmse"]) == pytest.approx(np.mean([float(v["relmse"]) for v in mine]))
    doc = json.loads((out / T.JSON_NAME).read_text())
    assert doc["metric"] == "relmse" and doc["split"] == "val"
    assert doc["dataset"]["manifest_sha256"] == sha256_file(tiny_data / "manifest.json")
    assert [p["spp"] for p in doc["path_tracing"]] == [1, 2, 4, 8]
    for key in ("time_s", "encoder_s", "decoder_s", "relmse", "psnr_tonemapped", "equal_error_speedup",
                "equal_error_bound", "equal_time_pt_error", "equal_time_bound"):
        assert key in doc["models"]["oracle"]
    assert doc["machine"]["cpu"]
    # kernel compilation is kept out of the timed renders by the warm-up
    assert all(v["compiled_kernels"] in ("0", "-1") for v in views if v["kind"] == "path_tracing")
    png = (out / T.PNG_NAME).read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert "path tracing 8 spp" in report.table and "oracle" in report.table


def test_path_tracing_error_decreases_with_spp(result):
    pt = result[0].path_tracing
    assert pt[-1]["relmse"] < pt[0]["relmse"]
    assert pt[-1]["psnr_tonemapped"] > pt[0]["psnr_tonemapped"]
    assert all(p["time_s"] > 0 for p in pt)


def test_oracle_scores_zero_and_its_speedup_is_a_lower_bound(result):
    report, out = result
    m = report.models["oracle"]
    assert m["relmse"] == 0.0
    assert m["equal_error_bound"] == "lower"
    pt_max_time = report.path_tracing[-1]["time_s"]
    assert m["equal_error_speedup"] == pytest.approx(pt_max_time / m["time_s"])
    assert m["time_source"] == "measured"
    views = [v for v in read_csv(out / T.VIEWS_CSV) if v["method"] == "oracle"]
    assert all(float(v["time_s"]) == pytest.approx(0.01 + 0.005) for v in views)  # encoder + the view's decoder


def test_constant_model_error_is_large_and_time_prorated(result, tiny_data):
    report, out = result
    m = report.models["constant"]
    assert m["relmse"] > 10 * report.summary["noise_floor_relmse"]
    assert m["relmse"] > report.path_tracing[-1]["relmse"]
    assert m["time_source"] == "prorated"
    assert m["equal_error_bound"] in (None, "upper")
    # prorated decoder time: decoder_s x view rows / scene queries
    for v in (v for v in read_csv(out / T.VIEWS_CSV) if v["method"] == "constant"):
        table = read_query_table(tiny_data / "scenes" / v["scene_id"] / "queries.parquet")
        share = int(v["pixels"]) / len(table.query_id)
        assert float(v["decoder_s"]) == pytest.approx(0.02 * share)


def test_noise_floor_matches_the_closed_form(result, tiny_data):
    from gi_bench.dataset.exr import read_exr
    from gi_bench.metrics.query import RELMSE_EPS

    assert T.RELMSE_EPS == RELMSE_EPS
    report, _ = result
    floors = []
    for sid in report.summary["scenes"]:
        exr = read_exr(tiny_data / "scenes" / sid / "views" / "view_00.exr")
        m = exr["pixel_class"] == 1
        g = exr["beauty"][m].astype(np.float64)
        s = exr["albedo"][m] * exr["stderr"][m] / np.pi
        floors.append(np.mean(s * s / (g * g + RELMSE_EPS)))
    assert report.summary["noise_floor_relmse"] == pytest.approx(np.mean(floors), rel=1e-3)


def test_high_spp_path_tracing_is_consistent_with_the_reference_noise(tiny_data):
    """PT (pixel-centre rays) and the reference are independent estimates of the same radiance, so
    E[relMSE(PT)] = var_PT + floor (+ 0 bias). var_PT is measured from two renders with different seeds
    (E[(p1 - p2)^2] / 2 per pixel). The per-pixel terms are heavy-tailed (fireflies) and the reference's
    stderr is itself an estimate (about 10 % relative per pixel on this preset), so the statistic
    Z = mean[((p1-g)^2 - (p1-p2)^2/2 - σ^2) / (g^2 + ε)] is tested to lie within 4 standard errors
    (its own sample SE over the K pixels) plus 15 % of (var_PT + floor). The box-filtered image of
    mi.render fails this on scenes with sub-pixel lights (footprint bias); the pixel-centre one passes."""
    from gi_bench.dataset.manifest import Manifest

    sid = Manifest.load(tiny_data / "manifest.json").splits["val"][0]
    scene = T._load_scene(tiny_data, sid)
    from gi_bench.render.mitsuba_scene import to_mitsuba
    from gi_bench.usd import read_usd

    converted = to_mitsuba(read_usd(tiny_data / "scenes" / sid / "scene.usdc"), allow_dark=True)
    view = scene.views[0]
    spp = 64
    p1 = T.render_path_traced_centre(converted, view.camera, view.width, view.height, spp, 11)[0][view.mask]
    p2 = T.render_path_traced_centre(converted, view.camera, view.width, view.height, spp, 12)[0][view.mask]
    g = view.reference[view.mask]
    w = 1.0 / (g * g + T.RELMSE_EPS)
    rel = np.mean((p1 - g) ** 2 * w)
    var_pt = np.mean((p1 - p2) ** 2 / 2 * w)
    sig2_over = view.floor  # mean(σ² w)
    z = (p1 - g) ** 2 * w - (p1 - p2) ** 2 / 2 * w
    z_mean = z.mean() - sig2_over
    se = z.std(ddof=1) / math.sqrt(z.size)
    assert rel > sig2_over  # PT can never beat the reference's own noise (in expectation, by far here)
    assert abs(z_mean) <= 4 * se + 0.15 * (var_pt + sig2_over), (rel, var_pt, sig2_over, z_mean, se)


def test_pixel_centre_and_box_estimate_the_same_mean_on_flat_pixels(tiny_data):
    """Sanity of the custom render loop: where a pixel's 3x3 neighbourhood is one flat surface the pixel-area
    average equals the centre value to first order, so both renderers agree on the mean there."""
    from gi_bench.dataset.manifest import Manifest
    from gi_bench.render.mitsuba_scene import to_mitsuba
    from gi_bench.render.views import render_path_traced
    from gi_bench.usd import read_usd

    sid = Manifest.load(tiny_data / "manifest.json").splits["val"][0]
    view = T._load_scene(tiny_data, sid).views[0]
    converted = to_mitsuba(read_usd(tiny_data / "scenes" / sid / "scene.usdc"), allow_dark=True)
    a = T.render_path_traced_centre(converted, view.camera, view.width, view.height, 32, 5)[0]
    b = render_path_traced(converted, view.camera, view.width, view.height, 32, 6)[0]
    assert a.shape == b.shape == (view.height, view.width, 3)
    m = view.mask
    ratio = a[m].mean() / b[m].mean()
    assert 0.9 < ratio < 1.1
    # and the image is not flipped: per-pixel correlation with the reference is high
    assert np.corrcoef(a[m].mean(1), view.reference[m].mean(1))[0, 1] > 0.8


# --- bad input ------------------------------------------------------------------------------------


def _run(data, out, subs=(), **kw):
    return T.run_tradeoff(T.TradeoffConfig(data=data, out=out, submissions=tuple(subs), max_spp=1, **kw))


def test_bad_inputs_raise_one_line_usage_errors(tiny_data, subs, tmp_path):
    out = tmp_path / "out"
    cases = [
        (dict(data=tmp_path / "nope"), "does not exist"),
        (dict(data=tiny_data, split="nosuch"), "unknown split"),
        (dict(data=tiny_data, repeats=0), "--repeats"),
    ]
    for kw, text in cases:
        data = kw.pop("data")
        with pytest.raises(UsageError, match=text) as e:
            _run(data, out, **kw)
        assert "\n" not in str(e.value)
    # a submission for another split
    other = make_submission(tmp_path / "train_sub", tiny_data, "m", lambda s, q, g: g, split="train")
    with pytest.raises(UsageError, match="split 'train'"):
        _run(tiny_data, out, [other])
    # for another dataset version
    alien = make_submission(tmp_path / "alien", tiny_data, "m", lambda s, q, g: g,
                            edit=lambda d: d["dataset"].update(manifest_sha256="0" * 64))
    with pytest.raises(UsageError, match="another dataset"):
        _run(tiny_data, out, [alien])
    # not a submission folder
    with pytest.raises(UsageError, match="gi-bench evaluate"):
        _run(tiny_data, out, [tmp_path / "missing_sub"])
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]


def test_missing_predictions_for_a_view_are_refused(tiny_data, tmp_path):
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    sub = make_submission(tmp_path / "sub", tiny_data, "m", lambda s, q, g: g)
    table = pq.read_table(sub / "predictions.parquet")
    keep = pc.invert(pc.equal(table.column("query_id"), int(table.column("query_id")[-1].as_py())))
    pq.write_table(table.filter(keep), sub / "predictions.parquet")
    doc = json.loads((sub / "submission.json").read_text())
    doc["predictions"].update(sha256=sha256_file(sub / "predictions.parquet"), rows=table.num_rows - 1)
    (sub / "submission.json").write_text(json.dumps(doc))
    with pytest.raises(UsageError, match="missing|lack") as e:
        _run(tiny_data, tmp_path / "out", [sub])
    assert "gi-bench" in str(e.value)
    assert not (tmp_path / "out").exists()


def test_dataset_without_views_or_ground_truth_is_refused(tiny_data, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(tiny_data, copy, ignore=shutil.ignore_patterns("*.usdc", "*.exr", "*.png"))
    for sid in json.loads((copy / "manifest.json").read_text())["splits"]["val"]:
        (copy / "scenes" / sid / "ground_truth.parquet").unlink()
    with pytest.raises(UsageError, match="ground_truth.parquet"):
        _run(copy, tmp_path / "out")
    doc = json.loads((copy / "manifest.json").read_text())
    doc["ground_truth"] = "withheld"
    (copy / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(UsageError, match="no ground truth"):
        _run(copy, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_out_is_refused_when_not_empty_and_failure_leaves_it_unchanged(tiny_data, subs, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep")
    with pytest.raises(UsageError, match="not empty"):
        _run(tiny_data, out)
    with pytest.raises(UsageError, match="did not write"):
        _run(tiny_data, out, overwrite=True)
    assert [p.name for p in out.iterdir()] == ["mine.txt"]


def test_cli_parser_and_overwrite(tiny_data, tmp_path, capsys):
    from gi_bench.cli import build_parser
    from gi_bench.cli import tradeoff as cli_tradeoff

    parser = build_parser()
    out = tmp_path / "out"
    args = parser.parse_args(["tradeoff", "--data", str(tiny_data), "--out", str(out), "--max-spp", "2"])
    assert args.func is cli_tradeoff.run and args.split == "val" and args.submissions == []
    assert args.func(args) == 0
    assert "path tracing 2 spp" in capsys.readouterr().out
    first = (out / T.JSON_NAME).read_text()
    args = parser.parse_args(["tradeoff", "--data", str(tiny_data), "--out", str(out), "--max-spp", "1",
                              "--overwrite"])
    assert args.func(args) == 0
    assert (out / T.JSON_NAME).read_text() != first
    assert [p["spp"] for p in json.loads((out / T.JSON_NAME).read_text())["path_tracing"]] == [1]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith((".tmp-", ".trash-"))]
