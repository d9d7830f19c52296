"""Fuzzing the submission validator: corrupt, mistyped or malformed submissions and datasets never make
`validate_submission` raise, and an invalid submission always gives Problems with the expected codes.

tests/benchmark/test_submission.py fuzzes single byte flips and truncations of a valid submission's two
files; this file adds structured mutations (Parquet columns of the wrong type, missing, extra, null, NaN,
huge; rows duplicated, dropped, renamed; JSON values of the wrong type at random paths), random bytes and
empty files, a corrupt dataset side (manifest.json, queries.parquet), and the `gi-bench validate` CLI.
The dataset is tiny and synthetic (manifest.json + queries.parquet per scene, written with gi-bench's own
writers), so each example costs milliseconds.
"""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gi_bench.benchmark.submission import PROBLEM_CODES, Problem, validate_submission, write_predictions
from gi_bench.dataset.io import write_queries
from gi_bench.dataset.layout import QUERIES_NAME, DatasetLayout, scene_id
from gi_bench.dataset.manifest import Manifest
from gi_bench.dataset.schema import FORMAT_VERSION
from gi_bench.files import sha256_file

ROOT = Path(__file__).resolve().parents[2]
FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
IRR = ("irradiance_r", "irradiance_g", "irradiance_b")
COLUMNS = ("scene_id", "query_id", *IRR)
VAL = [scene_id("val", 1_000_000 + k) for k in range(2)]
TEST = [scene_id("test", 1_100_000)]
QUERIES_PER_SCENE = 12


# --- a tiny synthetic dataset and a valid submission for it ------------------------------------------


def build_dataset(root: Path) -> Path:
    """manifest.json + one queries.parquet per scene (non-contiguous query ids), no other scene files."""
    layout = DatasetLayout(root)
    rng = np.random.default_rng(0)
    for k, sid in enumerate(VAL + TEST):
        layout.scene_dir(sid).mkdir(parents=True)
        qid = np.sort(rng.choice(1000, QUERIES_PER_SCENE, replace=False)).astype(np.uint32) + np.uint32(k)
        write_queries(layout.scene_file(sid, QUERIES_NAME), rng.random((QUERIES_PER_SCENE, 9), np.float32), qid)
    manifest = Manifest(format_version=FORMAT_VERSION, gi_bench_version="fuzz", preset="synthetic",
                        preset_config={"name": "synthetic"}, seed=0, num_scenes=3,
                        splits={"val": VAL, "test": TEST}, files={})
    layout.manifest_path.write_text(manifest.to_json())
    return root


def split_columns(data: Path) -> dict[str, pa.Array]:
    """A valid predictions table for the val split, as pyarrow arrays."""
    scenes, ids = [], []
    for sid in VAL:
        qid = pq.read_table(data / "scenes" / sid / QUERIES_NAME, columns=["query_id"]).column(0).to_numpy()
        scenes += [sid] * len(qid)
        ids.append(qid)
    qid = np.concatenate(ids)
    irr = np.random.default_rng(1).uniform(0, 5, (len(qid), 3)).astype(np.float32)
    return {"scene_id": pa.array(scenes, pa.string()), "query_id": pa.array(qid, pa.uint32()),
            **{c: pa.array(irr[:, k]) for k, c in enumerate(IRR)}}


def submission_doc(data: Path, predictions: dict) -> dict:
    timing = {"encoder_s": 0.25, "decoder_s": 0.5, "peak_memory_bytes": 1 << 20, "device": "cpu"}
    return {
        "schema_version": "1.0",
        "kind": "gi-bench-submission",
        "model": {"name": "fuzz", "version": "1", "parameters": 0},
        "training_data": {"description": "none"},
        "hardware": {"device": "cpu", "name": "test CPU", "memory_bytes": 1 << 30},
        "timings": {"scenes": {sid: dict(timing) for sid in VAL},
                    "total": {"encoder_s": 0.5, "decoder_s": 1.0, "peak_memory_bytes": 1 << 20}},
        "dataset": {"format_version": FORMAT_VERSION, "split": "val",
                    "manifest_sha256": sha256_file(data / "manifest.json")},
        "predictions": predictions,
    }


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return build_dataset(tmp_path_factory.mktemp("fuzzdata"))


