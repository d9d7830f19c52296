"""Tests of RenderFormerConfig: presets, dict round trip, every-problem validation, and the analytic score-matrix
size checked against the figures quoted in BACKGROUND.md."""

from __future__ import annotations

import dataclasses

import pytest

from gi_bench.baselines.renderformer import (
    PRESETS,
    RenderFormerBaseline,
    RenderFormerConfig,
    RenderFormerConfigError,
    attention_score_bytes,
    token_count,
)
from gi_bench.errors import UsageError

MIB = 2**20


def test_paper_preset_has_the_published_sizes():
    c = RenderFormerConfig.preset("paper")
    assert (c.encoder_layers, c.width, c.heads, c.registers, c.decoder_layers) == (12, 768, 6, 16, 6)
    assert c.qk_norm and c.ffn_hidden == 4 * 768
    assert c.validate() == []
    assert RenderFormerConfig.preset("default") == c  # what the model registry builds by default


def test_tiny_preset_is_small_and_valid():
    c = RenderFormerConfig.preset("tiny")
    assert c.width == 64 and c.registers == 4 and 2 <= c.encoder_layers <= 3
    assert c.rope_pairs_per_axis >= 4  # enough rotary frequencies to resolve positions (see the preset comment)
    assert c.validate() == []
    assert c.rope_pairs_per_axis >= 1


def test_presets_is_an_explicit_dict_shared_by_the_class():
    assert set(PRESETS) == {"paper", "default", "tiny"}
    assert RenderFormerConfig.PRESETS is PRESETS
    with pytest.raises(dataclasses.FrozenInstanceError):
        PRESETS["tiny"].width = 8  # type: ignore[misc]


def test_unknown_preset_suggests_the_closest_name():
    with pytest.raises(RenderFormerConfigError, match=r"'tiy'.*did you mean 'tiny'.*paper"):
        RenderFormerConfig.preset("tiy")
    # A UsageError for the CLI and a ValueError for the model registry.
    assert issubclass(RenderFormerConfigError, UsageError) and issubclass(RenderFormerConfigError, ValueError)


@pytest.mark.parametrize("name", ["paper", "tiny"])
def test_dict_round_trip(name):
    c = dataclasses.replace(RenderFormerConfig.preset(name), attention="math", query_chunk=17)
    d = c.to_dict()
    assert d["attention"] == "math"  # the kernel is recorded with the config
    assert RenderFormerConfig.from_dict(d) == c


def test_from_dict_missing_keys_take_the_published_defaults():
    assert RenderFormerConfig.from_dict({"width": 96, "heads": 4}) == dataclasses.replace(
        RenderFormerConfig(), width=96, heads=4)


def test_from_dict_names_unknown_keys_with_suggestions():
    with pytest.raises(RenderFormerConfigError, match=r"'widht' \(did you mean 'width'\?\).*'colour'"):
        RenderFormerConfig.from_dict({"widht": 64, "colour": 1})
    with pytest.raises(RenderFormerConfigError, match="must be a dict"):
        RenderFormerConfig.from_dict([("width", 64)])


def test_validate_lists_every_problem():
    bad = dataclasses.replace(RenderFormerConfig(), width=100, heads=3, encoder_layers=0, registers=-1,
                              attention="flash", query_chunk=1.5, rope_min_freq=8.0, rope_max_freq=2.0,
                              qk_norm="yes")
    problems = bad.validate()
    text = " | ".join(problems)
    for needle in ("width (100) must be divisible by heads (3)", "encoder_layers must be >= 1",
                   "registers must be >= 0", "attention must be one of math, efficient", "query_chunk must be an int",
                   "rope_min_freq (8.0) must not exceed", "qk_norm must be true or false"):
        assert needle in text, (needle, problems)
    assert len(problems) == 7
    with pytest.raises(RenderFormerConfigError, match="invalid RenderFormer config: .*flash.*divisible"):
        RenderFormerBaseline(bad)


def test_validate_rejects_heads_too_narrow_for_3d_rope():
    problems = dataclasses.replace(RenderFormerConfig(), width=16, heads=4).validate()
    assert len(problems) == 1 and "head width width/heads = 4 must be >= 6" in problems[0]
    problems = dataclasses.replace(RenderFormerConfig(), width=14, heads=2).validate()
    assert len(problems) == 1 and "must be even" in problems[0]


def test_score_bytes_match_the_quoted_renderformer_figures():
    # BACKGROUND.md: batch 1, 6 heads, bf16: 4,096 tokens ≈ 194 MiB per layer, 8,192 ≈ 771 MiB (with 16 registers).
    paper = RenderFormerConfig.preset("paper")
    assert token_count(paper, 4096) == 4112
    assert attention_score_bytes(paper, token_count(paper, 4096), 2) / MIB == pytest.approx(194, abs=0.5)
    assert attention_score_bytes(paper, token_count(paper, 8192), 2) / MIB == pytest.approx(771, abs=0.5)
    # Exactly quadratic in tokens, linear in heads and element size.
    tiny = RenderFormerConfig.preset("tiny")
    assert attention_score_bytes(tiny, 2000) == 4 * attention_score_bytes(tiny, 1000) == 4 * tiny.heads * 1000**2 * 4
    with pytest.raises(ValueError):
        attention_score_bytes(tiny, -1)
