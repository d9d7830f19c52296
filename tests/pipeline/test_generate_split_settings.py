"""`generate` honours each split's reference settings (`Preset.settings(split)`): a split's override changes that
split's references, surface queries and views, and nothing of the other splits."""

from __future__ import annotations

import dataclasses
import json

import pytest

from gi_bench.dataset.io import read_ground_truth, read_query_table
from gi_bench.generators import presets
from gi_bench.pipeline.generate import GenerateConfig, generate_scene_task

TRAIN = {"target_rel_error": 0.3, "min_spp": 4, "max_spp": 16, "query_points": 1024, "views": 0}


@pytest.fixture
def split_preset(monkeypatch):
    """tiny with a cheap train split, registered under its own name (in this process only)."""
    preset = dataclasses.replace(presets.PRESETS["tiny"], name="tiny-split", split_settings={"train": TRAIN})
    monkeypatch.setitem(presets.PRESETS, preset.name, preset)
    return preset


@pytest.mark.slow
def test_each_split_is_rendered_at_its_own_settings(split_preset, tmp_path):
    out = tmp_path / "data"
    (out / "scenes").mkdir(parents=True)
    config = GenerateConfig(out=out, preset=split_preset.name, num_scenes=4, render_device="cpu")
    metas = {}
    for split, index in (("train", 0), ("val", 1_000_000)):
        result = generate_scene_task(config, split, index)
        folder = out / "scenes" / result.scene_id
        metas[split] = (json.loads((folder / "meta.json").read_text()), folder)

    meta, folder = metas["train"]
    assert meta["references"]["split_settings"] == dataclasses.asdict(split_preset.settings("train"))
    assert meta["references"]["views_requested"] == 0 and meta["views"] == []
    assert not (folder / "views").exists()
    gt = read_ground_truth(folder / "ground_truth.parquet")
    assert len(read_query_table(folder / "queries.parquet").query_id) == len(gt["query_id"]) <= TRAIN["query_points"]
    assert int(gt["spp"].max()) <= TRAIN["max_spp"] and int(gt["spp"].min()) >= TRAIN["min_spp"]

    meta, folder = metas["val"]
    tiny = presets.PRESETS["tiny"]
    assert meta["references"]["split_settings"] == dataclasses.asdict(tiny.settings("val"))
    assert len(meta["views"]) == tiny.views and (folder / "views" / "view_00.json").exists()
    gt = read_ground_truth(folder / "ground_truth.parquet")
    assert int(gt["spp"].max()) > TRAIN["max_spp"]  # the val split keeps the preset's precise settings


def test_split_setting_flag_overrides_one_split_and_is_part_of_the_dataset(tmp_path):
    """`--split-setting SPLIT.FIELD=VALUE` lays a value over the preset's split settings; the dataset records it,
    so a resume without it is refused; bad fields and values are one-line usage errors that write nothing."""
    from gi_bench.dataset.manifest import Manifest
    from tests.helpers.cli import gi

    out = tmp_path / "d"
    r = gi("generate", "--out", out, "--num-scenes", 3, "--no-references", "--split-setting", "val.query_points=300",
           "--split-setting", "val.views=0")
    assert r.returncode == 0, r.stderr
    manifest = Manifest.load(out / "manifest.json")
    assert manifest.preset == "tiny"
    assert manifest.preset_config["split_settings"] == {"val": {"query_points": 300, "views": 0}}
    queries = {sid: len(read_query_table(out / "scenes" / sid / "queries.parquet").query_id)
               for sid in manifest.scene_ids()}
    tiny = presets.PRESETS["tiny"]
    assert queries == {"train_0000000": tiny.query_points, "val_1000000": 300, "test_1100000": tiny.query_points}

    again = gi("generate", "--out", out, "--num-scenes", 3, "--no-references")
    assert again.returncode == 2 and "a different definition of preset 'tiny'" in again.stderr

    for flag, needle in (("val.spp=3", "unknown keys ['spp']"), ("dev.views=0", "unknown split 'dev'"),
                         ("train.max_spp=8", "max_spp (8) must be >= min_spp (16)"),
                         ("test.target_rel_error=2", "target_rel_error must be a number in (0, 1)"),
                         ("train.views=1.5", "views must be an integer >= 0"),
                         ("train.max_spp=x", "must be a number"), ("train=3", "expected SPLIT.FIELD=VALUE")):
        bad = gi("generate", "--out", tmp_path / "bad", "--no-references", "--split-setting", flag)
        assert bad.returncode == 2 and "Traceback" not in bad.stderr, bad.stderr
        lines = bad.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], lines
        assert not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_train_works_unchanged_on_a_cheap_train_split(tmp_path):
    """A train split with noisy references and no views (the cheap budget) trains like any other, views asked for
    or not; val keeps its views and precise references."""
    from tests.helpers.cli import gi

    data = tmp_path / "d"
    cheap = ["--split-setting", "train.views=0", "--split-setting", "train.target_rel_error=0.3",
             "--split-setting", "train.min_spp=4", "--split-setting", "train.max_spp=16"]
    r = gi("generate", "--out", data, "--num-scenes", 3, *cheap)
    assert r.returncode == 0, r.stderr
    train_meta = json.loads((data / "scenes" / "train_0000000" / "meta.json").read_text())
    assert train_meta["views"] == [] and train_meta["references"]["spp_max"] <= 16
    assert json.loads((data / "scenes" / "val_1000000" / "meta.json").read_text())["views"]
    for extra in ([], ["--include-views"]):
        out = tmp_path / f"run{len(extra)}" / "model.pt"
        t = gi("train", "--data", data, "--model", "lte", "--preset", "tiny", "--steps", 2, "--out", out,
               "--device", "cpu", "--val-every", 2, "--queries-per-scene", 512, *extra)
        assert t.returncode == 0, t.stderr
        rows = (out.parent / "log.csv").read_text().strip().splitlines()
        assert rows[-1].split(",")[0] == "2" and rows[-1].split(",")[4] != ""  # step 2 with a val loss


