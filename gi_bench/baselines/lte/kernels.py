"""The eager, plain-tensor code behind the registered operators of `ops` (``torch.ops.gi_bench.*``).

Nothing here imports `ops` or the model modules, so `ops` imports this module and registers its functions;
the model modules call the operators. Sections: point sampling (FPS, voxel-grid sampling, `sample_indices`)
and exact k-nearest-neighbour search (`knn_search`), see `sampling`; the PTv3 voxel grid, patch layout and
pooling cells (`grid_coordinates_impl`, `patch_layout_impl`, `pool_cells_impl`), see `ptv3`; the sparse
convolution's neighbour table (`neighbour_table_tensors`), see `sparse_conv`. Serialization codes are
`serialization.encode`.
"""

from __future__ import annotations

import math

import torch

from gi_bench.baselines.lte.serialization import DEPTH, encode


# ----------------------------------------------------------------------- sampling and neighbour search
def farthest_point_sampling(xyz: torch.Tensor, n: int) -> torch.Tensor:
    """[N, 3] -> [min(n, N)] int64 indices of exact farthest point sampling."""
    count = xyz.shape[0]
    n = min(int(n), count)
    if n <= 0:
        return torch.zeros(0, dtype=torch.long, device=xyz.device)
    xyz = xyz.float()
    # Start at the point farthest from the centroid: an order-independent choice.
    far = torch.argmax(((xyz - xyz.mean(0)) ** 2).sum(1))
    dist = torch.full((count,), float("inf"), device=xyz.device)
    out = torch.empty(n, dtype=torch.long, device=xyz.device)
    for i in range(n):
        out[i] = far  # tensor indices: no host synchronisation per step on a GPU
        dist = torch.minimum(dist, ((xyz - xyz[far]) ** 2).sum(1))
        far = torch.argmax(dist)
    return out


def _voxel_keys(xyz: torch.Tensor, low: torch.Tensor, size: float) -> torch.Tensor:
    cells = torch.floor((xyz - low) / size).long()
    # 21 bits per axis: sizes below extent / 2^21 are never needed (N < 2^21 in practice).
    cells = cells.clamp(0, (1 << 21) - 1)
    return (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]


def voxel_grid_sampling(xyz: torch.Tensor, n: int, iterations: int = 30) -> torch.Tensor:
    """[N, 3] -> [min(n, N)] int64 indices: one point per voxel of a bisected voxel size (module docstring)."""
    count = xyz.shape[0]
    n = min(int(n), count)
    if n <= 0:
        return torch.zeros(0, dtype=torch.long, device=xyz.device)
    if n == count:
        return torch.arange(count, device=xyz.device)
    xyz = xyz.float()
    low = xyz.min(0).values
    extent = float((xyz.max(0).values - low).max())
    if extent <= 0:  # all points coincide: any n of them are equally good
        return torch.arange(n, device=xyz.device)
    # Smallest occupied-voxel count >= n: bisect on the voxel size (count falls as the size grows).
    small, large = extent / (1 << 20), extent * 1.01
    for _ in range(iterations):
        middle = (small * large) ** 0.5
        if torch.unique(_voxel_keys(xyz, low, middle)).numel() >= n:
            small = middle
        else:
            large = middle
    size = small
    keys = _voxel_keys(xyz, low, size)
    unique, inverse, counts = torch.unique(keys, return_inverse=True, return_counts=True)
    voxels = unique.numel()
    # Distance to the voxel's centre, not to the mean of its points: with two points in a voxel both are
    # equally far from their mean, and breaking that tie by index would make the choice order-dependent.
    centre = (torch.floor((xyz - low) / size) + 0.5) * size + low
    dist = ((xyz - centre) ** 2).sum(1)
    # Per voxel, the point nearest the voxel centre (ties -> lowest index): sort by (voxel, dist, index).
    order = torch.argsort(dist, stable=True)
    order = order[torch.argsort(inverse[order], stable=True)]
    first = torch.zeros(voxels, dtype=torch.long, device=xyz.device)
    first[1:] = torch.cumsum(counts, 0)[:-1]
    chosen = order[first]  # [voxels], in voxel-key order
    if voxels > n:
        cells = torch.floor((xyz[chosen] - low) / (extent / ((1 << 16) - 1))).long().clamp(0, (1 << 16) - 1)
        along = torch.argsort(encode(cells, "z"), stable=True)
        keep = torch.linspace(0, voxels - 1, n, device=xyz.device).round().long()
        chosen = chosen[along[keep]]
    return chosen


def centre_count(ratio: float, n: int) -> int:
    """Centres of a grouping stage of sample ratio `ratio` on `n` points: max(1, ceil(ratio · n))."""
    return max(1, math.ceil(ratio * n))


