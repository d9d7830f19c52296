"""LightTransportEmbedding: contract (shapes, dtype, device), encode/decode, permutation, bad input, overfitting,
scaling; plus its config, decoder algebra and kNN."""

import time

import pytest
import torch
from helpers.point_clouds import box_room_points, smooth_target

from gi_bench.baselines import registry
from gi_bench.baselines.common import ModelInputError
from gi_bench.baselines.losses import relative_l2_log_loss
from gi_bench.baselines.lte import LightTransportEmbedding, LTEConfig, kernels, sampling
from gi_bench.baselines.lte.decoder import VectorCrossAttentionBlock

# Permutation tolerance (also in the model docstring): relative to the largest output; measured 0.0 on this scene
# with both samplers: ties in voxels / distances are the only order dependence, and the room has none.
PERMUTATION_RTOL = 1e-4


def tiny(**changes) -> LightTransportEmbedding:
    torch.manual_seed(0)
    return LightTransportEmbedding(LTEConfig.preset("tiny").replace(**changes)).eval()


# ------------------------------------------------------------------------------------------ contract
def test_shapes_dtype_positivity_and_encode_decode_equal_forward():
    model = tiny()
    scene, query = box_room_points(600, 100)
    with torch.no_grad():
        out = model(scene, query)
        again = model.decode(model.encode(scene), query)
    assert out.shape == (100, 3) and out.dtype == torch.float32 and out.device == scene.device
    assert bool((out >= 0).all()) and bool(torch.isfinite(out).all())
    assert torch.equal(out, again)
    assert model(scene, query[:0]).shape == (0, 3)


def test_float64_inputs_are_accepted_and_cast_to_the_model_dtype():
    model = tiny()
    scene, query = box_room_points(400, 50)
    with torch.no_grad():
        out32 = model(scene, query)
        out64 = model(scene.double(), query.double())
    assert out64.dtype == torch.float32
    torch.testing.assert_close(out64, out32)


def test_inputs_on_another_device_than_the_model_are_a_clear_error():
    model = tiny()
    scene, query = box_room_points(100, 10)
    with pytest.raises(ModelInputError, match="scene_points is on meta but the model is on cpu"):
        model(scene.to("meta"), query)
    with pytest.raises(ModelInputError, match="query_points is on meta"):
        model.decode(model.encode(scene), query.to("meta"))


def test_encode_batch_matches_single_encodes():
    model = tiny()
    (a, qa), (b, _) = box_room_points(500, 40, seed=1), box_room_points(700, 40, seed=2)
    with torch.no_grad():
        batched = model.encode_batch([a, b])
        single = model.encode(a)
        torch.testing.assert_close(model.decode(batched[0], qa), model.decode(single, qa), rtol=1e-5, atol=1e-5)


