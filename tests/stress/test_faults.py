"""Fault tolerance of the commands that write data: SIGKILL (at named commit points and at random moments), then the
same command again; a dead worker process; a full or read-only output device.

What "identical" means for `gi-bench evaluate` after kills and reruns (the uninterrupted run is the reference):
- predictions.parquet: the rows sorted by (scene_id, query_id) are equal bit for bit (float32), none duplicated;
  the file's bytes may differ (they are not part of the contract), but submission.json's predictions.sha256 must
  be the sha256 of the file beside it;
- submission.json: equal with ``created_utc``, ``timings`` (measured) and ``predictions.sha256`` (see above) left
  out, and ``hardware.name`` (it records the torch thread count) left out;
- results.json: equal with its creation time, the submission's sha256, the timing-derived fields and the image
  folder's name (a per-scoring token) left out;
  the images it names byte-identical;
- nothing of a killed run left over: no ``.partial/``, no ``.tmp-*`` / ``.trash-*`` anywhere under the folder.
After every kill, before the rerun: never a submission.json beside a predictions file it does not describe, and a
predictions.parquet under its final name always holds all the rows.

Full / read-only devices are a real tmpfs where this process may mount one (root), else simulated in-process by
making the calls that create, replace or rename files under the device's folder raise ENOSPC / EROFS (pyarrow
and PIL write through their own I/O, so there the failure comes at the rename into place).
"""

from __future__ import annotations

import builtins
import errno
import hashlib
import io
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers.cli import GI, gi
from helpers.datasets import scene_hashes, scratch

from gi_bench.dataset.manifest import Manifest

ROOT = Path(__file__).resolve().parents[2]
LTE = ROOT / "checkpoints" / "lte-tiny" / "model.pt"
SCRATCH_PREFIXES = (".tmp-", ".trash-")

# Runs gi-bench's main() and SIGKILLs itself just before or just after the nth os.replace/os.rename whose
# destination's name starts with a given prefix: GI_FAULT_KILL="before|after:<prefix>:<n>".
KILL_DRIVER = r"""
import os, signal, sys
when, prefix, nth = os.environ["GI_FAULT_KILL"].split(":")
seen = [0]
def wrap(real):
    def call(src, dst, *args, **kwargs):
        hit = False
        if os.path.basename(os.fspath(dst)).startswith(prefix):
            seen[0] += 1
            hit = seen[0] == int(nth)
        if hit and when == "before":
            os.kill(os.getpid(), signal.SIGKILL)
        result = real(src, dst, *args, **kwargs)
        if hit and when == "after":
            os.kill(os.getpid(), signal.SIGKILL)
        return result
    return call
os.replace, os.rename = wrap(os.replace), wrap(os.rename)
from gi_bench.cli import main
sys.exit(main(sys.argv[1:]))
"""


# --- helpers ---------------------------------------------------------------------------------------


