"""The dataset card (README.md, Hugging Face YAML header) and Croissant metadata (croissant.json) of
`gi-bench publish`: what they say matches the published files, Hugging Face `datasets` and
`mlcroissant` load them offline, and the regenerate command makes the same scenes."""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import shlex
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from helpers.datasets import write_synthetic_dataset

from gi_bench.dataset.card import (
    CARD_NAME,
    COLUMN_DOCS,
    CROISSANT_CONFORMS_TO,
    CROISSANT_NAME,
    LICENSE_ID,
    TABLE_KINDS,
    regenerate_commands,
    size_category,
    write_card,
)
from gi_bench.dataset.layout import GROUND_TRUTH_NAME
from gi_bench.dataset.manifest import Manifest, plain
from gi_bench.dataset.publish import publish_dataset
from gi_bench.files import sha256_file
from gi_bench.generators.presets import get_preset

KIND_FILES = {k.name: k.file_name for k in TABLE_KINDS}


@pytest.fixture(scope="module")
def published(tiny_data, tmp_path_factory) -> Path:
    """The session's tiny dataset (4 scenes, references and views) published: no ground truth."""
    out = tmp_path_factory.mktemp("card") / "public"
    publish_dataset(tiny_data, out)
    return out


@pytest.fixture(scope="module")
def with_truth(tmp_path_factory) -> Path:
    """A small synthetic dataset (real Parquet writers; 2 train and 1 val scene) with its ground truth
    included and its card written in place: every table kind, a few rows each."""
    root = write_synthetic_dataset(tmp_path_factory.mktemp("card-gt") / "data", n_train=2, n_val=1,
                                   scene_points=30, queries=25)
    manifest = Manifest.load(root / "manifest.json")
    manifest.files = {p.relative_to(root).as_posix(): sha256_file(p)
                      for p in sorted((root / "scenes").rglob("*")) if p.is_file()}
    (root / "manifest.json").write_text(manifest.to_json())
    write_card(root)
    return root


def card_header(root: Path) -> dict:
    """The YAML header of the card as Hugging Face's own card reader parses it."""
    hub = pytest.importorskip("huggingface_hub")
    return hub.DatasetCard.load(root / CARD_NAME).data.to_dict()


def files_of(manifest: Manifest, kind: str, split: str) -> list[str]:
    return sorted(rel for rel in manifest.files
                  if rel.endswith("/" + KIND_FILES[kind]) and rel.split("/")[1].startswith(split + "_"))


def test_every_column_of_the_schema_is_documented():
    assert {c for k in TABLE_KINDS for c in k.columns} <= set(COLUMN_DOCS)


@pytest.mark.parametrize(("rows", "category"), [(0, "n<1K"), (999, "n<1K"), (1000, "1K<n<10K"),
                                                (44_428, "10K<n<100K"), (2 * 10**9, "1B<n<10B"),
                                                (10**12, "n>1T")])
def test_size_category_follows_hugging_face_bounds(rows, category):
    assert size_category(rows) == category


@pytest.mark.parametrize("dataset", ["published", "with_truth"])
def test_card_header_globs_match_exactly_the_published_tables(dataset, request):
    root = request.getfixturevalue(dataset)
    manifest = Manifest.load(root / "manifest.json")
    header = card_header(root)
    assert header["license"] == LICENSE_ID and header["task_categories"] and header["pretty_name"]
    configs = {c["config_name"]: c["data_files"] for c in header["configs"]}
    expected_kinds = ["scene_points", "queries"] + (["ground_truth"] if manifest.ground_truth == "included" else [])
    assert list(configs) == expected_kinds
    covered = []
    for kind, entries in configs.items():
        splits = [e["split"] for e in entries]
        assert splits == [s for s in ("train", "val", "test") if manifest.splits.get(s)]
        for entry in entries:
            matched = sorted(p.relative_to(root).as_posix() for p in root.glob(entry["path"]))
            assert matched == files_of(manifest, kind, entry["split"]) and matched
            covered += matched
    parquet = sorted(p.relative_to(root).as_posix() for p in root.rglob("*.parquet"))
    assert sorted(covered) == parquet  # every table file in exactly one config and split
    queries = sum(pq.read_metadata(root / p).num_rows for p in parquet if p.endswith("/queries.parquet"))
    assert header["size_categories"] == [size_category(queries)]


def test_published_card_withholds_the_ground_truth(published):
    manifest = Manifest.load(published / "manifest.json")
    assert manifest.ground_truth == "withheld" and manifest.splits["test"]
    assert not list(published.rglob(GROUND_TRUTH_NAME))
    assert "ground_truth" not in {c["config_name"] for c in card_header(published)["configs"]}
    text = (published / CARD_NAME).read_text(encoding="utf-8")
    assert "withheld" in text and "| test | 1 |" in text
    kinds = {rs["@id"] for rs in json.loads((published / CROISSANT_NAME).read_text())["recordSet"]}
    assert kinds == {"scene_points", "queries"}
    assert manifest.validate(published) == []  # the card and Croissant files are not scene content


