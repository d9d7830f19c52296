"""Atomic writes, folder commits, safe deletes, the folder lock and the writability probe."""

import os
import subprocess
import sys

import pytest

from gi_bench.dataset.layout import DatasetLayout, parse_scene_id, scene_id
from gi_bench.errors import GiBenchError
from gi_bench.files import (
    DirectoryLock,
    atomic_write_text,
    check_writable_location,
    commit_dir,
    discard,
    make_temp_dir,
)


def test_scene_ids():
    assert scene_id("val", 1_000_000) == "val_1000000"
    assert scene_id("train", 3) == "train_0000003"
    assert parse_scene_id("train_0000003") == ("train", 3)
    assert parse_scene_id(".tmp-train_0000003-1") is None
    assert parse_scene_id("foo_0000001") is None


def test_atomic_write_leaves_no_temp(tmp_path):
    atomic_write_text(tmp_path / "a.json", "one")
    atomic_write_text(tmp_path / "a.json", "two")
    assert (tmp_path / "a.json").read_text() == "two"
    assert sorted(os.listdir(tmp_path)) == ["a.json"]


def test_commit_dir_never_replaces(tmp_path):
    tmp = make_temp_dir(tmp_path, "s")
    assert tmp.name.startswith(".tmp-s-")
    (tmp / "f").write_text("x")
    commit_dir(tmp, tmp_path / "s")
    assert (tmp_path / "s" / "f").read_text() == "x"
    tmp2 = make_temp_dir(tmp_path, "s")
    (tmp2 / "f").write_text("y")
    with pytest.raises(FileExistsError):
        commit_dir(tmp2, tmp_path / "s")
    assert (tmp_path / "s" / "f").read_text() == "x"


def test_discard_removes_and_scratch_listing(tmp_path):
    layout = DatasetLayout(tmp_path)
    (tmp_path / "scenes" / "train_0000000").mkdir(parents=True)
    (tmp_path / "scenes" / "train_0000000" / "f").write_text("x")
    (tmp_path / "scenes" / ".tmp-train_0000001-9").mkdir()
    (tmp_path / ".trash-scenes-9").mkdir()
    assert layout.complete_scene_names() == ["train_0000000"]
    assert [p.name for p in layout.scratch_entries()] == [".trash-scenes-9", ".tmp-train_0000001-9"]
    discard(tmp_path / "scenes" / "train_0000000")
    for p in layout.scratch_entries():
        discard(p)
    assert os.listdir(tmp_path / "scenes") == []
    assert os.listdir(tmp_path) == ["scenes"]


def test_writable_location(tmp_path):
    assert check_writable_location(tmp_path / "new" / "deeper") is None
    assert not (tmp_path / "new").exists()
    assert os.listdir(tmp_path) == []  # the probe left nothing
    (tmp_path / "file").write_text("x")
    assert "existing file" in check_writable_location(tmp_path / "file")
    assert "is a file" in check_writable_location(tmp_path / "file" / "sub")
    assert "not writable" in check_writable_location("/proc/gi-bench-test/out")


def test_lock_excludes_another_process(tmp_path):
    lock = DirectoryLock(tmp_path / ".lock")
    with lock:
        code = (
            "import sys\n"
            "from gi_bench.files import DirectoryLock\n"
            "from gi_bench.errors import GiBenchError\n"
            f"try:\n    DirectoryLock({str(tmp_path / '.lock')!r}).acquire()\nexcept GiBenchError:\n    sys.exit(3)\n"
        )
        assert subprocess.run([sys.executable, "-c", code]).returncode == 3
    # released: a second holder succeeds
    DirectoryLock(tmp_path / ".lock").acquire()
    with pytest.raises(GiBenchError):
        # flock locks are per open file description: a second open in this process conflicts too
        DirectoryLock(tmp_path / ".lock").acquire()


def test_exchange_dirs_swaps_two_folders_in_one_step(tmp_path):
    from gi_bench.files import exchange_dirs

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "old").write_text("1")
    (tmp_path / "b" / "new").write_text("2")
    if not exchange_dirs(tmp_path / "b", tmp_path / "a"):
        import pytest

        pytest.skip("renameat2(RENAME_EXCHANGE) is not available here")
    assert [p.name for p in (tmp_path / "a").iterdir()] == ["new"]
    assert [p.name for p in (tmp_path / "b").iterdir()] == ["old"]