@pytest.fixture(scope="module")
def pristine(dataset, tmp_path_factory) -> Path:
    sub = tmp_path_factory.mktemp("pristine")
    cols = split_columns(dataset)
    block = write_predictions(sub / "predictions.parquet", cols["scene_id"], cols["query_id"].to_numpy(),
                              np.stack([cols[c].to_numpy() for c in IRR], 1))
    (sub / "submission.json").write_text(json.dumps(submission_doc(dataset, block)))
    return sub


def codes(problems: list[Problem]) -> set[str]:
    return {p.code for p in problems}


def checked(sub: Path, data: Path | None) -> list[Problem]:
    """validate_submission, asserting the contract every result keeps: Problems with known codes."""
    problems = validate_submission(sub, data)
    assert isinstance(problems, list)
    for p in problems:
        assert isinstance(p, Problem) and p.code in PROBLEM_CODES and p.message and "\n" not in p.message
    return problems


def write_table_submission(sub: Path, data: Path, table: pa.Table, **write_options) -> Path:
    """`table` as predictions.parquet with a submission.json whose hash and row count match it."""
    sub.mkdir(parents=True, exist_ok=True)
    path = sub / "predictions.parquet"
    pq.write_table(table, path, **write_options)
    block = {"file": path.name, "sha256": sha256_file(path), "rows": pq.read_metadata(path).num_rows}
    (sub / "submission.json").write_text(json.dumps(submission_doc(data, block)))
    return sub


def test_the_fixture_submission_is_valid(pristine, dataset):
    assert checked(pristine, dataset) == []
    assert checked(pristine, None) == []


# --- Parquet mutations, each with the problem codes it must give --------------------------------------

# per column: (a wrong or an acceptable re-encoding of its values, whether the validator must accept it)
_RETYPES = {
    "scene_id": [("large_string", True), ("dictionary", True), ("binary", False), ("int32", False)],
    "query_id": [("int64", False), ("uint64", False), ("float32", False), ("string", False), ("int16", False)],
    **{c: [("float64", False), ("float16", False), ("int32", False), ("string", False), ("bool", False)]
       for c in IRR},
}


def _retype(array: pa.Array, kind: str) -> pa.Array:
    if kind == "large_string":
        return array.cast(pa.large_string())
    if kind == "dictionary":
        return array.dictionary_encode()
    if kind == "binary":
        return array.cast(pa.binary())
    if kind == "string":
        return array.cast(pa.string())
    if kind == "bool":
        return pa.array(np.asarray(array) > 1)
    if pa.types.is_string(array.type):  # scene_id -> int32: the numeric part of the id
        return pa.array([int(s.split("_")[1]) for s in array.to_pylist()], pa.int32())
    if kind == "int16":
        return pa.array(np.asarray(array).astype(np.int16))  # query ids < 1100 fit
    if kind == "float16":
        return pa.array(np.asarray(array).astype(np.float16))
    return array.cast(getattr(pa, kind)(), safe=False)


def _with(cols: dict, name: str, array: pa.Array) -> dict:
    out = dict(cols)
    out[name] = array
    return out


def _set_value(array: pa.Array, row: int, value) -> pa.Array:
    values = array.to_pylist()
    values[row] = value
    return pa.array(values, array.type)


def _take(cols: dict, index: np.ndarray) -> dict:
    return {k: v.take(pa.array(index, pa.int64())) for k, v in cols.items()}


