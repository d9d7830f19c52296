"""The submission format and its validator: a valid submission passes, every defect is named, nothing raises."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gi_bench.benchmark.submission import (
    PROBLEM_CODES,
    SCHEMA_FILES,
    SKIPPED_WITHOUT_DATA,
    Problem,
    load_schema,
    schema_problems,
    schema_text,
    validate_results_document,
    validate_submission,
    write_predictions,
)
from gi_bench.cli.validate import validate_main
from gi_bench.errors import UsageError
from gi_bench.files import sha256_file

ROOT = Path(__file__).resolve().parents[2]
SPLIT = "val"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    import io

    from gi_bench.pipeline.generate import GenerateConfig, generate_dataset
    from gi_bench.progress import LogProgress

    out = tmp_path_factory.mktemp("data") / "tiny"
    generate_dataset(GenerateConfig(out=out, preset="tiny", num_scenes=3, references=False),
                     progress=LogProgress(io.StringIO()))
    return out


def split_queries(data: Path, split: str = SPLIT) -> tuple[list[str], np.ndarray]:
    manifest = json.loads((data / "manifest.json").read_text())
    scenes, ids = [], []
    for sid in manifest["splits"][split]:
        qid = pq.read_table(data / "scenes" / sid / "queries.parquet", columns=["query_id"]).column(0).to_numpy()
        scenes += [sid] * len(qid)
        ids.append(qid)
    return scenes, np.concatenate(ids)


def submission_doc(data: Path, predictions: dict, split: str = SPLIT) -> dict:
    manifest = json.loads((data / "manifest.json").read_text())
    timing = {"encoder_s": 0.25, "decoder_s": 0.5, "peak_memory_bytes": 1 << 20, "device": "cpu"}
    return {
        "schema_version": "1.0",
        "kind": "gi-bench-submission",
        "model": {"name": "constant", "version": "1", "parameters": 0},
        "training_data": {"description": "none"},
        "hardware": {"device": "cpu", "name": "test CPU", "memory_bytes": 1 << 30},
        "timings": {"scenes": {sid: dict(timing) for sid in manifest["splits"][split]},
                    "total": {"encoder_s": 0.25, "decoder_s": 0.5, "peak_memory_bytes": 1 << 20}},
        "dataset": {"format_version": manifest["format_version"], "split": split,
                    "manifest_sha256": sha256_file(data / "manifest.json")},
        "predictions": predictions,
    }


def write_raw(path: Path, columns: dict) -> dict:
    """A predictions file written with plain pyarrow (so defects write_predictions refuses can be made)."""
    pq.write_table(pa.table(columns), path)
    return {"file": path.name, "sha256": sha256_file(path), "rows": pq.read_metadata(path).num_rows}


def good_columns(data: Path, split: str = SPLIT) -> dict:
    scenes, qid = split_queries(data, split)
    rng = np.random.default_rng(0)
    irr = rng.uniform(0, 5, size=(len(qid), 3)).astype(np.float32)
    return {"scene_id": pa.array(scenes, pa.string()), "query_id": pa.array(qid.astype(np.uint32)),
            "irradiance_r": irr[:, 0], "irradiance_g": irr[:, 1], "irradiance_b": irr[:, 2]}


def make(tmp: Path, data: Path, columns: dict | None = None, edit=None) -> Path:
    """A submission folder: `columns` (default: a valid prediction), submission.json edited by `edit`."""
    sub = tmp / "sub"
    sub.mkdir(exist_ok=True)
    pred = write_raw(sub / "predictions.parquet", columns if columns is not None else good_columns(data))
    doc = submission_doc(data, pred)
    if edit is not None:
        edit(doc)
    (sub / "submission.json").write_text(json.dumps(doc, indent=2))
    return sub


def codes(problems: list[Problem]) -> list[str]:
    return sorted({p.code for p in problems})


def only(problems: list[Problem], code: str) -> list[str]:
    assert codes(problems) == [code], problems
    return [p.message for p in problems]


# --- valid submissions -------------------------------------------------------------------------


def test_valid_submission_written_by_write_predictions_passes(tmp_path, dataset):
    scenes, qid = split_queries(dataset)
    irr = np.random.default_rng(1).uniform(0, 2, (len(qid), 3))  # float64 input is stored as float32
    block = write_predictions(tmp_path / "predictions.parquet", scenes, qid, irr)
    assert block["rows"] == len(qid) and block["sha256"] == sha256_file(tmp_path / "predictions.parquet")
    (tmp_path / "submission.json").write_text(json.dumps(submission_doc(dataset, block)))
    assert validate_submission(tmp_path, dataset) == []
    notes: list[str] = []
    assert validate_submission(tmp_path, notes=notes) == []
    assert notes == [SKIPPED_WITHOUT_DATA]
    schema = pq.read_schema(tmp_path / "predictions.parquet")
    assert [str(t) for t in schema.types] == ["string", "uint32", "float", "float", "float"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_rows_in_any_order_and_identity_by_preset_and_seed_pass(tmp_path, dataset):
    cols = good_columns(dataset)
    order = np.random.default_rng(2).permutation(len(cols["query_id"]))
    shuffled = {k: (v.take(pa.array(order)) if isinstance(v, pa.Array) else v[order]) for k, v in cols.items()}

    def by_preset(doc):
        del doc["dataset"]["manifest_sha256"]
        doc["dataset"].update(preset="tiny", seed=0, num_scenes=3)

    assert validate_submission(make(tmp_path, dataset, shuffled, by_preset), dataset) == []


# --- each defect -------------------------------------------------------------------------------


def test_schema_violations_are_all_reported_with_their_json_path(tmp_path, dataset):
    def edit(doc):
        del doc["model"]["name"]
        doc["model"]["parameters"] = -1
        doc["hardware"]["device"] = "gpu"
        doc["colour"] = "blue"

    messages = only(validate_submission(make(tmp_path, dataset, edit=edit), dataset), "schema")
    assert len(messages) == 4
    text = "\n".join(messages)
    for path in ("$.model:", "$.model.parameters:", "$.hardware.device:", "$:"):
        assert f"at {path}" in text, text
    assert "'name' is a required property" in text and "'colour'" in text


def test_wrong_schema_version_is_refused(tmp_path, dataset):
    messages = only(validate_submission(make(tmp_path, dataset, edit=lambda d: d.update(schema_version="2.0")),
                                        dataset), "schema")
    assert "$.schema_version" in messages[0] and "'1.0' was expected" in messages[0]


def test_wrong_dataset_version_and_manifest_hash(tmp_path, dataset):
    def edit(doc):
        doc["dataset"]["format_version"] = "9.9"
        doc["dataset"]["manifest_sha256"] = "0" * 64

    problems = validate_submission(make(tmp_path, dataset, edit=edit), dataset)
    assert codes(problems) == ["dataset_identity", "dataset_version"]
    assert any("'9.9'" in p.message for p in problems)
    # without the dataset these cannot be checked
    assert validate_submission(tmp_path / "sub") == []


def test_wrong_preset_or_seed(tmp_path, dataset):
    def edit(doc):
        del doc["dataset"]["manifest_sha256"]
        doc["dataset"].update(preset="tiny", seed=7)

    messages = only(validate_submission(make(tmp_path, dataset, edit=edit), dataset), "dataset_identity")
    assert "dataset.seed is 7" in messages[0]


def test_split_the_dataset_lacks(tmp_path, dataset):
    other = tmp_path / "other"
    other.mkdir()
    manifest = json.loads((dataset / "manifest.json").read_text())
    manifest["splits"]["val"] = []
    (other / "manifest.json").write_text(json.dumps(manifest))
    problems = validate_submission(make(tmp_path, dataset, edit=lambda d: d["dataset"].pop("manifest_sha256")
                                        and d["dataset"].update(preset="tiny", seed=0)), other)
    assert codes(problems) == ["split"] and "no scenes in split 'val'" in problems[0].message


def test_rows_of_another_split_without_dataset(tmp_path, dataset):
    cols = good_columns(dataset, "test")
    messages = only(validate_submission(make(tmp_path, dataset, cols, edit=lambda d: d["timings"].update(
        scenes={s: d["timings"]["scenes"].popitem()[1] for s in set(cols["scene_id"].to_pylist())}))), "split")
    assert "test_" in messages[0] and "'val'" in messages[0]


def _drop(cols: dict, keep: np.ndarray) -> dict:
    return {k: (v.filter(pa.array(keep)) if isinstance(v, pa.Array) else v[keep]) for k, v in cols.items()}


def test_missing_rows_are_counted_with_examples(tmp_path, dataset):
    cols = good_columns(dataset)
    keep = np.ones(len(cols["query_id"]), bool)
    keep[[3, 10, 11, 50, 51]] = False
    messages = only(validate_submission(make(tmp_path, dataset, _drop(cols, keep)), dataset), "missing_rows")
    assert messages[0].startswith("5 queries") and "1 scene)" in messages[0]
    qid = cols["query_id"].to_numpy()
    assert f"({cols['scene_id'][3]}, {qid[3]})" in messages[0]


def test_extra_rows_are_counted(tmp_path, dataset):
    cols = good_columns(dataset)
    n = 7
    extra = {"scene_id": pa.array(["val_1000000"] * 4 + ["val_9999999"] * 3),
             "query_id": pa.array(np.arange(4_000_000, 4_000_000 + n, dtype=np.uint32)),
             **{c: np.ones(n, np.float32) for c in ("irradiance_r", "irradiance_g", "irradiance_b")}}
    both = {k: pa.concat_arrays([cols[k], extra[k]]) if isinstance(cols[k], pa.Array)
            else np.concatenate([cols[k], extra[k]]) for k in cols}
    problems = validate_submission(make(tmp_path, dataset, both), dataset)
    assert codes(problems) == ["extra_rows"]  # timings are judged against the split's scenes, not the file's
    message = next(p.message for p in problems if p.code == "extra_rows")
    assert message.startswith("7 rows (2 scenes)") and "4000000" in message


def test_duplicate_rows_are_counted(tmp_path, dataset):
    cols = good_columns(dataset)
    idx = np.concatenate([np.arange(len(cols["query_id"])), [0, 0, 5, 9]])
    dup = {k: (v.take(pa.array(idx)) if isinstance(v, pa.Array) else v[idx]) for k, v in cols.items()}
    messages = only(validate_submission(make(tmp_path, dataset, dup), dataset), "duplicate_rows")
    assert messages[0].startswith("4 rows repeat") and "3 pairs" in messages[0]
    assert only(validate_submission(tmp_path / "sub"), "duplicate_rows") == messages  # needs no dataset


def test_nan_inf_and_negative_values_are_counted_per_column(tmp_path, dataset):
    cols = good_columns(dataset)
    cols["irradiance_g"][[0, 1, 2]] = [np.nan, np.inf, -np.inf]
    cols["irradiance_b"][[4, 5]] = [-1.0, -0.5]
    problems = validate_submission(make(tmp_path, dataset, cols), dataset)
    assert codes(problems) == ["negative", "non_finite"]
    by_code = {p.code: p.message for p in problems}
    assert by_code["non_finite"].startswith("irradiance_g has 3 non-finite") and "1 NaN, 2 Inf" in by_code["non_finite"]
    assert by_code["negative"].startswith("irradiance_b has 2 negative") and "min -1" in by_code["negative"]


def test_float64_column_is_a_dtype_problem(tmp_path, dataset):
    cols = good_columns(dataset)
    cols["irradiance_r"] = cols["irradiance_r"].astype(np.float64)
    cols["query_id"] = pa.array(cols["query_id"].to_numpy().astype(np.int64))
    messages = only(validate_submission(make(tmp_path, dataset, cols), dataset), "dtype")
    assert len(messages) == 2
    assert any("'irradiance_r' is double (expected float32)" in m for m in messages)
    assert any("'query_id' is int64 (expected uint32)" in m for m in messages)


def test_missing_column(tmp_path, dataset):
    cols = good_columns(dataset)
    del cols["irradiance_b"]
    messages = only(validate_submission(make(tmp_path, dataset, cols), dataset), "missing_column")
    assert "'irradiance_b'" in messages[0]


def test_null_values(tmp_path, dataset):
    cols = good_columns(dataset)
    values = cols["irradiance_r"].astype(object)
    values[3] = None
    cols["irradiance_r"] = pa.array(values, pa.float32())
    messages = only(validate_submission(make(tmp_path, dataset, cols), dataset), "null_values")
    assert "'irradiance_r' has 1 null" in messages[0]


def test_hash_and_row_count_mismatch(tmp_path, dataset):
    def edit(doc):
        doc["predictions"]["sha256"] = "f" * 64
        doc["predictions"]["rows"] += 1

    problems = validate_submission(make(tmp_path, dataset, edit=edit), dataset)
    assert codes(problems) == ["hash", "row_count"]
    assert "ffffffffffff" in next(p.message for p in problems if p.code == "hash")


def test_missing_timings(tmp_path, dataset):
    messages = only(validate_submission(make(tmp_path, dataset, edit=lambda d: d["timings"]["scenes"].clear()),
                                        dataset), "timings")
    assert "val_1000000" in messages[0]


def test_truncated_parquet_is_unreadable_not_a_traceback(tmp_path, dataset):
    sub = make(tmp_path, dataset)
    path = sub / "predictions.parquet"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    problems = validate_submission(sub, dataset)
    assert codes(problems) == ["hash", "unreadable"]
    assert "predictions.parquet" in next(p.message for p in problems if p.code == "unreadable")


def test_invalid_json_is_unreadable_and_the_predictions_are_still_checked(tmp_path, dataset):
    cols = good_columns(dataset)
    cols["irradiance_r"][0] = np.nan
    sub = make(tmp_path, dataset, cols)
    (sub / "submission.json").write_text('{"schema_version": "1.0", "model": ')
    problems = validate_submission(sub, dataset)
    assert codes(problems) == ["non_finite", "unreadable"]
    assert "submission.json" in next(p.message for p in problems if p.code == "unreadable")
    (sub / "submission.json").write_text('{"x": NaN}')
    assert "unreadable" in codes(validate_submission(sub, dataset))


def test_missing_files_and_folder(tmp_path, dataset):
    assert codes(validate_submission(tmp_path / "nowhere")) == ["unreadable"]
    sub = make(tmp_path, dataset)
    (sub / "predictions.parquet").unlink()
    messages = only(validate_submission(sub, dataset), "unreadable")
    assert "does not exist" in messages[0]
    assert codes(validate_submission(make(tmp_path, dataset), tmp_path / "no-data")) == ["unreadable"]


def test_several_defects_are_all_reported(tmp_path, dataset):
    cols = good_columns(dataset)
    cols["irradiance_g"][7] = np.inf
    cols["irradiance_r"][8] = -2.0
    keep = np.ones(len(cols["query_id"]), bool)
    keep[100:110] = False
    cols = _drop(cols, keep)

    def edit(doc):
        doc["model"]["parameters"] = "many"
        doc["dataset"]["format_version"] = "0.9"
        doc["predictions"]["sha256"] = "a" * 64

    problems = validate_submission(make(tmp_path, dataset, cols, edit), dataset)
    assert codes(problems) == ["dataset_version", "hash", "missing_rows", "negative", "non_finite", "schema"]


# --- the CLI entry point -----------------------------------------------------------------------


def test_validate_main_exit_codes_and_output(tmp_path, dataset, capsys):
    sub = make(tmp_path, dataset)
    assert validate_main([str(sub), "--data", str(dataset)]) == 0
    out = capsys.readouterr()
    assert out.out.startswith("gi-bench: OK: ") and "'constant'" in out.out and out.err == ""
    assert validate_main([str(sub)]) == 0
    assert "dataset checks skipped" in capsys.readouterr().out

    (sub / "submission.json").write_text(json.dumps({"schema_version": "1.0"}))
    assert validate_main([str(sub), "--data", str(dataset)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) >= 3 and all(line.startswith("gi-bench: error: ") for line in err)
    assert validate_main([]) == 2  # argparse usage error


# --- write_predictions -------------------------------------------------------------------------


@pytest.mark.parametrize("bad, needle", [
    (dict(irradiance=[[np.nan, 0, 0]]), "non-finite"),
    (dict(irradiance=[[-1.0, 0, 0]]), "negative"),
    (dict(irradiance=[[1e39, 0, 0]]), "float32 range"),
    (dict(irradiance=[[0.0, 0.0]]), "[M, 3]"),
    (dict(query_ids=[-1]), "uint32"),
    (dict(query_ids=[0.5]), "integers"),
    (dict(scene_ids=["kitchen"]), "not gi-bench scene ids"),
    (dict(scene_ids=["val_1000000", "val_1000000"]), "2 entries"),
])
def test_write_predictions_refuses_bad_input_and_writes_nothing(tmp_path, bad, needle):
    args = dict(scene_ids=["val_1000000"], query_ids=[0], irradiance=[[1.0, 2.0, 3.0]]) | bad
    with pytest.raises(UsageError, match=re.escape(needle)):
        write_predictions(tmp_path / "predictions.parquet", **args)
    assert list(tmp_path.iterdir()) == []


def test_write_predictions_single_scene_id_and_round_trip(tmp_path):
    irr = np.arange(12, dtype=np.float32).reshape(4, 3)
    block = write_predictions(tmp_path / "p.parquet", "test_1100000", np.array([3, 1, 2, 0], np.uint32), irr)
    table = pq.read_table(tmp_path / "p.parquet")
    assert block["rows"] == 4 and table.column("scene_id").to_pylist() == ["test_1100000"] * 4
    assert table.column("query_id").to_pylist() == [3, 1, 2, 0]
    assert np.array_equal(np.stack([table.column(c).to_numpy() for c in table.column_names[2:]], 1), irr)


# --- the schemas -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(SCHEMA_FILES))
def test_packaged_schemas_are_byte_identical_to_leaderboard_schema(name):
    from jsonschema import Draft202012Validator

    public = (ROOT / "leaderboard_schema" / SCHEMA_FILES[name]).read_text(encoding="utf-8")
    assert schema_text(name) == public
    schema = load_schema(name)
    Draft202012Validator.check_schema(schema)
    assert schema["properties"]["schema_version"] == {"const": "1.0"} or \
        schema["properties"]["schema_version"]["const"] == "1.0"
    assert schema["$id"].endswith(":1.0")


def test_readme_example_submission_is_valid():
    text = (ROOT / "leaderboard_schema" / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```json\n(.*?)```", text, flags=re.S)
    examples = [json.loads(b) for b in blocks]
    sub = [e for e in examples if e.get("kind") == "gi-bench-submission"]
    res = [e for e in examples if e.get("kind") == "gi-bench-results"]
    assert sub and res
    assert schema_problems(sub[0], "submission", "README example") == []
    assert validate_results_document(res[0]) == []


def test_results_schema_accepts_infinite_psnr_and_refuses_nan_like_values():
    doc = {"schema_version": "1.0", "kind": "gi-bench-results", "gi_bench_version": "0.1.0",
           "created_utc": "2026-01-02T03:04:05Z", "submission_sha256": "1" * 64,
           "dataset": {"format_version": "1.1", "manifest_sha256": "2" * 64, "split": "val", "scenes": 1},
           "model": {"name": "oracle", "version": "1"},
           "metrics": {"per_scene": {"val_1000000": {"psnr": "inf", "rel_mse": 0.0}},
                       "mean": {"psnr": "inf", "rel_mse": 0.0}},
           "noise_floors": {"per_scene": {}, "mean": {"rel_mse": 1e-4}}}
    assert validate_results_document(doc) == []
    doc["metrics"]["mean"]["psnr"] = "nan"
    doc["metrics"]["per_scene"]["val_1000000"]["LPIPS"] = 0.1
    assert len(validate_results_document(doc)) == 2


def test_results_schema_allows_intervals_and_the_bootstrap_block_but_checks_them():
    doc = {"schema_version": "1.0", "kind": "gi-bench-results", "gi_bench_version": "0.1.0",
           "created_utc": "2026-01-02T03:04:05Z", "submission_sha256": "1" * 64,
           "dataset": {"format_version": "1.1", "manifest_sha256": "2" * 64, "split": "val", "scenes": 2},
           "model": {"name": "m", "version": "1"},
           "metrics": {"per_scene": {}, "mean": {"relmse": 0.1, "relmse_corrected": 0.09},
                       "ci95": {"relmse": [0.05, 0.2], "relmse_corrected": [None, None]}},
           "noise_floors": {"per_scene": {}, "mean": {"relmse": 1e-4}},  # no ci95: older files stay valid
           "bootstrap": {"method": "percentile", "resamples": 2000, "seed": 0, "level": 0.95, "unit": "scene"}}
    assert validate_results_document(doc) == []
    doc["metrics"]["ci95"]["relmse"] = [0.05, 0.1, 0.2]
    doc["metrics"]["ci95"]["relmse_corrected"] = ["inf", 1.0]
    doc["bootstrap"]["method"] = "bca"
    doc["bootstrap"]["level"] = 95
    assert len(validate_results_document(doc)) == 4
    del doc["bootstrap"]["seed"]
    assert any("seed" in p.message for p in validate_results_document(doc))


def test_problem_codes_are_a_fixed_set():
    with pytest.raises(ValueError, match="unknown problem code"):
        Problem("oops", "x")
    readme = (ROOT / "leaderboard_schema" / "README.md").read_text(encoding="utf-8")
    for code in PROBLEM_CODES:
        assert f"`{code}`" in readme, f"README does not document problem code {code}"


# --- fuzzing: corrupt files never raise, always give problems ----------------------------------


@pytest.fixture(scope="module")
def pristine(dataset, tmp_path_factory) -> Path:
    return make(tmp_path_factory.mktemp("pristine"), dataset)


def _corrupt(data: bytes, position: float, flip: int, truncate: bool) -> bytes:
    if truncate:
        return data[: int(position * (len(data) - 1))]
    k = int(position * (len(data) - 1))
    return data[:k] + bytes([data[k] ^ flip]) + data[k + 1:]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(position=st.floats(0, 1), flip=st.integers(1, 255), truncate=st.booleans())
def test_fuzz_corrupt_parquet(pristine, dataset, tmp_path_factory, position, flip, truncate):
    sub = tmp_path_factory.mktemp("fuzzp")
    (sub / "submission.json").write_bytes((pristine / "submission.json").read_bytes())
    (sub / "predictions.parquet").write_bytes(_corrupt((pristine / "predictions.parquet").read_bytes(),
                                                       position, flip, truncate))
    problems = validate_submission(sub, dataset)
    assert problems and "hash" in codes(problems)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(position=st.floats(0, 1), flip=st.integers(1, 255), truncate=st.booleans())
def test_fuzz_corrupt_json(pristine, dataset, tmp_path_factory, position, flip, truncate):
    sub = tmp_path_factory.mktemp("fuzzj")
    original = (pristine / "submission.json").read_bytes().rstrip()
    corrupted = _corrupt(original, position, flip, truncate)
    (sub / "submission.json").write_bytes(corrupted)
    (sub / "predictions.parquet").write_bytes((pristine / "predictions.parquet").read_bytes())
    problems = validate_submission(sub, dataset)
    if truncate:
        assert "unreadable" in codes(problems)  # a proper prefix of a JSON object is never JSON
        return
    # a flipped byte may leave valid JSON (a digit of a timing changed): then judge it independently
    try:
        doc = json.loads(corrupted.decode("utf-8"), parse_constant=lambda t: 1 / 0)
    except (ValueError, ZeroDivisionError):
        assert "unreadable" in codes(problems)
        return
    independent = schema_problems(doc, "submission", "x")
    if independent or doc.get("predictions") != json.loads(original)["predictions"] \
            or doc.get("dataset") != json.loads(original)["dataset"]:
        assert problems
    else:
        assert all(p.code == "timings" for p in problems)


def test_cli_validate_subcommand_reports_and_exits_2(tmp_path, capsys):
    from gi_bench.cli import main

    assert main(["validate", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert "gi-bench: error: unreadable:" in err and "Traceback" not in err
