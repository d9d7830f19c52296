"""The standard submission format: write predictions, validate a submission folder, `gi-bench validate`.

A submission is a folder with two files (specified in ``leaderboard_schema/``, which a team
without gi-bench can follow):

```
SUBMISSION_DIR/submission.json       model, training data, hardware, timings, dataset identity,
                                     predictions file name + sha256 + rows (submission.schema.json)
SUBMISSION_DIR/predictions.parquet   scene_id (string), query_id (uint32),
                                     irradiance_r irradiance_g irradiance_b (float32, finite, >= 0):
                                     one row per query of every scene of the split (view rows included)
```

`validate_submission` returns every problem it finds, each a `Problem(code, message)` with a
code from the fixed set `PROBLEM_CODES`; it never raises on bad files. It is vectorised
(pyarrow + numpy, no per-row Python): a 10-million-row submission validates in seconds.

The JSON Schemas ship inside the package (``gi_bench/benchmark/schemas/``, byte-identical
copies of ``leaderboard_schema/``, a test keeps them so), so an installed gi-bench finds them.
"""

from __future__ import annotations

import json
import os
import re
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from gi_bench.dataset.layout import QUERIES_NAME, DatasetLayout
from gi_bench.dataset.manifest import Manifest
from gi_bench.errors import UsageError
from gi_bench.files import TEMP_PREFIX, fsync_dir, new_token, sha256_file
from gi_bench.values import is_int, nested_get

SCHEMA_VERSION = "1.0"
SUBMISSION_KIND = "gi-bench-submission"
RESULTS_KIND = "gi-bench-results"
SUBMISSION_NAME = "submission.json"
RESULTS_NAME = "results.json"
DEFAULT_PREDICTIONS_NAME = "predictions.parquet"
SCHEMA_FILES = {"submission": "submission.schema.json", "results": "results.schema.json"}

SCENE_ID_COLUMN = "scene_id"
QUERY_ID_COLUMN = "query_id"
IRRADIANCE_COLUMNS: tuple[str, ...] = ("irradiance_r", "irradiance_g", "irradiance_b")
PREDICTION_COLUMNS: tuple[str, ...] = (SCENE_ID_COLUMN, QUERY_ID_COLUMN, *IRRADIANCE_COLUMNS)
PREDICTIONS_METADATA = {b"gi_bench.predictions_version": SCHEMA_VERSION.encode()}

# The fixed, documented set of problem codes (leaderboard_schema/README.md lists them too).
PROBLEM_CODES: dict[str, str] = {
    "unreadable": "a file is missing, not UTF-8 JSON, or not a readable Parquet file",
    "schema": "submission.json breaks the JSON Schema (one problem per violation, with its JSON path)",
    "dataset_version": "dataset.format_version differs from the dataset's manifest.json",
    "dataset_identity": "dataset.inputs_sha256 (else manifest_sha256) / preset / seed / num_scenes differ from the "
                        "dataset's",
    "split": "the split is not in the dataset, or rows name scenes of another split",
    "missing_column": "a required predictions column is absent",
    "dtype": "a predictions column has the wrong type",
    "null_values": "a predictions column holds nulls",
    "non_finite": "irradiance values that are NaN or infinite (counted per column)",
    "negative": "irradiance values below zero (counted per column)",
    "duplicate_rows": "a (scene_id, query_id) pair appears more than once",
    "missing_rows": "queries of the split that have no prediction row",
    "extra_rows": "rows for (scene_id, query_id) pairs that are not queries of the split",
    "row_count": "predictions.rows differs from the number of rows of the file",
    "hash": "predictions.sha256 differs from the sha256 of the file",
    "timings": "timings.scenes does not list exactly the scenes of the predictions / split",
}

