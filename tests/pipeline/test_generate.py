"""`gi-bench generate` as a process: determinism, resume, SIGKILL safety, overwrite, refusals.

One uninterrupted reference run (tiny preset, seed 0) is shared by the module; every other
run is compared with it file by file.
"""

from __future__ import annotations

import fcntl
import json
import os
import pty
import random
import shutil
import signal
import struct
import subprocess
import termios
import time
from pathlib import Path

import numpy as np
import pytest
from helpers.cli import GI, gi
from helpers.datasets import expected_scene_files, scene_file_names, scene_hashes, scratch

from gi_bench.dataset.layout import LOCK_NAME, SCENE_FILES, DatasetLayout
from gi_bench.dataset.manifest import Manifest, RunLog, SceneMeta
from gi_bench.files import DirectoryLock
from gi_bench.generators.presets import get_preset
from gi_bench.machine import cpu_name

REF_SCENES = 6  # tiny: train 0..3, val 1000000, test 1100000








def last_run(root: Path):
    return RunLog.load(root / "run.json").runs[-1]


def _all_keys(obj) -> set[str]:
    if isinstance(obj, dict):
        return set(obj) | set().union(*(_all_keys(v) for v in obj.values()))
    if isinstance(obj, list):
        return set().union(*(_all_keys(v) for v in obj))
    return set()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ref") / "data"
    r = gi("generate", "--out", root, "--num-scenes", REF_SCENES, "--workers", 1)
    assert r.returncode == 0, r.stderr
    return root


@pytest.fixture(scope="module")
def ref_hashes(reference) -> dict[str, str]:
    return scene_hashes(reference)


def test_reference_layout_and_manifest(reference, ref_hashes):
    manifest = Manifest.load(reference / "manifest.json")
    assert manifest.validate(reference) == []
    assert manifest.splits == {
        "train": [f"train_{k:07d}" for k in range(4)], "val": ["val_1000000"], "test": ["test_1100000"],
    }
    assert manifest.files == ref_hashes  # every content file, nothing else
    assert len(ref_hashes) == REF_SCENES * len(expected_scene_files())  # + ground truth + views
    assert len(expected_scene_files()) == len(SCENE_FILES) + 1 + 5  # tiny: one view of 5 files
    assert scratch(reference) == []
    # content files hold no run information; run.json does
    run_keys = {"wall_s", "host", "started_utc", "finished_utc", "worker", "workers", "pid", "run_id", "time", "date"}
    for path in [reference / "manifest.json", *(reference / "scenes").rglob("meta.json"),
                 *(reference / "scenes").rglob("view_*.json")]:
        text = path.read_text()
        data = json.loads(text)
        assert not run_keys & _all_keys(data), path
        assert "seconds" not in _all_keys(data) and "threads" not in _all_keys(data), path
        # nor the host's CPU: the renderer is named by its device kind only (issue 14: one benchmark everywhere)
        assert cpu_name() not in text and "libllvm" not in text, path
        renderer = data.get("renderer") or (data.get("references") or {}).get("renderer")
        assert path.name == "manifest.json" or renderer["device"] in ("cpu", "cuda"), path
        if path.name != "meta.json" and path.name != "manifest.json":
            continue  # view JSON keeps its own (readable) key order
        assert text == json.dumps(data, sort_keys=True, indent=2) + "\n"
    run = last_run(reference)
    assert run.status == "completed" and run.workers == 1
    assert {sid for sid, s in run.scenes.items() if s.status == "generated"} == set(manifest.scene_ids())
    # the views' wall times (and the path-traced image's spp) are in run.json instead
    for sid, s in run.scenes.items():
        assert [v["view_id"] for v in s.views] == manifest.views[sid] == ["view_00"]
        assert all(v["path_traced_s"] > 0 and v["pt_spp"] == 16 and v["ground_truth_s"] > 0 for v in s.views)
        assert s.started_utc <= s.finished_utc and s.worker.rsplit(":", 1)[1].isdigit()  # ISO strings sort
        assert s.renderer["device"] == f"cpu: {cpu_name()}" or s.renderer["device"].startswith("cuda")
    assert manifest.inputs_sha256 is not None and json.loads((reference / "manifest.json").read_text())[
        "inputs_sha256"] == manifest.inputs_sha256


