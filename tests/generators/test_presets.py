"""Presets: registry, did-you-mean, disjoint split ranges, split allocation, published scale."""

import itertools

import pytest

from gi_bench.generators.presets import PRESETS, SPLITS, UnknownPresetError, get_preset


def test_registry_and_hint():
    assert set(PRESETS) == {"tiny", "small", "v1", "paper", "mega"}
    with pytest.raises(UnknownPresetError, match="did you mean 'small'"):
        get_preset("smal")
    with pytest.raises(UnknownPresetError, match="choose one of: tiny, small, v1, paper, mega"):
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


@pytest.mark.parametrize("name", list(PRESETS))
def test_split_settings_default_to_the_presets_own(name):
    p = get_preset(name)
    for split in SPLITS:
        s = p.settings(split)
        expected = p.split_settings.get(split, {})
        for key, flat in (("target_rel_error", p.reference_target_rel_error), ("min_spp", p.reference_min_spp),
                          ("max_spp", p.reference_max_spp), ("query_points", p.query_points), ("views", p.views),
                          ("view_width", p.view_width), ("view_height", p.view_height),
                          ("view_pt_spp", p.view_pt_spp)):
            assert getattr(s, key) == expected.get(key, flat), (split, key)
        assert 0 < s.target_rel_error < 1 and 2 <= s.min_spp <= s.max_spp and s.query_points >= 1 and s.views >= 0


def test_split_settings_override_one_split_and_refuse_unknown_names():
    import dataclasses

    tiny = get_preset("tiny")
    p = dataclasses.replace(tiny, split_settings={"train": {"views": 0, "max_spp": 64, "query_points": 1024}})
    assert (p.settings("train").views, p.settings("train").max_spp, p.settings("train").query_points) == (0, 64, 1024)
    assert p.settings("train").target_rel_error == tiny.reference_target_rel_error
    assert p.settings("val") == tiny.settings("val")
    assert p.to_dict()["split_settings"] == {"train": {"views": 0, "max_spp": 64, "query_points": 1024}}
    with pytest.raises(ValueError, match="unknown split 'dev'"):
        dataclasses.replace(tiny, split_settings={"dev": {"views": 0}})
    with pytest.raises(ValueError, match="unknown keys \\['spp'\\]"):
        dataclasses.replace(tiny, split_settings={"train": {"spp": 4}})
    with pytest.raises(ValueError, match="unknown split"):
        tiny.settings("dev")


@pytest.mark.parametrize("name", ["small", "paper", "mega", "v1"])
def test_built_in_budgets_cheap_train_references_precise_evaluation(name):
    """Train: 12 % target, at most 256 spp, no views; val/test: the preset's precise target and views,
    fewer surface queries (docs/scenes.md, "Reference budgets per split")."""
    p = get_preset(name)
    train, val, test = (p.settings(s) for s in SPLITS)
    assert (train.target_rel_error, train.views) == (0.12, 0)
    assert train.max_spp == (128 if name == "v1" else 256)
    assert train.query_points == (8_192 if name == "v1" else p.query_points)
    assert val == test
    assert (val.target_rel_error, val.max_spp, val.views) == (p.reference_target_rel_error, p.reference_max_spp,
                                                              p.views)
    assert val.target_rel_error <= 0.05 and val.views > 0
    assert val.query_points < p.query_points or name == "v1"
    assert get_preset("paper").settings("test").query_points == 131_072


def test_tiny_keeps_one_setting_for_every_split():
    """The CI/demo preset is already cheap: its splits share the preset's values."""
    tiny = get_preset("tiny")
    assert tiny.split_settings == {} and tiny.settings("train") == tiny.settings("test")


def test_v1_fixes_its_splits_and_their_settings():
    """The v1 benchmark: 2,000 / 32 / 64 scenes, 20,000 scene points, 1-3 rooms with daylight; val/test at a 5 %
    target with 2 views; its splits can be made one at a time (`split_scene_indices`), the same scenes a full
    run makes."""
    v1 = get_preset("v1")
    assert v1.split_counts(v1.num_scenes) == {"train": 2_000, "val": 32, "test": 64}
    assert v1.scene_points == 20_000 and (v1.min_rooms, v1.max_rooms) == (1, 3) and v1.exterior_emitter
    test = v1.settings("test")
    assert test.target_rel_error <= 0.05 and test.views == 2 and test.query_points >= 16_384
    full = v1.scene_indices(v1.num_scenes)
    for split in SPLITS:
        assert v1.split_scene_indices(split) == [(s, i) for s, i in full if s == split]
    assert v1.split_scene_indices("test", 3) == full[2_032:2_035]
    with pytest.raises(ValueError, match="fixes its test split at 64 scenes, asked for 65"):
        v1.split_scene_indices("test", 65)
    with pytest.raises(ValueError, match="unknown split"):
        v1.split_scene_indices("dev")
    # a smaller dataset keeps the proportions, with at least one val and test scene
    assert v1.split_counts(100) == {"train": 96, "val": 1, "test": 3}
    assert v1.split_counts(1048) == {"train": 1_000, "val": 16, "test": 32}
    # without fixed sizes a split is bounded by its index range only
    small = get_preset("small")
    assert small.split_scene_indices("val", 50)[-1] == ("val", 1_000_049)
    with pytest.raises(ValueError, match="holds at most"):
        small.split_scene_indices("val", 100_001)


def test_split_sizes_must_cover_every_split_and_sum_to_num_scenes():
    import dataclasses

    with pytest.raises(ValueError, match="split_sizes must give every split"):
        dataclasses.replace(get_preset("v1"), num_scenes=10)
    with pytest.raises(ValueError, match="split_sizes must give every split"):
        dataclasses.replace(get_preset("tiny"), split_sizes={"train": 4})