def test_one_split_is_byte_identical_to_the_same_scenes_of_a_full_run(tiny_data, tmp_path):
    """`generate --split test` makes the test split alone: the same scene folders, file for file, as the full
    dataset's; `--num-scenes` then counts that split's scenes; a bad split or too many scenes of a preset that
    fixes its split sizes is a one-line usage error that writes nothing."""
    from gi_bench.dataset.manifest import Manifest
    from tests.helpers.cli import gi

    out = tmp_path / "test-only"
    r = gi("generate", "--out", out, "--preset", "tiny", "--split", "test")
    assert r.returncode == 0, r.stderr
    manifest = Manifest.load(out / "manifest.json")
    assert manifest.scene_ids() == ["test_1100000"]
    full = Manifest.load(tiny_data / "manifest.json")
    mine, theirs = (json.loads(m.to_json()) for m in (manifest, full))
    assert mine["files"] == {k: v for k, v in theirs["files"].items() if k.startswith("scenes/test_1100000/")}
    assert mine["splits"]["test"] == theirs["splits"]["test"] and not mine["splits"].get("train")
    folder, reference = out / "scenes" / "test_1100000", tiny_data / "scenes" / "test_1100000"
    names = sorted(p.relative_to(reference).as_posix() for p in reference.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())
    for name in names:
        assert (folder / name).read_bytes() == (reference / name).read_bytes(), name
    # the split's identity is the same in both, so a submission made on the full dataset's test split is one for
    # the test-only dataset too (the whole datasets' inputs_sha256 and scene counts differ)
    assert manifest.split_inputs_sha256 == {"test": full.split_inputs_sha256["test"]}
    assert manifest.inputs_sha256 != full.inputs_sha256
    sub = tmp_path / "sub"
    e = gi("evaluate", "constant", "--data", tiny_data, "--split", "test", "--out", sub, "--no-score")
    assert e.returncode == 0, e.stderr
    named = json.loads((sub / "submission.json").read_text())["dataset"]
    assert named["inputs_sha256"] == full.split_inputs_sha256["test"] and named["num_scenes"] == 4
    v = gi("validate", sub, "--data", out)
    assert v.returncode == 0, v.stdout + v.stderr

    for args, needle in ((["--split", "dev"], "unknown split 'dev'; pass --split with one of train, val, test"),
                         (["--preset", "v1", "--split", "test", "--num-scenes", "65"],
                          "fixes its test split at 64 scenes, asked for 65")):
        bad = gi("generate", "--out", tmp_path / "bad", "--no-references", *args)
        assert bad.returncode == 2 and "Traceback" not in bad.stderr, bad.stderr
        lines = bad.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], lines
        assert not (tmp_path / "bad").exists()