def test_scene_meta_and_point_files(reference):
    from gi_bench.dataset.io import read_ground_truth, read_queries, read_query_table, read_scene_points
    from gi_bench.generators.presets import get_preset

    tiny = get_preset("tiny")
    folder = reference / "scenes" / "val_1000000"
    meta = SceneMeta.load(folder / "meta.json")
    assert meta.validate() == []
    assert (meta.split, meta.index, meta.preset, meta.seed) == ("val", 1_000_000, "tiny", 0)
    assert meta.rooms >= 1 and meta.triangles > 0 and meta.meshes > 0
    assert set(meta.lights) == {"rect", "disk", "sphere", "distant", "dome"}
    assert len(meta.room_lights) == meta.rooms
    points = read_scene_points(folder / "scene_points.parquet")
    qid, queries = read_queries(folder / "queries.parquet")
    table = read_query_table(folder / "queries.parquet")
    surface = table.surface
    assert points.shape == (tiny.scene_points, 12) and queries.shape == (len(qid), 9)
    assert meta.scene_points.count == tiny.scene_points and meta.queries.count == tiny.query_points
    # surface queries first (ids of the drawn points; probe-check drops leave gaps), then view rows
    n_surface = meta.references["queries_kept"]
    assert surface[:n_surface].all() and not surface[n_surface:].any()
    assert set(qid[:n_surface]) <= set(range(tiny.query_points))
    assert (table.px[:n_surface] == -1).all() and (table.py[:n_surface] == -1).all()
    assert (qid[n_surface:] == tiny.query_points + np.arange(len(qid) - n_surface)).all()
    gt = read_ground_truth(folder / "ground_truth.parquet")
    assert np.array_equal(gt["query_id"], qid)


def test_view_rows_files_and_hashes(reference, ref_hashes):
    """The view raster rows: one per kept pixel, at the pixel's primary hit; files hashed."""
    from gi_bench.dataset.exr import read_exr
    from gi_bench.dataset.io import read_ground_truth, read_query_table
    from gi_bench.render.views import PIXEL_CLASSES, PIXEL_QUERY, pixel_directions
    from gi_bench.scene import Camera

    tiny = get_preset("tiny")
    manifest = Manifest.load(reference / "manifest.json")
    for sid in manifest.scene_ids():
        folder = reference / "scenes" / sid
        meta = SceneMeta.load(folder / "meta.json")
        assert scene_file_names(folder) == expected_scene_files() == sorted([*meta.files, "meta.json"])
        for name, rec in meta.files.items():
            assert ref_hashes[f"scenes/{sid}/{name}"] == rec.sha256 == manifest.files[f"scenes/{sid}/{name}"]
        table = read_query_table(folder / "queries.parquet")
        gt = read_ground_truth(folder / "ground_truth.parquet")
        (view,) = meta.views
        record = json.loads((folder / "views" / "view_00.json").read_text())
        assert (record["view_id"], record["view_index"]) == ("view_00", 0) == (view["view_id"], view["view_index"])
        assert record["resolution"] == {"width": tiny.view_width, "height": tiny.view_height}
        assert record["ground_truth"]["estimator"]["target_rel_error"] == tiny.reference_target_rel_error
        assert record["path_traced"]["spp"] == tiny.view_pt_spp
        rows = np.flatnonzero(table.view_id == 0)
        assert len(rows) == view["queries"] == record["counts"]["queries"] > 0.3 * tiny.view_width * tiny.view_height
        assert view["query_id_first"] == table.query_id[rows[0]] and view["query_id_last"] == table.query_id[rows[-1]]
        # rejected and non-query pixels are absent; all pixel classes add up
        assert sum(view["pixels_by_class"][c] for c in PIXEL_CLASSES) == tiny.view_width * tiny.view_height
        px, py = table.px[rows], table.py[rows]
        assert (px >= 0).all() and (px < tiny.view_width).all() and (py >= 0).all() and (py < tiny.view_height).all()
        layers = read_exr(folder / "views" / "view_00.exr")
        assert (layers["pixel_class"][py, px] == PIXEL_QUERY).all()
        assert int((layers["pixel_class"] == PIXEL_QUERY).sum()) == len(rows)
        # the row's position is the pixel's primary hit: on the ray through the pixel centre
        cam = Camera(**{k: tuple(v) if isinstance(v, list) else v for k, v in record["camera"].items()})
        dirs = pixel_directions(cam, tiny.view_width, tiny.view_height)[py.astype(np.int64) * tiny.view_width + px]
        depth = layers["depth"][py, px].astype(np.float64)
        np.testing.assert_allclose(table.values[rows, :3], np.asarray(cam.position) + depth[:, None] * dirs,
                                   atol=1e-4)
        np.testing.assert_array_equal(layers["position"][py, px], table.values[rows, :3])
        # the ground truth rows of the pixels are the EXR's irradiance at those pixels
        np.testing.assert_array_equal(gt["irradiance"][rows], layers["irradiance"][py, px])


