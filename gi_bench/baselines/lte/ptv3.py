"""A Point Transformer V3 style U-Net in plain torch: packed point clouds in, per-point features out.

    PointTransformerV3(config, in_channels)(coord [ΣN, 3], feat [ΣN, C_in], offsets [B]) -> [ΣN, dec_channels[0]]

`offsets` are cumulative cloud ends (Pointcept's convention: cloud b is rows offsets[b-1]:offsets[b]).
Clouds never mix: every sort key, voxel key and pooling cluster carries the cloud index above the
code bits, and attention patches are cut per cloud.

- Serialization: grid = floor((coord − cloud min) / grid_size); each level keeps the codes of all
  `config.orders` (see `serialization`) and the point order of each; block i of a stage attends
  along order i mod len(orders). In training with `shuffle_orders` the order list is permuted at
  every level (torch's global RNG, so a seeded run repeats); in eval it is never permuted.
- Patch attention: each cloud's serialized points are cut into patches of K = min(patch_size,
  largest cloud) consecutive points; the last patch of a cloud is padded with masked slots (PTv3
  pads by repeating points instead; masking keeps a cloud smaller than a patch exactly equal to
  full attention). `scaled_dot_product_attention` runs on [patches, heads, K, head_dim].
- Block (pre-norm): x += CPE(x) (submanifold 3x3x3 conv -> Linear -> LayerNorm);
  x += DropPath(Attn(LN(x))); x += DropPath(MLP(LN(x))).
- Serialized pooling (stride s = 2^l): points whose codes share the prefix code >> 3l (one octree
  cell of the level's grid >> l) become one point: features max-pooled after Linear, positions
  averaged, codes shifted; then LayerNorm + GELU. Unpooling adds the coarse features (after
  Linear + LN + GELU) to the skip features of the finer level (after their own Linear + LN + GELU).
- Data-dependent index steps (voxel grid, serialization codes, patch layouts, neighbour tables, pooling
  cells) are the registered operators of `ops` (eager code in `kernels`), so a one-cloud forward
  (``offsets=None``) can be traced.
- Stem: Linear + LayerNorm + GELU (PTv3 uses a 5x5x5 sparse conv stem; here the grouping stages
  in front have already aggregated each anchor's neighbourhood).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn

from gi_bench.baselines.lte import ops
from gi_bench.baselines.lte.config import LTEConfig
from gi_bench.baselines.lte.serialization import CODE_BITS
from gi_bench.baselines.lte.sparse_conv import NeighbourTable, SubMConv3d, build_neighbour_table


# ---------------------------------------------------------------------------------------------- levels
@dataclass
class PointLevel:
    """One resolution of a packed batch: positions, voxel grid, serialization and cached layouts."""

    coord: torch.Tensor  # [N, 3] float
    grid: torch.Tensor  # [N, 3] int64
    batch: torch.Tensor  # [N] int64 cloud index
    num_clouds: int
    codes: torch.Tensor  # [O, N] int64, row o = code of orders[o] (already shuffled)
    orders: list[str]
    _sorted: list[torch.Tensor] = field(default_factory=list)
    _patches: dict = field(default_factory=dict)
    _table: NeighbourTable | None = None

    def __post_init__(self) -> None:
        key_base = self.batch << CODE_BITS
        self._sorted = [torch.argsort(key_base | c, stable=True) for c in self.codes]

    @property
    def table(self) -> NeighbourTable:
        if self._table is None:
            self._table = build_neighbour_table(self.batch, self.grid)
        return self._table

    def patches(self, order_index: int, patch_size: int) -> tuple[torch.Tensor, torch.Tensor | None]:
        """[P, K] point index of each patch slot (-1 = padding) and the [P, K] validity mask (None if full, except
        while a program is traced or exported: whether a slot is padding depends on the data, and attention with
        an all-true mask is bit-identical to no mask on CPU, so a program always takes the masked path)."""
        key = (order_index % len(self.orders), patch_size)
        if key not in self._patches:
            index, valid = ops.patch_layout(self._sorted[key[0]], self.batch, self.num_clouds, patch_size)
            if not _capturing() and bool(valid.all()):
                valid = None
            self._patches[key] = (index, valid)
        return self._patches[key]


def _capturing() -> bool:
    """True while torch.jit.trace, torch.export or torch.compile records the model (no data-dependent branches)."""
    return torch.jit.is_tracing() or torch.compiler.is_compiling() or torch.compiler.is_exporting()


def make_level(coord, grid, batch, num_clouds, orders, codes=None, shuffle=False) -> PointLevel:
    """A `PointLevel`; `codes` [O, N] in `orders`' order are computed from `grid` when not given."""
    if codes is None:
        codes = ops.serialize(grid, ",".join(orders))
    orders = list(orders)
    if shuffle and len(orders) > 1:
        perm = torch.randperm(len(orders)).tolist()
        orders, codes = [orders[i] for i in perm], codes[perm]
    return PointLevel(coord=coord, grid=grid, batch=batch, num_clouds=num_clouds, codes=codes, orders=orders)


