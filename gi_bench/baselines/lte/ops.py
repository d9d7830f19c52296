"""The data-dependent index computations of the LTE model as registered torch operators (``torch.ops.gi_bench.*``).

Sampling, neighbour search, voxel keys, serialization codes, patch layouts and pooling cells produce
tensors whose sizes (or validity) depend on the point values, not only on the input shapes. As plain
Python they cannot be captured in a program: torch.export stops at the first ``int(tensor)``
(GuardOnDataDependentSymNode) and tracing freezes every count it sees. Wrapped as operators they are
single nodes of a graph: tracing records the call, torch.export sees a size-unbacked result (the fake
implementations allocate ``torch.library.get_ctx().new_dynamic_size()``), and the eager model calls the
same operators, so there is one implementation (the eager code is in `kernels`, which imports none of the
model modules; they import this one). A saved program that uses them needs this module imported
before it is loaded (`gi_bench.baselines.export.load_model_file` does that; the file's ``gi_bench.json``
lists it under ``requires``).

Operators (no gradients: every output is an integer index tensor):

- ``gi_bench::sample_centres(xyz [N, 3], ratio, sampler, fps_max_points) -> [S] int64``: the centres of a
  grouping stage, S = min(N, max(1, ceil(ratio·N))) (`kernels.sample_indices`).
- ``gi_bench::knn(queries [M, 3], points [N, 3], k, chunk) -> [M, min(k, N)] int64`` (`kernels.knn_search`).
- ``gi_bench::grid_coordinates(coord [N, 3], batch [N], num_clouds, grid_size) -> [N, 3] int64``: voxel
  coordinates from each cloud's minimum corner, with the 2^16-cells check (`kernels.grid_coordinates_impl`).
- ``gi_bench::serialize(grid [N, 3], orders "z,hilbert,..") -> [O, N] int64`` codes (`serialization.encode`).
- ``gi_bench::patch_layout(order [N], batch [N], num_clouds, patch_size) -> (index [P, K], valid [P, K])``
  (`kernels.patch_layout_impl`).
- ``gi_bench::neighbour_table(batch [N], grid [N, 3]) -> (inverse [N], counts [V], neighbours [V, 27])``
  (`kernels.neighbour_table_tensors`).
- ``gi_bench::pool_cells(key [N]) -> (cluster [N], counts [C], head [C])``: the cell of each point, the
  points per cell and the first point of each cell, cells in key order (`kernels.pool_cells_impl`).
"""

from __future__ import annotations

import torch

from gi_bench.baselines.lte.kernels import (
    centre_count,
    grid_coordinates_impl,
    knn_search,
    neighbour_table_tensors,
    patch_layout_impl,
    pool_cells_impl,
    sample_indices,
)
from gi_bench.baselines.lte.serialization import encode

NAMESPACE = "gi_bench"
MODULE = __name__  # what a saved program that calls these operators must import first


def _unbacked() -> object:
    return torch.library.get_ctx().new_dynamic_size()


@torch.library.custom_op(f"{NAMESPACE}::sample_centres", mutates_args=())
def sample_centres(xyz: torch.Tensor, ratio: float, sampler: str, fps_max_points: int) -> torch.Tensor:
    return sample_indices(xyz, centre_count(ratio, xyz.shape[0]), sampler, fps_max_points)


@sample_centres.register_fake
def _(xyz, ratio, sampler, fps_max_points):
    return xyz.new_empty(_unbacked(), dtype=torch.long)


@torch.library.custom_op(f"{NAMESPACE}::knn", mutates_args=())
def knn(queries: torch.Tensor, points: torch.Tensor, k: int, chunk: int) -> torch.Tensor:
    return knn_search(queries, points, k, chunk)


@knn.register_fake
def _(queries, points, k, chunk):
    return queries.new_empty(queries.shape[0], _unbacked(), dtype=torch.long)


@torch.library.custom_op(f"{NAMESPACE}::grid_coordinates", mutates_args=())
def grid_coordinates(coord: torch.Tensor, batch: torch.Tensor, num_clouds: int, grid_size: float) -> torch.Tensor:
    return grid_coordinates_impl(coord, batch, num_clouds, grid_size)


@grid_coordinates.register_fake
def _(coord, batch, num_clouds, grid_size):
    return coord.new_empty(coord.shape[0], 3, dtype=torch.long)


@torch.library.custom_op(f"{NAMESPACE}::serialize", mutates_args=())
def serialize(grid: torch.Tensor, orders: str) -> torch.Tensor:
    return torch.stack([encode(grid, o) for o in orders.split(",")])


@serialize.register_fake
def _(grid, orders):
    return grid.new_empty(len(orders.split(",")), grid.shape[0], dtype=torch.long)


@torch.library.custom_op(f"{NAMESPACE}::patch_layout", mutates_args=())
def patch_layout(order: torch.Tensor, batch: torch.Tensor, num_clouds: int,
                 patch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
    return patch_layout_impl(order, batch, num_clouds, patch_size)


@patch_layout.register_fake
def _(order, batch, num_clouds, patch_size):
    p, k = _unbacked(), _unbacked()
    return order.new_empty(p, k, dtype=torch.long), order.new_empty(p, k, dtype=torch.bool)


@torch.library.custom_op(f"{NAMESPACE}::neighbour_table", mutates_args=())
def neighbour_table(batch: torch.Tensor, grid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return neighbour_table_tensors(batch, grid)


@neighbour_table.register_fake
def _(batch, grid):
    v = _unbacked()
    return (batch.new_empty(batch.shape[0], dtype=torch.long), batch.new_empty(v, dtype=torch.long),
            batch.new_empty(v, 27, dtype=torch.long))


@torch.library.custom_op(f"{NAMESPACE}::pool_cells", mutates_args=())
def pool_cells(key: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return pool_cells_impl(key)


@pool_cells.register_fake
def _(key):
    c = _unbacked()
    return key.new_empty(key.shape[0], dtype=torch.long), key.new_empty(c, dtype=torch.long), key.new_empty(
        c, dtype=torch.long)