def test_publishing_twice_gives_the_same_card_and_croissant_bytes(tiny_data, published, tmp_path):
    again = tmp_path / "again"
    publish_dataset(tiny_data, again)
    for name in (CARD_NAME, CROISSANT_NAME, "manifest.json"):
        assert (again / name).read_bytes() == (published / name).read_bytes(), name


def test_croissant_describes_the_files_and_columns(published):
    doc = json.loads((published / CROISSANT_NAME).read_text(encoding="utf-8"))
    assert doc["conformsTo"] == CROISSANT_CONFORMS_TO and doc["@type"] == "sc:Dataset"
    manifest_object = next(d for d in doc["distribution"] if d["@id"] == "manifest.json")
    assert manifest_object["sha256"] == sha256_file(published / "manifest.json")
    header = {c["config_name"]: [e["path"] for e in c["data_files"]] for c in card_header(published)["configs"]}
    for record_set in doc["recordSet"]:
        kind = next(k for k in TABLE_KINDS if k.name == record_set["@id"])
        file_set = next(d for d in doc["distribution"] if d["@id"] == f"{kind.name}-files")
        assert file_set["includes"] == header[kind.name]  # the same globs as the card
        names = [f["name"] for f in record_set["field"]]
        assert names == ["scene_id", "split", *kind.columns]
        schema = pq.read_schema(next(published.glob(f"scenes/*/{kind.file_name}")))
        for f in record_set["field"][2:]:
            is_float = str(schema.field(f["name"]).type) in ("float", "double")
            assert f["dataType"] == ("sc:Float" if is_float else "sc:Integer")


def _values(value):
    return value.decode() if isinstance(value, bytes) else value


def test_mlcroissant_validates_and_reads_the_published_records(published):
    mlc = pytest.importorskip("mlcroissant")
    ds = mlc.Dataset(jsonld=published / CROISSANT_NAME)
    issues = ds.metadata.ctx.issues
    assert not issues.errors
    # the only warning: no datePublished (the files hold no dates, so two publishes give the same bytes)
    assert all("datePublished" in w for w in issues.warnings), issues.warnings
    for kind in ("scene_points", "queries"):
        first = sorted(published.glob(f"scenes/*/{KIND_FILES[kind]}"))[0]  # mlcroissant reads files in path order
        table = pq.read_table(first).to_pylist()[:300]
        records = list(itertools.islice(ds.records(kind), len(table)))
        assert len(records) == len(table)
        for row, record in zip(table, records, strict=True):
            assert _values(record[f"{kind}/scene_id"]) == first.parent.name
            assert _values(record[f"{kind}/split"]) == first.parent.name.split("_")[0]
            assert {c: record[f"{kind}/{c}"] for c in row} == row


def test_mlcroissant_reads_every_record_of_every_table(with_truth):
    mlc = pytest.importorskip("mlcroissant")
    ds = mlc.Dataset(jsonld=with_truth / CROISSANT_NAME)
    assert not ds.metadata.ctx.issues.errors
    manifest = Manifest.load(with_truth / "manifest.json")
    for kind in TABLE_KINDS:
        by_scene = defaultdict(list)
        for record in ds.records(kind.name):
            sid = _values(record[f"{kind.name}/scene_id"])
            assert _values(record[f"{kind.name}/split"]) == sid.split("_")[0]
            by_scene[sid].append({c: record[f"{kind.name}/{c}"] for c in kind.columns})
        assert sorted(by_scene) == sorted(manifest.scene_ids())
        for sid, rows in by_scene.items():
            assert rows == pq.read_table(with_truth / "scenes" / sid / kind.file_name).to_pylist()


# Loads every (folder, config or data_files) job with Hugging Face `datasets`, offline, and prints per split the
# row count, the column types and a digest of each column (its values in row order)
_HF_SCRIPT = r"""
import hashlib, json, sys
import numpy as np
from datasets import load_dataset

out = []
for root, config, data_files in json.loads(sys.argv[1]):
    if data_files is None:
        d = load_dataset(root, config)
    else:
        d = load_dataset("parquet", data_dir=root, data_files=data_files)
    result = {}
    for split in d:
        table = d[split].with_format("arrow")[:]  # the rows in order, with the features' types
        result[split] = {"rows": d[split].num_rows,
                         "types": {f.name: str(f.type) for f in table.schema},
                         "digests": {c: hashlib.sha256(np.ascontiguousarray(table.column(c).to_numpy()).tobytes())
                                     .hexdigest() for c in table.column_names}}
    out.append(result)
print(json.dumps(out))
"""


def _expected(root: Path, files: list[str]) -> dict:
    """What the loaders must give for `files` concatenated in path (scene-id) order."""
    tables = [pq.read_table(root / f) for f in files]
    cols = tables[0].column_names
    return {"rows": sum(t.num_rows for t in tables),
            "types": {f.name: str(f.type) for f in tables[0].schema},
            "digests": {c: hashlib.sha256(b"".join(t.column(c).to_numpy().tobytes() for t in tables)).hexdigest()
                        for c in cols}}