# ---------------------------------------------------------------------------------------------- layers
class DropPath(nn.Module):
    """Stochastic depth per point (as PTv3 applies timm's DropPath to [N, C] features)."""

    def __init__(self, p: float) -> None:
        super().__init__()
        self.p = float(p)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        keep = x.new_empty(x.shape[0], 1).bernoulli_(1.0 - self.p)
        return x * keep / (1.0 - self.p)


class SerializedAttention(nn.Module):
    """Multi-head self-attention inside patches of serialized points."""

    def __init__(self, channels: int, heads: int, patch_size: int) -> None:
        super().__init__()
        self.heads, self.patch_size = heads, patch_size
        self.qkv = nn.Linear(channels, 3 * channels)
        self.proj = nn.Linear(channels, channels)

    def forward(self, feat: torch.Tensor, level: PointLevel, order_index: int) -> torch.Tensor:
        n, c = feat.shape
        index, valid = level.patches(order_index, self.patch_size)
        p, k = index.shape
        qkv = self.qkv(feat)[index.clamp(min=0)]  # [P, K, 3C]
        q, key, v = qkv.view(p, k, 3, self.heads, c // self.heads).permute(2, 0, 3, 1, 4)  # [P, H, K, D]
        mask = None if valid is None else valid[:, None, None, :]  # padding never attended to
        out = F.scaled_dot_product_attention(q, key, v, attn_mask=mask)  # [P, H, K, D]
        out = out.transpose(1, 2).reshape(p * k, c)
        flat = index.view(-1)
        if valid is None:
            result = out.new_empty(n, c).index_copy(0, flat, out)
        else:
            keep = flat >= 0
            result = out.new_empty(n, c).index_copy(0, flat[keep], out[keep])
        return self.proj(result)


class Block(nn.Module):
    """PTv3 block: conditional positional encoding, patch attention, MLP, all residual and pre-norm."""

    def __init__(self, channels: int, heads: int, patch_size: int, mlp_ratio: float, drop_path: float) -> None:
        super().__init__()
        self.cpe_conv = SubMConv3d(channels, channels)
        self.cpe_linear = nn.Linear(channels, channels)
        self.cpe_norm = nn.LayerNorm(channels)
        self.norm1 = nn.LayerNorm(channels)
        self.attn = SerializedAttention(channels, heads, patch_size)
        self.norm2 = nn.LayerNorm(channels)
        hidden = max(1, int(round(channels * mlp_ratio)))
        self.mlp = nn.Sequential(nn.Linear(channels, hidden), nn.GELU(), nn.Linear(hidden, channels))
        self.drop_path = DropPath(drop_path)

    def forward(self, feat: torch.Tensor, level: PointLevel, order_index: int) -> torch.Tensor:
        feat = feat + self.cpe_norm(self.cpe_linear(self.cpe_conv(feat, level.table)))
        feat = feat + self.drop_path(self.attn(self.norm1(feat), level, order_index))
        return feat + self.drop_path(self.mlp(self.norm2(feat)))


class SerializedPooling(nn.Module):
    """Merge the points of each octree cell of stride `stride` (code prefix): [N, C_in] -> [N', C_out]."""

    def __init__(self, in_channels: int, out_channels: int, stride: int) -> None:
        super().__init__()
        self.depth = int(math.log2(stride))
        self.proj = nn.Linear(in_channels, out_channels)
        self.norm = nn.LayerNorm(out_channels)
        self.act = nn.GELU()

    def forward(self, feat: torch.Tensor, level: PointLevel, shuffle: bool):
        shift = 3 * self.depth
        key = (level.batch << CODE_BITS) | (level.codes[0] >> shift)  # every order's prefix: same cells
        cluster, counts, head = ops.pool_cells(key)
        m = counts.shape[0]
        coord = level.coord.new_zeros(m, 3).index_add(0, cluster, level.coord) / counts[:, None].to(level.coord.dtype)
        x = self.proj(feat)
        pooled = x.new_zeros(m, x.shape[1]).scatter_reduce(0, cluster[:, None].expand_as(x), x, "amax",
                                                           include_self=False)
        coarse = make_level(coord, level.grid[head] >> self.depth, level.batch[head], level.num_clouds,
                            level.orders, codes=level.codes[:, head] >> shift, shuffle=shuffle)
        return self.act(self.norm(pooled)), coarse, cluster


class SerializedUnpooling(nn.Module):
    """Coarse features back onto the finer level, added to that level's (projected) skip features."""

    def __init__(self, in_channels: int, skip_channels: int, out_channels: int) -> None:
        super().__init__()
        self.proj = nn.Sequential(nn.Linear(in_channels, out_channels), nn.LayerNorm(out_channels), nn.GELU())
        self.proj_skip = nn.Sequential(nn.Linear(skip_channels, out_channels), nn.LayerNorm(out_channels), nn.GELU())

    def forward(self, coarse: torch.Tensor, skip: torch.Tensor, cluster: torch.Tensor) -> torch.Tensor:
        return self.proj_skip(skip) + self.proj(coarse)[cluster]


class Stage(nn.Module):
    def __init__(self, channels, heads, depth, patch_size, mlp_ratio, drop_paths) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(Block(channels, heads, patch_size, mlp_ratio, drop_paths[i])
                                    for i in range(depth))

    def forward(self, feat: torch.Tensor, level: PointLevel) -> torch.Tensor:
        for i, block in enumerate(self.blocks):
            feat = block(feat, level, i)
        return feat


# ---------------------------------------------------------------------------------------------- U-Net
class PointTransformerV3(nn.Module):
    """The U-Net: stem, encoder stages with pooling between them, decoder stages with unpooling."""

    def __init__(self, config: LTEConfig, in_channels: int) -> None:
        super().__init__()
        c = config
        self.config = c
        self.out_channels = c.dec_channels[0] if c.dec_channels else c.enc_channels[0]
        self.stem = nn.Sequential(nn.Linear(in_channels, c.enc_channels[0]), nn.LayerNorm(c.enc_channels[0]),
                                  nn.GELU())
        stages = len(c.enc_depths)
        enc_dp = torch.linspace(0, c.drop_path, max(1, sum(c.enc_depths))).tolist()
        self.pools = nn.ModuleList()
        self.enc = nn.ModuleList()
        for s in range(stages):
            if s > 0:
                self.pools.append(SerializedPooling(c.enc_channels[s - 1], c.enc_channels[s], c.strides[s - 1]))
            start = sum(c.enc_depths[:s])
            self.enc.append(Stage(c.enc_channels[s], c.enc_heads[s], c.enc_depths[s], c.patch_size, c.mlp_ratio,
                                  enc_dp[start:start + c.enc_depths[s]]))
        dec_dp = torch.linspace(0, c.drop_path, max(1, sum(c.dec_depths))).tolist()
        self.unpools = nn.ModuleList()
        self.dec = nn.ModuleList()
        for s in range(stages - 1):  # index s = decoder stage at encoder resolution s
            coarse = c.enc_channels[-1] if s == stages - 2 else c.dec_channels[s + 1]
            self.unpools.append(SerializedUnpooling(coarse, c.enc_channels[s], c.dec_channels[s]))
            start = sum(c.dec_depths[:s])
            rates = dec_dp[start:start + c.dec_depths[s]][::-1]
            self.dec.append(Stage(c.dec_channels[s], c.dec_heads[s], c.dec_depths[s], c.patch_size, c.mlp_ratio,
                                  rates))

    def grid_coordinates(self, coord: torch.Tensor, batch: torch.Tensor, num_clouds: int) -> torch.Tensor:
        """[N, 3] positions -> [N, 3] int64 voxel coordinates from each cloud's own minimum corner."""
        return ops.grid_coordinates(coord, batch, num_clouds, float(self.config.grid_size))

    def forward(self, coord: torch.Tensor, feat: torch.Tensor, offsets: torch.Tensor | None = None) -> torch.Tensor:
        """`offsets` None: one cloud (no data-dependent checks, the path a single-scene program takes)."""
        if offsets is None:
            num_clouds = 1
            batch = torch.zeros_like(coord[:, 0], dtype=torch.long)
        else:
            offsets = offsets.to(device=coord.device, dtype=torch.long)
            counts = torch.diff(offsets, prepend=offsets.new_zeros(1))
            if (offsets.ndim != 1 or offsets.numel() == 0 or bool((counts <= 0).any())
                    or int(offsets[-1]) != len(coord)):
                raise ValueError(f"offsets must be increasing cumulative cloud ends ending at {len(coord)} with no "
                                 f"empty cloud, got {offsets.tolist()}")
            num_clouds = offsets.numel()
            batch = torch.repeat_interleave(torch.arange(num_clouds, device=coord.device), counts)
        shuffle = self.training and self.config.shuffle_orders
        level = make_level(coord, self.grid_coordinates(coord, batch, num_clouds), batch, num_clouds,
                           self.config.orders, shuffle=shuffle)
        x = self.stem(feat)
        skips = []
        for s, stage in enumerate(self.enc):
            if s > 0:
                skips.append((x, level))
                x, level, cluster = self.pools[s - 1](x, level, shuffle)
                skips[-1] = (*skips[-1], cluster)
            x = stage(x, level)
        for s in reversed(range(len(self.dec))):
            skip, level, cluster = skips[s]
            x = self.dec[s](self.unpools[s](x, skip, cluster), level)
        return x
