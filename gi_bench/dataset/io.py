"""Parquet files of point sets: writers with byte-deterministic output, checked readers.

Writers produce the same bytes for the same values (fixed compression, fixed row-group
size, no timestamps: Parquet footers hold none, only the writer library's version string).
Readers validate column names and dtypes against `gi_bench.dataset.schema` and raise a
`UsageError` naming the file, the problem and the fix. Extra columns are allowed (view
rasters add `view_id`, `px`, `py`), missing or mistyped ones are not.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gi_bench.dataset.schema import (
    FORMAT_VERSION,
    GROUND_TRUTH_COLUMNS,
    QUERY_CHANNEL_COLUMNS,
    SCENE_POINT_COLUMNS,
)
from gi_bench.errors import UsageError

COMPRESSION = "zstd"
COMPRESSION_LEVEL = 3
ROW_GROUP_SIZE = 1 << 20
_FILE_METADATA = {b"gi_bench.format_version": FORMAT_VERSION.encode()}


def _float_table(values: np.ndarray, columns: tuple[str, ...], what: str) -> list[pa.Array]:
    values = np.asarray(values)
    if values.ndim != 2 or values.shape[1] != len(columns):
        raise ValueError(f"{what} must be [n, {len(columns)}], got shape {values.shape}")
    if values.dtype != np.float32:
        raise ValueError(f"{what} must be float32, got {values.dtype}")
    return [pa.array(np.ascontiguousarray(values[:, k])) for k in range(len(columns))]


def _write(path: str | os.PathLike, arrays: list[pa.Array], names: list[str]) -> None:
    schema = pa.schema([pa.field(n, a.type, nullable=False) for n, a in zip(names, arrays, strict=True)],
                       metadata=_FILE_METADATA)
    table = pa.Table.from_arrays(arrays, schema=schema)
    pq.write_table(
        table,
        str(path),
        compression=COMPRESSION,
        compression_level=COMPRESSION_LEVEL,
        row_group_size=ROW_GROUP_SIZE,
        use_dictionary=False,
        write_statistics=True,
        data_page_version="1.0",
        version="2.6",
    )


def write_scene_points(path: str | os.PathLike, values: np.ndarray) -> None:
    """Write [n, 12] float32 scene points in `SCENE_POINT_COLUMNS` order."""
    arrays = _float_table(values, SCENE_POINT_COLUMNS, "scene points")
    _write(path, arrays, list(SCENE_POINT_COLUMNS))


def write_queries(path: str | os.PathLike, values: np.ndarray, query_id: np.ndarray | None = None) -> None:
    """Write [m, 9] float32 query points; `query_id` defaults to 0..m-1 (uint32, unique)."""
    arrays = _float_table(values, QUERY_CHANNEL_COLUMNS, "query points")
    m = len(arrays[0])
    if query_id is None:
        query_id = np.arange(m, dtype=np.uint32)
    query_id = np.asarray(query_id)
    if query_id.shape != (m,) or query_id.dtype != np.uint32:
        raise ValueError(f"query_id must be [{m}] uint32, got {query_id.shape} {query_id.dtype}")
    _write(path, [pa.array(query_id), *arrays], ["query_id", *QUERY_CHANNEL_COLUMNS])


def _read_table(path: str | os.PathLike, columns: tuple[str, ...], dtypes: dict[str, pa.DataType],
                what: str) -> pa.Table:
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"{what} file {str(path)!r} does not exist; check the path or regenerate the dataset")
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError) as exc:
        raise UsageError(
            f"{str(path)!r} is not a readable Parquet file ({exc}); regenerate it with gi-bench generate"
        ) from None
    missing = [c for c in columns if c not in schema.names]
    if missing:
        raise UsageError(
            f"{str(path)!r} lacks {what} column(s) {', '.join(missing)} (has {', '.join(schema.names)}); "
            f"write the columns {', '.join(columns)}"
        )
    wrong = [
        f"{c} is {schema.field(c).type} (expected {dtypes[c]})"
        for c in columns
        if schema.field(c).type != dtypes[c]
    ]
    if wrong:
        raise UsageError(f"{str(path)!r} has mistyped {what} column(s): {'; '.join(wrong)}; "
                         "write them with the dtypes of the data contract")
    try:
        return pq.read_table(path, columns=list(columns))
    except (pa.ArrowException, OSError) as exc:
        raise UsageError(f"{str(path)!r} cannot be read ({exc}); regenerate it with gi-bench generate") from None


def _columns_to_array(table: pa.Table, columns: tuple[str, ...], path, what: str) -> np.ndarray:
    out = np.empty((table.num_rows, len(columns)), dtype=np.float32)
    for k, c in enumerate(columns):
        col = table.column(c)
        if col.null_count:
            raise UsageError(f"{str(path)!r} has {col.null_count} null value(s) in {what} column {c}; "
                             "write every value")
        out[:, k] = col.to_numpy()
    return out


def read_scene_points(path: str | os.PathLike) -> np.ndarray:
    """[n, 12] float32 scene points in `SCENE_POINT_COLUMNS` order."""
    dtypes = {c: pa.float32() for c in SCENE_POINT_COLUMNS}
    table = _read_table(path, SCENE_POINT_COLUMNS, dtypes, "scene point")
    return _columns_to_array(table, SCENE_POINT_COLUMNS, path, "scene point")


def read_queries(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """(query_id [m] uint32, values [m, 9] float32 in `QUERY_CHANNEL_COLUMNS` order)."""
    columns = ("query_id", *QUERY_CHANNEL_COLUMNS)
    dtypes = {"query_id": pa.uint32(), **{c: pa.float32() for c in QUERY_CHANNEL_COLUMNS}}
    table = _read_table(path, columns, dtypes, "query")
    qid_col = table.column("query_id")
    if qid_col.null_count:
        raise UsageError(f"{str(path)!r} has null query_id values; give every query an id")
    query_id = qid_col.to_numpy().astype(np.uint32, copy=False)
    if len(np.unique(query_id)) != len(query_id):
        raise UsageError(f"{str(path)!r} has duplicate query_id values; query ids must be unique per scene")
    values = _columns_to_array(table, QUERY_CHANNEL_COLUMNS, path, "query")
    return query_id, values


_GT_FLOATS = GROUND_TRUTH_COLUMNS[1:7]


def write_ground_truth(path: str | os.PathLike, query_id: np.ndarray, irradiance: np.ndarray,
                       stderr: np.ndarray, spp: np.ndarray) -> None:
    """Write `ground_truth.parquet`: query_id (uint32), irradiance_r/g/b and their standard
    errors (float32, W·m⁻²), spp (uint32 samples spent)."""
    query_id = np.asarray(query_id)
    m = len(query_id)
    if query_id.dtype != np.uint32:
        raise ValueError(f"query_id must be uint32, got {query_id.dtype}")
    values = np.concatenate([np.asarray(irradiance, np.float32).reshape(m, 3),
                             np.asarray(stderr, np.float32).reshape(m, 3)], axis=1)
    if not np.isfinite(values).all() or (values < 0).any():
        raise ValueError("ground truth must be finite and non-negative")
    spp = np.asarray(spp)
    if spp.shape != (m,) or spp.dtype != np.uint32:
        raise ValueError(f"spp must be [{m}] uint32, got {spp.shape} {spp.dtype}")
    arrays = _float_table(values, _GT_FLOATS, "ground truth")
    _write(path, [pa.array(query_id), *arrays, pa.array(spp)], list(GROUND_TRUTH_COLUMNS))


def read_ground_truth(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """{"query_id": [m] uint32, "irradiance": [m, 3], "stderr": [m, 3] float32, "spp": [m] uint32}."""
    dtypes = {"query_id": pa.uint32(), "spp": pa.uint32(), **{c: pa.float32() for c in _GT_FLOATS}}
    table = _read_table(path, GROUND_TRUTH_COLUMNS, dtypes, "ground truth")
    values = _columns_to_array(table, _GT_FLOATS, path, "ground truth")
    query_id = table.column("query_id").to_numpy().astype(np.uint32, copy=False)
    if len(np.unique(query_id)) != len(query_id):
        raise UsageError(f"{str(path)!r} has duplicate query_id values; query ids must be unique per scene")
    return {"query_id": query_id, "irradiance": values[:, :3], "stderr": values[:, 3:],
            "spp": table.column("spp").to_numpy().astype(np.uint32, copy=False)}
