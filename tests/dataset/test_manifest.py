"""Manifest, scene meta and run log records: JSON round trips and validate() reporting every problem."""

import hashlib

import pytest

from gi_bench.dataset.layout import SCENE_FILES
from gi_bench.dataset.manifest import (
    FileRecord,
    Manifest,
    PointStats,
    RunLog,
    RunRecord,
    SceneMeta,
    SceneRun,
)
from gi_bench.dataset.schema import FORMAT_VERSION
from gi_bench.errors import UsageError


def _dataset(root, scene_ids=("train_0000000", "val_1000000")):
    """A fake dataset on disk with a matching manifest."""
    files = {}
    splits = {}
    for sid in scene_ids:
        splits.setdefault(sid.split("_")[0], []).append(sid)
        for name in SCENE_FILES:
            path = root / "scenes" / sid / name
            path.parent.mkdir(parents=True, exist_ok=True)
            data = f"{sid}/{name}".encode()
            path.write_bytes(data)
            files[f"scenes/{sid}/{name}"] = hashlib.sha256(data).hexdigest()
    return Manifest(
        format_version=FORMAT_VERSION, gi_bench_version="0.1.0", preset="tiny",
        preset_config={"name": "tiny", "num_scenes": 4}, seed=0, num_scenes=len(scene_ids),
        splits=splits, files=files,
    )


def test_round_trip_is_byte_stable(tmp_path):
    m = _dataset(tmp_path)
    text = m.to_json()
    again = Manifest.from_json(text)
    assert again == m
    assert again.to_json() == text
    assert m.validate(tmp_path) == []


def test_validate_catches_tampered_and_missing_files(tmp_path):
    m = _dataset(tmp_path)
    (tmp_path / "scenes/train_0000000/queries.parquet").write_bytes(b"tampered")
    (tmp_path / "scenes/val_1000000/scene.usdc").unlink()
    (tmp_path / "scenes/val_1000000/extra.bin").write_bytes(b"x")
    problems = m.validate(tmp_path)
    assert any("scenes/train_0000000/queries.parquet has sha256" in p for p in problems)
    assert any("scenes/val_1000000/scene.usdc is missing" in p for p in problems)
    assert any("extra.bin is on disk but not in the manifest" in p for p in problems)
    assert len(problems) == 3
    # scratch folders are ignored
    (tmp_path / "scenes/.tmp-train_0000001-1").mkdir()
    assert len(m.validate(tmp_path)) == 3


def test_validate_reports_every_structural_problem(tmp_path):
    m = _dataset(tmp_path)
    m.format_version = "0.0"
    m.seed = -1
    m.splits["bogus"] = ["bogus_0000001"]
    m.splits["test"] = ["train_0000000"]
    m.files["scenes/train_0000000/scene.usdc"] = "XYZ"
    del m.files["scenes/val_1000000/meta.json"]
    m.files["../outside"] = "0" * 64
    problems = m.validate()
    text = "\n".join(problems)
    for needle in ("format version", "seed", "unknown split 'bogus'", "is listed under split 'test'",
                   "more than once", "num_scenes", "not 64 lowercase hex", "no sha256 for scenes/val_1000000/meta.json",
                   "'../outside' is not a relative POSIX path"):
        assert needle in text, needle


def test_from_json_rejects_non_manifests():
    with pytest.raises(UsageError, match="not valid JSON"):
        Manifest.from_json("{nope")
    with pytest.raises(UsageError, match="missing"):
        Manifest.from_json('{"format_version": "1.0"}')
    with pytest.raises(UsageError, match="not a JSON object"):
        Manifest.from_json("[]")


def _meta():
    return SceneMeta(
        scene_id="train_0000003", split="train", index=3, preset="tiny", seed=0, gi_bench_version="0.1.0",
        format_version=FORMAT_VERSION, rooms=1, triangles=12, meshes=1,
        lights={"rect": 1, "disk": 0, "sphere": 0, "distant": 0}, emissive_meshes=0, any_glossy=False,
        bounds={"min": [0.0, 0.0, 0.0], "max": [1.0, 2.0, 3.0]},
        scene_points=PointStats(10, 12, 2, 9, 1), queries=PointStats(20, 20, 0, 20, 0),
        room_lights=[{"room": 0, "kind": "room", "lights_on": True, "lights": 1}],
        files={n: FileRecord("a" * 64, 10) for n in SCENE_FILES if n != "meta.json"},
    )


def test_scene_meta_round_trip_and_validate():
    meta = _meta()
    text = meta.to_json()
    assert SceneMeta.from_json(text) == meta
    assert meta.validate() == []
    assert meta.num_lights == 1
    meta.scene_id = "train_0000004"
    meta.queries = PointStats(20, 10, 0, 20, 0)
    meta.files.pop("scene.usdc")
    problems = meta.validate()
    assert len(problems) == 3, problems