_SCENE_ID_RE = re.compile(r"^(train|val|test)_\d{7,}$")
_HEX64 = re.compile(r"^[0-9a-f]{64}$")
_EXAMPLES = 3
_MAX_MESSAGE = 300


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a submission: `code` from `PROBLEM_CODES`, `message` says what and how to fix it."""

    code: str
    message: str

    def __post_init__(self) -> None:
        if self.code not in PROBLEM_CODES:
            raise ValueError(f"unknown problem code {self.code!r}; use one of {', '.join(PROBLEM_CODES)}")

    def __str__(self) -> str:
        return f"{self.code}: {self.message}"


# --- schemas -------------------------------------------------------------------------------------


def schema_text(name: str) -> str:
    """The text of the packaged JSON Schema `name` ("submission" or "results")."""
    if name not in SCHEMA_FILES:
        raise UsageError(f"unknown schema {name!r}; choose one of {', '.join(SCHEMA_FILES)}")
    return resources.files("gi_bench.benchmark").joinpath("schemas", SCHEMA_FILES[name]).read_text(encoding="utf-8")


def load_schema(name: str) -> dict:
    """The packaged JSON Schema `name` ("submission" or "results") as a dict."""
    return json.loads(schema_text(name))


def _short(text: str) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= _MAX_MESSAGE else text[: _MAX_MESSAGE - 3] + "..."


def schema_problems(doc: Any, name: str, source: str) -> list[Problem]:
    """Every violation of schema `name` by `doc`, one "schema" Problem each, named by its JSON path."""
    from jsonschema import Draft202012Validator

    validator = Draft202012Validator(load_schema(name))
    try:
        errors = sorted(validator.iter_errors(doc), key=lambda e: (list(map(str, e.absolute_path)), e.message))
    except RecursionError:
        return [Problem("schema", f"{source} is nested too deeply to validate; write the flat document "
                                  "the schema describes")]
    return [Problem("schema", _short(f"{source} at {e.json_path}: {e.message}; see leaderboard_schema/"
                                     f"{SCHEMA_FILES[name]}")) for e in errors]


def _refuse_constant(token: str):
    raise ValueError(f"{token} is not valid JSON")


def read_json_document(path: Path, what: str) -> tuple[Any, Problem | None]:
    """(document, None), or (None, an "unreadable" Problem) when `path` is not a JSON file."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        return None, Problem("unreadable", f"cannot read {what} {str(path)!r} ({reason}); write it next to the "
                                           "predictions as leaderboard_schema/README.md says")
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_refuse_constant), None
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        return None, Problem("unreadable", _short(f"{what} {str(path)!r} is not valid UTF-8 JSON ({exc}); "
                                                  "rewrite it as plain JSON (no NaN/Infinity)"))


def validate_results_document(doc: Any, source: str = RESULTS_NAME) -> list[Problem]:
    """Every schema violation of a results.json document (what `gi-bench score` writes)."""
    return schema_problems(doc, "results", source)


# --- helpers -------------------------------------------------------------------------------------


def _examples(pairs: list[tuple[str, int]], total: int) -> str:
    shown = ", ".join(f"({s}, {q})" for s, q in pairs[:_EXAMPLES])
    return f"e.g. {shown}" + (", ..." if total > len(pairs[:_EXAMPLES]) else "")


def _plural(n: int, word: str) -> str:
    if n == 1:
        return f"1 {word}"
    return f"{n} {word[:-1]}ies" if word.endswith("y") else f"{n} {word}s"


# --- the dataset side ----------------------------------------------------------------------------


def identity_problem(ds: Any, manifest_sha256: str, inputs_sha256: str | None, where: str) -> str | None:
    """Why a submission's ``dataset`` block `ds` names another dataset than the one at `where` (whose
    manifest.json bytes hash to `manifest_sha256` and whose manifest gives `inputs_sha256` for the
    submission's split: `Manifest.split_inputs_sha256`), or None.

    ``dataset.inputs_sha256`` (what a model sees: scenes, scene points, every query row) decides when
    both sides have it: a copy regenerated on another machine has the same inputs but references that
    differ within their error bars, so another manifest.json; it is accepted. Otherwise (submissions
    written before inputs_sha256 existed, or a dataset whose manifest lacks an input's hash)
    ``dataset.manifest_sha256`` must match the manifest's bytes.
    """
    ds = ds if isinstance(ds, dict) else {}
    inputs, digest = ds.get("inputs_sha256"), ds.get("manifest_sha256")
    if isinstance(inputs, str) and inputs_sha256 is not None:
        if inputs == inputs_sha256:
            return None
        return (f"dataset.inputs_sha256 is {inputs[:12]}... but the inputs (scenes, scene points, queries) of "
                f"{where} hash to {inputs_sha256[:12]}...; predict on this dataset (or fix the hash: the "
                "manifest's inputs_sha256)")
    if isinstance(digest, str):
        if digest == manifest_sha256:
            return None
        return (f"dataset.manifest_sha256 is {digest[:12]}... but the manifest.json of {where} has sha256 "
                f"{manifest_sha256[:12]}...; the predictions are for another dataset (or fix the hash, or name "
                "dataset.inputs_sha256 to accept a regenerated copy)")
    if isinstance(inputs, str):
        return (f"dataset.inputs_sha256 cannot be checked: the manifest of {where} lacks hashes of its inputs; "
                "regenerate the dataset, or name dataset.manifest_sha256")
    return None