@st.composite
def mutations(draw, n_rows: int):
    """(a mutation of the valid predictions columns, the exact set of problem codes it must give)."""
    row = draw(st.integers(0, n_rows - 1))
    kind = draw(st.sampled_from(["drop", "retype", "null", "non_finite", "negative", "harmless_value",
                                 "extra_column", "duplicate_row", "drop_row", "foreign_query", "foreign_scene",
                                 "reorder", "empty"]))
    if kind == "drop":
        col = draw(st.sampled_from(COLUMNS))
        return (lambda c: {k: v for k, v in c.items() if k != col}), {"missing_column"}
    if kind == "retype":
        col = draw(st.sampled_from(COLUMNS))
        to, ok = draw(st.sampled_from(_RETYPES[col]))
        return (lambda c: _with(c, col, _retype(c[col], to))), set() if ok else {"dtype"}
    if kind == "null":
        col = draw(st.sampled_from(COLUMNS))
        return (lambda c: _with(c, col, _set_value(c[col], row, None))), {"null_values"}
    if kind == "non_finite":
        col, value = draw(st.sampled_from(IRR)), draw(st.sampled_from([np.nan, np.inf, -np.inf]))
        return (lambda c: _with(c, col, _set_value(c[col], row, value))), {"non_finite"}
    if kind == "negative":
        col = draw(st.sampled_from(IRR))
        value = draw(st.floats(-3.4e38, -1e-38, width=32))
        return (lambda c: _with(c, col, _set_value(c[col], row, value))), {"negative"}
    if kind == "harmless_value":  # huge, tiny, zero: all finite and >= 0, so valid
        col = draw(st.sampled_from(IRR))
        value = draw(st.sampled_from([0.0, -0.0, 1e-45, 3.4028235e38, 1e30]))
        return (lambda c: _with(c, col, _set_value(c[col], row, value))), set()
    if kind == "extra_column":
        name = draw(st.sampled_from(["view_id", "notes", "irradiance_a", "x"]))
        values = draw(st.sampled_from([pa.int16(), pa.string(), pa.float64()]))
        return (lambda c: {**c, name: pa.nulls(n_rows).cast(values)}), set()
    if kind == "duplicate_row":
        return (lambda c: _take(c, np.r_[np.arange(n_rows), row])), {"duplicate_rows"}
    if kind == "drop_row":
        return (lambda c: _take(c, np.delete(np.arange(n_rows), row))), {"missing_rows"}
    if kind == "foreign_query":  # a query id no scene of the dataset has (ids are < 1100)
        qid = draw(st.sampled_from([1100, 65535, 2**31, 2**32 - 1]))
        return (lambda c: _with(c, "query_id", _set_value(c["query_id"], row, qid))), {"missing_rows", "extra_rows"}
    if kind == "foreign_scene":
        name = draw(st.sampled_from([TEST[0], "val_9999999", "kitchen", "", "../val_1000000", "val_1000000 "]))
        return (lambda c: _with(c, "scene_id", _set_value(c["scene_id"], row, name))), {"missing_rows", "extra_rows"}
    if kind == "reorder":
        seed = draw(st.integers(0, 2**16))
        return (lambda c: _take(c, np.random.default_rng(seed).permutation(n_rows))), set()
    return (lambda c: _take(c, np.zeros(0, np.int64))), {"missing_rows"}


N_ROWS = QUERIES_PER_SCENE * len(VAL)


@FUZZ
@given(case=mutations(N_ROWS), row_group_size=st.sampled_from([None, 1, 5]))
def test_fuzz_mutated_predictions_give_exactly_their_problems(dataset, tmp_path_factory, case, row_group_size):
    mutate, expected = case
    table = pa.table(mutate(split_columns(dataset)))
    sub = write_table_submission(tmp_path_factory.mktemp("mut"), dataset, table, row_group_size=row_group_size)
    assert codes(checked(sub, dataset)) == expected


@st.composite
def column_defects(draw):
    """1-3 defects, each on its own column (so none can cancel another), and the codes they give."""
    cols = draw(st.lists(st.sampled_from(COLUMNS), min_size=1, max_size=3, unique=True))
    edits, expected = [], set()
    for col in cols:
        kind = draw(st.sampled_from(["drop", "retype", "null"] + (["non_finite", "negative"] if col in IRR else [])))
        row = draw(st.integers(0, N_ROWS - 1))
        if kind == "drop":
            edits.append(lambda c, col=col: {k: v for k, v in c.items() if k != col})
            expected.add("missing_column")
        elif kind == "retype":
            to = draw(st.sampled_from([t for t, ok in _RETYPES[col] if not ok]))
            edits.append(lambda c, col=col, to=to: _with(c, col, _retype(c[col], to)))
            expected.add("dtype")
        elif kind == "null":
            edits.append(lambda c, col=col, row=row: _with(c, col, _set_value(c[col], row, None)))
            expected.add("null_values")
        elif kind == "non_finite":
            edits.append(lambda c, col=col, row=row: _with(c, col, _set_value(c[col], row, np.nan)))
            expected.add("non_finite")
        else:
            edits.append(lambda c, col=col, row=row: _with(c, col, _set_value(c[col], row, -1.0)))
            expected.add("negative")
    return edits, expected