def test_query_chunking_does_not_change_predictions():
    scene, query = box_room_points(500, 300)
    with torch.no_grad():
        whole = tiny()(scene, query)
        chunked = tiny(query_chunk=7)(scene, query)
    torch.testing.assert_close(chunked, whole, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("sampler", ["voxel", "fps"])
def test_permuting_scene_points_leaves_eval_output_nearly_unchanged(sampler):
    model = tiny(sampler=sampler)
    scene, query = box_room_points(1500 if sampler == "voxel" else 600, 200)
    with torch.no_grad():
        ref = model(scene, query)
        worst = 0.0
        for seed in range(2):
            perm = torch.randperm(scene.shape[0], generator=torch.Generator().manual_seed(seed))
            worst = max(worst, float((model(scene[perm], query) - ref).abs().max() / ref.abs().max()))
    assert worst <= PERMUTATION_RTOL


def test_eval_outputs_repeat_exactly():
    model = tiny()
    scene, query = box_room_points(500, 30)
    with torch.no_grad():
        assert torch.equal(model(scene, query), model(scene, query))


# ------------------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize(("scene", "query", "match"), [
    (torch.zeros(10, 11), torch.zeros(3, 9), r"scene_points must have shape \[n, 12\]"),
    (torch.zeros(10, 12), torch.zeros(3, 8), r"query_points must have shape \[n, 9\]"),
    (torch.zeros(0, 12), torch.zeros(3, 9), "scene_points is empty"),
    (torch.zeros(10, 12, dtype=torch.long), torch.zeros(3, 9), "floating-point"),
    ("points", torch.zeros(3, 9), "must be a torch.Tensor"),
])
def test_malformed_inputs_raise_model_input_error(scene, query, match):
    with pytest.raises(ModelInputError, match=match):
        tiny()(scene, query)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_inputs_raise_model_input_error(bad):
    model = tiny()
    scene, query = box_room_points(50, 5)
    s2 = scene.clone()
    s2[7, 10] = bad
    with pytest.raises(ModelInputError, match="scene_points has non-finite values in 1 rows"):
        model(s2, query)
    q2 = query.clone()
    q2[2, 0] = bad
    with pytest.raises(ModelInputError, match="query_points has non-finite"):
        model(scene, q2)
    with pytest.raises(ModelInputError, match="query_points has non-finite"):
        model.decode(model.encode(scene), q2)


@pytest.mark.parametrize("n", [1, 2, 5, 40])
def test_scenes_smaller_than_k_or_a_patch_work(n):
    """Documented behaviour: k (grouping and decoder) is clamped to the points available; a cloud smaller than
    a patch is one padded patch."""
    model = tiny()
    scene, query = box_room_points(n, 20)
    with torch.no_grad():
        out = model(scene, query)
    assert out.shape == (20, 3) and bool(torch.isfinite(out).all()) and bool((out >= 0).all())


def test_all_points_in_one_spot_work():
    scene, query = box_room_points(30, 5)
    scene[:, :3] = 1.0
    with torch.no_grad():
        out = tiny()(scene, query)
    assert bool(torch.isfinite(out).all())


# ------------------------------------------------------------------------------------------ config
def test_config_round_trip_and_unknown_keys():
    for name in ("paper", "tiny", "default"):
        cfg = LTEConfig.preset(name)
        assert LTEConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match=r"unknown LTEConfig field\(s\) decoder_kk \(did you mean 'decoder_k'\?\)"):
        LTEConfig.from_dict({"decoder_kk": 3})
    with pytest.raises(ValueError, match=r"unknown LTE preset 'tinny' \(did you mean 'tiny'\?\)"):
        LTEConfig.preset("tinny")
    with pytest.raises(ValueError, match="enc_channels must be divisible by enc_heads"):
        LTEConfig.preset("tiny").replace(enc_heads=(5, 3, 3))
    with pytest.raises(ValueError, match="len\\(enc_depths\\) == len\\(strides\\) \\+ 1"):
        LTEConfig.preset("tiny").replace(strides=(2,), dec_depths=(1,), dec_channels=(32,), dec_heads=(2,))
    assert isinstance(registry.build_model("lte", preset="tiny"), LightTransportEmbedding)


def test_paper_preset_is_the_published_configuration():
    c = LTEConfig.preset("paper")
    assert (c.grouping_ratios, c.grouping_k, c.grouping_channels) == ((0.5, 0.5), (32, 32), (64, 128))
    assert c.grid_size == 0.01 and c.patch_size == 1024 and c.strides == (2, 2, 2, 2)
    assert (c.enc_depths, c.enc_channels, c.enc_heads) == ((2, 2, 2, 6, 2), (128, 128, 128, 256, 256),
                                                           (4, 4, 4, 8, 8))
    assert (c.dec_depths, c.dec_channels) == ((2, 2, 2, 2), (128, 128, 256, 256))
    assert c.orders == ("z", "z-trans", "hilbert", "hilbert-trans") and c.shuffle_orders
    assert (c.drop_path, c.mlp_ratio) == (0.3, 4.0)
    assert (c.decoder_k, c.decoder_blocks, c.decoder_channels, c.decoder_ffn_ratio, c.decoder_dropout) == (
        32, 6, 128, 4.0, 0.1)
    params = sum(p.numel() for p in LightTransportEmbedding(c).parameters())
    assert 30e6 < params < 50e6  # published: ~42 M