@dataclass
class _DatasetView:
    """What the validator needs of a dataset folder: its scenes of the split and their query ids."""

    scenes: list[str] | None = None  # None: unknown (no usable dataset or split)
    query_ids: dict[str, np.ndarray] | None = None  # None: some queries file could not be read


def _dataset_checks(sub: Any, data_dir: Path, problems: list[Problem]) -> _DatasetView:
    layout = DatasetLayout(data_dir)
    try:
        manifest = Manifest.load(layout.manifest_path)
    except UsageError as exc:
        problems.append(Problem("unreadable", _short(f"dataset manifest: {exc}")))
        return _DatasetView()
    except (RecursionError, ValueError) as exc:  # nested too deeply, or an integer too long to parse
        problems.append(Problem("unreadable", _short(f"dataset manifest {str(layout.manifest_path)!r} is not a "
                                                     f"gi-bench manifest ({type(exc).__name__}: {exc}); "
                                                     "regenerate the dataset with gi-bench generate")))
        return _DatasetView()
    if not isinstance(manifest.splits, dict):
        problems.append(Problem("unreadable", f"{str(layout.manifest_path)!r} has no splits object; "
                                              "regenerate the dataset with gi-bench generate"))
        return _DatasetView()
    ds = nested_get(sub, "dataset")
    ds = ds if isinstance(ds, dict) else {}
    version = ds.get("format_version")
    if isinstance(version, str) and version != manifest.format_version:
        problems.append(Problem("dataset_version", f"the submission is for dataset format {version!r} but "
                                                   f"{str(data_dir)!r} is format {manifest.format_version!r}; "
                                                   "predict on the dataset version you submit for"))
    split_inputs = manifest.split_inputs_sha256.get(ds["split"]) if isinstance(ds.get("split"), str) else None
    if isinstance(ds.get("manifest_sha256"), str) or isinstance(ds.get("inputs_sha256"), str):
        why = identity_problem(ds, sha256_file(layout.manifest_path), split_inputs, repr(str(data_dir)))
        if why is not None:
            problems.append(Problem("dataset_identity", _short(why)))
    # the split's inputs decide: a dataset of that split alone (generate --split) has fewer scenes in all
    same_inputs = split_inputs is not None and ds.get("inputs_sha256") == split_inputs
    for key, have in (("preset", manifest.preset), ("seed", manifest.seed), ("num_scenes", manifest.num_scenes)):
        if key == "num_scenes" and same_inputs:
            continue
        want = ds.get(key)
        if want is not None and want != have:
            problems.append(Problem("dataset_identity", f"dataset.{key} is {want!r} but the dataset in "
                                                        f"{str(data_dir)!r} has {key} {have!r}; predict on "
                                                        "that dataset or fix submission.json"))
    split = ds.get("split")
    if not isinstance(split, str):
        return _DatasetView()  # the schema problem is reported already
    scenes = manifest.splits.get(split)
    if not isinstance(scenes, list) or not scenes:
        have = ", ".join(sorted(s for s, ids in manifest.splits.items() if ids)) or "none"
        problems.append(Problem("split", f"the dataset in {str(data_dir)!r} has no scenes in split {split!r} "
                                         f"(it has: {have}); submit for a split the dataset has"))
        return _DatasetView()
    scenes = [str(s) for s in scenes]
    query_ids: dict[str, np.ndarray] | None = {}
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    for sid in scenes:
        path = layout.scene_file(sid, QUERIES_NAME)
        try:
            column = pq.read_table(path, columns=[QUERY_ID_COLUMN]).column(QUERY_ID_COLUMN)
            if not pa.types.is_integer(column.type):
                raise TypeError(f"query_id is {column.type}, not uint32")
            if column.null_count:
                raise ValueError(f"{column.null_count} null query_id value(s)")
            # a safe cast: ids outside uint32 (or fractional) must not wrap into the 64-bit row keys
            qid = pc.cast(column, pa.uint32(), safe=True).to_numpy().astype(np.uint64)
        except Exception as exc:  # noqa: BLE001 - any failure to read is one named problem
            problems.append(Problem("unreadable", _short(f"dataset queries file {str(path)!r} cannot be read "
                                                         f"({type(exc).__name__}: {exc}); row checks skipped; "
                                                         "repair the dataset (gi-bench generate resumes)")))
            query_ids = None
            continue
        if query_ids is not None:
            query_ids[sid] = qid
    return _DatasetView(scenes=scenes, query_ids=query_ids)


