"""`gi-bench publish`: a dataset copy with every ground truth withheld, checked and atomic."""

import json
import subprocess
import sys

import pytest

from gi_bench.dataset.layout import GROUND_TRUTH_NAME
from gi_bench.dataset.manifest import Manifest, SceneMeta
from gi_bench.dataset.publish import PUBLIC_VIEW_KEYS, publish_dataset
from gi_bench.errors import UsageError
from gi_bench.files import sha256_file
from gi_bench.generators.presets import get_preset
from gi_bench.pipeline.generate import GenerateConfig, generate_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("pub") / "data"
    generate_dataset(GenerateConfig(out=out, preset="tiny", num_scenes=3, seed=1))
    return out


def test_publish_withholds_ground_truth_and_keeps_the_rest(dataset, tmp_path):
    src = Manifest.load(dataset / "manifest.json")
    assert src.ground_truth == "included"
    report = publish_dataset(dataset, tmp_path / "public")
    public = tmp_path / "public"
    views = sum(len(v) for v in src.views.values())
    assert views == 3 * get_preset("tiny").views
    # per scene its ground truth; per view its EXR, PNG and path-traced pair (the JSON stays, rewritten)
    assert report.withheld_files == 3 + 4 * views and report.state == "withheld"
    assert not list(public.rglob(GROUND_TRUTH_NAME))
    assert sorted(p.name for p in public.rglob("views/*")) == sorted(f"{v}.json" for vs in src.views.values()
                                                                     for v in vs)
    for view_json in public.rglob("views/*.json"):
        record = json.loads(view_json.read_text())
        assert record["withheld"] is True and set(record) <= {*PUBLIC_VIEW_KEYS, "files", "withheld"}
    assert not (public / "run.json").exists()
    manifest = Manifest.load(public / "manifest.json")
    assert manifest.ground_truth == "withheld"
    assert manifest.validate(public) == []
    for rel, digest in src.files.items():
        if rel.endswith(GROUND_TRUTH_NAME) or (rel.split("/")[-2] == "views" and not rel.endswith(".json")):
            assert rel not in manifest.files
        elif not rel.endswith(".json"):  # meta.json and view JSONs are rewritten
            assert manifest.files[rel] == digest == sha256_file(public / rel)  # inputs byte-identical
    for sid in manifest.scene_ids():
        meta = SceneMeta.load(public / "scenes" / sid / "meta.json")
        assert meta.validate() == []
        assert meta.references["withheld"] is True and GROUND_TRUTH_NAME not in meta.files
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]


def test_publish_refuses_a_tampered_source_and_a_busy_target(dataset, tmp_path):
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "x").write_text("x")
    with pytest.raises(UsageError, match="not an empty folder"):
        publish_dataset(dataset, busy)
    with pytest.raises(UsageError, match="no gi-bench dataset"):
        publish_dataset(tmp_path, tmp_path / "p2")
    copy = tmp_path / "copy"
    subprocess.run(["cp", "-r", str(dataset), str(copy)], check=True)
    sid = Manifest.load(copy / "manifest.json").scene_ids()[0]
    gt = copy / "scenes" / sid / GROUND_TRUTH_NAME
    gt.write_bytes(gt.read_bytes()[:-8] + b"12345678")
    with pytest.raises(UsageError, match="not a complete, intact dataset"):
        publish_dataset(copy, tmp_path / "p3")
    assert not (tmp_path / "p3").exists()


def test_publish_cli_bad_input_is_one_line_exit_2(dataset, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "gi_bench.cli", "publish", str(tmp_path / "nothing"),
                           "--out", str(tmp_path / "pub")], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "pub").exists()
    ok = subprocess.run([sys.executable, "-m", "gi_bench.cli", "publish", str(dataset),
                         "--out", str(tmp_path / "pub")], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert json.loads((tmp_path / "pub" / "manifest.json").read_text())["ground_truth"] == "withheld"
