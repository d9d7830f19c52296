"""Tests of RenderFormerBaseline: the model contract, the symmetries its construction promises (permutation
invariance, relative-only RoPE, independent queries), agreement of the two attention kernels, triangles, input
errors, and that it can fit one scene.

Tolerances: float32 throughout; results that differ only by the order of floating-point sums (permuted tokens,
another attention kernel, another query batch) must agree to 1e-5 relative (+1e-6 absolute, outputs are O(1..100)
W·m⁻²); the measured worst case on these inputs is ~1e-6.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from helpers.point_clouds import box_room_points, point_light_target, random_inputs

from gi_bench.baselines.common import ModelInputError
from gi_bench.baselines.registry import build_model
from gi_bench.baselines.renderformer import MODEL_NAME, RenderFormerBaseline, RenderFormerConfig
from gi_bench.baselines.renderformer.model import Rotary3D, apply_rotary

RTOL, ATOL = 1e-5, 1e-6


def _close(a: torch.Tensor, b: torch.Tensor) -> None:
    torch.testing.assert_close(a, b, rtol=RTOL, atol=ATOL)


def _model(seed: int = 0, **changes) -> RenderFormerBaseline:
    torch.manual_seed(seed)
    return RenderFormerBaseline(dataclasses.replace(RenderFormerConfig.preset("tiny"), **changes)).eval()


def _twin(model: RenderFormerBaseline, **changes) -> RenderFormerBaseline:
    """The same weights under another config (kernel, chunk size)."""
    other = RenderFormerBaseline(dataclasses.replace(model.config, **changes)).eval()
    other.load_state_dict(model.state_dict())
    return other


@pytest.fixture(scope="module")
def model() -> RenderFormerBaseline:
    return _model()


@pytest.fixture(scope="module")
def inputs() -> tuple[torch.Tensor, torch.Tensor]:
    return random_inputs(300, 40, seed=1)


def _triangles(t: int, seed: int = 2) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    tri = torch.rand(t, 15, generator=g)
    tri[:, :9] = tri[:, :9] * 4.0
    tri[:, 12:15] *= 5.0
    return tri


# -- contract --------------------------------------------------------------------------------------------------------

def test_shapes_dtype_and_range(model, inputs):
    scene, queries = inputs
    with torch.no_grad():
        out = model(scene, queries)
    assert out.shape == (40, 3) and out.dtype == torch.float32
    assert bool(torch.isfinite(out).all()) and bool((out >= 0).all())
    assert model.config.attention == "efficient" and MODEL_NAME == "renderformer"
    with torch.no_grad():
        assert model(scene, queries[:0]).shape == (0, 3)
        assert model(scene.double(), queries.double()).dtype == torch.float32  # cast to the model's dtype


def test_encode_decode_equals_forward_and_is_reusable(model, inputs):
    scene, queries = inputs
    with torch.no_grad():
        encoded = model.encode(scene)
        assert encoded.n_tokens == 300 + model.config.registers
        assert len(encoded.kv) == model.config.decoder_layers
        _close(model.decode(encoded, queries), model(scene, queries))
        _close(model.decode(encoded, queries[:5]), model.decode(encoded, queries)[:5])


def test_output_head_never_overflows(inputs):
    model = _model()
    scene, queries = inputs
    with torch.no_grad():
        model.head.bias.fill_(1e4)  # a wildly saturated head
        out = model(scene, queries)
    assert bool(torch.isfinite(out).all())
    assert float(out.max()) == pytest.approx(1e30, rel=1e-3)


def test_registry_builds_it_and_state_dict_round_trips(inputs):
    scene, queries = inputs
    m = build_model("renderformer", preset="tiny")
    assert isinstance(m, RenderFormerBaseline) and m.config == RenderFormerConfig.preset("tiny")
    assert not any("freqs" in k for k in m.state_dict())  # RoPE frequencies follow from the config, not saved
    rebuilt = build_model("renderformer", config=m.config.to_dict())
    rebuilt.load_state_dict(m.state_dict())
    with torch.no_grad():
        _close(rebuilt.eval()(scene, queries), m.eval()(scene, queries))


# -- symmetries ------------------------------------------------------------------------------------------------------

def test_permuting_scene_points_leaves_output_unchanged(model, inputs):
    scene, queries = inputs
    perm = torch.randperm(scene.shape[0], generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        _close(model(scene[perm], queries), model(scene, queries))


def test_math_and_efficient_kernels_agree(model, inputs):
    scene, queries = inputs
    math_model = _twin(model, attention="math")
    with torch.no_grad():
        _close(math_model(scene, queries), model(scene, queries))
        tri = _triangles(20)
        _close(math_model(scene, queries, triangles=tri), model(scene, queries, triangles=tri))


def test_queries_are_independent(model, inputs):
    scene, queries = inputs
    with torch.no_grad():
        batch = model(scene, queries)
        alone = torch.cat([model(scene, queries[i:i + 1]) for i in range(0, 40, 7)])
        _close(alone, batch[0:40:7])
        # Other queries in the batch, in another order or chunking, change nothing either.
        perm = torch.randperm(40, generator=torch.Generator().manual_seed(4))
        _close(model(scene, queries[perm]), batch[perm])
        _close(_twin(model, query_chunk=3)(scene, queries), batch)


def test_rope_scores_depend_only_on_relative_position():
    d = 16
    rope = Rotary3D(d, 1.0, 64.0)
    g = torch.Generator().manual_seed(5)
    q, k = torch.randn(2, 50, d, generator=g), torch.randn(2, 60, d, generator=g)
    pq, pk = torch.rand(50, 3, generator=g) * 2 - 1, torch.rand(60, 3, generator=g) * 2 - 1
    shift = torch.tensor([0.37, -0.81, 0.55])

    def scores(pq, pk):
        return apply_rotary(q, *rope.cos_sin(pq)) @ apply_rotary(k, *rope.cos_sin(pk)).transpose(-2, -1)

    base = scores(pq, pk)
    scale = float(base.abs().max())
    torch.testing.assert_close(scores(pq + shift, pk + shift), base, rtol=0, atol=1e-5 * scale)
    # The encoding is not vacuous: moving only the keys changes the scores, along every axis.
    for axis in range(3):
        moved = pk.clone()
        moved[:, axis] += 0.5
        assert float((scores(pq, moved) - base).abs().max()) > 0.05 * scale
    # And it is a rotation: it keeps each vector's norm.
    torch.testing.assert_close(apply_rotary(q, *rope.cos_sin(pq)).norm(dim=-1), q.norm(dim=-1))


def test_encoder_block_is_translation_invariant(model):
    # A whole attention block sees positions only through RoPE, so shifting every position changes nothing.
    g = torch.Generator().manual_seed(6)
    x = torch.randn(80, model.config.width, generator=g)
    pos = torch.rand(80, 3, generator=g) * 2 - 1
    block = model.encoder[0]
    with torch.no_grad():
        a = block(x, *model.rope.cos_sin(pos))
        b = block(x, *model.rope.cos_sin(pos + torch.tensor([0.3, 0.2, -0.6])))
        c = block(x, *model.rope.cos_sin(pos * 1.5))
    torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-4)
    assert float((c - a).abs().max()) > 1e-2  # relative geometry, not nothing, is what it sees


def test_whole_model_ignores_where_the_scene_sits_and_its_size(model, inputs):
    # Per-scene normalisation: translating and uniformly scaling scene and queries together changes nothing.
    scene, queries = inputs
    shift, s = torch.tensor([3.0, -2.0, 1.0]), 2.0
    scene2, queries2 = scene.clone(), queries.clone()
    scene2[:, :3] = scene[:, :3] * s + shift
    queries2[:, :3] = queries[:, :3] * s + shift
    with torch.no_grad():
        torch.testing.assert_close(model(scene2, queries2), model(scene, queries), rtol=1e-4, atol=1e-5)


# -- triangles -------------------------------------------------------------------------------------------------------

def test_triangles_are_tokens(model, inputs):
    scene, queries = inputs
    tri = _triangles(25)
    with torch.no_grad():
        plain = model(scene, queries)
        with_tri = model(scene, queries, triangles=tri)
        assert model.encode(scene, tri).n_tokens == 300 + 25 + model.config.registers
        assert with_tri.shape == (40, 3) and float((with_tri - plain).abs().max()) > 1e-3
        perm = torch.randperm(25, generator=torch.Generator().manual_seed(7))
        _close(model(scene, queries, triangles=tri[perm]), with_tri)
        # Reversing the winding flips the face normal, which the model sees.
        flipped = tri.clone()
        flipped[:, 3:6], flipped[:, 6:9] = tri[:, 6:9], tri[:, 3:6]
        assert float((model(scene, queries, triangles=flipped) - with_tri).abs().max()) > 1e-4
        _close(model(scene, queries, triangles=tri[:0]), plain)  # no triangles == none given


# -- bad input -------------------------------------------------------------------------------------------------------

def _nan_at(x: torch.Tensor, row: int) -> torch.Tensor:
    x = x.clone()
    x[row, 1] = math.nan
    return x


def _collapse(tri: torch.Tensor, row: int) -> torch.Tensor:
    tri = tri.clone()
    tri[row, 3:6] = tri[row, 0:3]
    tri[row, 6:9] = tri[row, 0:3]
    return tri


@pytest.mark.parametrize("scene_fn, query_fn, tri_fn, message", [
    (lambda s: s[:, :11], None, None, r"scene_points must have shape \[n, 12\], got \[300, 11\]"),
    (None, lambda q: q[:, :8], None, r"query_points must have shape \[n, 9\], got \[40, 8\]"),
    (lambda s: _nan_at(s, 17), None, None, r"scene_points has non-finite values in 1 rows \(first at row 17\)"),
    (None, lambda q: _nan_at(q, 3), None, r"query_points has non-finite values in 1 rows \(first at row 3\)"),
    (lambda s: s[:0], None, None, "scene_points is empty"),
    (lambda s: s.long(), None, None, "scene_points must be a floating-point tensor"),
    (lambda s: s.numpy(), None, None, "scene_points must be a torch.Tensor, got ndarray"),
    (None, None, lambda t: t[:, :9], r"triangles must have shape \[t, 15\]"),
    (None, None, lambda t: _nan_at(t, 4), r"triangles has non-finite values in 1 rows \(first at row 4\)"),
    (None, None, lambda t: _collapse(t, 6), r"triangles has 1 zero-area faces \(first at row 6\)"),
])
def test_bad_input_gets_one_clear_error(model, inputs, scene_fn, query_fn, tri_fn, message):
    scene, queries = inputs
    scene = scene_fn(scene) if scene_fn else scene
    queries = query_fn(queries) if query_fn else queries
    tri = tri_fn(_triangles(10)) if tri_fn else None
    with pytest.raises(ModelInputError, match=message):
        model(scene, queries, triangles=tri)


def test_decode_checks_queries(model, inputs):
    scene, queries = inputs
    with torch.no_grad():
        encoded = model.encode(scene)
    with pytest.raises(ModelInputError, match="query_points has non-finite values"):
        model.decode(encoded, _nan_at(queries, 0))
    with pytest.raises(ModelInputError, match="query_points must be a torch.Tensor"):
        model.decode(encoded, [[0.0] * 9])


# -- learning --------------------------------------------------------------------------------------------------------

try:  # the published loss, from the shared losses module when it exists
    from gi_bench.baselines.losses import relative_l2_log_loss
except ImportError:  # pragma: no cover - only until gi_bench/baselines/losses.py lands
    def relative_l2_log_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        out, tgt = torch.log1p(pred), torch.log1p(target)
        return torch.linalg.vector_norm(out - tgt) / (torch.linalg.vector_norm(out.detach()) + 0.01)


@pytest.fixture
def one_thread():
    # On a shared 2-core machine two intra-op threads fight other processes for the cores; one thread is ~4x faster
    # here for these toy sizes and makes the timing of the overfit test predictable.
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_overfits_one_scene(one_thread):
    # Tiny preset, N = 256 scene points, M = 256 queries, a smooth made-up target (point_light_target); Adam with a
    # cosine schedule and gradient clipping, 100 full-batch steps (~15-20 s on one loaded CPU core). Over model
    # seeds 0-2 the loss fell 80-115x in 120 steps when this was written; 10x is what the test asks.
    scene, queries = box_room_points(256, 256, seed=0, albedo="random", light=(12.0, 10.0, 8.0), queries="floor")
    target = point_light_target(queries)
    model = _model(seed=0).train()
    steps = 100
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    losses = []
    for _ in range(steps):
        opt.zero_grad()
        loss = relative_l2_log_loss(model(scene, queries), target)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        schedule.step()
        losses.append(loss.item())
    assert all(math.isfinite(v) for v in losses)
    assert min(losses[-10:]) <= losses[0] / 10, (losses[0], losses[-10:])


# -- small scenes and export ------------------------------------------------------------------------------------------

def test_one_point_and_coincident_points_are_documented_behaviour(model, inputs):
    # N = 1 (or N points all at one place) is a valid scene: the half-extent clamps to MIN_SCENE_HALF_EXTENT, so the
    # normalised positions stay finite and the prediction is finite and >= 0, not a division by zero.
    _, queries = inputs
    scene, _ = random_inputs(1, 1, seed=8)
    with torch.no_grad():
        one = model(scene, queries)
        same_place = model(scene.repeat(5, 1), queries)
    for out in (one, same_place):
        assert out.shape == (40, 3) and bool(torch.isfinite(out).all()) and bool((out >= 0).all())
    assert model.encode(scene).n_tokens == 1 + model.config.registers


def test_torch_export_program_matches_eager_at_other_sizes(model):
    from gi_bench.baselines.export import StandardSignature, example_inputs

    wrapper = StandardSignature(model).eval()
    dyn = torch.export.Dim.DYNAMIC
    program = torch.export.export(wrapper, example_inputs(120, 30), strict=False,
                                  dynamic_shapes={"scene_points": {0: dyn}, "query_points": {0: dyn}})
    scene, queries = example_inputs(201, 17, seed=1)  # N and M stay dynamic: no re-specialisation on the traced sizes
    with torch.no_grad():
        _close(program.module()(scene, queries), wrapper(scene, queries))
