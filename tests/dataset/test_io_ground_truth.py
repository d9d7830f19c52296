"""ground_truth.parquet: the data contract's columns and dtypes, deterministic bytes, checked reads."""

import hashlib

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from gi_bench.dataset.io import read_ground_truth, write_ground_truth
from gi_bench.dataset.schema import GROUND_TRUTH_COLUMNS
from gi_bench.errors import UsageError


def _data(m=100, seed=0):
    rng = np.random.default_rng(seed)
    return (np.arange(m, dtype=np.uint32) * 3, rng.uniform(0, 10, (m, 3)).astype(np.float32),
            rng.uniform(0, 0.2, (m, 3)).astype(np.float32), rng.integers(32, 4096, m).astype(np.uint32))


def test_round_trip_and_schema(tmp_path):
    qid, irr, err, spp = _data()
    path = tmp_path / "ground_truth.parquet"
    write_ground_truth(path, qid, irr, err, spp)
    schema = pq.read_schema(path)
    assert schema.names == list(GROUND_TRUTH_COLUMNS)
    assert schema.field("query_id").type == pa.uint32() and schema.field("spp").type == pa.uint32()
    assert all(schema.field(c).type == pa.float32() for c in GROUND_TRUTH_COLUMNS[1:7])
    back = read_ground_truth(path)
    np.testing.assert_array_equal(back["query_id"], qid)
    np.testing.assert_array_equal(back["irradiance"], irr)
    np.testing.assert_array_equal(back["stderr"], err)
    np.testing.assert_array_equal(back["spp"], spp)
    again = tmp_path / "again.parquet"
    write_ground_truth(again, qid, irr, err, spp)
    assert hashlib.sha256(path.read_bytes()).digest() == hashlib.sha256(again.read_bytes()).digest()


def test_writer_refuses_bad_values(tmp_path):
    qid, irr, err, spp = _data()
    irr[3, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        write_ground_truth(tmp_path / "a.parquet", qid, irr, err, spp)
    qid, irr, err, spp = _data()
    with pytest.raises(ValueError, match="uint32"):
        write_ground_truth(tmp_path / "b.parquet", qid.astype(np.int64), irr, err, spp)


def test_reader_names_the_problem(tmp_path):
    qid, irr, err, spp = _data()
    path = tmp_path / "gt.parquet"
    pq.write_table(pa.table({"query_id": qid, "irradiance_r": irr[:, 0]}), path)
    with pytest.raises(UsageError, match="lacks ground truth column"):
        read_ground_truth(path)
    dup = tmp_path / "dup.parquet"
    write_ground_truth(dup, np.zeros(len(qid), np.uint32), irr, err, spp)
    with pytest.raises(UsageError, match="duplicate query_id"):
        read_ground_truth(dup)