# --- the predictions side ------------------------------------------------------------------------


def _is_string_type(t) -> bool:
    import pyarrow as pa

    if pa.types.is_dictionary(t):
        t = t.value_type
    string_view = getattr(pa.types, "is_string_view", lambda _t: False)
    return pa.types.is_string(t) or pa.types.is_large_string(t) or string_view(t)


def _scene_codes(column) -> tuple[np.ndarray, list[str]]:
    """(per-row index into the distinct scene ids, the distinct scene ids) of a string column."""
    import pyarrow as pa
    import pyarrow.compute as pc

    if not pa.types.is_dictionary(column.type):
        column = pc.dictionary_encode(column)
    if isinstance(column, pa.ChunkedArray):
        column = column.unify_dictionaries()
        chunks = column.chunks
    else:
        chunks = [column]
    if not chunks:
        return np.zeros(0, np.int64), []
    names = [str(v) for v in chunks[0].dictionary.to_pylist()]
    codes = np.concatenate([c.indices.to_numpy(zero_copy_only=False).astype(np.int64) for c in chunks])
    return codes, names


def _read_predictions(path: Path, problems: list[Problem]):
    """The predictions table (required columns that exist), or None after an "unreadable" problem."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        pf = pq.ParquetFile(path)
        schema = pf.schema_arrow
    except Exception as exc:  # noqa: BLE001 - corrupt files raise many kinds of errors
        problems.append(Problem("unreadable", _short(f"predictions file {str(path)!r} is not a readable Parquet "
                                                     f"file ({type(exc).__name__}: {exc}); write it again "
                                                     "(see leaderboard_schema/predictions.md)")))
        return None, None
    repeated = [c for c in PREDICTION_COLUMNS if schema.names.count(c) > 1]
    for c in repeated:  # an ambiguous column cannot be read by name: not checked further
        problems.append(Problem("dtype", f"predictions column {c!r} appears {schema.names.count(c)} times; "
                                         "write each column once"))
    present = [c for c in PREDICTION_COLUMNS if c in schema.names and c not in repeated]
    missing = [c for c in PREDICTION_COLUMNS if c not in schema.names]
    for c in missing:
        problems.append(Problem("missing_column", f"predictions file lacks column {c!r} (has: "
                                                  f"{', '.join(schema.names) or 'none'}); write the columns "
                                                  f"{', '.join(PREDICTION_COLUMNS)}"))
    expected = {SCENE_ID_COLUMN: "string", QUERY_ID_COLUMN: "uint32", **{c: "float32" for c in IRRADIANCE_COLUMNS}}
    for c in present:
        t = schema.field(c).type
        ok = (_is_string_type(t) if c == SCENE_ID_COLUMN else
              t == pa.uint32() if c == QUERY_ID_COLUMN else t == pa.float32())
        if not ok:
            problems.append(Problem("dtype", f"predictions column {c!r} is {t} (expected {expected[c]}); "
                                             f"write it as {expected[c]}"))
    read_dict = [SCENE_ID_COLUMN] if SCENE_ID_COLUMN in present and _is_string_type(
        schema.field(SCENE_ID_COLUMN).type) and not pa.types.is_dictionary(schema.field(SCENE_ID_COLUMN).type) \
        else None
    try:
        table = pf.read(columns=present, use_threads=True) if read_dict is None else \
            pq.read_table(path, columns=present, read_dictionary=read_dict)
    except Exception as exc:  # noqa: BLE001
        problems.append(Problem("unreadable", _short(f"predictions file {str(path)!r} cannot be read "
                                                     f"({type(exc).__name__}: {exc}); write it again")))
        return None, None
    return table, schema


def _value_checks(table, problems: list[Problem]) -> None:
    import pyarrow as pa
    import pyarrow.compute as pc

    for c in IRRADIANCE_COLUMNS:
        if c not in table.column_names or not pa.types.is_floating(table.schema.field(c).type):
            continue
        col = table.column(c)
        if col.null_count:
            col = pc.fill_null(col, 0.0)
        values = col.to_numpy()
        finite = np.isfinite(values)
        n_bad = int(values.size - np.count_nonzero(finite))
        if n_bad:
            n_nan = int(np.count_nonzero(np.isnan(values)))
            problems.append(Problem("non_finite", f"{c} has {n_bad} non-finite value(s) ({n_nan} NaN, "
                                                  f"{n_bad - n_nan} Inf); every irradiance must be finite"))
        n_neg = int(np.count_nonzero((values < 0) & finite))
        if n_neg:
            low = float(values[finite].min())
            problems.append(Problem("negative", f"{c} has {n_neg} negative value(s) (min {low:g}); irradiance "
                                                "is >= 0 (clamp or use a non-negative output head)"))


def _key_arrays(table, problems: list[Problem]):
    """(scene code per row, query id per row as uint64, distinct scene names), or None when unusable."""
    import pyarrow as pa
    import pyarrow.compute as pc

    names = table.column_names
    if SCENE_ID_COLUMN not in names or QUERY_ID_COLUMN not in names:
        return None
    scol, qcol = table.column(SCENE_ID_COLUMN), table.column(QUERY_ID_COLUMN)
    if not _is_string_type(scol.type) or not pa.types.is_integer(qcol.type):
        return None  # the dtype problem is reported already
    if scol.null_count or qcol.null_count:
        return None  # null_values reported by the caller
    try:
        qid = pc.cast(qcol, pa.uint32(), safe=True).to_numpy().astype(np.uint64)
    except pa.ArrowInvalid:
        problems.append(Problem("dtype", "query_id holds values outside 0..4294967295; query ids are the "
                                         "uint32 query_id values of queries.parquet"))
        return None
    codes, scene_names = _scene_codes(scol)
    return codes, qid, scene_names


def _decode(keys: np.ndarray, names: list[str]) -> list[tuple[str, int]]:
    return [(names[int(k >> np.uint64(32))], int(k & np.uint64(0xFFFFFFFF))) for k in keys[:_EXAMPLES]]


def _not_in(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elements of sorted unique `a` that are not in sorted unique `b`."""
    if b.size == 0 or a.size == 0:
        return a
    idx = np.searchsorted(b, a)
    np.minimum(idx, b.size - 1, out=idx)
    return a[b[idx] != a]


