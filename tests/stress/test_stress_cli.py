"""`gi-bench stress`: runs its axes, writes the report, exits 1 on a failed check, 2 on bad input; the leaderboard
shows the report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers.cli import gi

from gi_bench.benchmark.stress.checks import check
from gi_bench.benchmark.stress.suite import StressConfig, run_stress

FROZEN_RESULTS = Path(__file__).resolve().parents[1] / "benchmark" / "data" / "frozen" / "results.json"


def test_the_command_writes_the_report_and_the_leaderboard_shows_it(tmp_path):
    out = tmp_path / "stress"
    r = gi("stress", "--out", out, "--axis", "degenerate_geometry")
    assert r.returncode == 0, r.stdout + r.stderr
    doc = json.loads((out / "stress.json").read_text())
    assert doc["kind"] == "gi-bench-stress-report" and doc["profile"] == "quick"
    assert doc["checks"] and all(c["axis"] == "degenerate_geometry" and c["passed"] for c in doc["checks"])
    assert doc["total"] == len(doc["checks"]) == doc["passed"] and doc["failed"] == 0
    md = (out / "stress.md").read_text()
    assert "## degenerate_geometry" in md and "| flipped_floor / sampled queries |" in md
    assert "<table>" in (out / "stress.html").read_text()
    assert "checks," in r.stdout and "0 failed" in r.stdout

    from gi_bench.benchmark.leaderboard import build_leaderboard

    site = build_leaderboard([FROZEN_RESULTS], tmp_path / "site", stress=out)
    page = site.index.read_text()
    assert 'id="stress"' in page and "degenerate_geometry" in page
    assert f"{doc['passed']} of {doc['total']} checks passed" in page
    assert (tmp_path / "site" / "assets" / "stress.html").is_file()

    again = gi("stress", "--out", out, "--axis", "degenerate_geometry")
    assert again.returncode == 2 and "--overwrite" in again.stderr


def test_a_failing_or_crashing_axis_is_a_failed_check_and_the_run_still_reports(tmp_path, monkeypatch):
    import gi_bench.benchmark.stress.suite as stress

    def fails(ctx):
        yield check("demo_fail", "case", "suite", "a value over its tolerance", 2.0, 1.0)

    def crashes(ctx):
        raise ZeroDivisionError("boom")
        yield  # pragma: no cover

    monkeypatch.setattr(stress, "_axes", lambda: {"demo_fail": fails, "demo_crash": crashes})
    report = run_stress(StressConfig(out=tmp_path / "r"))
    assert [c.passed for c in report.checks] == [False, False]
    assert "ZeroDivisionError: boom" in report.checks[1].note
    assert json.loads((tmp_path / "r" / "stress.json").read_text())["passed"] == 0


@pytest.mark.parametrize("args, needle", [
    (["--axis", "light_scal"], "unknown stress axis"),
    (["--model", "nowhere.pt"], "does not exist"),
    (["--profile", "huge"], "invalid choice"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, needle):
    r = gi("stress", "--out", tmp_path / "s", *args)
    assert r.returncode == 2 and needle in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "s").exists()


def test_a_documented_limitation_is_reported_as_known_and_does_not_fail_the_run(tmp_path, monkeypatch):
    import gi_bench.benchmark.stress.suite as stress

    def limited(ctx):
        c = check("demo_known", "case", "reference", "a value over its tolerance", 2.0, 1.0)
        c.known = "a documented limitation"
        yield c
        yield check("demo_known", "case 2", "reference", "fine", 0.5, 1.0)

    monkeypatch.setattr(stress, "_axes", lambda: {"demo_known": limited})
    report = run_stress(StressConfig(out=tmp_path / "r"))
    assert report.failed == [] and len(report.known) == 1
    assert "known limitation" in (tmp_path / "r" / "stress.md").read_text()
    assert "1 known limitation(s)" in report.summary_line()