def test_tiny_preset_is_small():
    params = sum(p.numel() for p in tiny().parameters())
    assert 0.2e6 <= params <= 0.6e6


# ------------------------------------------------------------------------------------------ parts
def test_decoder_block_fast_path_equals_the_literal_formula():
    torch.manual_seed(0)
    block = VectorCrossAttentionBlock(16, 4.0, 0.0, pos_hidden=8, weight_hidden=12).eval()
    anchors = torch.randn(30, 16)
    x, nb, rel = torch.randn(20, 16), torch.randint(0, 30, (20, 5)), torch.randn(20, 5, 3)
    keys_w1, values = block.project_anchors(anchors)
    torch.testing.assert_close(block(x, keys_w1, values, nb, rel), block.reference_forward(x, anchors, nb, rel),
                               rtol=1e-5, atol=1e-5)


def test_decoder_block_in_place_inference_path_equals_the_autograd_path():
    # Under no_grad the block updates its [m, k, C] tensors in place and normalises the softmax after the sum;
    # with gradients on it takes the out-of-place path. Both must equal the literal formula, and the gradient
    # path must give the literal formula's gradients.
    torch.manual_seed(1)
    block = VectorCrossAttentionBlock(16, 2.0, 0.0, pos_hidden=8, weight_hidden=12).eval()
    anchors = torch.randn(40, 16, requires_grad=True)
    x, nb, rel = torch.randn(25, 16), torch.randint(0, 40, (25, 7)), torch.randn(25, 7, 3) * 3.0
    with torch.no_grad():
        keys_w1, values = block.project_anchors(anchors)
        fast = block(x, keys_w1, values, nb, rel)
    literal = block.reference_forward(x, anchors, nb, rel)
    torch.testing.assert_close(fast, literal.detach(), rtol=1e-5, atol=1e-5)
    (literal ** 2).sum().backward()
    want = anchors.grad.clone()
    anchors.grad = None
    keys_w1, values = block.project_anchors(anchors)
    (block(x, keys_w1, values, nb, rel) ** 2).sum().backward()
    torch.testing.assert_close(anchors.grad, want, rtol=1e-4, atol=1e-5)


def test_decoder_block_attention_dropout_applies_in_training_only():
    torch.manual_seed(2)
    block = VectorCrossAttentionBlock(16, 2.0, 0.5, pos_hidden=8, weight_hidden=12)
    anchors = torch.randn(30, 16)
    x, nb, rel = torch.randn(20, 16), torch.randint(0, 30, (20, 5)), torch.randn(20, 5, 3)
    keys_w1, values = block.project_anchors(anchors)
    train_a, train_b = block(x, keys_w1, values, nb, rel), block(x, keys_w1, values, nb, rel)
    assert not torch.allclose(train_a, train_b)  # dropout draws differ
    block.eval()
    torch.testing.assert_close(block(x, keys_w1, values, nb, rel), block.reference_forward(x, anchors, nb, rel),
                               rtol=1e-5, atol=1e-5)


def test_cpu_row_blocks_do_not_change_predictions(monkeypatch):
    from gi_bench.baselines.lte import decoder

    scene, query = box_room_points(800, 300)
    model = tiny()
    with torch.no_grad():
        whole = model(scene, query)
        monkeypatch.setattr(decoder, "CPU_BLOCK_ELEMENTS", 16 * 64 * 11)  # 11 rows per block
        blocked = model(scene, query)
    torch.testing.assert_close(blocked, whole, rtol=1e-5, atol=1e-6)