def test_run_log_round_trip_and_scene_times():
    rec1 = RunRecord("a", "t0", "t1", "completed", "h", 1, "local", 1, "tiny", 0, 2, False, "0.1.0", 1.0,
                     {"train_0000000": SceneRun("generated", 0.5), "train_0000001": SceneRun("generated", 0.7)})
    rec2 = RunRecord("b", "t2", "t3", "completed", "h", 2, "local", 2, "tiny", 0, 2, False, "0.1.0", 1.0,
                     {"train_0000000": SceneRun("skipped", 0.0), "train_0000001": SceneRun("generated", 0.9)})
    log = RunLog(runs=[rec1, rec2])
    again = RunLog.from_json(log.to_json())
    assert again == log
    assert again.validate() == []
    assert again.scene_times() == {"train_0000000": 0.5, "train_0000001": 0.9}
    again.runs[0].status = "weird"
    assert len(again.validate()) == 1


@pytest.mark.parametrize("text", ["[" * 100000 + "]" * 100000, '{"format_version": ' + "9" * 5000 + "}"])
def test_regression_a_deeply_nested_or_huge_integer_manifest_is_a_usage_error(tmp_path, text):
    from gi_bench.dataset.manifest import Manifest
    from gi_bench.errors import UsageError

    path = tmp_path / "manifest.json"
    path.write_text(text)
    with pytest.raises(UsageError, match="manifest"):
        Manifest.load(path)


def test_views_expect_path_traced_files_by_the_splits_own_setting():
    """A split whose override sets view_pt_spp 0 has views without _pt images; the other splits have them."""
    from gi_bench.dataset.layout import GROUND_TRUTH_NAME, view_file_names

    config = {"name": "tiny", "view_pt_spp": 16, "split_settings": {"train": {"view_pt_spp": 0}}}
    splits = {"train": ["train_0000000"], "val": ["val_1000000"]}
    files = {}
    for sid, kinds in (("train_0000000", ("json", "exr", "png")),
                       ("val_1000000", ("json", "exr", "png", "pt_exr", "pt_png"))):
        for name in (*SCENE_FILES, GROUND_TRUTH_NAME, *(view_file_names("view_00")[k] for k in kinds)):
            files[f"scenes/{sid}/{name}"] = "0" * 64
    m = Manifest(format_version=FORMAT_VERSION, gi_bench_version="0.1.0", preset="tiny", preset_config=config,
                 seed=0, num_scenes=2, splits=splits, files=files, ground_truth="included",
                 views={"train_0000000": ["view_00"], "val_1000000": ["view_00"]})
    assert m.validate() == []
    flat = Manifest(**{**m.__dict__, "preset_config": {"name": "tiny", "view_pt_spp": 16}})
    assert flat.validate() == ["no sha256 for scenes/train_0000000/views/view_00_pt.exr",
                               "no sha256 for scenes/train_0000000/views/view_00_pt.png"]


def _scene_refs(kept, spp_total, median, p95):
    return {"queries_kept": kept, "spp_total": spp_total, "rel_error_median": median, "rel_error_p95": p95}


def test_references_summary_pools_a_splits_scenes():
    from gi_bench.dataset.manifest import references_summary

    settings = {"target_rel_error": 0.12, "max_spp": 256}
    s = references_summary(settings, [_scene_refs(100, 9000, 0.08, 0.19), _scene_refs(50, 4000, 0.06, 0.31),
                                      _scene_refs(70, 5000, 0.07, 0.22)])
    assert s == {"settings": settings, "scenes": 3, "queries": 220, "samples": 18000, "rel_error_median": 0.07,
                 "rel_error_p95": 0.22, "rel_error_p95_max": 0.31}
    assert references_summary(settings, [])["scenes"] == 0


def test_validate_checks_the_reference_summaries(tmp_path):
    from gi_bench.dataset.manifest import references_summary

    m = _dataset(tmp_path)
    one = references_summary({"target_rel_error": 0.1}, [_scene_refs(10, 100, 0.05, 0.1)])
    assert m.validate(tmp_path) == []
    summarized = Manifest(**{**m.__dict__, "references": {"train": one}})
    assert summarized.validate() == ["references summarizes splits but ground_truth is 'none'"]
    bad = Manifest(**{**m.__dict__, "ground_truth": "withheld",
                      "references": {"train": {**one, "scenes": 2}, "test": one, "val": {"scenes": 1}}})
    assert bad.validate() == [
        "references summarizes split 'test', which splits does not list",
        "references of split 'train' counts 2 scenes, splits lists 1",
        "references of split 'val' lacks settings, queries, samples, rel_error_median, rel_error_p95, "
        "rel_error_p95_max",
    ]
    assert Manifest.from_json(summarized.to_json()).references == {"train": one}
    text = m.to_json()
    assert '  "references": {},\n' in text
    old = Manifest.from_json(text.replace('  "references": {},\n', ""))  # written before the field existed
    assert old.references == {} and old.validate(tmp_path) == []
