"""`gi_bench.baselines.lte.ops`: the LTE model's data-dependent steps as registered operators.

Each operator must equal the eager code it wraps, have a fake (meta) implementation that gives shapes
without running the data-dependent code, and be what the model actually calls, so that a trace of the
model at one size records operator calls (not frozen counts) and gives the same values at another size."""

from __future__ import annotations

import warnings

import pytest
import torch
from torch._subclasses.fake_tensor import FakeTensorMode
from torch.fx.experimental.symbolic_shapes import ShapeEnv

from gi_bench.baselines.lte import ops, sampling
from gi_bench.baselines.lte.grouping import GroupingStage
from gi_bench.baselines.lte.kernels import neighbour_table_tensors, patch_layout_impl, pool_cells_impl
from gi_bench.baselines.lte.serialization import encode
from gi_bench.baselines.lte.sparse_conv import build_neighbour_table
from gi_bench.baselines.registry import build_model, make_config

SMALL = dict(grouping_k=[8, 8], grouping_channels=[16, 16], enc_channels=[16, 16, 16], enc_heads=[1, 1, 1],
             dec_channels=[16, 16], dec_heads=[1, 1], patch_size=32, decoder_k=8, decoder_channels=16)
OPS = ["sample_centres", "knn", "grid_coordinates", "serialize", "patch_layout", "neighbour_table", "pool_cells"]


def _cloud(n, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(n, 3, generator=g) * 2 - 1


def test_every_operator_is_registered_in_the_gi_bench_namespace():
    for name in OPS:
        assert hasattr(torch.ops.gi_bench, name), name
    assert ops.MODULE == "gi_bench.baselines.lte.ops"


def test_operators_equal_the_eager_code_they_wrap():
    xyz = _cloud(500)
    for sampler in ("voxel", "fps"):
        got = ops.sample_centres(xyz, 0.5, sampler, 32768)
        assert torch.equal(got, sampling.sample_indices(xyz, sampling.centre_count(0.5, 500), sampler))
        assert got.shape == (250,) and got.unique().numel() == 250
    queries = _cloud(40, seed=1)
    assert torch.equal(sampling.knn(queries, xyz, 8), sampling.brute_force_knn(queries, xyz, 8))
    assert sampling.knn(queries, xyz[:5], 8).shape == (40, 5)  # k clamped to N, as before
    with pytest.raises(ValueError, match="at least one point"):
        sampling.knn(queries, xyz[:0], 8)
    batch = torch.zeros(500, dtype=torch.long)
    grid = ops.grid_coordinates(xyz, batch, 1, 0.1)
    assert torch.equal(grid, torch.floor((xyz - xyz.min(0).values) / 0.1).long())
    with pytest.raises(ValueError, match="raise grid_size"):
        ops.grid_coordinates(xyz, batch, 1, 1e-6)
    codes = ops.serialize(grid, "z,hilbert-trans")
    assert torch.equal(codes, torch.stack([encode(grid, "z"), encode(grid, "hilbert-trans")]))
    order = torch.argsort(codes[0], stable=True)
    index, valid = ops.patch_layout(order, batch, 1, 64)
    want_index, want_valid = patch_layout_impl(order, batch, 1, 64)
    assert torch.equal(index, want_index) and torch.equal(valid, want_valid)
    assert index.shape == (8, 64) and int(valid.sum()) == 500 and torch.equal(index[valid].sort().values,
                                                                               torch.arange(500))
    full_index, full_valid = ops.patch_layout(order[:256], batch[:256], 1, 64)  # no padding: still a mask
    assert full_valid.dtype == torch.bool and bool(full_valid.all()) and full_index.shape == (4, 64)
    for got, want in zip(ops.neighbour_table(batch, grid), neighbour_table_tensors(batch, grid), strict=True):
        assert torch.equal(got, want)
    table = build_neighbour_table(batch, grid)
    assert table.neighbours.shape == (table.num_voxels, 27) and int(table.counts.sum()) == 500
    key = codes[0] >> 6
    for got, want in zip(ops.pool_cells(key), pool_cells_impl(key), strict=True):
        assert torch.equal(got, want)
    cluster, counts, head = ops.pool_cells(key)
    assert torch.equal(key[head], key.unique()) and torch.equal(torch.bincount(cluster), counts)


def test_fake_implementations_give_shapes_without_running_the_data_dependent_code():
    mode = FakeTensorMode(shape_env=ShapeEnv())
    with mode:
        xyz = torch.empty(100, 3)
        grid = torch.empty(100, 3, dtype=torch.long)
        batch = torch.empty(100, dtype=torch.long)
        centres = ops.sample_centres(xyz, 0.5, "voxel", 10)
        nn_index = ops.knn(xyz[:7], xyz, 8, 4096)
        coords = ops.grid_coordinates(xyz, batch, 1, 0.02)
        codes = ops.serialize(grid, "z,z-trans,hilbert")
        index, valid = ops.patch_layout(batch, batch, 1, 32)
        inverse, counts, neighbours = ops.neighbour_table(batch, grid)
        cluster, cell_counts, head = ops.pool_cells(batch)
    assert centres.dtype == torch.long and centres.ndim == 1
    assert not isinstance(centres.shape[0], int)  # an unbacked size: the count depends on the values
    assert nn_index.shape[0] == 7 and not isinstance(nn_index.shape[1], int)
    assert coords.shape == (100, 3) and coords.dtype == torch.long
    assert codes.shape == (3, 100)
    assert index.dtype == torch.long and valid.dtype == torch.bool and index.ndim == valid.ndim == 2
    assert inverse.shape == (100,) and neighbours.shape[1] == 27 and str(neighbours.shape[0]) == str(counts.shape[0])
    assert cluster.shape == (100,) and str(cell_counts.shape[0]) == str(head.shape[0])


def test_a_trace_records_the_operators_and_generalises_to_other_point_counts():
    torch.manual_seed(0)
    stage = GroupingStage(12, 16, 0.5, 8, sampler="voxel").eval()
    feat = torch.randn(300, 12)
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        traced = torch.jit.trace(stage, (_cloud(300), feat), check_trace=False)
    kinds = {n.kind() for n in traced.inlined_graph.nodes()}
    assert {"gi_bench::sample_centres", "gi_bench::knn"} <= kinds
    xyz, feat = _cloud(457, seed=3), torch.randn(457, 12)
    with torch.no_grad():
        got, want = traced(xyz, feat), stage(xyz, feat)
    assert got[0].shape == (229, 3) and torch.equal(got[0], want[0]) and torch.equal(got[1], want[1])


def test_one_cloud_encode_equals_the_packed_batch_path():
    torch.manual_seed(0)
    model = build_model("lte", config=make_config("lte", "tiny", SMALL)).eval()
    scenes = []
    for n, seed in [(300, 0), (410, 1)]:
        g = torch.Generator().manual_seed(seed)
        pts = torch.rand(n, 12, generator=g)
        pts[:, 3:6] = torch.nn.functional.normalize(pts[:, 3:6] - 0.5, dim=1)
        scenes.append(pts)
    with torch.no_grad():
        packed = model.encode_batch(scenes)
        for scene, enc in zip(scenes, packed, strict=True):
            single = model.encode(scene)
            assert torch.equal(single.anchors, enc.anchors) and torch.equal(single.features, enc.features)