@FUZZ
@given(case=column_defects())
def test_fuzz_several_column_defects_are_all_reported(dataset, tmp_path_factory, case):
    edits, expected = case
    cols = split_columns(dataset)
    for edit in edits:
        cols = edit(cols)
    sub = write_table_submission(tmp_path_factory.mktemp("multi"), dataset, pa.table(cols))
    found = codes(checked(sub, dataset))
    assert expected <= found, (expected, found)
    assert found <= expected | {"missing_rows", "extra_rows"}, (expected, found)


# --- random bytes and empty files ----------------------------------------------------------------------


@FUZZ
@given(blob=st.one_of(st.just(b""), st.binary(max_size=512), st.binary(min_size=4, max_size=512).map(
    lambda b: b"PAR1" + b + b"PAR1")), which=st.sampled_from(["predictions.parquet", "submission.json"]))
def test_fuzz_random_bytes_are_unreadable_or_schema_problems(pristine, dataset, tmp_path_factory, blob, which):
    sub = tmp_path_factory.mktemp("bytes")
    for name in ("predictions.parquet", "submission.json"):
        (sub / name).write_bytes(blob if name == which else (pristine / name).read_bytes())
    found = codes(checked(sub, dataset))
    if which == "predictions.parquet":
        assert "unreadable" in found and "hash" in found
    else:  # random bytes may happen to be JSON (b"1", b"[]"): then the schema refuses the document
        assert found & {"unreadable", "schema"}


@FUZZ
@given(doc=st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False, allow_infinity=False),
                     st.text(max_size=20), st.lists(st.integers(), max_size=3),
                     st.dictionaries(st.text(max_size=5), st.integers(), max_size=3)))
def test_fuzz_submission_json_of_the_wrong_shape_is_a_schema_problem(pristine, dataset, tmp_path_factory, doc):
    sub = tmp_path_factory.mktemp("shape")
    (sub / "submission.json").write_text(json.dumps(doc))
    (sub / "predictions.parquet").write_bytes((pristine / "predictions.parquet").read_bytes())
    assert "schema" in codes(checked(sub, dataset))


# --- JSON values of the wrong type at random paths --------------------------------------------------


def _paths(doc, prefix=()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, prefix + (k,))
    return out


json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2**70, 2**70), st.floats(allow_nan=False, allow_infinity=False),
              st.text(max_size=12)),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6)


def _independent_schema_errors(doc) -> list:
    from jsonschema import Draft202012Validator

    schema = json.loads((ROOT / "leaderboard_schema" / "submission.schema.json").read_text())
    return list(Draft202012Validator(schema).iter_errors(doc))


# paths whose value the validator compares with the dataset or the predictions file, beyond the schema
_CROSS_CHECKED = (("dataset",), ("predictions",), ("timings", "scenes"))


@FUZZ
@given(data=st.data())
def test_fuzz_json_values_replaced_or_deleted_at_random_paths(pristine, dataset, tmp_path_factory, data):
    original = json.loads((pristine / "submission.json").read_text())
    doc = copy.deepcopy(original)
    path = data.draw(st.sampled_from(_paths(original)), label="path")
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    if data.draw(st.booleans(), label="delete"):
        del parent[path[-1]]
    else:
        parent[path[-1]] = data.draw(json_values, label="value")
    sub = tmp_path_factory.mktemp("json")
    (sub / "submission.json").write_text(json.dumps(doc))
    (sub / "predictions.parquet").write_bytes((pristine / "predictions.parquet").read_bytes())
    found = codes(checked(sub, dataset))
    if _independent_schema_errors(doc):
        assert "schema" in found
    elif doc == original or not any(path[:len(p)] == p for p in _CROSS_CHECKED):
        assert found == set()  # a schema-valid change of a field nothing else checks
    else:
        # a schema-valid change of a cross-checked field: valid only if it still matches
        assert "schema" not in found


@FUZZ
@given(name=st.one_of(st.text(min_size=1, max_size=40), st.integers(200, 5000).map(lambda n: "p" * n + ".parquet"),
                      st.sampled_from(["..", ".", "/", "a/b.parquet", "\x00.parquet", "predictions.parquet/"])))