def _row_checks(codes: np.ndarray, qid: np.ndarray, scene_names: list[str], split: str | None,
                dataset: _DatasetView, problems: list[Problem]) -> None:
    """Duplicate, missing and extra (scene_id, query_id) rows, vectorised on 64-bit keys (scene << 32 | query)."""
    expected_scenes = dataset.scenes or []
    position = {s: k for k, s in enumerate(expected_scenes)}
    # every distinct scene name of the file gets a code: its position in the split, else one past it
    all_names = list(expected_scenes)
    index = dict(position)
    for s in scene_names:
        if s not in index:
            index[s] = len(all_names)
            all_names.append(s)
    remap = np.array([index[s] for s in scene_names], dtype=np.uint64)
    keys = (remap[codes] << np.uint64(32)) | qid if codes.size else np.zeros(0, np.uint64)
    keys.sort()
    first = np.ones(keys.size, bool)
    if keys.size > 1:
        np.not_equal(keys[1:], keys[:-1], out=first[1:])
    unique = keys[first]
    n_dup_rows = int(keys.size - unique.size)
    if n_dup_rows:
        dup_keys = np.unique(keys[~first])
        problems.append(Problem("duplicate_rows", f"{_plural(n_dup_rows, 'row')} repeat a (scene_id, query_id) "
                                                  f"pair ({_plural(dup_keys.size, 'pair')} affected), "
                                                  f"{_examples(_decode(dup_keys, all_names), dup_keys.size)}; "
                                                  "write exactly one row per query"))
    if dataset.scenes is None:
        if split is not None:
            other = sorted(s for s in scene_names if not (_SCENE_ID_RE.match(s) and s.startswith(f"{split}_")))
            if other:
                problems.append(Problem("split", _short(f"{_plural(len(other), 'scene id')} in the predictions "
                                                        f"are not scenes of split {split!r}: "
                                                        f"{', '.join(other[:_EXAMPLES])}"
                                                        f"{', ...' if len(other) > _EXAMPLES else ''}; "
                                                        "predict only the split's scenes")))
        return
    if dataset.query_ids is None:
        return  # a dataset queries file was unreadable: reported, nothing to compare with
    parts = [(np.uint64(k) << np.uint64(32)) | np.sort(dataset.query_ids[s]) for k, s in enumerate(expected_scenes)]
    expected = np.concatenate(parts) if parts else np.zeros(0, np.uint64)  # sorted: scenes in code order
    missing = _not_in(expected, unique)
    if missing.size:
        n_scenes = np.unique(missing >> np.uint64(32)).size
        problems.append(Problem("missing_rows", f"{_plural(missing.size, 'query')} of split {split!r} "
                                                f"({_plural(n_scenes, 'scene')}) have no prediction row, "
                                                f"{_examples(_decode(missing, all_names), missing.size)}; "
                                                "predict every row of every queries.parquet of the split"))
    extra = _not_in(unique, expected)
    if extra.size:
        n_scenes = np.unique(extra >> np.uint64(32)).size
        problems.append(Problem("extra_rows", f"{_plural(extra.size, 'row')} ({_plural(n_scenes, 'scene')}) are "
                                              f"not queries of split {split!r}, "
                                              f"{_examples(_decode(extra, all_names), extra.size)}; "
                                              "drop them (rows must match the split's queries.parquet files)"))