def test_usd_provenance(reference):
    from pxr import Sdf

    from gi_bench.generators.presets import get_preset

    layer = Sdf.Layer.OpenAsAnonymous(str(reference / "scenes" / "train_0000001" / "scene.usdc"))
    prov = json.loads(layer.customLayerData["gibench:provenance"])
    assert prov["preset"] == "tiny" and prov["seed"] == 0 and prov["scene_index"] == 1
    assert prov["split"] == "train"
    assert json.loads(json.dumps(prov["preset_config"])) == json.loads(json.dumps(get_preset("tiny").to_dict()))


def test_deterministic_across_runs_and_worker_counts(tmp_path, reference, ref_hashes):
    two = tmp_path / "w2"
    r = gi("generate", "--out", two, "--num-scenes", REF_SCENES, "--workers", 2)
    assert r.returncode == 0, r.stderr
    assert scene_hashes(two) == ref_hashes
    assert (two / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    assert last_run(two).workers == 2
    # a scene depends only on (preset, seed, index), not on the dataset's size
    small = tmp_path / "n3"
    r = gi("generate", "--out", small, "--num-scenes", 3)
    assert r.returncode == 0, r.stderr
    hashes = scene_hashes(small)
    assert sorted({k.split("/")[1] for k in hashes}) == ["test_1100000", "train_0000000", "val_1000000"]
    assert all(ref_hashes[k] == v for k, v in hashes.items())


def test_resume_redoes_only_missing_or_damaged_scenes(tmp_path, reference, ref_hashes):
    root = tmp_path / "data"
    shutil.copytree(reference, root)
    shutil.rmtree(root / "scenes" / "train_0000001")
    damaged = root / "scenes" / "val_1000000" / "queries.parquet"
    damaged.write_bytes(damaged.read_bytes()[:100])
    stale = root / "scenes" / ".tmp-test_1100000-12345-dead"
    stale.mkdir()
    (stale / "scene.usdc").write_bytes(b"half written")
    (root / ".trash-scenes-1-dead").mkdir()
    (root / "scenes" / "train_0000003" / "views" / "view_00_pt.png").unlink()  # a missing view file
    kept = root / "scenes" / "train_0000002" / "queries.parquet"
    kept_stat = kept.stat()

    t0 = time.perf_counter()
    r = gi("generate", "--out", root, "--num-scenes", REF_SCENES)
    assert r.returncode == 0, r.stderr
    run = last_run(root)
    generated = {sid for sid, s in run.scenes.items() if s.status == "generated"}
    assert generated == {"train_0000001", "val_1000000", "train_0000003"}
    assert len(run.scenes) == REF_SCENES
    assert scene_hashes(root) == ref_hashes
    assert (root / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    assert scratch(root) == []
    after = kept.stat()
    assert (after.st_ino, after.st_mtime_ns) == (kept_stat.st_ino, kept_stat.st_mtime_ns)
    assert len(RunLog.load(root / "run.json").runs) == 2
    # plain progress lines when stderr is not a terminal: one per scene plus a summary
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("gi-bench: [")]
    assert len(lines) == REF_SCENES
    assert sum("skipped" in ln for ln in lines) == REF_SCENES - 3
    assert "3 generated" in r.stderr.splitlines()[-1]

    # a complete dataset resumes without regenerating anything, quickly
    t1 = time.perf_counter()
    r = gi("generate", "--out", root, "--num-scenes", REF_SCENES)
    assert r.returncode == 0, r.stderr
    assert all(s.status == "skipped" for s in last_run(root).scenes.values())
    assert time.perf_counter() - t1 < max(5.0, 0.5 * (t1 - t0))


def _complete(root: Path) -> list[str]:
    return DatasetLayout(root).complete_scene_names()


def test_sigkill_loses_nothing_complete(tmp_path, reference, ref_hashes):
    root = tmp_path / "data"
    rng = random.Random(1234)
    ref_times = RunLog.load(reference / "run.json").scene_times().values()
    window = 2.0 * sum(ref_times) / len(ref_times) + 0.05  # about two scenes' time
    kills = 0
    for trial in range(6):
        before = len(_complete(root))
        if before == REF_SCENES:
            break
        proc = subprocess.Popen([*GI, "generate", "--out", str(root), "--num-scenes", str(REF_SCENES),
                                 "--workers", "2"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 60
        while len(_complete(root)) <= before and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)
        # the first kill comes right after a scene completed (the run is surely still going),
        # the others at random moments up to about two scenes later
        time.sleep(0.0 if trial == 0 else rng.uniform(0.0, window))
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            kills += 1
        proc.wait(timeout=30)
        time.sleep(0.1)
        # workers die with their parent: nothing appears after the kill
        seen = (_complete(root), scratch(root))
        time.sleep(window)
        assert (_complete(root), scratch(root)) == seen
        # every folder with a final name is complete and identical to the uninterrupted run
        assert _complete(root), "no scene completed before the kill"
        for sid in _complete(root):
            assert scene_file_names(root / "scenes" / sid) == expected_scene_files(), sid
        hashes = scene_hashes(root)
        assert all(ref_hashes[k] == v for k, v in hashes.items())
        if (root / "manifest.json").exists():  # only a finished run leaves a manifest
            assert (root / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    assert kills >= 1
    r = gi("generate", "--out", root, "--num-scenes", REF_SCENES)
    assert r.returncode == 0, r.stderr
    assert (root / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    assert scene_hashes(root) == ref_hashes
    assert scratch(root) == []
    runs = RunLog.load(root / "run.json").runs
    assert runs[-1].status == "completed"
    # a killed run's record says so (a kill that landed after the run's end finds it completed)
    assert {r.status for r in runs} <= {"aborted", "completed"}
    assert 1 <= sum(r.status == "aborted" for r in runs) <= kills


def _one_error_line(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("gi-bench: error: ") and ";" in lines[0]
    return lines[0]


def test_mismatched_dataset_is_refused_and_overwrite_replaces_it(tmp_path, reference, ref_hashes):
    root = tmp_path / "data"
    shutil.copytree(reference, root)
    manifest_before = (root / "manifest.json").read_bytes()
    runs_before = len(RunLog.load(root / "run.json").runs)

    line = _one_error_line(gi("generate", "--out", root, "--num-scenes", REF_SCENES, "--seed", 1))
    assert "seed 0 (this run: 1)" in line and "--overwrite" in line
    line = _one_error_line(gi("generate", "--out", root, "--preset", "small", "--num-scenes", 3))
    assert "preset 'tiny' (this run: 'small')" in line
    line = _one_error_line(gi("generate", "--out", root, "--num-scenes", 3))
    assert "would not produce" in line and "train_0000001" in line and "--num-scenes 6" in line
    assert (root / "manifest.json").read_bytes() == manifest_before
    assert len(RunLog.load(root / "run.json").runs) == runs_before
    assert scene_hashes(root) == ref_hashes

    r = gi("generate", "--out", root, "--num-scenes", 2, "--seed", 1, "--overwrite")
    assert r.returncode == 0, r.stderr
    manifest = Manifest.load(root / "manifest.json")
    assert manifest.seed == 1 and manifest.scene_ids() == ["train_0000000", "train_0000001"]
    assert manifest.validate(root) == []
    assert sorted(_complete(root)) == ["train_0000000", "train_0000001"]
    assert manifest.files["scenes/train_0000000/scene_points.parquet"] != \
        ref_hashes["scenes/train_0000000/scene_points.parquet"]
    assert scratch(root) == []
    run = last_run(root)
    assert run.overwrite and all(s.status == "generated" for s in run.scenes.values())
    assert len(RunLog.load(root / "run.json").runs) == runs_before + 1


def test_scene_of_another_dataset_without_manifest_is_refused(tmp_path, reference):
    root = tmp_path / "data"
    shutil.copytree(reference, root)
    (root / "manifest.json").unlink()  # as if the run was killed before the end
    line = _one_error_line(gi("generate", "--out", root, "--num-scenes", REF_SCENES, "--seed", 7))
    assert "seed 0 (this run: 7)" in line


def test_non_dataset_folder_and_busy_folder_are_refused(tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    (other / "README.txt").write_text("mine")
    line = _one_error_line(gi("generate", "--out", other, "--num-scenes", 1))
    assert "holds no gi-bench dataset" in line
    assert os.listdir(other) == ["README.txt"]

    busy = tmp_path / "busy"
    busy.mkdir()
    with DirectoryLock(busy / LOCK_NAME):
        line = _one_error_line(gi("generate", "--out", busy, "--num-scenes", 1))
    assert "another gi-bench process" in line
    assert sorted(os.listdir(busy)) == [LOCK_NAME]


def test_progress_bar_on_a_terminal(tmp_path, reference):
    root = tmp_path / "data"
    shutil.copytree(reference, root)
    shutil.rmtree(root / "scenes" / "test_1100000")
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    try:
        proc = subprocess.Popen([*GI, "generate", "--out", str(root), "--num-scenes", str(REF_SCENES)],
                                stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
        assert proc.wait(timeout=60) == 0
    finally:
        os.close(master)
    text = b"".join(chunks).decode(errors="replace")
    assert "100%" in text and f"{REF_SCENES}/{REF_SCENES}" in text, text
    assert "1 generated" in text
    assert "gi-bench: [" not in text  # no per-scene log lines on a terminal


def test_config_validate_reports_every_problem(tmp_path):
    from gi_bench.errors import UsageError
    from gi_bench.pipeline.generate import GenerateConfig, generate_dataset

    config = GenerateConfig(tmp_path / "out", preset="tinyy", num_scenes=0, seed=-1, workers=0, executor="dsk")
    problems = config.validate()
    assert len(problems) == 5, problems
    assert all("; " in p for p in problems)
    with pytest.raises(UsageError, match="did you mean 'tiny'"):
        generate_dataset(config)
    assert os.listdir(tmp_path) == []
    assert GenerateConfig(tmp_path / "out").validate() == []
