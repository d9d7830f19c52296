"""The Dask executor: same bytes as the local executor, survives a worker killed mid-scene,
clear one-line errors for bad or unreachable scheduler addresses.

Uses real `distributed.LocalCluster`s with 2 worker processes. Skipped without dask.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")

from helpers.cli import GI, gi  # noqa: E402
from helpers.datasets import expected_scene_files, scene_file_names, scene_hashes, scratch  # noqa: E402

from gi_bench.dataset.layout import DatasetLayout  # noqa: E402
from gi_bench.dataset.manifest import RunLog  # noqa: E402
from gi_bench.pipeline.executors import THREAD_ENV_VARS, DaskExecutor, check_dask_address  # noqa: E402

N = 6  # tiny: train 0..3, val 1000000, test 1100000
FAST_CONNECT = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "3s"}








def one_error_line(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("gi-bench: error: ") and ";" in lines[0]
    return lines[0]


def assert_same_as_reference(root: Path, reference: Path, ref_hashes: dict[str, str]) -> None:
    assert scene_hashes(root) == ref_hashes
    assert (root / "manifest.json").read_bytes() == (reference / "manifest.json").read_bytes()
    assert scratch(root) == []
    for sid in DatasetLayout(root).complete_scene_names():
        assert scene_file_names(root / "scenes" / sid) == expected_scene_files("tiny")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ref") / "data"
    r = gi("generate", "--out", root, "--num-scenes", N, "--workers", 1)
    assert r.returncode == 0, r.stderr
    return root


@pytest.fixture(scope="module")
def ref_hashes(reference) -> dict[str, str]:
    hashes = scene_hashes(reference)
    assert len(hashes) == N * len(expected_scene_files("tiny"))  # + ground_truth.parquet and the views
    return hashes


def _probe(k):
    return k * k, os.getpid(), {name: os.environ.get(name) for name in THREAD_ENV_VARS}


def test_local_cluster_workers_are_single_threaded_processes(monkeypatch):
    monkeypatch.setenv("OMP_NUM_THREADS", "4")  # the workers must not inherit this
    with DaskExecutor(workers=2) as ex:
        out = list(ex.map_unordered(_probe, [(k,) for k in range(6)]))
        info = ex.client.scheduler_info()["workers"]
        cluster = ex._cluster
    assert len(info) == 2 and all(w["nthreads"] == 1 for w in info.values())
    assert sorted(item[0] for item, _ in out) == list(range(6))
    assert all(result[0] == item[0] ** 2 for item, result in out)
    assert all(result[1] != os.getpid() for _, result in out)
    assert all(set(result[2].values()) == {"1"} for _, result in out), out
    assert os.environ["OMP_NUM_THREADS"] == "4"  # this process's environment is restored
    assert cluster.status.name == "closed"


def test_dask_executor_output_is_identical_to_local(tmp_path, reference, ref_hashes):
    root = tmp_path / "data"
    r = gi("generate", "--out", root, "--num-scenes", N, "--executor", "dask", "--workers", 2)
    assert r.returncode == 0, r.stderr
    assert_same_as_reference(root, reference, ref_hashes)
    run = RunLog.load(root / "run.json").runs[-1]
    assert run.executor == "dask" and run.workers == 2 and run.status == "completed"
    assert all(s.status == "generated" for s in run.scenes.values()) and len(run.scenes) == N
    # each task's interval and worker process are logged (perf/bench_dask.py --steady reads them)
    for s in run.scenes.values():
        started, finished = (datetime.strptime(t, "%Y-%m-%dT%H:%M:%S.%fZ") for t in (s.started_utc, s.finished_utc))
        assert started <= finished and (finished - started).total_seconds() <= s.wall_s + 1.0
        host, pid = s.worker.rsplit(":", 1)
        assert host == socket.gethostname() and int(pid) != os.getpid()


@pytest.fixture
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=logging.ERROR) as c:
        with distributed.Client(c, set_as_default=False) as client:
            yield c, client


def _pid_gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except (FileNotFoundError, ProcessLookupError):
        return True


def test_worker_killed_mid_scene_loses_and_duplicates_nothing(tmp_path, cluster, reference, ref_hashes):
    c, client = cluster
    root = tmp_path / "data"
    scenes = root / "scenes"
    proc = subprocess.Popen([*GI, "generate", "--out", str(root), "--num-scenes", str(N), "--executor", "dask",
                             "--dask-address", c.scheduler_address],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    worker_pids = set(client.run(os.getpid).values())
    killed = None  # (scene id, worker pid) of a scene whose worker died before committing it
    deadline = time.monotonic() + 60
    try:
        while killed is None and proc.poll() is None and time.monotonic() < deadline:
            try:
                tmps = [n for n in os.listdir(scenes) if n.startswith(".tmp-")]
            except FileNotFoundError:
                tmps = []
            if not tmps:
                time.sleep(0.001)
                continue
            name = tmps[0]  # .tmp-<scene id>-<worker pid>-<hex>
            _, sid, pid, _ = name.split("-")
            pid = int(pid)
            if pid not in worker_pids:
                worker_pids = set(client.run(os.getpid).values())
            assert pid in worker_pids  # written by a Dask worker process
            os.kill(pid, signal.SIGKILL)
            t_kill = time.monotonic()
            while not _pid_gone(pid) and time.monotonic() - t_kill < 5:
                time.sleep(0.001)
            # the scratch folder outlives its writer: the scene was not committed by it
            if (scenes / name).is_dir():
                killed = sid, pid
        out, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert killed is not None, "could not kill a worker while it was writing a scene"
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    # every scene reported exactly once, the killed one redone by another (or the restarted) worker
    lines = [ln for ln in err.splitlines() if ln.startswith("gi-bench: [")]
    assert len(lines) == N, err
    assert len({ln.split()[2] for ln in lines}) == N
    assert killed[0] in {ln.split()[2] for ln in lines}
    assert_same_as_reference(root, reference, ref_hashes)  # also: no scratch folders left
    run = RunLog.load(root / "run.json").runs[-1]
    assert run.status == "completed" and len(run.scenes) == N
    assert all(s.status == "generated" for s in run.scenes.values())
    # the external cluster is left running (and the dead worker replaced by its nanny)
    assert c.status.name == "running"
    client.wait_for_workers(2, timeout=30)
    assert killed[1] not in client.run(os.getpid).values()


def test_a_second_commit_of_a_scene_keeps_the_first(tmp_path):
    """A retried task whose first attempt did commit (the worker died before reporting)."""
    from gi_bench.errors import GiBenchError
    from gi_bench.pipeline.generate import GenerateConfig, generate_scene_task

    config = GenerateConfig(tmp_path / "data", num_scenes=1)
    layout = DatasetLayout(config.out)
    layout.scenes_dir.mkdir(parents=True)
    first = generate_scene_task(config, "train", 0)
    folder = layout.scene_dir(first.scene_id)
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in folder.iterdir()}
    again = generate_scene_task(config, "train", 0)
    assert again.meta == first.meta
    assert {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in folder.iterdir()} == before
    assert scratch(config.out) == []
    # a folder with other content is an error, not silently accepted
    (folder / "queries.parquet").write_bytes(b"other")
    with pytest.raises(GiBenchError, match="written meanwhile"):
        generate_scene_task(config, "train", 0)
    assert (folder / "queries.parquet").read_bytes() == b"other"
    assert scratch(config.out) == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("address", ["localhost:8786", "tcp://localhost", "tcp://:8786", "http://h:8786",
                                     "tcp://h:0", "tcp://h:70000", "tcp://h:port", "tcp://h:8786/x", ""])
def test_check_dask_address_rejects(address):
    assert "tcp://HOST:PORT" in check_dask_address(address)


def test_check_dask_address_accepts():
    for address in ("tcp://127.0.0.1:8786", "tcp://scheduler.example:1", "tcp://[::1]:8786"):
        assert check_dask_address(address) is None


BAD = {
    "bad address": (["generate", "--executor", "dask", "--dask-address", "localhost:8786"], "tcp://HOST:PORT"),
    "demo bad address": (["demo", "--executor", "dask", "--dask-address", "tcp://x"], "tcp://HOST:PORT"),
    "address without dask": (["generate", "--dask-address", "tcp://127.0.0.1:8786"], "needs --executor dask"),
    "unreachable": (["generate", "--executor", "dask", "--dask-address", "tcp://127.0.0.1:{port}"],
                    "cannot reach the Dask scheduler at tcp://127.0.0.1:{port}"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_dask_arguments_are_one_line_exit_2_and_write_nothing(case, tmp_path):
    argv, needle = BAD[case]
    port = _free_port()
    out = tmp_path / "out"
    t0 = time.monotonic()
    line = one_error_line(gi(*[a.format(port=port) for a in argv], "--out", out, env=FAST_CONNECT, cwd=tmp_path))
    assert needle.format(port=port) in line, line
    if case == "unreachable":
        assert "start one with 'dask scheduler' or drop --dask-address" in line
        assert time.monotonic() - t0 < 30
    assert os.listdir(tmp_path) == []


def _run_python(code: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=cwd)


def test_missing_dask_install_is_one_line(tmp_path):
    code = ("import sys\n"
            "sys.modules['distributed'] = None  # as if not installed\n"
            "from gi_bench.cli import main\n"
            f"sys.exit(main(['generate', '--out', {str(tmp_path / 'out')!r}, '--executor', 'dask']))\n")
    line = one_error_line(_run_python(code, tmp_path))
    assert 'pip install "dask[distributed]"' in line
    assert os.listdir(tmp_path) == []


def test_help_and_local_runs_never_import_dask(tmp_path):
    code = ("import sys\n"
            "from gi_bench.cli import main\n"
            "try:\n"
            "    main(['generate', '--help'])\n"
            "except SystemExit as e:\n"
            "    assert e.code == 0\n"
            "assert not {'dask', 'distributed'} & set(sys.modules)\n"
            f"assert main(['generate', '--out', {str(tmp_path / 'out')!r}, '--num-scenes', '1']) == 0\n"
            "loaded = sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed'))\n"
            "assert not loaded, loaded\n")
    r = _run_python(code, tmp_path)
    assert r.returncode == 0, r.stderr
