"""Space-filling-curve codes of voxel-grid coordinates: z-order (Morton) and Hilbert, each also transposed.

`encode(grid, order)` maps int64 grid coordinates [N, 3] (each in [0, 2^16)) to int64 codes [N] of
3·16 = 48 bits; sorting points by code is PTv3's "serialization". The orders:

- ``z``: Morton code, bits interleaved x (most significant), y, z at every level.
- ``hilbert``: the 3D Hilbert index by Skilling's transpose algorithm ("Programming the Hilbert
  curve", AIP Conf. Proc. 707, 2004): consecutive codes are face-adjacent cells.
- ``z-trans`` / ``hilbert-trans``: the same curves with x and y swapped (yxz), so the curves run
  along another axis and patches cut the scene differently.

Every order uses the same fixed depth (16 bits per axis), so the prefix ``code >> 3·l`` identifies the
octree cell ``grid >> l`` one-to-one (for Hilbert it is not that cell's index in a coarser Hilbert curve,
but the fine curve visits each cell's points contiguously): pooling by code prefix is pooling to octree
cells, and the shifted codes still order the pooled points along the same curve.
"""

from __future__ import annotations

import torch

DEPTH = 16  # bits per axis
CODE_BITS = 3 * DEPTH


def _check_grid(grid: torch.Tensor) -> None:
    if grid.ndim != 2 or grid.shape[1] != 3 or grid.dtype != torch.int64:
        raise ValueError(f"grid coordinates must be an int64 [N, 3] tensor, got {grid.dtype} {list(grid.shape)}")
    if grid.numel() and (int(grid.min()) < 0 or int(grid.max()) >= 1 << DEPTH):
        raise ValueError(f"grid coordinates must lie in [0, {1 << DEPTH}); make grid_size larger")


def morton(grid: torch.Tensor) -> torch.Tensor:
    """[N, 3] int64 -> [N] int64 Morton code (x is the most significant bit of each 3-bit group)."""
    x, y, z = grid.unbind(1)
    code = torch.zeros_like(x)
    for bit in range(DEPTH):
        code |= ((x >> bit) & 1) << (3 * bit + 2)
        code |= ((y >> bit) & 1) << (3 * bit + 1)
        code |= ((z >> bit) & 1) << (3 * bit)
    return code


def hilbert(grid: torch.Tensor) -> torch.Tensor:
    """[N, 3] int64 -> [N] int64 Hilbert index (Skilling's AxestoTranspose, then bit interleaving)."""
    axes = [grid[:, i].clone() for i in range(3)]
    # Undo excess work: walk the levels from the top, reflecting / swapping the lower bits so every
    # sub-cube is traversed in the orientation the curve enters it.
    q = 1 << (DEPTH - 1)
    while q > 1:
        p = q - 1
        for i in range(3):
            has = (axes[i] & q) != 0
            t = (axes[0] ^ axes[i]) & p
            new0 = torch.where(has, axes[0] ^ p, axes[0] ^ t)
            if i == 0:
                axes[0] = new0
            else:
                axes[i] = torch.where(has, axes[i], axes[i] ^ t)
                axes[0] = new0
        q >>= 1
    # Gray encode.
    for i in range(1, 3):
        axes[i] = axes[i] ^ axes[i - 1]
    t = torch.zeros_like(axes[0])
    q = 1 << (DEPTH - 1)
    while q > 1:
        t = torch.where((axes[2] & q) != 0, t ^ (q - 1), t)
        q >>= 1
    axes = [a ^ t for a in axes]
    # The transposed index holds bit j of the Hilbert index's level j in axes[0..2], axis 0 first.
    code = torch.zeros_like(axes[0])
    for bit in range(DEPTH):
        for i in range(3):
            code |= ((axes[i] >> bit) & 1) << (3 * bit + 2 - i)
    return code


def encode(grid: torch.Tensor, order: str) -> torch.Tensor:
    """[N, 3] int64 grid coordinates -> [N] int64 code of `order` (see the module docstring)."""
    _check_grid(grid)
    if order.endswith("-trans"):
        grid = grid[:, [1, 0, 2]]
        order = order[: -len("-trans")]
    if order == "z":
        return morton(grid)
    if order == "hilbert":
        return hilbert(grid)
    raise ValueError(f"unknown serialization order {order!r}; choose z, z-trans, hilbert or hilbert-trans")
