"""The `gi-bench` command line as a user meets it: help, version, bad input, demo."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from helpers.cli import gi as run_gi


def gi(*args, timeout=120, cwd=None) -> subprocess.CompletedProcess:
    return run_gi(*args, timeout=timeout, cwd=cwd)


@pytest.mark.parametrize("argv", [["--help"], ["generate", "--help"], ["demo", "--help"]])
def test_help_imports_no_heavy_modules(argv):
    code = (
        "import sys\n"
        "from gi_bench.cli import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit as e:\n"
        "    assert e.code == 0, e.code\n"
        "heavy = [m for m in ('pxr', 'pyarrow', 'numpy', 'tqdm') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "usage: gi-bench" in r.stdout


def test_version():
    from gi_bench import __version__

    r = gi("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"gi-bench {__version__}"


@pytest.fixture
def a_file(tmp_path) -> Path:
    path = tmp_path / "somefile"
    path.write_text("x")
    return path


BAD = {
    "no command": ([], "no command"),
    "unknown command": (["frobnicate"], "invalid choice: 'frobnicate'"),
    "unknown flag": (["generate", "--out", "{out}", "--bogus"], "unrecognized arguments: --bogus"),
    "missing out": (["generate"], "--out"),
    "unknown preset": (["generate", "--out", "{out}", "--preset", "tinyy"], "did you mean 'tiny'?"),
    "zero scenes": (["generate", "--out", "{out}", "--num-scenes", "0"], "at least 1"),
    "negative scenes": (["generate", "--out", "{out}", "--num-scenes", "-3"], "at least 1"),
    "not a number": (["generate", "--out", "{out}", "--num-scenes", "many"], "expected an integer"),
    "too many scenes": (["generate", "--out", "{out}", "--num-scenes", "100000000"], "at most"),
    "negative seed": (["generate", "--out", "{out}", "--seed", "-1"], "--seed"),
    "zero workers": (["generate", "--out", "{out}", "--workers", "0"], "--workers"),
    "demo zero workers": (["demo", "--out", "{out}", "--workers", "0"], "--workers"),
    "unknown executor": (["generate", "--out", "{out}", "--executor", "dsk"], "invalid choice: 'dsk'"),
    "out is a file": (["generate", "--out", "{file}"], "existing file"),
    "demo out is a file": (["demo", "--out", "{file}"], "existing file"),
    "out under a file": (["generate", "--out", "{file}/sub"], "is a file"),
    "out not writable": (["generate", "--out", "/proc/gi-bench-test/data"], "not writable"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path, a_file):
    argv, needle = BAD[case]
    out = tmp_path / "out"
    argv = [a.format(out=out, file=a_file) for a in argv]
    before = sorted(os.listdir(tmp_path))
    r = gi(*argv, cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("gi-bench: error: ") and "; " in lines[0], lines[0]
    assert needle in lines[0], lines[0]
    assert r.stdout == ""
    assert sorted(os.listdir(tmp_path)) == before
    assert not out.exists()
    assert a_file.read_text() == "x"


COLUMNS = ["scene", "split", "rooms", "triangles", "lights", "scene points", "queries", "dropped", "ref spp",
           "ref target", "ref err med", "ref err p95", "views", "view px", "pt spp", "pt (s)", "time (s)"]


def _table(stdout: str) -> tuple[list[str], list[list[str]], list[str]]:
    """The dataset table of the demo's output (the lines between its first two section headers)."""
    section = stdout.split("== dataset", 1)[1].split("\n== ", 1)[0]
    lines = [ln for ln in section.splitlines()[1:] if ln.strip()]
    header = lines[0]
    assert re.split(r"\s{2,}", header.strip()) == COLUMNS
    rows = [re.split(r"\s{2,}", ln.strip()) for ln in lines if not ln.startswith(("-", "scene "))]
    body = [r for r in rows if r[0] != "total"]
    total = [r for r in rows if r[0] == "total"]
    assert len(total) == 1
    return header, body, total[0]


