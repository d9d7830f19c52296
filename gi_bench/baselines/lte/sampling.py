"""Point sampling and nearest-neighbour search for one point cloud, in plain torch.

The samplers and searches are implemented in `kernels` (which the operators of `ops` run) and importable
from here; `knn` is the model's entry point to the ``gi_bench::knn`` operator.

- `farthest_point_sampling(xyz, n)`: exact FPS, O(n·N) work in n sequential steps. It starts at the
  point farthest from the centroid (not at index 0), so it does not depend on the input order except
  for exact distance ties.
- `voxel_grid_sampling(xyz, n)`: the scalable sampler, O(N log N): bisect a voxel size until about
  `n` voxels are occupied, keep in each voxel the point nearest the voxel's centre, and if more than
  `n` voxels remain take `n` of them evenly spaced along the z-order curve (so the dropped voxels are
  spread over the scene, not clustered). It returns exactly min(n, N) distinct indices, covers space
  almost as evenly as FPS, and is order-independent except for ties.
- `sample_indices(xyz, n, sampler, fps_max_points)`: "fps", "voxel", or "auto" = FPS while N <=
  `fps_max_points`, else voxel-grid sampling (this keeps the model linear in N for large scenes).
- `knn(queries, points, k, chunk)` (the registered operator ``gi_bench::knn``, running `knn_search`):
  exact k nearest neighbours, nearest first; k > N is clamped to N. Small searches run brute force
  (`brute_force_knn`: `torch.cdist` + `topk` in row chunks, memory O(chunk·N) whatever the number of
  queries), larger ones a k-d tree on the CPU (`kdtree_knn`, scipy) and a hash grid elsewhere (`grid_knn`),
  both O((M + N) log N).
"""

from __future__ import annotations

import torch

from gi_bench.baselines.lte import ops
from gi_bench.baselines.lte.kernels import (
    BRUTE_FORCE_PAIRS,
    BRUTE_FORCE_POINTS,
    brute_force_knn,
    centre_count,
    farthest_point_sampling,
    grid_knn,
    kdtree_knn,
    knn_search,
    sample_indices,
    voxel_grid_sampling,
)

__all__ = ["BRUTE_FORCE_PAIRS", "BRUTE_FORCE_POINTS", "brute_force_knn", "centre_count", "farthest_point_sampling",
           "grid_knn", "kdtree_knn", "knn", "knn_search", "sample_indices", "voxel_grid_sampling"]


def knn(queries: torch.Tensor, points: torch.Tensor, k: int, chunk: int = 4096) -> torch.Tensor:
    """`knn_search` through the registered operator ``gi_bench::knn`` (`ops`), so that a traced or exported
    model records one call instead of the search's data-dependent steps. Same arguments and result."""
    return ops.knn(queries, points, int(k), int(chunk))
