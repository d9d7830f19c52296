"""Fuzzing the Parquet readers of gi_bench.dataset.io: corrupt bytes and wrong columns give a one-line
`UsageError` naming the file (and the column), never another exception, and never a silent wrong read.

read_scene_points, read_queries, read_query_table and read_ground_truth each get: byte corruption
(truncation, flips, random bytes, empty files), missing / mistyped / null / duplicated / extra columns,
and values at the edges (NaN, huge). The readers check the structure of a file (columns, dtypes, nulls,
unique ids, the view columns' rules); the values of scene points and queries are passed through as they
are (their consumers judge them), while ground truth must be finite and >= 0 as its writer demands.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gi_bench.dataset.io import (
    read_ground_truth,
    read_queries,
    read_query_table,
    read_scene_points,
    write_ground_truth,
    write_queries,
    write_scene_points,
)
from gi_bench.dataset.schema import GROUND_TRUTH_COLUMNS, QUERY_FILE_COLUMNS, SCENE_POINT_COLUMNS
from gi_bench.errors import UsageError

FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
N = 16

READERS = {"scene_points": read_scene_points, "queries": read_queries, "query_table": read_query_table,
           "ground_truth": read_ground_truth}
# the columns each reader requires
REQUIRED = {"scene_points": SCENE_POINT_COLUMNS, "queries": QUERY_FILE_COLUMNS[:10],
            "query_table": QUERY_FILE_COLUMNS, "ground_truth": GROUND_TRUTH_COLUMNS}


def write_valid(kind: str, path: Path) -> Path:
    rng = np.random.default_rng(0)
    if kind == "scene_points":
        write_scene_points(path, rng.random((N, 12), np.float32))
    elif kind in ("queries", "query_table"):
        view = np.full(N, -1, np.int16)
        px = np.full(N, -1, np.int32)
        py = np.full(N, -1, np.int32)
        view[:4], px[:4], py[:4] = 0, np.arange(4), 0  # four view raster rows
        qid = rng.choice(10_000, N, replace=False).astype(np.uint32)
        write_queries(path, rng.random((N, 9), np.float32), qid, view, px, py)
    else:
        write_ground_truth(path, np.arange(N, dtype=np.uint32), rng.random((N, 3)), rng.random((N, 3)) * 0.1,
                           np.full(N, 64, np.uint32))
    return path


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("valid")
    return {kind: write_valid(kind, root / f"{kind}.parquet") for kind in READERS}


def read_or_usage_error(kind: str, path: Path):
    """The reader's result, or None after a UsageError that names the file on one line; anything else fails."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # e.g. "invalid value encountered in cast": a silent misread
        try:
            return READERS[kind](path)
        except UsageError as exc:
            message = str(exc)
            assert str(path) in message and "\n" not in message, message
            return None


def check_shapes(kind: str, result) -> None:
    """A successful read has the documented shapes and dtypes."""
    if kind == "scene_points":
        assert result.dtype == np.float32 and result.ndim == 2 and result.shape[1] == 12
    elif kind == "queries":
        qid, values = result
        assert qid.dtype == np.uint32 and values.dtype == np.float32 and values.shape == (len(qid), 9)
        assert len(np.unique(qid)) == len(qid)
    elif kind == "query_table":
        m = len(result.query_id)
        assert result.values.shape == (m, 9) and result.view_id.dtype == np.int16 and result.px.shape == (m,)
    else:
        assert result["irradiance"].shape == result["stderr"].shape == (len(result["query_id"]), 3)
        assert np.isfinite(result["irradiance"]).all() and (result["irradiance"] >= 0).all()
        assert result["spp"].dtype == np.uint32


# --- byte corruption ----------------------------------------------------------------------------------


@FUZZ
@given(kind=st.sampled_from(sorted(READERS)), corruption=st.sampled_from(["truncate", "flip", "random", "empty",
                                                                          "wrapped"]),
       position=st.floats(0, 1), flip=st.integers(1, 255), blob=st.binary(max_size=300))
