"""Grouping stages: scene points -> fewer "anchor" points with features of their neighbourhoods.

    GroupingStage(in_channels, out_channels, ratio, k)(xyz [N, 3], feat [N, C]) -> (xyz [S, 3], feat [S, C_out])

S = ceil(ratio · N) centres are picked by the configured sampler (exact FPS, or voxel-grid sampling
above `fps_max_points`, see `sampling`); each centre gathers its k nearest points (k is clamped to
N when N < k), runs a shared MLP on [relative position, point features] and max-pools over the
neighbours (PointNet++ set abstraction). The centre itself is its own nearest neighbour, so its
features always take part.
"""

from __future__ import annotations

import torch
from torch import nn

from gi_bench.baselines.lte import ops
from gi_bench.baselines.lte.sampling import centre_count, knn


class GroupingStage(nn.Module):
    """One set-abstraction stage: sample centres, gather k neighbours, MLP, max-pool."""

    def __init__(self, in_channels: int, out_channels: int, ratio: float, k: int, sampler: str = "auto",
                 fps_max_points: int = 32768, knn_chunk: int = 4096) -> None:
        super().__init__()
        self.ratio, self.k = float(ratio), int(k)
        self.sampler, self.fps_max_points, self.knn_chunk = sampler, fps_max_points, knn_chunk
        self.mlp = nn.Sequential(
            nn.Linear(in_channels + 3, out_channels), nn.LayerNorm(out_channels), nn.GELU(),
            nn.Linear(out_channels, out_channels), nn.LayerNorm(out_channels), nn.GELU(),
        )

    def num_centres(self, n: int) -> int:
        return centre_count(self.ratio, n)

    def forward(self, xyz: torch.Tensor, feat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():  # sampling and neighbour search are index computations: no gradient
            # one operator call (gi_bench::sample_centres): the centre count and the sampler's loop are data-dependent
            centres_index = ops.sample_centres(xyz, self.ratio, self.sampler, self.fps_max_points)
            centres = xyz[centres_index]
            neighbours = knn(centres, xyz, self.k, self.knn_chunk)  # [S, k']
        rel = xyz[neighbours] - centres[:, None, :]  # [S, k', 3]
        h = self.mlp(torch.cat([rel, feat[neighbours]], dim=-1))  # [S, k', C_out]
        return centres, h.max(dim=1).values
