"""Parquet files of point sets: writers with byte-deterministic output, checked readers.

Writers produce the same bytes for the same values (fixed compression, fixed row-group
size, no timestamps: Parquet footers hold none, only the writer library's version string).
Readers validate column names and dtypes against `gi_bench.dataset.schema` and raise a
`UsageError` naming the file, the problem and the fix. Extra columns are allowed, missing or
mistyped ones are not.

Query files (format 1.1) end with ``view_id`` (int16) and ``px`` ``py`` (int32): -1 for the
sampled surface queries, else the view index and pixel (column from the left, row from the
top) of a view raster query. `read_queries` returns the ids and the 9 channels of every row
(view rows included); `read_query_table` also returns the view columns, filled with -1 for
a format-1.0 file that has none.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gi_bench.dataset.schema import (
    FORMAT_VERSION,
    GROUND_TRUTH_COLUMNS,
    NOT_A_VIEW,
    QUERY_CHANNEL_COLUMNS,
    SCENE_POINT_COLUMNS,
    VIEW_QUERY_EXTRA_COLUMNS,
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


_VIEW_DTYPES = {"view_id": np.int16, "px": np.int32, "py": np.int32}


def write_queries(path: str | os.PathLike, values: np.ndarray, query_id: np.ndarray | None = None,
                  view_id: np.ndarray | None = None, px: np.ndarray | None = None,
                  py: np.ndarray | None = None) -> None:
    """Write [m, 9] float32 query points; `query_id` defaults to 0..m-1 (uint32, unique).

    view_id (int16), px, py (int32): [m] each, -1 on sampled surface queries; all three
    default to -1 (no view rows). A row is a view row exactly when its view_id is >= 0, and
    then px, py must be >= 0 too.
    """
    arrays = _float_table(values, QUERY_CHANNEL_COLUMNS, "query points")
    m = len(arrays[0])
    if query_id is None:
        query_id = np.arange(m, dtype=np.uint32)
    query_id = np.asarray(query_id)
    if query_id.shape != (m,) or query_id.dtype != np.uint32:
        raise ValueError(f"query_id must be [{m}] uint32, got {query_id.shape} {query_id.dtype}")
    view_cols = []
    for name, col in zip(VIEW_QUERY_EXTRA_COLUMNS, (view_id, px, py), strict=True):
        dtype = _VIEW_DTYPES[name]
        col = np.full(m, NOT_A_VIEW, dtype) if col is None else np.asarray(col)
        if col.shape != (m,) or col.dtype != dtype:
            raise ValueError(f"{name} must be [{m}] {np.dtype(dtype)}, got {col.shape} {col.dtype}")
        view_cols.append(col)
    problem = _view_columns_problem(*view_cols)
    if problem:
        raise ValueError(problem)
    _write(path, [pa.array(query_id), *arrays, *(pa.array(c) for c in view_cols)],
           ["query_id", *QUERY_CHANNEL_COLUMNS, *VIEW_QUERY_EXTRA_COLUMNS])


def _view_columns_problem(view_id: np.ndarray, px: np.ndarray, py: np.ndarray) -> str | None:
    view = view_id >= 0
    if (view_id[~view] != NOT_A_VIEW).any():
        return "view_id must be -1 (a sampled surface query) or a view index >= 0"
    if (px[~view] != NOT_A_VIEW).any() or (py[~view] != NOT_A_VIEW).any():
        return "px and py must be -1 on rows with view_id -1"
    if (px[view] < 0).any() or (py[view] < 0).any():
        return "px and py must be >= 0 on view rows"
    if view.any():
        key = (view_id[view].astype(np.int64) << 40) | (py[view].astype(np.int64) << 20) | px[view].astype(np.int64)
        if len(np.unique(key)) != len(key):
            return "a pixel (view_id, px, py) appears more than once"
    return None


def _read_table(path: str | os.PathLike, columns: tuple[str, ...], dtypes: dict[str, pa.DataType],
                what: str) -> pa.Table:
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"{what} file {str(path)!r} does not exist; check the path or regenerate the dataset")
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowException, OSError, ValueError) as exc:  # ValueError: e.g. a column name that is not UTF-8
        raise UsageError(
            f"{str(path)!r} is not a readable Parquet file ({_one_line(exc)}); regenerate it with gi-bench generate"
        ) from None
    repeated = [f"{c} appears {schema.names.count(c)} times" for c in columns if schema.names.count(c) > 1]
    if repeated:
        raise UsageError(f"{str(path)!r} has {what} column(s) written more than once ({'; '.join(repeated)}); "
                         "write each column once")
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
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise UsageError(f"{str(path)!r} cannot be read ({_one_line(exc)}); regenerate it with gi-bench generate"
                         ) from None


def _one_line(exc: Exception) -> str:
    """An exception's message on one line (Arrow's messages can span several), at most 300 characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 300 else text[:297] + "..."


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
    """(query_id [m] uint32, values [m, 9] float32 in `QUERY_CHANNEL_COLUMNS` order) of every
    row, view raster rows included (`read_query_table` tells them apart)."""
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


