"""Parquet point-set files: deterministic bytes, round trips, and checked readers."""

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from gi_bench.dataset.io import read_queries, read_scene_points, write_queries, write_scene_points
from gi_bench.dataset.schema import NOT_A_VIEW, QUERY_COLUMNS, QUERY_FILE_COLUMNS, SCENE_POINT_COLUMNS
from gi_bench.errors import UsageError


def _values(n, c, seed=0):
    return np.random.default_rng(seed).standard_normal((n, c)).astype(np.float32)


def test_scene_points_round_trip_and_columns(tmp_path):
    v = _values(500, 12)
    write_scene_points(tmp_path / "p.parquet", v)
    schema = pq.read_schema(tmp_path / "p.parquet")
    assert tuple(schema.names) == SCENE_POINT_COLUMNS
    assert all(t == pa.float32() for t in schema.types)
    out = read_scene_points(tmp_path / "p.parquet")
    assert out.dtype == np.float32 and out.shape == (500, 12)
    np.testing.assert_array_equal(out, v)


def test_queries_round_trip_with_ids(tmp_path):
    v = _values(300, 9)
    write_queries(tmp_path / "q.parquet", v)
    schema = pq.read_schema(tmp_path / "q.parquet")
    assert tuple(schema.names) == QUERY_FILE_COLUMNS  # view columns always present since format 1.1
    assert schema.field("query_id").type == pa.uint32()
    assert schema.field("view_id").type == pa.int16() and schema.field("px").type == pa.int32()
    assert (pq.read_table(tmp_path / "q.parquet").column("view_id").to_numpy() == NOT_A_VIEW).all()
    qid, out = read_queries(tmp_path / "q.parquet")
    np.testing.assert_array_equal(qid, np.arange(300, dtype=np.uint32))
    np.testing.assert_array_equal(out, v)


def test_bytes_are_deterministic(tmp_path):
    v = _values(2000, 9, seed=3)
    write_queries(tmp_path / "a.parquet", v)
    write_queries(tmp_path / "b.parquet", v.copy())
    assert (tmp_path / "a.parquet").read_bytes() == (tmp_path / "b.parquet").read_bytes()
    # and the bytes depend on the values
    v[0, 0] += 1
    write_queries(tmp_path / "c.parquet", v)
    assert (tmp_path / "a.parquet").read_bytes() != (tmp_path / "c.parquet").read_bytes()


def test_writer_refuses_wrong_shape_or_dtype(tmp_path):
    with pytest.raises(ValueError):
        write_scene_points(tmp_path / "p.parquet", _values(10, 9))
    with pytest.raises(ValueError):
        write_queries(tmp_path / "q.parquet", _values(10, 9).astype(np.float64))


def _write_table(path, columns: dict):
    pq.write_table(pa.table(columns), path)


def test_reader_reports_missing_column(tmp_path):
    v = _values(5, 12)
    cols = {c: v[:, k] for k, c in enumerate(SCENE_POINT_COLUMNS) if c != "emission_g"}
    _write_table(tmp_path / "p.parquet", cols)
    with pytest.raises(UsageError, match="emission_g"):
        read_scene_points(tmp_path / "p.parquet")


def test_reader_reports_wrong_dtype(tmp_path):
    v = _values(5, 12).astype(np.float64)
    _write_table(tmp_path / "p.parquet", {c: v[:, k] for k, c in enumerate(SCENE_POINT_COLUMNS)})
    with pytest.raises(UsageError, match="double"):
        read_scene_points(tmp_path / "p.parquet")


def test_reader_reports_wrong_query_id_dtype_and_duplicates(tmp_path):
    v = _values(4, 9)
    cols = {"query_id": np.arange(4, dtype=np.int64), **{c: v[:, k] for k, c in enumerate(QUERY_COLUMNS[1:])}}
    _write_table(tmp_path / "q.parquet", cols)
    with pytest.raises(UsageError, match="query_id"):
        read_queries(tmp_path / "q.parquet")
    write_queries(tmp_path / "d.parquet", v, query_id=np.array([0, 1, 1, 2], dtype=np.uint32))
    with pytest.raises(UsageError, match="duplicate"):
        read_queries(tmp_path / "d.parquet")


def test_reader_allows_extra_columns(tmp_path):
    v = _values(4, 9)
    cols = {"query_id": np.arange(4, dtype=np.uint32), **{c: v[:, k] for k, c in enumerate(QUERY_COLUMNS[1:])},
            "view_id": np.zeros(4, np.uint32)}
    _write_table(tmp_path / "q.parquet", cols)
    qid, out = read_queries(tmp_path / "q.parquet")
    np.testing.assert_array_equal(out, v)


def test_reader_reports_missing_and_garbage_files(tmp_path):
    with pytest.raises(UsageError, match="does not exist"):
        read_queries(tmp_path / "nope.parquet")
    (tmp_path / "junk.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(UsageError, match="not a readable Parquet"):
        read_scene_points(tmp_path / "junk.parquet")