def test_fuzz_any_predictions_file_name_is_a_problem_not_a_crash(pristine, dataset, tmp_path_factory, name):
    doc = json.loads((pristine / "submission.json").read_text())
    doc["predictions"]["file"] = name
    sub = tmp_path_factory.mktemp("name")
    (sub / "submission.json").write_text(json.dumps(doc))
    found = codes(checked(sub, dataset))  # no predictions file under any name: always unreadable
    assert "unreadable" in found


# --- the dataset side -----------------------------------------------------------------------------


@FUZZ
@given(blob=st.one_of(st.binary(max_size=256), json_values.map(lambda v: json.dumps(v).encode()),
                      st.integers(1, 3).map(lambda k: json.dumps({"splits": 1}).encode() * k)))
def test_fuzz_corrupt_dataset_manifest_is_unreadable(pristine, tmp_path_factory, blob):
    data = tmp_path_factory.mktemp("badmanifest")
    (data / "manifest.json").write_bytes(blob)
    found = codes(checked(pristine, data))
    assert found & {"unreadable", "dataset_identity", "split"}


@FUZZ
@given(value=st.one_of(json_values, st.sampled_from([[1, 2], ["../../etc"], [""], [None], "val_1000000", {}])),
       key=st.sampled_from(["splits", "format_version", "preset", "seed", "num_scenes", "files"]))
def test_fuzz_dataset_manifest_fields_of_the_wrong_type(pristine, dataset, tmp_path_factory, value, key):
    data = tmp_path_factory.mktemp("fieldmanifest")
    manifest = json.loads((dataset / "manifest.json").read_text())
    manifest[key] = {"val": value} if key == "splits" else value
    (data / "manifest.json").write_text(json.dumps(manifest))
    (data / "scenes").symlink_to(dataset / "scenes")
    found = codes(checked(pristine, data))
    assert "dataset_identity" in found  # the submission's manifest_sha256 names the original manifest


@FUZZ
@given(corruption=st.sampled_from(["truncate", "flip", "random", "empty", "int64_ids", "negative_ids", "float_ids",
                                   "string_ids", "null_ids", "no_ids"]),
       position=st.floats(0, 1), flip=st.integers(1, 255))
def test_fuzz_corrupt_dataset_queries_file(pristine, dataset, tmp_path_factory, corruption, position, flip):
    data = tmp_path_factory.mktemp("badqueries")
    (data / "manifest.json").write_bytes((dataset / "manifest.json").read_bytes())
    for sid in VAL + TEST:
        (data / "scenes" / sid).mkdir(parents=True)
        (data / "scenes" / sid / QUERIES_NAME).write_bytes((dataset / "scenes" / sid / QUERIES_NAME).read_bytes())
    target = data / "scenes" / VAL[1] / QUERIES_NAME
    raw = target.read_bytes()
    k = int(position * (len(raw) - 1))
    if corruption == "truncate":
        target.write_bytes(raw[:k])
    elif corruption == "flip":
        target.write_bytes(raw[:k] + bytes([raw[k] ^ flip]) + raw[k + 1:])
    elif corruption == "random":
        target.write_bytes(np.random.default_rng(flip).bytes(len(raw)))
    elif corruption == "empty":
        target.write_bytes(b"")
    else:
        table = pq.read_table(target)
        qid = table.column("query_id").to_numpy()
        new = {"int64_ids": pa.array(qid.astype(np.int64)),
               "negative_ids": pa.array(qid.astype(np.int64) - 2**33),
               "float_ids": pa.array(qid.astype(np.float64) + 0.5),
               "string_ids": pa.array(qid.astype(str)),
               "null_ids": pa.array([None] + qid[1:].tolist(), pa.uint32())}.get(corruption)
        table = table.drop_columns(["query_id"])
        if new is not None:
            table = table.append_column("query_id", new)
        pq.write_table(table, target)
    problems = checked(pristine, data)
    found = codes(problems)
    if corruption == "flip" and not found:
        # a flip in a page the query_id column does not use (or in a statistics byte) can leave the ids intact
        assert pq.read_table(target, columns=["query_id"]).column(0).equals(
            pq.read_table(dataset / "scenes" / VAL[1] / QUERIES_NAME, columns=["query_id"]).column(0))
        return
    if corruption == "int64_ids":  # in-range ids of a wider integer type: read as they are
        assert found == set()
        return
    assert found, corruption
    if corruption != "flip":
        assert "unreadable" in found and any(VAL[1] in p.message for p in problems if p.code == "unreadable")