def sample_indices(xyz: torch.Tensor, n: int, sampler: str = "auto", fps_max_points: int = 32768) -> torch.Tensor:
    """[N, 3] -> [min(n, N)] indices from the configured sampler ("auto", "fps" or "voxel")."""
    if sampler == "fps" or (sampler == "auto" and xyz.shape[0] <= fps_max_points):
        return farthest_point_sampling(xyz, n)
    if sampler in ("voxel", "auto"):
        return voxel_grid_sampling(xyz, n)
    raise ValueError(f"unknown sampler {sampler!r}; choose auto, fps or voxel")


# Searches over at most this many points, or this many query-point pairs, run brute force (faster there).
BRUTE_FORCE_POINTS = 8192
BRUTE_FORCE_PAIRS = 1 << 22
# Larger CPU searches use the k-d tree (`kdtree_knn`); False restores the torch-only searches (perf/ compares them).
KDTREE_ON_CPU = True
# (dx, dy) of the 9 columns of 3 cells around a cell: with keys x|y|z, a column is one run of sorted keys.
_COLUMNS = [(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)]
_CELL_LIMIT = (1 << 21) - 1


def brute_force_knn(queries: torch.Tensor, points: torch.Tensor, k: int, chunk: int = 4096) -> torch.Tensor:
    """[M, 3], [N, 3] -> [M, min(k, N)] int64 exact nearest points, nearest first; O(M·N) work, O(chunk·N) memory."""
    k = min(int(k), points.shape[0])
    out = [torch.topk(torch.cdist(queries[start:start + chunk].float(), points.float()), k, dim=1, largest=False,
                      sorted=True).indices for start in range(0, queries.shape[0], chunk)]
    return torch.cat(out) if out else torch.zeros(0, k, dtype=torch.long, device=queries.device)


def _cell_keys(cells: torch.Tensor) -> torch.Tensor:
    return (cells[..., 0] << 42) | (cells[..., 1] << 21) | cells[..., 2]


