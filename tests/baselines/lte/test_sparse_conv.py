"""The plain-torch submanifold convolution against a dense conv3d holding the same voxels."""

import pytest
import torch
import torch.nn.functional as F

from gi_bench.baselines.lte.kernels import _OFFSETS
from gi_bench.baselines.lte.sparse_conv import SubMConv3d, build_neighbour_table


def dense_reference(conv: SubMConv3d, batch, grid, feat, num_clouds, shape):
    """conv3d (zero padding 1) on one dense [C, X, Y, Z] grid per cloud, read back at the active voxels."""
    weight = torch.zeros(conv.out_channels, conv.in_channels, 3, 3, 3)
    for o, (dx, dy, dz) in enumerate(_OFFSETS):
        weight[:, :, dx + 1, dy + 1, dz + 1] = conv.weight[o].T
    dense = torch.zeros(num_clouds, conv.in_channels, *shape)
    dense[batch, :, grid[:, 0], grid[:, 1], grid[:, 2]] = feat
    out = F.conv3d(dense, weight, conv.bias, padding=1)
    return out[batch, :, grid[:, 0], grid[:, 1], grid[:, 2]]


def random_voxels(g, count, shape):
    """`count` distinct voxels of a grid of `shape`."""
    flat = torch.randperm(shape[0] * shape[1] * shape[2], generator=g)[:count]
    return torch.stack([flat // (shape[1] * shape[2]), (flat // shape[2]) % shape[1], flat % shape[2]], 1)


@pytest.mark.parametrize(("c_in", "c_out"), [(1, 1), (3, 5), (8, 4), (16, 16)])
def test_submanifold_conv_equals_dense_conv3d_at_active_voxels(c_in, c_out):
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(c_in * 10 + c_out)
    shape = (6, 5, 7)
    # two clouds whose voxels overlap in grid coordinates: they must not see each other
    a, b = random_voxels(g, 80, shape), random_voxels(g, 60, shape)
    grid = torch.cat([a, b])
    batch = torch.cat([torch.zeros(80, dtype=torch.long), torch.ones(60, dtype=torch.long)])
    perm = torch.randperm(140, generator=g)  # packed order need not be sorted
    grid, batch = grid[perm], batch[perm]
    feat = torch.randn(140, c_in, generator=g)
    conv = SubMConv3d(c_in, c_out)
    got = conv(feat, build_neighbour_table(batch, grid))
    want = dense_reference(conv, batch, grid, feat, 2, shape)
    torch.testing.assert_close(got, want, rtol=1e-5, atol=1e-5)


def test_clouds_do_not_mix():
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    grid = random_voxels(g, 50, (4, 4, 4))
    grid = torch.cat([grid, grid])
    batch = torch.cat([torch.zeros(50, dtype=torch.long), torch.ones(50, dtype=torch.long)])
    feat = torch.randn(100, 4, generator=g)
    conv = SubMConv3d(4, 3)
    out = conv(feat, build_neighbour_table(batch, grid))
    feat2 = feat.clone()
    feat2[50:] = torch.randn(50, 4, generator=g)
    out2 = conv(feat2, build_neighbour_table(batch, grid))
    assert torch.equal(out[:50], out2[:50])
    assert not torch.allclose(out[50:], out2[50:])


def test_points_sharing_a_voxel_average_and_share_the_output():
    torch.manual_seed(0)
    grid = torch.tensor([[1, 1, 1], [1, 1, 1], [1, 1, 2]])
    batch = torch.zeros(3, dtype=torch.long)
    feat = torch.tensor([[1.0, 2.0], [3.0, 6.0], [0.5, 0.5]])
    conv = SubMConv3d(2, 2)
    out = conv(feat, build_neighbour_table(batch, grid))
    single = conv(torch.tensor([[2.0, 4.0], [0.5, 0.5]]), build_neighbour_table(batch[:2], grid[1:]))
    torch.testing.assert_close(out[0], out[1])
    torch.testing.assert_close(out[[0, 2]], single)
