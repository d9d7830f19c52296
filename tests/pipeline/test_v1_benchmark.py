"""The v1 benchmark's test split is the same on every machine: its committed input hashes
(benchmarks/v1/test_inputs.json) hold for a scene regenerated here."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gi_bench import __version__
from gi_bench.dataset.manifest import INPUT_FILE_NAMES, inputs_sha256
from gi_bench.dataset.schema import FORMAT_VERSION
from gi_bench.files import sha256_file
from gi_bench.generators.presets import get_preset

RECORD = Path(__file__).resolve().parents[2] / "benchmarks" / "v1" / "test_inputs.json"


def _record() -> dict:
    return json.loads(RECORD.read_text(encoding="utf-8"))


def test_the_record_covers_the_whole_test_split_and_its_identity_follows_from_its_hashes():
    doc = _record()
    v1 = get_preset("v1")
    assert (doc["preset"], doc["seed"], doc["split"]) == ("v1", 0, "test")
    assert (doc["format_version"], doc["gi_bench_version"]) == (FORMAT_VERSION, __version__), (
        "the format or version changed: regenerate the v1 test split and rerun benchmarks/v1/record_inputs.py")
    assert list(doc["scenes"]) == [f"test_{i:07d}" for _, i in v1.split_scene_indices("test")]
    files = {f"scenes/{sid}/{name}": digest for sid, names in doc["scenes"].items() for name, digest in names.items()}
    assert {name for names in doc["scenes"].values() for name in names} == set(INPUT_FILE_NAMES)
    assert inputs_sha256(files, {"test": list(doc["scenes"])}) == doc["inputs_sha256"]


@pytest.mark.slow
def test_the_first_test_scene_regenerated_here_has_the_recorded_inputs(tmp_path):
    """`gi-bench generate --preset v1 --split test --num-scenes 1` (with references: the view rasters' query rows
    come with them) reproduces the recorded scene, scene points and queries byte for byte; its references may
    differ across machines within their error bars, so they are not compared."""
    from gi_bench.dataset.manifest import Manifest
    from tests.helpers.cli import gi

    out = tmp_path / "v1-test"
    r = gi("generate", "--preset", "v1", "--split", "test", "--num-scenes", 1, "--out", out, "--render-device", "cpu")
    assert r.returncode == 0, r.stderr
    doc = _record()
    sid = next(iter(doc["scenes"]))
    got = {name: sha256_file(out / "scenes" / sid / name) for name in INPUT_FILE_NAMES}
    assert got == doc["scenes"][sid], f"the v1 test split drifted on this machine: {got} != {doc['scenes'][sid]}"
    manifest = Manifest.load(out / "manifest.json")
    assert manifest.inputs_sha256 == inputs_sha256({f"scenes/{sid}/{k}": v for k, v in doc["scenes"][sid].items()},
                                                   {"test": [sid]})