# --- regression tests: each bug the fuzzing found, by name ------------------------------------------------


def test_regression_overlong_predictions_file_name_is_a_problem_not_an_oserror(pristine, dataset, tmp_path):
    doc = json.loads((pristine / "submission.json").read_text())
    doc["predictions"]["file"] = "p" * 300 + ".parquet"  # ENAMETOOLONG from stat()
    (tmp_path / "submission.json").write_text(json.dumps(doc))
    found = codes(checked(tmp_path, dataset))
    assert {"schema", "unreadable"} <= found


def test_regression_duplicated_predictions_column_is_a_problem_not_a_keyerror(dataset, tmp_path):
    cols = split_columns(dataset)
    table = pa.Table.from_arrays([*cols.values(), cols["irradiance_r"]], names=[*cols, "irradiance_r"])
    problems = checked(write_table_submission(tmp_path, dataset, table), dataset)
    assert codes(problems) == {"dtype"} and "'irradiance_r'" in problems[0].message
    assert "2 times" in problems[0].message or "more than once" in problems[0].message


def test_regression_deeply_nested_dataset_manifest_is_unreadable_not_a_recursionerror(pristine, tmp_path):
    (tmp_path / "manifest.json").write_text("[" * 100_000 + "]" * 100_000)
    problems = checked(pristine, tmp_path)
    assert "unreadable" in codes(problems)
    assert any("manifest.json" in p.message for p in problems if p.code == "unreadable")


def test_regression_dataset_query_ids_outside_uint32_are_unreadable_not_wrapped(pristine, dataset, tmp_path):
    """A dataset queries file whose query_id is int64 with negative values used to be wrapped to uint64,
    corrupting the (scene << 32 | query) row keys; it is now one "unreadable" problem naming the file."""
    (tmp_path / "manifest.json").write_bytes((dataset / "manifest.json").read_bytes())
    for sid in VAL + TEST:
        (tmp_path / "scenes" / sid).mkdir(parents=True)
        table = pq.read_table(dataset / "scenes" / sid / QUERIES_NAME)
        if sid == VAL[0]:
            qid = table.column("query_id").to_numpy().astype(np.int64) - 2**40
            table = table.set_column(0, "query_id", pa.array(qid))
        pq.write_table(table, tmp_path / "scenes" / sid / QUERIES_NAME)
    problems = checked(pristine, tmp_path)
    assert codes(problems) == {"unreadable"} and VAL[0] in problems[0].message


# --- the command line: exit 2, one line per problem, no traceback --------------------------------------


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gi_bench.cli", *args], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)


@pytest.mark.parametrize("case", ["random_parquet", "empty_json", "duplicate_column", "long_name"])
def test_cli_validate_on_corrupt_submissions_exits_2_without_traceback(pristine, dataset, tmp_path, case):
    sub = tmp_path / "sub"
    sub.mkdir()
    for name in ("predictions.parquet", "submission.json"):
        (sub / name).write_bytes((pristine / name).read_bytes())
    if case == "random_parquet":
        (sub / "predictions.parquet").write_bytes(np.random.default_rng(3).bytes(2000))
    elif case == "empty_json":
        (sub / "submission.json").write_bytes(b"")
    elif case == "duplicate_column":
        cols = split_columns(dataset)
        table = pa.Table.from_arrays([*cols.values(), cols["query_id"]], names=[*cols, "query_id"])
        write_table_submission(sub, dataset, table)
    else:
        doc = json.loads((sub / "submission.json").read_text())
        doc["predictions"]["file"] = "q" * 400 + ".parquet"
        (sub / "submission.json").write_text(json.dumps(doc))
    proc = _cli("validate", str(sub), "--data", str(dataset))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines and all(line.startswith("gi-bench: error: ") for line in lines), proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert lines[-1].endswith("problem)") or lines[-1].endswith("problems)")
