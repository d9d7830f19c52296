"""The torch data loader: per-step batches that are a pure function of (seed, step), disjoint per rank,
aligned to the ground truth by query_id, skipping view raster rows; on the synthetic dataset of
tests/helpers/datasets.py and the real tiny one."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers.datasets import synthetic_target, tiny_dataset, write_synthetic_dataset

from gi_bench.dataset.torch_data import StepStream, TrainBatches, eval_scenes, load_scene, open_split
from gi_bench.errors import UsageError


@pytest.fixture
def data(tmp_path):
    return write_synthetic_dataset(tmp_path / "data", n_train=5, views=6)


def test_batch_shapes_and_targets_aligned_by_query_id(data):
    tb = TrainBatches(data, scenes_per_step=3, queries_per_scene=16, seed=1)
    batch = tb.batch(0)
    assert len(batch) == 3
    for sb in batch:
        assert sb.scene_points.shape == (48, 12) and sb.scene_points.dtype == torch.float32
        assert sb.queries.shape == (16, 9) and sb.target.shape == (16, 3)
        index = int(sb.scene_id.split("_")[1])
        expected = synthetic_target(index, sb.query_id.numpy())
        np.testing.assert_array_equal(sb.target.numpy(), expected)
        # view raster rows (ids 5 + 3*40 ... ) are never drawn by default
        assert int(sb.query_id.max()) < 5 + 3 * 40
        assert len(set(sb.query_id.tolist())) == 16  # without replacement


def test_queries_match_their_rows_in_the_file(data):
    arrays = load_scene(data, "train_0000002")
    assert len(arrays.queries) == 40  # surface rows only
    tb = TrainBatches(data, scenes_per_step=5, queries_per_scene=8, seed=0)
    sb = next(s for s in tb.batch(0) if s.scene_id == "train_0000002")
    rows = [int(np.nonzero(arrays.query_id == q)[0][0]) for q in sb.query_id.tolist()]
    np.testing.assert_array_equal(sb.queries.numpy(), arrays.queries[rows])
    with_views = load_scene(data, "train_0000002", include_views=True)
    assert len(with_views.queries) == 46
    np.testing.assert_array_equal(with_views.irradiance, synthetic_target(2, with_views.query_id))


def test_a_step_is_a_pure_function_of_seed_and_step(data):
    fresh = TrainBatches(data, scenes_per_step=2, queries_per_scene=8, seed=3).batch(7)
    used = TrainBatches(data, scenes_per_step=2, queries_per_scene=8, seed=3)
    for k in range(7):
        used.batch(k)
    again = used.batch(7)
    for a, b in zip(fresh, again, strict=True):
        assert a.scene_id == b.scene_id
        assert torch.equal(a.queries, b.queries) and torch.equal(a.target, b.target)
    other_seed = TrainBatches(data, scenes_per_step=2, queries_per_scene=8, seed=4).batch(7)
    assert any(not torch.equal(a.query_id, b.query_id) for a, b in zip(fresh, other_seed, strict=True))


def test_epochs_visit_every_scene_once(data):
    tb = TrainBatches(data, scenes_per_step=1, queries_per_scene=4, seed=0)
    for epoch in range(3):
        seen = [tb.global_scenes(epoch * 5 + k)[0] for k in range(5)]
        assert sorted(seen) == open_split(data, "train").scene_ids
    orders = {tuple(tb.global_scenes(e * 5 + k)[0] for k in range(5)) for e in range(4)}
    assert len(orders) > 1  # reshuffled per epoch


def test_ranks_get_disjoint_slots_of_the_same_global_batch(data):
    one = TrainBatches(data, scenes_per_step=4, queries_per_scene=8, seed=2)
    r0 = TrainBatches(data, scenes_per_step=4, queries_per_scene=8, seed=2, rank=0, world_size=2)
    r1 = TrainBatches(data, scenes_per_step=4, queries_per_scene=8, seed=2, rank=1, world_size=2)
    for step in (0, 1, 5):
        full = one.batch(step)
        a, b = r0.batch(step), r1.batch(step)
        assert len(a) == len(b) == 2
        assert set(r0.slots(step)).isdisjoint(r1.slots(step))
        # slot j of the global batch is on rank j % 2, with the very same queries
        interleaved = [a[0], b[0], a[1], b[1]]
        for x, y in zip(full, interleaved, strict=True):
            assert x.scene_id == y.scene_id and torch.equal(x.query_id, y.query_id)
    # within each epoch (5 consecutive slots of the endless sequence) the ranks read disjoint scenes, all once
    for epoch in range(4):
        per_rank = {0: [], 1: []}
        for p in range(epoch * 5, epoch * 5 + 5):
            step, slot = divmod(p, 4)
            rank = 0 if slot in r0.slots(step) else 1
            assert slot in (r0.slots(step) if rank == 0 else r1.slots(step))
            per_rank[rank].append(one.global_scenes(step)[slot])
        assert not set(per_rank[0]) & set(per_rank[1])
        assert sorted(per_rank[0] + per_rank[1]) == one.scene_ids


def test_small_scene_gives_all_its_queries(data):
    tb = TrainBatches(data, scenes_per_step=1, queries_per_scene=1000, seed=0)
    sb = tb.batch(0)[0]
    assert sb.queries.shape == (40, 9)
    assert sorted(sb.query_id.tolist()) == [5 + 3 * i for i in range(40)]


def test_step_stream_with_workers_keeps_step_order(data):
    tb = TrainBatches(data, scenes_per_step=2, queries_per_scene=8, seed=5)
    expected = [tb.batch(k) for k in range(3, 9)]
    loader = torch.utils.data.DataLoader(StepStream(tb, 3, 9), batch_size=None, num_workers=2,
                                         collate_fn=lambda b: b)
    got = list(loader)
    assert len(got) == 6
    for e, g in zip(expected, got, strict=True):
        assert [s.scene_id for s in e] == [s.scene_id for s in g]
        assert all(torch.equal(a.queries, b.queries) for a, b in zip(e, g, strict=True))


def test_eval_scenes_fixed_capped_subset_and_sharding(data):
    info = open_split(data, "train")
    a = [sb.query_id for sb in eval_scenes(info, max_queries=10)]
    b = [sb.query_id for sb in eval_scenes(info, max_queries=10)]
    assert len(a) == 5 and all(len(x) == 10 for x in a)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    full = list(eval_scenes(info))
    assert all(len(sb.queries) == 40 for sb in full)
    ids0 = [sb.scene_id for sb in eval_scenes(info, rank=0, world_size=2)]
    ids1 = [sb.scene_id for sb in eval_scenes(info, rank=1, world_size=2)]
    assert sorted(ids0 + ids1) == info.scene_ids and not set(ids0) & set(ids1)


def test_bad_datasets_give_one_clear_error(tmp_path):
    with pytest.raises(UsageError, match="does not exist"):
        open_split(tmp_path / "nope", "train")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UsageError, match="no manifest.json"):
        open_split(tmp_path / "empty", "train")
    no_val = write_synthetic_dataset(tmp_path / "noval", n_train=2, n_val=0)
    with pytest.raises(UsageError, match="no val scenes"):
        open_split(no_val, "val")
    no_gt = write_synthetic_dataset(tmp_path / "nogt", n_train=2, ground_truth="none")
    with pytest.raises(UsageError, match="no ground truth"):
        open_split(no_gt, "train")
    with pytest.raises(UsageError, match="multiple of 2"):
        TrainBatches(no_val, scenes_per_step=3, world_size=2, rank=0)
    (no_val / "scenes" / "train_0000001" / "ground_truth.parquet").unlink()
    with pytest.raises(UsageError, match="does not exist"):
        TrainBatches(no_val, scenes_per_step=2).batch(0)


def test_include_views_adds_the_raster_rows(data):
    surface = TrainBatches(data, scenes_per_step=1, queries_per_scene=1000, seed=0).batch(0)[0]
    both = TrainBatches(data, scenes_per_step=1, queries_per_scene=1000, seed=0, include_views=True).batch(0)[0]
    assert surface.scene_id == both.scene_id
    assert len(surface.queries) == 40 and len(both.queries) == 46
    index = int(both.scene_id.split("_")[1])
    np.testing.assert_array_equal(both.target.numpy(), synthetic_target(index, both.query_id.numpy()))


@pytest.mark.slow
def test_real_tiny_dataset_streams_per_split(tmp_path_factory):
    root = tiny_dataset(tmp_path_factory)
    train = open_split(root, "train")
    val = open_split(root, "val")
    assert train.scene_ids and val.scene_ids and not set(train.scene_ids) & set(val.scene_ids)
    tb = TrainBatches(root, scenes_per_step=2, queries_per_scene=64, seed=0)
    for sb in tb.batch(0):
        assert sb.scene_id in train.scene_ids
        assert sb.scene_points.shape[1] == 12 and sb.queries.shape == (64, 9) and sb.target.shape == (64, 3)
        assert bool(torch.isfinite(sb.target).all()) and float(sb.target.min()) >= 0
    again = TrainBatches(root, scenes_per_step=2, queries_per_scene=64, seed=0).batch(0)
    assert all(torch.equal(a.queries, b.queries) and torch.equal(a.target, b.target)
               for a, b in zip(tb.batch(0), again, strict=True))
    arrays = load_scene(root, train.scene_ids[0])
    with_views = load_scene(root, train.scene_ids[0], include_views=True)
    assert len(with_views.queries) > len(arrays.queries)  # format 1.1: view raster rows exist and are skipped