def _timing_checks(sub: Any, scenes: list[str] | None, problems: list[Problem]) -> None:
    timed = nested_get(sub, "timings", "scenes")
    if not isinstance(timed, dict) or scenes is None:
        return
    lacking = sorted(set(scenes) - set(timed))
    extra = sorted(set(timed) - set(scenes))
    for words, ids in (("has no timings for", lacking), ("has timings for scenes not predicted:", extra)):
        if ids:
            problems.append(Problem("timings", _short(f"timings.scenes {words} {_plural(len(ids), 'scene')} "
                                                      f"({', '.join(ids[:_EXAMPLES])}{', ...' if len(ids) > 3 else ''})"
                                                      "; record one entry per scene of the split")))


# --- the whole submission ------------------------------------------------------------------------

SKIPPED_WITHOUT_DATA = ("dataset checks skipped (no dataset given): dataset version, dataset hashes, split, "
                        "missing and extra rows; pass --data DIR to run them")


def validate_submission(sub_dir: str | os.PathLike, data_dir: str | os.PathLike | None = None, *,
                        notes: list[str] | None = None) -> list[Problem]:
    """Every problem of the submission folder `sub_dir`; an empty list when it is valid.

    Without `data_dir` the checks that need the dataset (its format version, dataset hashes
    (`identity_problem`), split, missing and extra rows) are skipped and `SKIPPED_WITHOUT_DATA` is appended to
    `notes` (when given). Never raises for bad files: each is a Problem with a code of `PROBLEM_CODES`.
    """
    problems: list[Problem] = []
    sub_dir = Path(sub_dir)
    if not sub_dir.is_dir():
        return [Problem("unreadable", f"submission folder {str(sub_dir)!r} does not exist or is not a folder; "
                                      f"pass the folder that holds {SUBMISSION_NAME} and the predictions")]
    sub, problem = read_json_document(sub_dir / SUBMISSION_NAME, SUBMISSION_NAME)
    if problem:
        problems.append(problem)
    else:
        problems.extend(schema_problems(sub, "submission", SUBMISSION_NAME))

    name = nested_get(sub, "predictions", "file")
    if not (isinstance(name, str) and name and "/" not in name and "\\" not in name and name not in (".", "..")):
        name = DEFAULT_PREDICTIONS_NAME  # the schema problem is reported; still check the default file
    pred_path = sub_dir / name
    split = nested_get(sub, "dataset", "split")
    split = split if split in ("train", "val", "test") else None

    dataset = _DatasetView()
    if data_dir is not None:
        dataset = _dataset_checks(sub, Path(data_dir), problems)
    elif notes is not None:
        notes.append(SKIPPED_WITHOUT_DATA)

    try:
        is_file, why = pred_path.is_file(), "does not exist"
    except OSError as exc:  # e.g. a name longer than the file system allows
        is_file, why = False, f"cannot be opened ({exc.strerror or type(exc).__name__})"
    if not is_file:
        problems.append(Problem("unreadable", _short(f"predictions file {str(pred_path)!r} {why}; write it "
                                                     f"next to {SUBMISSION_NAME} under the name predictions.file "
                                                     "gives")))
        _timing_checks(sub, dataset.scenes, problems)
        return problems

    with ThreadPoolExecutor(max_workers=1) as pool:  # hashing overlaps reading (hashlib releases the GIL)
        digest_future = pool.submit(sha256_file, pred_path)
        table, _schema = _read_predictions(pred_path, problems)
        scenes_for_timings = dataset.scenes
        if table is not None:
            declared_rows = nested_get(sub, "predictions", "rows")
            if is_int(declared_rows) and declared_rows != table.num_rows:
                problems.append(Problem("row_count", f"predictions.rows is {declared_rows} but the file has "
                                                     f"{table.num_rows} rows; write the file's row count"))
            for c in table.column_names:
                nulls = table.column(c).null_count
                if nulls:
                    problems.append(Problem("null_values", f"predictions column {c!r} has {nulls} null value(s); "
                                                           "write a value in every row"))
            _value_checks(table, problems)
            keyed = _key_arrays(table, problems)
            if keyed is not None:
                codes, qid, scene_names = keyed
                _row_checks(codes, qid, scene_names, split, dataset, problems)
                if scenes_for_timings is None:
                    scenes_for_timings = sorted(set(np.asarray(scene_names)[np.unique(codes)].tolist())) \
                        if codes.size else []
        try:
            digest = digest_future.result()
        except OSError as exc:
            digest = None
            problems.append(Problem("unreadable", f"cannot read {str(pred_path)!r} to hash it ({exc})"))
    declared = nested_get(sub, "predictions", "sha256")
    if digest is not None and isinstance(declared, str) and _HEX64.match(declared) and declared != digest:
        problems.append(Problem("hash", f"predictions.sha256 is {declared[:12]}... but {name} has sha256 "
                                        f"{digest[:12]}...; write the sha256 of the file's bytes (sha256sum {name})"))
    _timing_checks(sub, scenes_for_timings, problems)
    return problems


