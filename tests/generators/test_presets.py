"""Presets: registry, did-you-mean, disjoint split ranges, split allocation, published scale."""

import itertools

import pytest

from gi_bench.generators.presets import PRESETS, SPLITS, UnknownPresetError, get_preset


def test_registry_and_hint():
    assert set(PRESETS) == {"tiny", "small", "paper", "mega"}
    with pytest.raises(UnknownPresetError, match="did you mean 'small'"):
        get_preset("smal")
    with pytest.raises(UnknownPresetError, match="choose one of: tiny, small, paper, mega"):
        get_preset("zzzz")


@pytest.mark.parametrize("name", list(PRESETS))
def test_split_ranges_are_disjoint_and_scene_indices_respect_them(name):
    p = get_preset(name)
    for a, b in itertools.combinations(SPLITS, 2):
        (a0, a1), (b0, b1) = p.split_ranges[a], p.split_ranges[b]
        assert a1 <= b0 or b1 <= a0, f"{a} and {b} overlap"
    pairs = p.scene_indices(p.num_scenes)
    assert len(pairs) == p.num_scenes == len({i for _, i in pairs})
    for split, i in pairs:
        lo, hi = p.split_ranges[split]
        assert lo <= i < hi


def test_split_counts():
    p = get_preset("small")
    assert p.split_counts(0) == {"train": 0, "val": 0, "test": 0}
    assert p.split_counts(2) == {"train": 2, "val": 0, "test": 0}
    assert p.split_counts(3) == {"train": 1, "val": 1, "test": 1}
    c = p.split_counts(100)
    assert sum(c.values()) == 100 and c["val"] == c["test"] == 10
    # the first validation scene is the same whatever the dataset size
    first_val = [i for s, i in p.scene_indices(10) if s == "val"][0]
    assert first_val == [i for s, i in p.scene_indices(300) if s == "val"][0]
    with pytest.raises(ValueError):
        p.split_counts(-1)


def test_published_scale_and_ci_scale():
    paper = get_preset("paper")
    assert paper.scene_points == 20_000 and paper.query_points == 2_097_152 == 256 * 256 * 32
    assert 13_000 <= paper.num_scenes <= 15_000
    tiny = get_preset("tiny")
    assert tiny.num_scenes <= 8 and tiny.query_points <= 10_000
    assert get_preset("mega").glossy and get_preset("mega").detail > 0