def _grid_knn_round(queries, points, k, size, low, pairs_chunk):
    """One hash-grid round: candidates from the 3x3x3 cells around each query. Returns the [M, k] result and
    which rows are exact (k candidates, the k-th no farther than `size`, which the 27 cells fully cover)."""
    device = queries.device
    keys, point_order = torch.sort(_cell_keys(torch.floor((points - low) / size).long().clamp(0, _CELL_LIMIT)))
    sorted_points = points[point_order]  # cell-ordered copy: the candidate gathers read nearby memory
    qc = torch.floor((queries - low) / size).long()  # [M, 3]
    cols = torch.tensor(_COLUMNS, device=device)
    xy = qc[:, None, :2] + cols  # [M, 9, 2]
    z = qc[:, None, 2:].expand(-1, 9, 1)
    inside = ((xy >= 0) & (xy <= _CELL_LIMIT)).all(-1)
    lo = _cell_keys(torch.cat([xy, (z - 1).clamp(min=0)], -1).clamp(0, _CELL_LIMIT))
    hi = _cell_keys(torch.cat([xy, (z + 1).clamp(max=_CELL_LIMIT)], -1).clamp(0, _CELL_LIMIT))
    first = torch.searchsorted(keys, lo)  # [M, 9]
    lens = torch.where(inside, torch.searchsorted(keys, hi, right=True) - first, 0)
    per_query = lens.sum(1)  # [M]
    m = queries.shape[0]
    result = torch.full((m, k), -1, dtype=torch.long, device=device)
    exact = torch.zeros(m, dtype=torch.bool, device=device)
    # Queries in order of candidate count, cut into pieces of about `pairs_chunk` padded candidates.
    by_count = torch.argsort(per_query)
    counts_sorted = per_query[by_count].tolist()
    start = 0
    while start < m:
        width = max(1, counts_sorted[min(m - 1, start + max(1, pairs_chunk // max(1, counts_sorted[start])) - 1)])
        stop = min(m, start + max(1, pairs_chunk // width))
        width = max(1, counts_sorted[stop - 1])
        rows = by_count[start:stop]
        ends = torch.cumsum(lens[rows], 1)  # [n, 9]
        slot = torch.arange(width, device=device).expand(rows.shape[0], width)
        column = torch.searchsorted(ends, slot.contiguous(), right=True)  # [n, width]: column of each slot, 9 = none
        valid = column < 9
        column = column.clamp(max=8)
        pos = first[rows].gather(1, column) + slot - (ends - lens[rows]).gather(1, column)
        pos = torch.where(valid, pos, 0)  # [n, width] rows of sorted_points
        d = ((sorted_points[pos] - queries[rows][:, None, :]) ** 2).sum(-1).masked_fill(~valid, float("inf"))
        kk = min(k, width)
        dist, arg = torch.topk(d, kk, dim=1, largest=False, sorted=True)
        found = point_order[pos.gather(1, arg)]
        if kk == k:
            result[rows] = found
            exact[rows] = dist[:, -1] <= size * size  # also false for inf (too few candidates)
        start = stop
    return result, exact


def grid_knn(queries: torch.Tensor, points: torch.Tensor, k: int, rounds: int = 4,
             pairs_chunk: int = 1 << 20) -> torch.Tensor:
    """Exact k nearest neighbours by a hash grid: [M, 3], [N, 3] -> [M, min(k, N)] int64, nearest first.

    Cells are sized so an occupied cell holds about k/2 points; a query takes the points of the 27 cells
    around it, and its answer is exact when k of them lie within one cell size (nothing outside the 27
    cells is that close). Queries that fail retry with cells twice as large (`rounds` times), then by
    brute force. Work is O((M + N) log N) for points spread over surfaces or volumes."""
    n_points = points.shape[0]
    k = min(int(k), n_points)
    m = queries.shape[0]
    if m == 0:
        return torch.zeros(0, k, dtype=torch.long, device=queries.device)
    points, queries = points.float(), queries.float()
    low = torch.minimum(points.min(0).values, queries.min(0).values)
    extent = float(torch.maximum(points.max(0).values, queries.max(0).values).sub(low).max())
    if extent <= 0:
        return brute_force_knn(queries, points, k)
    # Cell size with about k/2 points per occupied cell: a few multiplicative steps, assuming points on
    # surfaces (count per cell ~ size²); the exactness test makes a poor guess cost time, never correctness.
    size = extent / max(1.0, n_points ** 0.5)
    target = max(1.0, k / 2)
    for _ in range(4):
        per_cell = n_points / torch.unique(_cell_keys(torch.floor((points - low) / size).long().clamp(
            0, _CELL_LIMIT))).numel()
        size = min(extent * 1.01, size * (target / per_cell) ** 0.5)
    size = max(size, extent / (1 << 20))
    result = torch.empty(m, k, dtype=torch.long, device=queries.device)
    todo = torch.arange(m, device=queries.device)
    for _ in range(rounds):
        found, exact = _grid_knn_round(queries[todo], points, k, size, low, pairs_chunk)
        result[todo[exact]] = found[exact]
        todo = todo[~exact]
        if todo.numel() == 0:
            return result
        size *= 2.0
    result[todo] = brute_force_knn(queries[todo], points, k)
    return result


def knn_search(queries: torch.Tensor, points: torch.Tensor, k: int, chunk: int = 4096) -> torch.Tensor:
    """[M, 3] queries, [N, 3] points -> [M, min(k, N)] int64 indices of the exact nearest points, nearest first.

    Small searches (M·N <= `BRUTE_FORCE_PAIRS`) use `brute_force_knn` (chunks of `chunk` rows); larger ones a
    k-d tree on the CPU (`kdtree_knn`), and on other devices `brute_force_knn` up to `BRUTE_FORCE_POINTS` points
    and `grid_knn` above, so the work stays near-linear in M + N and the cost per query is bounded whatever N
    is. Results agree except for the order of points at (nearly: float32 against float64 distances) equal
    distances. k > N is clamped to N."""
    if points.shape[0] == 0:
        raise ValueError("knn needs at least one point to search")
    small = queries.shape[0] * points.shape[0] <= BRUTE_FORCE_PAIRS
    if KDTREE_ON_CPU and queries.device.type == "cpu" and points.device.type == "cpu" and not small:
        return kdtree_knn(queries, points, k)
    if points.shape[0] <= BRUTE_FORCE_POINTS or small:
        return brute_force_knn(queries, points, k, chunk)
    return grid_knn(queries, points, k)


def kdtree_knn(queries: torch.Tensor, points: torch.Tensor, k: int) -> torch.Tensor:
    """[M, 3], [N, 3] CPU tensors -> [M, min(k, N)] int64 exact nearest points, nearest first, by a k-d tree
    (`scipy.spatial.cKDTree`, distances in float64; O((M + N) log N), on `torch.get_num_threads()` threads).
    On a 2-core CPU 5-10x faster than `brute_force_knn` / `grid_knn` at the sizes of a 20,000-point scene
    (perf/RESULTS.md, "Where a training step goes")."""
    from scipy.spatial import cKDTree

    k = min(int(k), points.shape[0])
    if queries.shape[0] == 0:
        return torch.zeros(0, k, dtype=torch.long)
    tree = cKDTree(points.detach().double().numpy())
    _, index = tree.query(queries.detach().double().numpy(), k=k, workers=max(1, torch.get_num_threads()))
    return torch.from_numpy(index.reshape(queries.shape[0], k).astype("int64", copy=False))


# ----------------------------------------------------------------------------------------- PTv3 levels
def patch_layout_impl(order: torch.Tensor, batch: torch.Tensor, num_clouds: int,
                      patch_size: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Eager ``gi_bench::patch_layout``: cut each cloud's points (in `order`) into patches of K slots."""
    device = order.device
    counts = torch.bincount(batch, minlength=num_clouds)
    k = max(1, min(patch_size, int(counts.max())))
    per_cloud = (counts + k - 1) // k
    patch_start = torch.cumsum(per_cloud, 0) - per_cloud
    point_start = torch.cumsum(counts, 0) - counts
    cloud = torch.repeat_interleave(torch.arange(counts.shape[0], device=device), counts)
    position = torch.arange(order.shape[0], device=device)
    slot = patch_start[cloud] * k + (position - point_start[cloud])
    total = int(per_cloud.sum())
    index = torch.full((total * k,), -1, dtype=torch.long, device=device)
    index[slot] = order
    index = index.view(total, k)
    return index, index >= 0  # always a mask (an operator's outputs are tensors); `PointLevel.patches` decides


def pool_cells_impl(key: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Eager ``gi_bench::pool_cells``: (cell of each point [N], points per cell [C], first point of each cell [C]),
    cells in increasing key order."""
    _, cluster, counts = torch.unique(key, sorted=True, return_inverse=True, return_counts=True)
    head = torch.argsort(cluster, stable=True)[torch.cumsum(counts, 0) - counts]
    return cluster, counts, head


def grid_coordinates_impl(coord: torch.Tensor, batch: torch.Tensor, num_clouds: int, grid_size: float) -> torch.Tensor:
    """Eager ``gi_bench::grid_coordinates``: [N, 3] positions -> [N, 3] int64 voxel coordinates from each cloud's
    own minimum corner; ValueError if a cloud spans 2^16 cells or more."""
    low = coord.new_full((num_clouds, 3), float("inf")).scatter_reduce(
        0, batch[:, None].expand(-1, 3), coord, "amin", include_self=True)
    grid = torch.floor((coord - low[batch]) / grid_size).long()
    if grid.numel() and int(grid.max()) >= 1 << DEPTH:
        raise ValueError(f"a point cloud spans more than {1 << DEPTH} cells of grid_size "
                         f"{grid_size}; normalize positions or raise grid_size")
    return grid


# ---------------------------------------------------------------------------------- sparse convolution
_AXIS_BITS = 16
_OFFSETS = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)]


def voxel_keys(batch: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """[N] cloud index, [N, 3] int64 grid coords in [0, 2^16) -> [N] int64 keys sorted like (cloud, x, y, z)."""
    return (batch << (3 * _AXIS_BITS)) | (grid[:, 0] << (2 * _AXIS_BITS)) | (grid[:, 1] << _AXIS_BITS) | grid[:, 2]


def neighbour_table_tensors(batch: torch.Tensor, grid: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(inverse [N], counts [V], neighbours [V, 27]) of `sparse_conv.NeighbourTable`, computed eagerly.

    Unique sorted `voxel_keys` are the voxels; for each offset of `_OFFSETS` (the order of the convolution's
    weight rows) `torch.searchsorted` finds the neighbour voxel's row, or -1."""
    keys = voxel_keys(batch, grid)
    unique, inverse, counts = torch.unique(keys, sorted=True, return_inverse=True, return_counts=True)
    # One representative point per voxel gives the voxel's cloud and coordinates.
    rep = torch.zeros(unique.shape[0], dtype=torch.long, device=keys.device)
    rep.scatter_(0, inverse, torch.arange(keys.shape[0], device=keys.device))
    vb, vg = batch[rep], grid[rep]
    limit = (1 << _AXIS_BITS) - 1
    columns = []
    for dx, dy, dz in _OFFSETS:
        g = vg + torch.tensor([dx, dy, dz], device=vg.device)
        inside = ((g >= 0) & (g <= limit)).all(1)
        k = voxel_keys(vb, g.clamp(0, limit))
        pos = torch.searchsorted(unique, k).clamp(max=unique.shape[0] - 1)
        found = inside & (unique[pos] == k)
        columns.append(torch.where(found, pos, torch.full_like(pos, -1)))
    return inverse, counts, torch.stack(columns, 1)