# --- writing -------------------------------------------------------------------------------------


def write_predictions(path: str | os.PathLike, scene_ids, query_ids, irradiance) -> dict:
    """Write a predictions file in the exact standard format, atomically (temporary sibling + rename).

    scene_ids:  [M] scene ids (a sequence of str, a numpy str array or a pyarrow string /
                dictionary array), or one str for all rows
    query_ids:  [M] integers in 0..2**32-1 (the query_id of queries.parquet)
    irradiance: [M, 3] linear RGB irradiance, W·m⁻², finite and >= 0 (stored as float32)

    Returns the ``predictions`` block of submission.json: {"file", "sha256", "rows"}.
    Raises `UsageError` on malformed input; nothing is written then.
    """
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.name.endswith(".parquet"):
        raise UsageError(f"predictions file name {path.name!r} must end in .parquet; choose e.g. predictions.parquet")
    irr = np.asarray(irradiance)
    if irr.ndim != 2 or irr.shape[1] != 3 or not (np.issubdtype(irr.dtype, np.floating)
                                                   or np.issubdtype(irr.dtype, np.integer)):
        raise UsageError(f"irradiance must be a numeric [M, 3] array, got shape {irr.shape} {irr.dtype}; "
                         "pass one RGB row per query")
    m = irr.shape[0]
    with np.errstate(over="ignore"):
        irr32 = irr.astype(np.float32)
    finite = np.isfinite(irr32)
    if not finite.all():
        raise UsageError(f"irradiance has {int(irr32.size - finite.sum())} non-finite value(s) (NaN/Inf, or beyond "
                         "float32 range); fix the model output before writing")
    if (irr32 < 0).any():
        raise UsageError(f"irradiance has {int((irr32 < 0).sum())} negative value(s); irradiance is >= 0 "
                         "(clamp the output)")
    qid = np.asarray(query_ids)
    if qid.shape != (m,) or not np.issubdtype(qid.dtype, np.integer):
        raise UsageError(f"query_ids must be [{m}] integers, got shape {qid.shape} {qid.dtype}; pass the "
                         "query_id column of queries.parquet")
    if m and (int(qid.min()) < 0 or int(qid.max()) > 0xFFFFFFFF):
        raise UsageError("query_ids must lie in 0..4294967295 (uint32); pass the query_id column of queries.parquet")
    if isinstance(scene_ids, str):
        scenes = pa.DictionaryArray.from_arrays(pa.array(np.zeros(m, np.int32)), pa.array([scene_ids]))
    elif isinstance(scene_ids, pa.ChunkedArray):
        scenes = scene_ids.combine_chunks()
    elif isinstance(scene_ids, pa.Array):
        scenes = scene_ids
    else:
        try:
            scenes = pa.array(np.asarray(scene_ids, dtype=str) if not isinstance(scene_ids, np.ndarray)
                              else scene_ids.astype(str), type=pa.string())
        except (pa.ArrowException, ValueError, TypeError) as exc:
            raise UsageError(f"scene_ids must be strings ({exc}); pass the scene folder names") from None
    if len(scenes) != m:
        raise UsageError(f"scene_ids has {len(scenes)} entries but irradiance has {m} rows; pass one per row")
    if not _is_string_type(scenes.type):
        raise UsageError(f"scene_ids must be strings, got {scenes.type}; pass the scene folder names")
    if scenes.null_count:
        raise UsageError(f"scene_ids has {scenes.null_count} null(s); give every row its scene id")
    distinct = (scenes.dictionary if pa.types.is_dictionary(scenes.type) else pc.unique(scenes)).to_pylist()
    bad = sorted(str(s) for s in distinct if not _SCENE_ID_RE.match(str(s)))
    if bad:
        raise UsageError(f"scene id(s) {', '.join(bad[:3])} are not gi-bench scene ids (like 'val_1000000'); "
                         "pass the scene folder names of the dataset")
    scenes = scenes.cast(pa.string())
    arrays = [scenes, pa.array(qid.astype(np.uint32, copy=False)),
              *(pa.array(np.ascontiguousarray(irr32[:, k])) for k in range(3))]
    schema = pa.schema([pa.field(n, a.type, nullable=False) for n, a in zip(PREDICTION_COLUMNS, arrays, strict=True)],
                       metadata=PREDICTIONS_METADATA)
    table = pa.Table.from_arrays(arrays, schema=schema)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f"{TEMP_PREFIX}{path.name}-{new_token()}")
    try:
        pq.write_table(table, str(tmp), compression="zstd", compression_level=3, row_group_size=1 << 20,
                       use_dictionary=[SCENE_ID_COLUMN], write_statistics=True, version="2.6")
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        digest = sha256_file(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_dir(path.parent)
    return {"file": path.name, "sha256": digest, "rows": int(m)}


# --- what `gi-bench validate` prints -------------------------------------------------------------


def print_validation(sub_dir: str | os.PathLike, data_dir: str | os.PathLike | None = None) -> int:
    """`gi-bench validate SUBMISSION_DIR [--data DIR]`: every problem on stderr and 2, else the OK line and 0."""
    notes: list[str] = []
    problems = validate_submission(sub_dir, data_dir, notes=notes)
    for p in problems:
        print(f"gi-bench: error: {p.code}: {p.message}", file=sys.stderr)
    if problems:
        print(f"gi-bench: error: {str(sub_dir)!r} is not a valid submission "
              f"({_plural(len(problems), 'problem')})", file=sys.stderr)
        return 2
    sub, _ = read_json_document(Path(sub_dir) / SUBMISSION_NAME, SUBMISSION_NAME)
    rows = nested_get(sub, "predictions", "rows")
    scenes = nested_get(sub, "timings", "scenes") or {}
    line = (f"gi-bench: OK: {str(sub_dir)!r} is a valid submission: model {nested_get(sub, 'model', 'name')!r} "
            f"{nested_get(sub, 'model', 'version')!r}, split {nested_get(sub, 'dataset', 'split')!r}, {rows} rows, "
            f"{_plural(len(scenes), 'scene')}")
    print(line + (f"; {notes[0]}" if notes else ""))
    return 0