@dataclass
class QueryTable:
    """Every column of a queries.parquet. M rows; view rows have view_id >= 0."""

    query_id: np.ndarray  # [M] uint32
    values: np.ndarray  # [M, 9] float32, QUERY_CHANNEL_COLUMNS
    view_id: np.ndarray  # [M] int16, -1: a sampled surface query
    px: np.ndarray  # [M] int32 pixel column from the left (-1 off views)
    py: np.ndarray  # [M] int32 pixel row from the top (-1 off views)

    @property
    def surface(self) -> np.ndarray:
        """[M] bool: the sampled surface queries (not view raster rows)."""
        return self.view_id < 0


def read_query_table(path: str | os.PathLike) -> QueryTable:
    """All columns of a queries file, checked; a format-1.0 file (no view columns) reads as
    all surface queries (view_id, px, py = -1)."""
    query_id, values = read_queries(path)
    m = len(query_id)
    schema = pq.read_schema(path)
    present = [c for c in VIEW_QUERY_EXTRA_COLUMNS if c in schema.names]
    if not present:
        full = np.full(m, NOT_A_VIEW, np.int32)
        return QueryTable(query_id, values, full.astype(np.int16), full.copy(), full.copy())
    if len(present) != len(VIEW_QUERY_EXTRA_COLUMNS):
        missing = [c for c in VIEW_QUERY_EXTRA_COLUMNS if c not in present]
        raise UsageError(f"{str(path)!r} has view column(s) {', '.join(present)} but lacks {', '.join(missing)}; "
                         "write all of view_id, px, py or none")
    dtypes = {"view_id": pa.int16(), "px": pa.int32(), "py": pa.int32()}
    table = _read_table(path, VIEW_QUERY_EXTRA_COLUMNS, dtypes, "view")
    cols = []
    for c in VIEW_QUERY_EXTRA_COLUMNS:
        col = table.column(c)
        if col.null_count:
            raise UsageError(f"{str(path)!r} has null {c} values; write -1 on sampled surface queries")
        cols.append(col.to_numpy().astype(_VIEW_DTYPES[c], copy=False))
    problem = _view_columns_problem(*cols)
    if problem:
        raise UsageError(f"{str(path)!r}: {problem}; rewrite the view columns as the data contract says")
    return QueryTable(query_id, values, *cols)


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
    for c in ("query_id", "spp"):
        if table.column(c).null_count:
            raise UsageError(f"{str(path)!r} has {table.column(c).null_count} null value(s) in ground truth "
                             f"column {c}; write every value")
    values = _columns_to_array(table, _GT_FLOATS, path, "ground truth")
    bad = ~(np.isfinite(values) & (values >= 0))
    if bad.any():  # what write_ground_truth refuses to write is refused on reading too
        k = int(np.nonzero(bad.any(axis=0))[0][0])
        raise UsageError(f"{str(path)!r}: {_GT_FLOATS[k]} has {int(bad[:, k].sum())} non-finite or negative "
                         "value(s); ground truth is finite and >= 0 (render the scene's references again)")
    query_id = table.column("query_id").to_numpy().astype(np.uint32, copy=False)
    if len(np.unique(query_id)) != len(query_id):
        raise UsageError(f"{str(path)!r} has duplicate query_id values; query ids must be unique per scene")
    return {"query_id": query_id, "irradiance": values[:, :3], "stderr": values[:, 3:],
            "spp": table.column("spp").to_numpy().astype(np.uint32, copy=False)}