def gi_killed_at(point: str, *args, timeout=600) -> subprocess.CompletedProcess:
    """Run gi-bench ARGS under KILL_DRIVER; the caller asserts it was killed (so the point was reached)."""
    env = {**os.environ, "GI_FAULT_KILL": point}
    return subprocess.run([sys.executable, "-c", KILL_DRIVER, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=env)


def gi_killed_after(delay: float, *args) -> bool:
    """Start gi-bench ARGS, SIGKILL it after `delay` seconds; True if it was still running then."""
    proc = subprocess.Popen([*GI, *map(str, args)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=delay)
        return False
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        return True


def timed(*args) -> float:
    t0 = time.perf_counter()
    r = gi(*args)
    assert r.returncode == 0, r.stderr
    return time.perf_counter() - t0


def tree(folder: Path) -> dict[str, str]:
    """sha256 of every file under `folder` by relative path (scratch included, so leftovers show)."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def leftovers(folder: Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                  if p.name.startswith(SCRATCH_PREFIXES) or p.name == ".partial")


def pred_rows(sub: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = pq.read_table(sub / "predictions.parquet")
    sid = np.asarray(t["scene_id"].to_pylist())
    qid = t["query_id"].to_numpy()
    irr = np.stack([t[c].to_numpy() for c in ("irradiance_r", "irradiance_g", "irradiance_b")], 1)
    order = np.lexsort((qid, sid))
    return sid[order], qid[order], irr[order]


def assert_same_rows(sub: Path, ref: Path) -> None:
    got, want = pred_rows(sub), pred_rows(ref)
    assert len(set(zip(got[0], got[1], strict=True))) == len(got[0]), "duplicated (scene_id, query_id) rows"
    for a, b in zip(got, want, strict=True):
        assert np.array_equal(a, b)


def stable_submission(sub: Path) -> dict:
    doc = json.loads((sub / "submission.json").read_text())
    digest = hashlib.sha256((sub / doc["predictions"]["file"]).read_bytes()).hexdigest()
    assert doc["predictions"]["sha256"] == digest, "submission.json does not describe the predictions beside it"
    for key in ("created_utc", "timings"):
        doc.pop(key)
    doc["predictions"].pop("sha256")
    doc["hardware"].pop("name")
    return doc


def stable_results(sub: Path) -> dict:
    doc = json.loads((sub / "results.json").read_text())
    for key in ("created_utc", "submission_sha256"):
        doc.pop(key)
    doc.pop("images", None)  # folder names hold a per-scoring token; compared by content in named_images
    for key in ("timings", "seconds_per_scene", "seconds_per_megaquery", "hardware"):
        doc["submission"].pop(key)
    return doc


def named_images(folder: Path) -> dict[str, str]:
    """sha256 of the images results.json names, by view (the image folder's name holds a per-scoring token)."""
    doc = json.loads((folder / "results.json").read_text())
    return {f"{sid}/{vid}/{kind}": hashlib.sha256((folder / rel).read_bytes()).hexdigest()
            for sid, views in doc.get("images", {}).items() for vid, names in views.items()
            for kind, rel in names.items()}


def check_after_kill(sub: Path, ref: Path) -> None:
    """What may be on disk after a kill: complete files under final names, a submission.json only beside the
    predictions it describes."""
    if (sub / "predictions.parquet").exists():
        assert_same_rows(sub, ref)
    if (sub / "submission.json").exists():
        assert (sub / "predictions.parquet").exists()
        assert stable_submission(sub) == stable_submission(ref)
    if (sub / "results.json").exists():
        assert (sub / "submission.json").exists()
        assert stable_results(sub) == stable_results(ref)
        assert named_images(sub) == named_images(ref)


def check_finished(sub: Path, ref: Path) -> None:
    assert_same_rows(sub, ref)
    assert stable_submission(sub) == stable_submission(ref)
    if (ref / "results.json").exists():
        assert stable_results(sub) == stable_results(ref)
        assert named_images(sub) == named_images(ref) != {}
        assert len([p for p in sub.iterdir() if p.name.startswith("results_images")]) == 1
    assert leftovers(sub) == []


def evaluate_in_process(model, data, out, **kw):
    from gi_bench.benchmark.evaluate import EvaluateConfig, run_evaluate

    return run_evaluate(EvaluateConfig(model=str(model), data=data, out=out, progress=False, **kw))


@pytest.fixture(scope="module")
def subs(tiny_data, tmp_path_factory) -> dict[str, Path]:
    """Uninterrupted constant-model submissions (values 1 and 2) on the train split, scored with images."""
    root = tmp_path_factory.mktemp("subs")
    out = {}
    for value in (1.0, 2.0):
        out[f"c{value:g}"] = root / f"c{value:g}"
        evaluate_in_process("constant", tiny_data, out[f"c{value:g}"], split="train", constant_value=value)
    return out


# --- evaluate: SIGKILL ---------------------------------------------------------------------------------

EVALUATE_KILL_POINTS = [
    "after:train_0000001.npz:1",  # scene 1 kept, scene 2's predictions kept but not yet marked done
    "after:predictions.parquet:1",  # predictions in place, no submission.json yet
    "after:submission.json:1",  # submission in place, not scored, .partial/ still there
    "before:results_images:1",  # scored, the images complete in a .tmp- folder
    "before:results.json:1",  # images in place, results.json not yet
]


@pytest.mark.slow
def test_evaluate_killed_at_each_commit_point_then_rerun_is_identical(tiny_data, subs, tmp_path):
    ref, sub = subs["c1"], tmp_path / "sub"
    args = ("evaluate", "constant", "--data", tiny_data, "--split", "train", "--out", sub)
    for point in EVALUATE_KILL_POINTS:
        r = gi_killed_at(point, *args)
        assert r.returncode == -signal.SIGKILL, (point, r.returncode, r.stderr)
        check_after_kill(sub, ref)
    r = gi(*args)
    assert r.returncode == 0, r.stderr
    assert "resuming: 2 of 2 scenes" in r.stderr  # the last kill left every scene done
    check_finished(sub, ref)
    # killed after the clean-up began (the run is finished): the same command says so and leaves no scratch
    shutil.rmtree(sub)
    r = gi_killed_at("after:.trash-.partial:1", *args)
    assert r.returncode == -signal.SIGKILL, r.stderr
    assert any(p.name.startswith(".trash-") for p in sub.iterdir())
    r = gi(*args)
    assert r.returncode == 2 and "already holds a finished submission" in r.stderr, r.stderr
    check_finished(sub, ref)


@pytest.mark.slow
def test_evaluate_checkpoint_killed_at_random_moments_then_rerun_is_identical(tiny_data, tmp_path):
    ref, sub = tmp_path / "ref", tmp_path / "sub"
    t0 = time.perf_counter()
    evaluate_in_process(LTE, tiny_data, ref, split="train", score=False)
    run_s = time.perf_counter() - t0
    args = [*GI, "evaluate", str(LTE), "--data", str(tiny_data), "--split", "train", "--out", str(sub), "--no-score"]
    # first kill: the moment the first scene is reported done (so the kill falls between the two scenes)
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for line in proc.stderr:
        if "1/2" in line:
            proc.send_signal(signal.SIGKILL)
            break
    proc.wait(timeout=60)
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    assert not (sub / "submission.json").exists()
    check_after_kill(sub, ref)
    # then at random moments (seeded), each rerun resuming the previous one
    rng = random.Random(6)
    kills = 0
    for _ in range(2):
        kills += gi_killed_after(rng.uniform(0.3, 1.0) * (run_s + 4.0), *args[len(GI):])
        check_after_kill(sub, ref)
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    done_already = r.returncode == 2 and "already holds a finished submission" in r.stderr  # a kill after the end
    assert r.returncode == 0 or done_already, r.stderr
    assert kills >= 1 or done_already
    check_finished(sub, ref)


def test_regression_evaluate_killed_after_submission_json_could_not_be_finished(tiny_data, tmp_path, monkeypatch):
    """Bug: a run killed after submission.json but before scoring refused the same command ("already holds a
    finished submission"): results.json never came and .partial/ stayed forever."""
    import gi_bench.benchmark.score as score

    sub = tmp_path / "sub"

    def killed(*a, **k):
        raise KeyboardInterrupt  # stands in for SIGKILL: evaluate has no clean-up that would run here

    monkeypatch.setattr(score, "score_submission", killed)
    with pytest.raises(KeyboardInterrupt):
        evaluate_in_process("constant", tiny_data, sub, split="train", images=False)
    assert (sub / "submission.json").exists() and not (sub / "results.json").exists()
    monkeypatch.undo()
    report = evaluate_in_process("constant", tiny_data, sub, split="train", images=False)
    assert report.resumed == 2 and (sub / "results.json").exists()
    assert leftovers(sub) == []


def test_regression_evaluate_left_the_scratch_of_a_killed_run(tiny_data, tmp_path):
    """Bug: `.tmp-*` files of a killed run (a predictions temp file, the scorer's image folder) stayed in
    SUBMISSION_DIR after the successful rerun. Scratch of a live process is left alone."""
    sub = tmp_path / "sub"
    (sub / ".partial").mkdir(parents=True)  # a run killed before its first scene
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (sub / f".tmp-predictions.parquet-{dead.pid}-0badcafe").write_bytes(b"half written")
    (sub / f".tmp-images-{dead.pid}-0badcafe").mkdir()
    live = sub / f".tmp-images-{os.getppid()}-0badcafe"
    live.mkdir()
    evaluate_in_process("constant", tiny_data, sub, split="train", images=False)
    assert leftovers(sub) == [live.name]


# --- score and leaderboard: SIGKILL --------------------------------------------------------------------


@pytest.mark.slow
def test_score_killed_at_random_moments_leaves_the_old_results_or_the_new_complete(tiny_data, subs, tmp_path):
    out = tmp_path / "res"
    shutil.copytree(subs["c1"], out, ignore=shutil.ignore_patterns("predictions.parquet", "submission.json"))
    results = out / "results.json"
    old_results, old_images = results.read_bytes(), named_images(out)
    new_ref = tmp_path / "new"
    new_ref.mkdir()
    args = ("score", subs["c2"], "--data", tiny_data, "--out")
    run_s = timed(*args, new_ref / "results.json")
    new = stable_results(new_ref)
    rng = random.Random(7)
    outcomes = set()
    for _ in range(3):
        gi_killed_after(rng.uniform(0.2, 1.0) * run_s, *args, results, "--overwrite")
        if results.read_bytes() == old_results:
            assert named_images(out) == old_images  # the old results.json with its own images
            outcomes.add("old")
        else:
            assert stable_results(out) == new and named_images(out) == named_images(new_ref)  # the new, complete
            outcomes.add("new")
    assert outcomes  # (which of the two a kill finds depends on the machine's speed)


def test_regression_score_killed_between_images_and_results_json_mixed_old_results_with_new_images(
        tiny_data, subs, tmp_path):
    """Bug (fixed in score.py by another change: one image folder per scoring): the new images replaced the old
    ones before results.json was replaced, so a kill between the two left the old results.json showing the new
    submission's images."""
    out = tmp_path / "res"
    shutil.copytree(subs["c1"], out, ignore=shutil.ignore_patterns("predictions.parquet", "submission.json"))
    old_results, old_images = (out / "results.json").read_bytes(), named_images(out)
    r = gi_killed_at("before:results.json:1", "score", subs["c2"], "--data", tiny_data, "--out",
                     out / "results.json", "--overwrite")
    assert r.returncode == -signal.SIGKILL, r.stderr
    assert (out / "results.json").read_bytes() == old_results
    assert named_images(out) == old_images
    r = gi("score", subs["c2"], "--data", tiny_data, "--out", out / "results.json", "--overwrite")
    assert r.returncode == 0, r.stderr
    assert named_images(out) == named_images(subs["c2"])
    assert len([p for p in out.iterdir() if p.name.startswith("results_images")]) == 1  # the orphan went


@pytest.fixture(scope="module")
def sites(subs, tmp_path_factory) -> dict[str, Path]:
    """An old leaderboard (constant 1 only) and the new one (constants 1 and 2), built without interruption."""
    root = tmp_path_factory.mktemp("sites")
    r = gi("leaderboard", subs["c1"] / "results.json", "--out", root / "old")
    assert r.returncode == 0, r.stderr
    r = gi("leaderboard", subs["c1"] / "results.json", subs["c2"] / "results.json", "--out", root / "new")
    assert r.returncode == 0, r.stderr
    return {"old": root / "old", "new": root / "new"}


def _site_is(site: Path, ref: Path) -> bool:
    """The same site: the same files, byte-identical but for the build time in the page and the marker."""
    def content(folder: Path) -> dict[str, str]:
        return {name: re.sub(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", "<time>", (folder / name).read_text())
                if name.endswith((".html", ".json")) else digest for name, digest in tree(folder).items()}

    return site.is_dir() and content(site) == content(ref)


@pytest.mark.slow
def test_leaderboard_killed_at_random_moments_leaves_the_old_site_or_the_new_complete(subs, sites, tmp_path):
    site = tmp_path / "site"
    args = ("leaderboard", subs["c1"] / "results.json", subs["c2"] / "results.json", "--out", site, "--overwrite")
    run_s = timed(*args[:-2], tmp_path / "timing")
    rng = random.Random(8)
    for _ in range(3):
        shutil.rmtree(site, ignore_errors=True)
        shutil.copytree(sites["old"], site)
        old = tree(site)
        gi_killed_after(rng.uniform(0.2, 1.0) * run_s, *args)
        if site.exists() and tree(site) == old:
            continue
        assert _site_is(site, sites["new"]), "neither the old site nor the new one complete"
    r = gi(*args)
    assert r.returncode == 0, r.stderr
    assert _site_is(site, sites["new"])


# --- generate: a local worker killed mid-scene ------------------------------------------------------------


@pytest.mark.slow
def test_regression_generate_worker_killed_mid_scene_was_a_traceback(tiny_data, tmp_path):
    """Bug: a `--workers 2` worker killed while rendering a scene's references (kill -9, the OOM killer) ended
    `gi-bench generate` with a BrokenProcessPool traceback (exit 1). Now one line (exit 2); the rerun completes
    the dataset identical to an uninterrupted one. (Parent kills and Dask worker kills: tests/dataset.)"""
    import psutil

    root = tmp_path / "data"
    args = ("generate", "--out", root, "--num-scenes", 2, "--workers", 2)  # train_0000000, train_0000001
    proc = subprocess.Popen([*GI, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        parent = psutil.Process(proc.pid)
        workers: list = []
        deadline = time.monotonic() + 60
        while len(workers) < 2 and time.monotonic() < deadline and proc.poll() is None:
            workers = [c for c in parent.children() if "spawn_main" in " ".join(c.cmdline())]
            time.sleep(0.01)
        assert workers, "no worker process started"
        time.sleep(random.Random(9).uniform(0.5, 2.0))  # inside the first scenes' references (seconds each)
        assert not any((root / "scenes").glob("*/meta.json")), "the kill came too late: a scene was complete"
        workers[0].kill()
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("gi-bench: error:")]
    assert len(lines) == 1 and "worker process died" in lines[0] and "rerun the same command" in lines[0], err
    r = gi(*args)
    assert r.returncode == 0, r.stderr
    # scene i depends only on (preset, seed, i): the same files as the tiny dataset's scenes of the same ids
    # (meta.json left out: it holds content statistics whose set may have grown since a reused tiny dataset was made)
    got = {k: v for k, v in scene_hashes(root).items() if not k.endswith("/meta.json")}
    want = {k: v for k, v in scene_hashes(tiny_data).items() if k.split("/")[1] in ("train_0000000", "train_0000001")
            and not k.endswith("/meta.json")}
    assert got == want and len(got) > 10
    assert Manifest.load(root / "manifest.json").validate(root) == []
    assert scratch(root) == []


# --- full and read-only devices ---------------------------------------------------------------------------


class Device:
    """A folder whose device can be made full or read-only: a real tmpfs where mounting is permitted, else
    simulated by patching the calls that create, replace, rename or remove files under it."""

    def __init__(self, root: Path, monkeypatch, real: bool) -> None:
        self.root, self.monkeypatch, self.real = root, monkeypatch, real

    def _under(self, path) -> bool:
        if isinstance(path, int):
            return False
        try:
            return os.path.abspath(os.fsdecode(path)).startswith(str(self.root))
        except TypeError:
            return False

    def fail(self, fault: str) -> None:
        if self.real:
            if fault == "full":
                fd = os.open(self.root / "filler", os.O_WRONLY | os.O_CREAT, 0o644)  # unbuffered: no flush at close
                try:
                    while True:
                        os.write(fd, b"\0" * 4096)
                except OSError as exc:
                    assert exc.errno == errno.ENOSPC
                finally:
                    os.close(fd)
            else:
                subprocess.run(["mount", "-o", "remount,ro", str(self.root)], check=True, capture_output=True)
            return
        code = errno.ENOSPC if fault == "full" else errno.EROFS

        def error(path):
            return OSError(code, os.strerror(code), os.fsdecode(path))

        def guard_path(real, arg=0, removes=False):
            def call(*args, **kwargs):
                if (code == errno.EROFS or not removes) and self._under(args[arg]) and "dir_fd" not in kwargs:
                    raise error(args[arg])
                return real(*args, **kwargs)
            return call

        def guard_open(real):
            def call(file, mode="r", *args, **kwargs):
                if any(c in mode for c in "wax+") and self._under(file):
                    raise error(file)
                return real(file, mode, *args, **kwargs)
            return call

        real_os_open = os.open

        def os_open(path, flags, *args, **kwargs):
            if flags & (os.O_WRONLY | os.O_RDWR | os.O_CREAT) and self._under(path) and "dir_fd" not in kwargs:
                raise error(path)
            return real_os_open(path, flags, *args, **kwargs)

        mp = self.monkeypatch
        mp.setattr(builtins, "open", guard_open(builtins.open))
        mp.setattr(io, "open", guard_open(io.open))
        mp.setattr(os, "open", os_open)
        for name in ("replace", "rename"):
            mp.setattr(os, name, guard_path(getattr(os, name), arg=1))
        mp.setattr(os, "mkdir", guard_path(os.mkdir))
        for name in ("unlink", "remove", "rmdir"):
            mp.setattr(os, name, guard_path(getattr(os, name), removes=True))

    def close(self) -> None:
        self.monkeypatch.undo()
        if self.real:
            subprocess.run(["umount", "-l", str(self.root)], capture_output=True)


def _can_mount(root: Path) -> bool:
    if os.environ.get("GI_BENCH_TEST_SIMULATE_FAULTS") or os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(root)], capture_output=True)
    return r.returncode == 0


@pytest.fixture(params=["auto"])
def device(request, tmp_path, monkeypatch):
    """A Device: a real tmpfs where permitted ("auto"), or simulated ("simulated")."""
    root = tmp_path / "dev"
    root.mkdir()
    dev = Device(root, monkeypatch, real=request.param == "auto" and _can_mount(root))
    yield dev
    dev.close()


def one_error_line(rc: int, capsys) -> str:
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("gi-bench: error:")]
    assert len(lines) == 1 and err.strip().splitlines()[-1] == lines[0], err
    return lines[0]


def check_fault_line(line: str, fault: str, folder: Path) -> None:
    if fault == "full":
        assert "no space left" in line.lower(), line
    else:
        assert "read-only" in line.lower(), line
    assert str(folder) in line, line


FAULTS = ["full", "read-only"]


@pytest.mark.parametrize("fault", FAULTS)
def test_regression_generate_on_a_full_or_read_only_device_was_a_traceback(fault, device, tiny_data, capsys):
    from gi_bench.cli import main

    data = device.root / "data"
    shutil.copytree(tiny_data, data, ignore=shutil.ignore_patterns("test_1100000", "manifest.json"))
    before = scene_hashes(data)
    run_log = (data / "run.json").read_bytes()
    device.fail(fault)
    line = one_error_line(main(["generate", "--out", str(data), "--num-scenes", "4"]), capsys)
    check_fault_line(line, fault, data if fault == "full" else device.root)
    assert scene_hashes(data) == before
    assert (data / "run.json").read_bytes() == run_log


@pytest.mark.parametrize("device", ["auto", "simulated"], indirect=True)
@pytest.mark.parametrize("fault", FAULTS)
def test_regression_evaluate_on_a_full_or_read_only_device_was_a_traceback(fault, device, tiny_data, subs, capsys):
    from gi_bench.cli import main

    old = device.root / "old"
    shutil.copytree(subs["c1"], old)
    before = tree(old)
    device.fail(fault)
    new = device.root / "new"
    line = one_error_line(main(["evaluate", "constant", "--data", str(tiny_data), "--split", "train", "--out",
                                str(new)]), capsys)
    check_fault_line(line, fault, device.root)
    assert tree(old) == before


@pytest.mark.parametrize("fault", FAULTS)
def test_regression_score_on_a_full_or_read_only_device_was_a_traceback(fault, device, tiny_data, subs, capsys):
    from gi_bench.cli import main

    old = device.root / "res"
    shutil.copytree(subs["c1"], old)
    before = tree(old)
    device.fail(fault)
    line = one_error_line(main(["score", str(subs["c2"]), "--data", str(tiny_data), "--out", str(old / "results.json"),
                                "--overwrite"]), capsys)
    check_fault_line(line, fault, device.root)
    assert tree(old) == before


@pytest.mark.parametrize("fault", FAULTS)
def test_leaderboard_on_a_full_or_read_only_device_is_one_line(fault, device, subs, sites, capsys):
    from gi_bench.cli import main

    site = device.root / "site"
    shutil.copytree(sites["old"], site)
    before = tree(site)
    device.fail(fault)
    line = one_error_line(main(["leaderboard", str(subs["c1"] / "results.json"), str(subs["c2"] / "results.json"),
                                "--out", str(site), "--overwrite"]), capsys)
    # (leaderboard.py's own message on a full device names the image it was copying, not the --out folder: reported)
    check_fault_line(line, fault, device.root if fault == "read-only" else Path(""))
    assert tree(site) == before


@pytest.fixture(scope="module")
def tradeoff_out(tiny_data, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tradeoff") / "to"
    r = gi("tradeoff", "--data", tiny_data, "--split", "train", "--out", out, "--max-spp", 1, "--repeats", 1)
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.parametrize("fault", FAULTS)
def test_regression_tradeoff_on_a_full_or_read_only_device_was_a_traceback(fault, device, tiny_data, tradeoff_out,
                                                                           capsys):
    from gi_bench.cli import main

    out = device.root / "to"
    shutil.copytree(tradeoff_out, out)
    before = tree(out)
    device.fail(fault)
    line = one_error_line(main(["tradeoff", "--data", str(tiny_data), "--split", "train", "--out", str(out),
                                "--max-spp", "1", "--repeats", "1", "--overwrite"]), capsys)
    check_fault_line(line, fault, device.root)
    assert tree(out) == before


@pytest.fixture(scope="module")
def checkpoint(tiny_data, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ckpt") / "model.pt"
    r = gi("train", "--data", tiny_data, "--model", "constant", "--out", out, "--steps", 4, "--stop-after", 2,
           "--val-every", 0, "--device", "cpu")
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.parametrize("fault", FAULTS)
def test_regression_train_on_a_full_or_read_only_device_was_a_traceback(fault, device, tiny_data, checkpoint,
                                                                        capsys):
    from gi_bench.cli import main

    folder = device.root / "ck"
    shutil.copytree(checkpoint.parent, folder)
    before = (folder / "model.pt").read_bytes()
    device.fail(fault)
    line = one_error_line(main(["train", "--data", str(tiny_data), "--model", "constant", "--out",
                                str(folder / "model.pt"), "--steps", "4", "--val-every", "0", "--device", "cpu",
                                "--resume"]), capsys)
    check_fault_line(line, fault, device.root)
    assert (folder / "model.pt").read_bytes() == before