def _assert_exact_neighbours(search, k: int, seed: int):
    """That `search`(queries, points, k) finds neighbours at the brute-force distances, nearest first, as int64
    indices; returns (queries, points, its result)."""
    scene, query = box_room_points(3000, 500, seed=seed)
    points, queries = scene[:, :3], query[:, :3]
    got = search(queries, points, k)
    want = sampling.brute_force_knn(queries, points, k)
    d_got = ((points[got] - queries[:, None]) ** 2).sum(-1)
    d_want = ((points[want] - queries[:, None]) ** 2).sum(-1)
    torch.testing.assert_close(d_got, d_want, rtol=1e-4, atol=1e-5)
    assert got.dtype == torch.long and got.shape == (500, k) and bool((d_got[:, 1:] >= d_got[:, :-1]).all())
    return queries, points, got


@pytest.mark.parametrize("k", [1, 8, 32])
def test_grid_knn_finds_the_exact_neighbours(k):
    _assert_exact_neighbours(sampling.grid_knn, k, seed=k)


@pytest.mark.parametrize("k", [1, 8, 32])
def test_kdtree_knn_finds_the_exact_neighbours_and_is_what_the_cpu_runs(k, monkeypatch):
    queries, points, got = _assert_exact_neighbours(sampling.kdtree_knn, k, seed=10 + k)
    # above BRUTE_FORCE_PAIRS query-point pairs the CPU search is the k-d tree's
    monkeypatch.setattr(kernels, "BRUTE_FORCE_PAIRS", 1000)
    assert torch.equal(sampling.knn(queries, points, k), got)
    assert sampling.kdtree_knn(queries[:0], points, k).shape == (0, k)
    assert sampling.knn(queries, points[:3], k).shape == (500, min(k, 3))


def test_knn_clamps_k_and_handles_isolated_queries():
    points = torch.rand(5, 3)
    assert sampling.knn(torch.rand(4, 3), points, 10).shape == (4, 5)
    far = torch.tensor([[100.0, 100.0, 100.0]])
    got = sampling.grid_knn(far, torch.rand(2000, 3), 4)  # needs the brute-force fallback
    assert got.shape == (1, 4)


def test_voxel_sampler_returns_distinct_points_and_auto_switches_above_fps_max_points(monkeypatch):
    xyz = box_room_points(5000, 1)[0][:, :3]
    idx = sampling.voxel_grid_sampling(xyz, 1234)
    assert idx.shape == (1234,) and idx.unique().numel() == 1234

    def no_fps(*args):
        raise AssertionError("exact FPS must not run above fps_max_points")

    monkeypatch.setattr(kernels, "farthest_point_sampling", no_fps)  # where sample_indices looks it up
    assert sampling.sample_indices(xyz, 100, "auto", fps_max_points=4999).shape == (100,)
    with pytest.raises(AssertionError):
        sampling.sample_indices(xyz, 100, "auto", fps_max_points=5000)


# ------------------------------------------------------------------------------------------ training, scale
@pytest.fixture
def one_thread():
    """Two OpenMP threads on a busy 2-core machine spin-wait: the overfit loop ran 14x slower (565 s vs ~40 s)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.mark.slow
def test_tiny_overfits_one_scene(one_thread):
    model = LightTransportEmbedding(LTEConfig.preset("tiny"))
    torch.manual_seed(0)
    scene, query = box_room_points(1500, 512)
    target = smooth_target(query)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(120):
        loss = relative_l2_log_loss(model(scene, query), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    final = sum(losses[-5:]) / 5
    assert final <= losses[0] / 10
    assert final <= losses[20] / 2  # keeps learning after matching the overall brightness


@pytest.mark.slow
def test_tiny_encodes_200k_points():
    model = tiny()
    scene, _ = box_room_points(200_000, 1)
    start = time.perf_counter()
    with torch.no_grad():
        encoded = model.encode(scene)
    assert encoded.anchors.shape[0] == 50_000
    assert time.perf_counter() - start < 300
