"""Serialized patch attention: full attention when one patch holds everything, per-cloud padding, no mixing."""

import pytest
import torch

from gi_bench.baselines.lte.ptv3 import SerializedAttention, make_level


def level_of(counts, seed=0, extent=20):
    g = torch.Generator().manual_seed(seed)
    n = sum(counts)
    grid = torch.randint(0, extent, (n, 3), generator=g)
    batch = torch.repeat_interleave(torch.arange(len(counts)), torch.tensor(counts))
    return make_level(grid.float(), grid, batch, len(counts), ["z", "hilbert"]), g


def full_attention(attn: SerializedAttention, feat: torch.Tensor) -> torch.Tensor:
    """softmax(q kᵀ / √d) v per head over all rows, then the output projection, written out directly."""
    n, c = feat.shape
    h = attn.heads
    q, k, v = attn.qkv(feat).view(n, 3, h, c // h).unbind(1)  # [n, H, D] each
    scores = torch.einsum("ihd,jhd->hij", q, k) / (c // h) ** 0.5
    out = torch.einsum("hij,jhd->ihd", torch.softmax(scores, -1), v).reshape(n, c)
    return attn.proj(out)


@pytest.mark.parametrize(("channels", "heads"), [(8, 1), (16, 4)])
def test_one_patch_holding_all_points_is_full_attention(channels, heads):
    torch.manual_seed(0)
    level, g = level_of([37])
    attn = SerializedAttention(channels, heads, patch_size=64)
    feat = torch.randn(37, channels, generator=g)
    for order in (0, 1):
        torch.testing.assert_close(attn(feat, level, order), full_attention(attn, feat), rtol=1e-5, atol=1e-5)


def test_cloud_smaller_than_a_patch_is_padded_to_full_attention_of_that_cloud():
    torch.manual_seed(0)
    level, g = level_of([5, 40])  # patch 16: cloud A (5 points) is one padded patch, B is 3 patches (last padded)
    attn = SerializedAttention(8, 2, patch_size=16)
    feat = torch.randn(45, 8, generator=g)
    out = attn(feat, level, 0)
    index, valid = level.patches(0, 16)
    assert valid is not None and index.shape == (1 + 3, 16) and int(valid.sum()) == 45
    torch.testing.assert_close(out[:5], full_attention(attn, feat[:5]), rtol=1e-5, atol=1e-5)
    # every point belongs to exactly one patch slot
    assert sorted(index[valid].tolist()) == list(range(45))


def test_two_clouds_in_one_packed_batch_do_not_mix():
    torch.manual_seed(0)
    level, g = level_of([30, 50])
    attn = SerializedAttention(8, 2, patch_size=64)  # one patch per cloud would mix them if cut globally
    feat = torch.randn(80, 8, generator=g)
    out = attn(feat, level, 1)
    feat2 = feat.clone()
    feat2[30:] = torch.randn(50, 8, generator=g)
    out2 = attn(feat2, level, 1)
    assert torch.equal(out[:30], out2[:30])
    assert not torch.allclose(out[30:], out2[30:])
    torch.testing.assert_close(out[:30], full_attention(attn, feat[:30]), rtol=1e-5, atol=1e-5)


def test_patches_follow_the_serialization_order():
    level, _ = level_of([100])
    index, valid = level.patches(0, 25)
    assert valid is None and index.shape == (4, 25)
    codes = level.codes[0][index.reshape(-1)]
    assert bool((codes[1:] >= codes[:-1]).all())