def test_fuzz_corrupt_bytes_read_or_raise_a_named_usage_error(valid, tmp_path_factory, kind, corruption, position,
                                                              flip, blob):
    raw = valid[kind].read_bytes()
    k = int(position * (len(raw) - 1))
    data = {"truncate": raw[:k], "flip": raw[:k] + bytes([raw[k] ^ flip]) + raw[k + 1:], "random": blob,
            "empty": b"", "wrapped": b"PAR1" + blob + b"PAR1"}[corruption]
    path = tmp_path_factory.mktemp("bytes") / f"{kind}.parquet"
    path.write_bytes(data)
    result = read_or_usage_error(kind, path)
    if corruption in ("truncate", "empty", "wrapped") or (corruption == "random" and not blob.endswith(b"PAR1")):
        assert result is None  # no footer: never readable
    elif result is not None:
        check_shapes(kind, result)


# --- column mutations -------------------------------------------------------------------------------------


_WRONG_TYPES = [pa.float64(), pa.float16(), pa.int64(), pa.int16(), pa.uint32(), pa.float32(), pa.string(),
                pa.bool_(), pa.large_string(), pa.dictionary(pa.int32(), pa.string())]


def _recast(array: pa.Array, to: pa.DataType) -> pa.Array:
    values = array.to_numpy(zero_copy_only=False)
    if pa.types.is_dictionary(to):
        return pa.array(values.astype(str)).dictionary_encode()
    if pa.types.is_string(to) or pa.types.is_large_string(to):
        return pa.array(values.astype(str), to)
    if pa.types.is_boolean(to):
        return pa.array(values > 0)
    return pa.array(values.astype(to.to_pandas_dtype()), to)


@st.composite
def column_mutations(draw, kind: str):
    """(edit of the valid table, what the reader must do: "ok", or a phrase its UsageError contains)."""
    required = REQUIRED[kind]
    col = draw(st.sampled_from(required))
    what = draw(st.sampled_from(["drop", "retype", "null", "duplicate", "extra", "empty"]))
    row = draw(st.integers(0, N - 1))
    if what == "drop":
        return (lambda t: t.drop_columns([col])), col
    if what == "retype":
        to = draw(st.sampled_from(_WRONG_TYPES))
        return (lambda t: t.set_column(t.schema.get_field_index(col), col, _recast(t.column(col).chunk(0), to))), (
            "ok" if to == t_types(kind)[col] else col)
    if what == "null":
        def null(t):
            values = t.column(col).to_pylist()
            values[row] = None
            return t.set_column(t.schema.get_field_index(col), col, pa.array(values, t.schema.field(col).type))
        return null, "null"
    if what == "duplicate":
        return (lambda t: t.append_column(col, t.column(col))), col
    if what == "extra":
        name = draw(st.sampled_from(["notes", "x_", "query_id2", "view"]))
        return (lambda t: t.append_column(name, pa.array(np.arange(N, dtype=np.int64)))), "ok"
    return (lambda t: t.slice(0, 0)), "ok"


_TYPES: dict[str, dict[str, pa.DataType]] = {}


def t_types(kind: str) -> dict[str, pa.DataType]:
    return _TYPES[kind]


@pytest.fixture(scope="module", autouse=True)
def _types(valid):
    for kind, path in valid.items():
        _TYPES[kind] = {f.name: f.type for f in pq.read_schema(path)}