def test_datasets_loads_every_config_offline(published, with_truth, tmp_path):
    pytest.importorskip("datasets")
    jobs, expected = [], []
    for root in (published, with_truth):
        manifest = Manifest.load(root / "manifest.json")
        for config in card_header(root)["configs"]:
            data_files = {e["split"]: e["path"] for e in config["data_files"]}
            want = {split: _expected(root, files_of(manifest, config["config_name"], split)) for split in data_files}
            jobs += [(str(root), config["config_name"], None), (str(root), None, data_files)]
            expected += [want, want]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "HF_HOME": str(tmp_path / "hf"),
           "HF_DATASETS_CACHE": str(tmp_path / "hf" / "datasets")}
    proc = subprocess.run([sys.executable, "-c", _HF_SCRIPT, json.dumps(jobs)], capture_output=True, text=True,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == expected
    assert Manifest.load(published / "manifest.json").validate(published) == []  # loading wrote nothing there


# --- the regenerate command -------------------------------------------------------------------


def _plan(command: str):
    """(preset, {split: scene ids}, config) that the generate command `command` would make, by the real parser."""
    from gi_bench.cli import build_parser
    from gi_bench.cli.generate import from_args
    from gi_bench.pipeline.generate import plan_scenes

    args = build_parser().parse_args(shlex.split(command)[1:])
    config = from_args(args)
    preset, scenes = plan_scenes(config)
    splits: dict[str, list[str]] = {}
    for s in scenes:
        splits.setdefault(s.split, []).append(s.scene_id)
    return preset, splits, config


def _manifest(preset, pairs, seed=3, ground_truth="withheld") -> Manifest:
    splits: dict[str, list[str]] = {}
    for split, index in pairs:
        splits.setdefault(split, []).append(f"{split}_{index:07d}")
    return Manifest(format_version="1.1", gi_bench_version="0.1.0", preset=preset.name,
                    preset_config=plain(preset.to_dict()), seed=seed, num_scenes=len(pairs), splits=splits,
                    files={}, ground_truth=ground_truth)


def _assert_regenerates(manifest: Manifest):
    commands, why_not = regenerate_commands(manifest)
    assert why_not is None and commands[0].startswith("gi-bench generate --out DIR ")
    preset, splits, config = _plan(commands[0])
    assert splits == {s: ids for s, ids in manifest.splits.items() if ids}
    assert plain(preset.to_dict()) == manifest.preset_config
    assert config.seed == manifest.seed and config.references == (manifest.ground_truth != "none")
    assert (commands[1:] == ["gi-bench publish DIR --out PUBLIC"]) == (manifest.ground_truth == "withheld")
    return commands


def test_the_published_card_names_the_command_that_made_it(published):
    manifest = Manifest.load(published / "manifest.json")
    commands = _assert_regenerates(manifest)
    assert all(c in (published / CARD_NAME).read_text(encoding="utf-8") for c in commands)


def test_regenerate_commands_carry_split_settings_one_split_and_no_references():
    tiny = get_preset("tiny")
    custom = tiny.with_split_settings({"train": {"max_spp": 128, "target_rel_error": 0.05}, "test": {"views": 0}})
    commands = _assert_regenerates(_manifest(custom, custom.scene_indices(6)))
    assert "--split-setting train.max_spp=128" in commands[0] and "--split-setting test.views=0" in commands[0]
    commands = _assert_regenerates(_manifest(tiny, tiny.split_scene_indices("test", 2)))
    assert "--split test" in commands[0]
    commands = _assert_regenerates(_manifest(tiny, tiny.scene_indices(5), ground_truth="none"))
    assert commands[0].endswith("--no-references") and len(commands) == 1
    commands = _assert_regenerates(_manifest(get_preset("small"), get_preset("small").scene_indices(3)))
    assert "--split-setting" not in commands[0]  # the preset's own split settings need no flag


def test_no_command_when_none_makes_the_dataset():
    tiny = get_preset("tiny")
    changed = _manifest(tiny, tiny.scene_indices(4))
    changed.preset_config = {**changed.preset_config, "scene_points": 999}
    assert regenerate_commands(changed)[0] == [] and "differs" in regenerate_commands(changed)[1]
    unknown = _manifest(tiny, tiny.scene_indices(4))
    unknown.preset, unknown.preset_config = "nope", {**unknown.preset_config, "name": "nope"}
    assert regenerate_commands(unknown) == ([], "this gi-bench (publishing it) has no preset 'nope'")
    gap = _manifest(tiny, [("train", 0), ("train", 2), ("val", 1_000_000), ("test", 1_100_000)])
    assert regenerate_commands(gap)[0] == []


def test_a_failing_card_leaves_nothing_half_written(tiny_data, tmp_path, monkeypatch):
    import gi_bench.dataset.publish as publish_module

    def broken(root):
        (Path(root) / CARD_NAME).write_text("half")
        raise OSError("disk full")

    monkeypatch.setattr(publish_module, "write_card", broken)
    with pytest.raises(OSError, match="disk full"):
        publish_dataset(tiny_data, tmp_path / "public")
    assert not (tmp_path / "public").exists() and not list(tmp_path.iterdir())