@pytest.mark.slow
def test_demo_runs_the_whole_journey_and_resumes(tmp_path):
    import json

    from gi_bench.benchmark.leaderboard import read_embedded_data
    from gi_bench.benchmark.submission import validate_results_document, validate_submission
    from gi_bench.dataset.manifest import Manifest, RunLog, SceneMeta
    from gi_bench.generators.presets import get_preset

    out = tmp_path / "demo"
    r = gi("demo", "--out", out, timeout=1200)
    assert r.returncode == 0, r.stderr
    data = out / "dataset"
    _, body, total = _table(r.stdout)
    manifest = Manifest.load(data / "manifest.json")
    assert manifest.preset == "tiny" and manifest.seed == 0
    assert manifest.num_scenes == get_preset("tiny").num_scenes
    assert [row[0] for row in body] == manifest.scene_ids()
    times = RunLog.load(data / "run.json").scene_times()
    for row in body:
        meta = SceneMeta.load(data / "scenes" / row[0] / "meta.json")
        ref = meta.references
        assert row[1:7] == [meta.split, str(meta.rooms), str(meta.triangles), str(meta.num_lights),
                            str(meta.scene_points.count), str(ref["queries_kept"])]
        assert ref["queries_kept"] + sum(ref["dropped"].values()) == meta.queries.count
        target = get_preset("tiny").settings(meta.split).target_rel_error
        assert row[7:12] == [str(sum(ref["dropped"].values())), f"{ref['spp_median']:.0f}", f"{100 * target:.2f}%",
                             f"{100 * ref['rel_error_median']:.2f}%", f"{100 * ref['rel_error_p95']:.2f}%"]
        assert row[12:15] == [str(len(meta.views)), str(sum(v["queries"] for v in meta.views)),
                              str(get_preset("tiny").view_pt_spp)]
        assert len(meta.views) == get_preset("tiny").views and float(row[15]) > 0
        assert float(row[16]) == pytest.approx(times[row[0]], abs=0.006)
    assert int(total[2]) == sum(int(row[3]) for row in body)
    assert int(total[5]) == sum(int(row[6]) for row in body)
    # the manifest summarizes each split's reference settings and the noise they reached
    for split, ids in manifest.splits.items():
        summary = manifest.references[split]
        metas = [SceneMeta.load(data / "scenes" / sid / "meta.json").references for sid in ids]
        assert summary["settings"]["target_rel_error"] == get_preset("tiny").settings(split).target_rel_error
        assert summary["scenes"] == len(ids) and summary["queries"] == sum(m["queries_kept"] for m in metas)
        assert summary["rel_error_p95_max"] == max(m["rel_error_p95"] for m in metas)

    # every method evaluated, valid, scored, and on the page
    methods = ["lte-tiny", "renderformer-tiny", "constant"]
    for name in methods:
        sub = out / "submissions" / name
        assert validate_submission(sub, data) == [], name
        results = json.loads((sub / "results.json").read_text())
        assert validate_results_document(results) == [] and results["model"]["name"] == name
        assert results["dataset"]["split"] == "test" and name in r.stdout
    trade = json.loads((out / "tradeoff" / "tradeoff.json").read_text())
    assert set(trade["models"]) == set(methods)
    assert (out / "scaling" / "scaling.csv").is_file() and (out / "scaling" / "scaling.png").is_file()
    stress = json.loads((out / "stress" / "stress.json").read_text())
    assert stress["profile"] == "quick" and f"{stress['passed']} of {stress['total']} checks passed" in r.stdout
    assert stress["total"] == len(stress["checks"])
    index = out / "site" / "index.html"
    assert f"leaderboard page: {index}" in r.stdout
    page = read_embedded_data(index.read_text())
    assert json.dumps(page).count("renderformer-tiny") >= 1

    again = gi("demo", "--out", out, timeout=600)
    assert again.returncode == 0, again.stderr
    assert again.stdout == r.stdout  # resumed: nothing redone, the same tables from the files on disk
    assert all(s.status == "skipped" for s in RunLog.load(data / "run.json").runs[-1].scenes.values())
    assert "already scored" in again.stderr and "tradeoff: already done" in again.stderr
    assert "stress: already done" in again.stderr
