"""Submanifold sparse 3D convolution in plain torch (PTv3's conditional positional encoding).

A submanifold convolution computes outputs only at occupied voxels and reads only occupied
voxels, so on a sparse set of voxels it equals a dense `torch.nn.functional.conv3d` (zero padded)
evaluated at those voxels. The neighbour table is built once per point cloud level and shared by
every block at that level (operator ``gi_bench::neighbour_table``, eager code
`kernels.neighbour_table_tensors`):

- voxel keys ``(cloud << 48) | (x << 32) | (y << 16) | z`` (16 bits per axis) are sorted and made
  unique; several points in one voxel share it (their features are averaged into the voxel, and
  each gets its voxel's output);
- for each of the 3x3x3 offsets (`kernels._OFFSETS`), `torch.searchsorted` finds the neighbour voxel's row (or -1).

Weight layout: [27, C_in, C_out], offset index ``(dx+1)·9 + (dy+1)·3 + (dz+1)``, i.e. conv3d's
``weight[:, :, dx+1, dy+1, dz+1].T`` on a grid laid out [C, X, Y, Z].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from gi_bench.baselines.lte import ops


@dataclass
class NeighbourTable:
    """Occupied voxels of one level and their 3x3x3 neighbours."""

    inverse: torch.Tensor  # [N] voxel row of each point
    counts: torch.Tensor  # [V] points per voxel
    neighbours: torch.Tensor  # [V, 27] voxel row of each offset's neighbour, -1 where empty

    @property
    def num_voxels(self) -> int:
        return self.counts.shape[0]


def build_neighbour_table(batch: torch.Tensor, grid: torch.Tensor) -> NeighbourTable:
    """The `NeighbourTable` of points with cloud index `batch` [N] and grid coordinates `grid` [N, 3], from the
    operator ``gi_bench::neighbour_table`` (the voxel count is data-dependent, see `ops`)."""
    inverse, counts, neighbours = ops.neighbour_table(batch, grid)
    return NeighbourTable(inverse=inverse, counts=counts, neighbours=neighbours)


class SubMConv3d(nn.Module):
    """3x3x3 submanifold sparse convolution: [N, C_in] point features -> [N, C_out]."""

    def __init__(self, in_channels: int, out_channels: int, bias: bool = True) -> None:
        super().__init__()
        self.in_channels, self.out_channels = in_channels, out_channels
        self.weight = nn.Parameter(torch.empty(27, in_channels, out_channels))
        self.bias = nn.Parameter(torch.zeros(out_channels)) if bias else None
        # conv3d's default (kaiming uniform with a = sqrt(5)) over fan_in = 27 · C_in
        bound = 1.0 / math.sqrt(27 * in_channels)
        nn.init.uniform_(self.weight, -bound, bound)
        if self.bias is not None:
            nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, feat: torch.Tensor, table: NeighbourTable) -> torch.Tensor:
        voxels = table.num_voxels
        vfeat = torch.zeros(voxels, self.in_channels, dtype=feat.dtype, device=feat.device)
        vfeat = vfeat.index_add(0, table.inverse, feat) / table.counts[:, None].to(feat.dtype)
        # A zero row in front stands for every empty neighbour (-1 + 1 = 0), so one gather serves all offsets; a
        # shift rather than a row at index V keeps V out of the values, so a traced program stays valid at any V.
        padded = torch.cat([vfeat.new_zeros(1, self.in_channels), vfeat])
        rows = table.neighbours + 1
        out = vfeat.new_zeros(voxels, self.out_channels)
        for o in range(27):  # 27 small matmuls keep memory at O(V·C) instead of O(27·V·C)
            out = out + padded[rows[:, o]] @ self.weight[o]
        if self.bias is not None:
            out = out + self.bias
        return out[table.inverse]