@FUZZ
@given(data=st.data(), kind=st.sampled_from(sorted(READERS)))
def test_fuzz_wrong_columns_are_named_usage_errors(valid, tmp_path_factory, data, kind):
    edit, expect = data.draw(column_mutations(kind), label="mutation")
    table = edit(pq.read_table(valid[kind]))
    path = tmp_path_factory.mktemp("cols") / f"{kind}.parquet"
    pq.write_table(table, path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        if expect == "ok":
            check_shapes(kind, READERS[kind](path))
            return
        with pytest.raises(UsageError) as info:
            READERS[kind](path)
    message = str(info.value)
    assert str(path) in message and expect in message and "\n" not in message, (expect, message)


@FUZZ
@given(kind=st.sampled_from(["scene_points", "queries"]), row=st.integers(0, N - 1), col=st.integers(0, 8),
       value=st.sampled_from([np.nan, np.inf, -np.inf, 3.4028235e38, -3.4028235e38, 1e-45, 0.0]))
def test_fuzz_edge_values_of_points_and_queries_read_back_exactly(valid, tmp_path_factory, kind, row, col, value):
    """The readers check structure only: any float32 value comes back bit for bit (consumers judge values)."""
    table = pq.read_table(valid[kind])
    name = SCENE_POINT_COLUMNS[col]
    values = table.column(name).to_numpy().copy()
    values[row] = value
    table = table.set_column(table.schema.get_field_index(name), name, pa.array(values))
    path = tmp_path_factory.mktemp("edge") / f"{kind}.parquet"
    pq.write_table(table, path)
    result = READERS[kind](path)
    got = result[:, col] if kind == "scene_points" else result[1][:, col]
    np.testing.assert_array_equal(got, values)


@FUZZ
@given(col=st.sampled_from(GROUND_TRUTH_COLUMNS[1:7]), row=st.integers(0, N - 1),
       value=st.sampled_from([np.nan, np.inf, -np.inf, -1.0, -1e-30]))
def test_fuzz_non_finite_or_negative_ground_truth_is_refused(valid, tmp_path_factory, col, row, value):
    table = pq.read_table(valid["ground_truth"])
    values = table.column(col).to_numpy().copy()
    values[row] = value
    table = table.set_column(table.schema.get_field_index(col), col, pa.array(values))
    path = tmp_path_factory.mktemp("gt") / "ground_truth.parquet"
    pq.write_table(table, path)
    with pytest.raises(UsageError, match=col) as info:
        read_ground_truth(path)
    assert str(path) in str(info.value)


@st.composite
def view_column_edits(draw):
    """Edits of queries.parquet's view columns that break the data contract, and a phrase of the error."""
    row = draw(st.integers(0, N - 1))
    view_row = draw(st.integers(0, 3))  # rows 0..3 are view rows, the rest surface queries
    surface_row = draw(st.integers(4, N - 1))
    what = draw(st.sampled_from(["partial", "bad_view_id", "pixel_on_surface_row", "negative_pixel",
                                 "duplicate_pixel"]))

    def setv(t, name, r, v):
        values = t.column(name).to_numpy().copy()
        values[r] = v
        return t.set_column(t.schema.get_field_index(name), name, pa.array(values))

    if what == "partial":
        drop = draw(st.lists(st.sampled_from(["view_id", "px", "py"]), min_size=1, max_size=2, unique=True))
        return (lambda t: t.drop_columns(drop)), "write all of view_id, px, py or none"
    if what == "bad_view_id":
        value = draw(st.integers(-32768, -2))
        return (lambda t: setv(t, "view_id", row, value)), "view_id must be -1"
    if what == "pixel_on_surface_row":
        name, value = draw(st.sampled_from(["px", "py"])), draw(st.integers(0, 2**31 - 1))
        return (lambda t: setv(t, name, surface_row, value)), "must be -1 on rows with view_id -1"
    if what == "negative_pixel":
        name, value = draw(st.sampled_from(["px", "py"])), draw(st.integers(-2**31, -1))
        return (lambda t: setv(t, name, view_row, value)), ">= 0 on view rows"
    other = (view_row + 1) % 4
    return (lambda t: setv(setv(t, "px", view_row, int(t.column("px")[other].as_py())), "py", view_row,
                           int(t.column("py")[other].as_py()))), "appears more than once"


@FUZZ
@given(case=view_column_edits())
def test_fuzz_broken_view_columns_are_named_usage_errors(valid, tmp_path_factory, case):
    edit, phrase = case
    path = tmp_path_factory.mktemp("views") / "queries.parquet"
    pq.write_table(edit(pq.read_table(valid["query_table"])), path)
    read_queries(path)  # the 9 channels alone are still readable
    with pytest.raises(UsageError, match=phrase) as info:
        read_query_table(path)
    assert str(path) in str(info.value)


def test_format_1_0_queries_without_view_columns_read_as_surface_queries(valid, tmp_path):
    path = tmp_path / "queries.parquet"
    pq.write_table(pq.read_table(valid["query_table"]).drop_columns(["view_id", "px", "py"]), path)
    table = read_query_table(path)
    assert table.surface.all() and (table.px == -1).all()


# --- regression tests: each bug the fuzzing found, by name ---------------------------------------------------


@pytest.mark.parametrize("kind", sorted(READERS))
def test_regression_duplicated_column_is_a_usage_error_not_a_keyerror(valid, tmp_path, kind):
    table = pq.read_table(valid[kind])
    col = REQUIRED[kind][-1]
    path = tmp_path / f"{kind}.parquet"
    pq.write_table(table.append_column(col, table.column(col)), path)
    with pytest.raises(UsageError, match=f"{col}.*appears 2 times") as info:
        READERS[kind](path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("col", ["query_id", "spp"])
def test_regression_null_ground_truth_ids_or_spp_are_a_usage_error_not_garbage(valid, tmp_path, col):
    table = pq.read_table(valid["ground_truth"])
    values = table.column(col).to_pylist()
    values[2] = None
    path = tmp_path / "ground_truth.parquet"
    pq.write_table(table.set_column(table.schema.get_field_index(col), col, pa.array(values, pa.uint32())), path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(UsageError, match=f"null value.*{col}"):
            read_ground_truth(path)


def test_regression_nan_ground_truth_is_a_usage_error_not_read(valid, tmp_path):
    table = pq.read_table(valid["ground_truth"])
    values = table.column("irradiance_g").to_numpy().copy()
    values[5] = np.nan
    path = tmp_path / "ground_truth.parquet"
    pq.write_table(table.set_column(2, "irradiance_g", pa.array(values)), path)
    with pytest.raises(UsageError, match="irradiance_g has 1 non-finite or negative"):
        read_ground_truth(path)


def test_regression_column_name_that_is_not_utf8_is_a_usage_error_not_a_unicodedecodeerror(tmp_path):
    path = tmp_path / "scene_points.parquet"
    pq.write_table(pa.table({"x": [1.0], "zz\u00e9zz": [2.0]}), path, store_schema=False)
    raw = path.read_bytes()
    path.write_bytes(raw.replace("\u00e9".encode(), b"\xc3\x28"))  # same length, invalid UTF-8
    with pytest.raises(UnicodeDecodeError):
        pq.read_schema(path)  # what the reader used to let through
    with pytest.raises(UsageError, match="not a readable Parquet file") as info:
        read_scene_points(path)
    assert str(path) in str(info.value)


def test_regression_multi_line_arrow_errors_become_one_line_usage_errors(valid, tmp_path):
    """Arrow's thrift errors span lines; every flipped footer byte gives a one-line message (or a good read)."""
    raw = valid["queries"].read_bytes()
    path = tmp_path / "queries.parquet"
    multi_line_raw = 0
    for k in range(max(0, len(raw) - 1200), len(raw) - 8, 3):
        path.write_bytes(raw[:k] + bytes([raw[k] ^ 0x80]) + raw[k + 1:])
        try:
            pq.read_table(path)
        except Exception as exc:  # noqa: BLE001 - counting what pyarrow itself raises
            multi_line_raw += "\n" in str(exc)
        result = read_or_usage_error("queries", path)
        if result is not None:
            check_shapes("queries", result)
    assert multi_line_raw > 0  # the sweep does reach the multi-line errors
