"""Memory-scaling measurement: one fresh subprocess per point, OOM marked instead of crashing the sweep."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from gi_bench.benchmark.scaling import ScalingSpec, measure, sweep, synthetic_scene  # noqa: E402


def test_synthetic_scene_is_seeded_and_shaped():
    a, qa = synthetic_scene(500, 64, seed=3)
    b, qb = synthetic_scene(500, 64, seed=3)
    assert a.shape == (500, 12) and qa.shape == (64, 9) and a.dtype == torch.float32
    assert torch.equal(a, b) and torch.equal(qa, qb)
    assert not torch.equal(a, synthetic_scene(500, 64, seed=4)[0])
    assert torch.allclose(a[:, 3:6].norm(dim=1), torch.ones(500))
    assert (a[:, 9:12] >= 0).all() and (a[:, 9:12] > 0).any()


def test_measure_one_point_in_a_subprocess():
    point = measure(ScalingSpec("constant", primitives=2000, queries=256, threads=1))
    assert point.status == "ok", point.message
    assert point.peak_bytes is not None and point.peak_bytes >= 0 and point.seconds > 0
    assert point.baseline_bytes > 50 * 2**20  # the child imported torch: its RSS before the call
    assert point.parameters >= 1 and point.info["threads"] == 1


def test_training_step_of_a_real_model_needs_more_than_inference():
    spec = dict(model="renderformer", preset="tiny", primitives=1024, queries=256, threads=1,
                config_overrides={"attention": "math"})
    infer = measure(ScalingSpec(mode="infer", **spec))
    train = measure(ScalingSpec(mode="train", **spec))
    assert infer.status == train.status == "ok", (infer.message, train.message)
    assert infer.info["attention"] == "math"
    assert train.peak_bytes > infer.peak_bytes > 0


def test_out_of_memory_is_marked_and_the_sweep_goes_on():
    # a limit below the RSS of a Python process with torch imported: the child is killed
    small = [ScalingSpec("constant", primitives=n, queries=64) for n in (100, 200)]
    other = ScalingSpec("constant", primitives=100, queries=64, mode="train")
    points = sweep([*small, other], limit_bytes=20 * 2**20)
    assert [p.status for p in points] == ["oom", "skipped", "oom"]
    assert "limit" in points[0].message and "ran out of memory" in points[1].message


def test_bad_spec_is_refused():
    with pytest.raises(ValueError, match="mode must be one of"):
        measure(ScalingSpec("constant", primitives=10, mode="fit"))


# --- the study: `gi-bench scaling` ---------------------------------------------------------------

import csv  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

from gi_bench.benchmark import scaling  # noqa: E402
from gi_bench.benchmark.scaling import (  # noqa: E402
    CSV_COLUMNS,
    ScalingConfig,
    ScalingPoint,
    parse_primitives,
    run_scaling,
)
from gi_bench.cli import build_parser  # noqa: E402
from gi_bench.cli import scaling as cli_scaling  # noqa: E402
from gi_bench.errors import UsageError  # noqa: E402


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class FakeMeasure:
    """Stands in for `measure` (no subprocess): records each call; a point's numbers are functions of its spec and
    of how often that spec was measured, so repeats differ. `fail` maps (kernel or model, primitives) -> status."""

    def __init__(self, fail=None):
        self.calls = []
        self.fail = fail or {}

    def __call__(self, spec, limit_bytes=None, timeout_s=1800.0):
        self.calls.append(spec)
        kernel = spec.config_overrides.get("attention", spec.model)
        status = self.fail.get((kernel, spec.primitives))
        if status == "raise":
            raise RuntimeError("parent-side failure")
        if status == "oom":
            return ScalingPoint(spec, "oom", message="killed: RSS 9.00 GiB over the 1.00 GiB limit")
        if status == "timeout":
            return ScalingPoint(spec, "error", message=f"killed: over the {timeout_s:.0f} s time limit")
        if status == "error":
            return ScalingPoint(spec, "error", message="ModelInputError: bad\nsecond line")
        k = sum(1 for s in self.calls if s == spec)  # 1, 2, 3 ... for repeats of the same point
        quad = 2 if kernel == "math" else 1
        return ScalingPoint(spec, "ok", peak_bytes=spec.primitives ** quad * 10 + 1000 * k, seconds=0.01 * k,
                            parameters=123, info={"threads": spec.threads})


@pytest.fixture
def fake(monkeypatch):
    def install(**kw):
        f = FakeMeasure(**kw)
        monkeypatch.setattr(scaling, "measure", f)
        return f

    return install


def _config(out, **kw):
    base = dict(models=("lte", "renderformer"), primitives=(256, 512), queries=64, repeats=2,
                limit_bytes=2**30)
    base.update(kw)
    return ScalingConfig(out=str(out), **base)


def test_parse_primitives_accepts_scientific_and_plain_sizes():
    assert parse_primitives("1e3,4096, 1.6e4") == (1000, 4096, 16000)
    assert parse_primitives("512,256,512") == (256, 512)
    for text, match in (("1e3,abc", "'abc' is not a number"), ("0", "below 1"), ("-5", "below 1"),
                        ("1.5e0", "not a whole number"), ("inf", "not a whole number"), (" , ", "empty")):
        with pytest.raises(UsageError, match=match):
            parse_primitives(text)


def _args(argv):
    return build_parser().parse_args(["scaling", *argv])


def test_command_line_parses_into_a_config(tmp_path):
    args = _args(["--out", str(tmp_path), "--primitives", "1e3,2e3", "--repeats", "4", "--limit-gb", "0.5",
                  "--mode", "train", "--kernels", "math"])
    assert args.func is cli_scaling.run
    config = cli_scaling.from_args(args)
    assert config.primitives == (1000, 2000) and config.repeats == 4 and config.mode == "train"
    assert config.limit_bytes == 2**29 and config.threads == 1 and config.models == ("lte", "renderformer")
    assert config.curves() == [("lte", "-"), ("renderformer", "math")]
    assert ScalingConfig(out="x").curves() == [("lte", "-"), ("renderformer", "math"), ("renderformer", "efficient")]


def test_help_text_renders(capsys):
    with pytest.raises(SystemExit) as info:
        _args(["--help"])
    assert info.value.code == 0
    assert "--limit-gb" in capsys.readouterr().out


@pytest.mark.parametrize("argv, match", [
    (["--models", "lte,renderfomer"], "unknown model 'renderfomer' \\(did you mean 'renderformer'\\?\\)"),
    (["--primitives", "1e3,x"], "--primitives: 'x' is not a number"),
    (["--primitives", "0,10"], "below 1"),
    (["--kernels", "flash"], "unknown attention kernel 'flash'"),
    (["--models", "lte", "--kernels", "math"], "kernels apply only to renderformer"),
])
def test_bad_command_lines_are_one_line_usage_errors(tmp_path, argv, match):
    with pytest.raises(UsageError, match=match) as info:
        cli_scaling.from_args(_args(["--out", str(tmp_path), *argv]))
    assert "\n" not in str(info.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_is_refused(tmp_path):
    with pytest.raises(UsageError, match="no CUDA device.*--device cpu"):
        cli_scaling.from_args(_args(["--out", str(tmp_path), "--device", "cuda"]))


def test_unknown_preset_names_the_model(tmp_path, fake):
    fake()
    with pytest.raises(UsageError, match="model 'lte' has no preset 'huge'"):
        run_scaling(_config(tmp_path, preset="huge"))


def test_tables_json_and_figure_are_written(tmp_path, fake):
    f = fake()
    report = run_scaling(_config(tmp_path))
    assert len(f.calls) == report.measured == 3 * 2 * 2 and report.reused == 0
    assert {s.preset for s in f.calls} == {"tiny"} and {s.threads for s in f.calls} == {1}
    assert {s.config_overrides.get("attention") for s in f.calls if s.model == "renderformer"} == {"math",
                                                                                                   "efficient"}
    rows = _read_csv(tmp_path / "scaling.csv")
    assert tuple(rows[0]) == CSV_COLUMNS and len(rows) == 12
    assert {(r["model"], r["kernel"]) for r in rows} == {("lte", "-"), ("renderformer", "math"),
                                                          ("renderformer", "efficient")}
    assert {r["status"] for r in rows} == {"ok"} and {r["repeat"] for r in rows} == {"0", "1"}
    summary = _read_csv(tmp_path / "scaling_summary.csv")
    assert len(summary) == 6
    meta = json.loads((tmp_path / "scaling.json").read_text())
    assert meta["state"] == "complete" and meta["config"]["primitives"] == [256, 512]
    assert meta["torch"] == torch.__version__ and meta["machine"]["cores"] >= 1 and meta["date"]
    assert meta["counts"]["ok"] == 12 and meta["limit_bytes_used"] == 2**30
    assert (tmp_path / "scaling.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "RenderFormer (math attention)" in (tmp_path / "scaling.svg").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scaling.csv", "scaling.json", "scaling.png",
                                                           "scaling.svg", "scaling_summary.csv"]  # no temp files


def test_repeats_give_median_and_spread(tmp_path, fake):
    fake()
    run_scaling(_config(tmp_path, models=("renderformer",), kernels=("math",), primitives=(300,), repeats=3))
    rows = _read_csv(tmp_path / "scaling.csv")
    (s,) = _read_csv(tmp_path / "scaling_summary.csv")
    peaks, secs = [int(r["peak_bytes"]) for r in rows], [float(r["seconds"]) for r in rows]
    assert len(set(peaks)) == 3
    assert int(s["peak_bytes_median"]) == statistics.median(peaks)
    assert int(s["peak_bytes_min"]) == min(peaks) < int(s["peak_bytes_max"]) == max(peaks)
    assert float(s["seconds_median"]) == pytest.approx(statistics.median(secs))
    assert s["status"] == "ok" and s["repeats"] == s["ok"] == "3"


def test_out_of_memory_skips_the_rest_of_that_curve_only(tmp_path, fake):
    f = fake(fail={("math", 512): "oom"})
    run_scaling(_config(tmp_path, primitives=(256, 512, 1024)))
    rows = {(r["kernel"], int(r["primitives"]), int(r["repeat"])): r for r in _read_csv(tmp_path / "scaling.csv")}
    assert rows["math", 512, 0]["status"] == "oom" and "limit" in rows["math", 512, 0]["message"]
    assert [rows["math", n, r]["status"] for n, r in ((512, 1), (1024, 0), (1024, 1))] == ["skipped"] * 3
    assert "512 ran out of memory" in rows["math", 1024, 0]["message"]
    assert rows["efficient", 1024, 1]["status"] == rows["-", 1024, 1]["status"] == "ok"
    assert not any(s.primitives == 1024 and s.config_overrides.get("attention") == "math" for s in f.calls)
    summary = {(s["kernel"], int(s["primitives"])): s for s in _read_csv(tmp_path / "scaling_summary.csv")}
    assert summary["math", 512]["status"] == "oom" and summary["math", 1024]["status"] == "skipped"
    assert summary["math", 512]["peak_bytes_median"] == ""
    svg = (tmp_path / "scaling.svg").read_text()
    assert "OOM" in svg and "O(N)" in svg and "O(N²)" in svg


def test_a_point_over_the_time_limit_skips_larger_sizes(tmp_path, fake):
    fake(fail={("lte", 256): "timeout"})
    run_scaling(_config(tmp_path, models=("lte",), timeout_s=7))
    statuses = [r["status"] for r in _read_csv(tmp_path / "scaling.csv")]
    assert statuses == ["error", "skipped", "skipped", "skipped"]
    assert "time limit" in (tmp_path / "scaling.svg").read_text()
    f = fake()
    report = run_scaling(_config(tmp_path, models=("lte",), timeout_s=7))  # a time-out is not paid for twice
    assert f.calls == [] and report.reused == 1
    with pytest.raises(UsageError, match="timeout_s 7 -> 9"):
        run_scaling(_config(tmp_path, models=("lte",), timeout_s=9))


def test_a_bad_point_is_recorded_and_the_sweep_goes_on(tmp_path, fake):
    fake(fail={("lte", 256): "error", ("efficient", 256): "raise"})
    report = run_scaling(_config(tmp_path))
    rows = {(r["kernel"], int(r["primitives"]), int(r["repeat"])): r for r in _read_csv(tmp_path / "scaling.csv")}
    assert rows["-", 256, 0]["status"] == "error" and rows["-", 256, 0]["message"] == "ModelInputError: bad second line"
    assert rows["efficient", 256, 1]["status"] == "error"
    assert "RuntimeError: parent-side failure" in rows["efficient", 256, 1]["message"]
    assert rows["-", 512, 0]["status"] == rows["efficient", 512, 0]["status"] == "ok"  # errors do not skip
    assert report.measured == 12


def test_rerun_reuses_measured_points_and_measures_only_new_ones(tmp_path, fake, monkeypatch):
    monkeypatch.setattr(scaling, "plot_scaling", lambda *a, **k: None)  # the figure is tested elsewhere
    fake(fail={("lte", 512): "error"})
    run_scaling(_config(tmp_path))
    before = (tmp_path / "scaling.csv").read_text()
    lines = []
    f = fake()
    report = run_scaling(_config(tmp_path), progress=lines.append)
    assert [s.model for s in f.calls] == ["lte", "lte"]  # only the two error repeats are measured again
    assert report.reused == 10 and report.measured == 2
    assert "10 of 12 points already measured are not re-run" in lines[0]
    assert sum("(already measured)" in x for x in lines) == 10
    old = {tuple(r[c] for c in ("kernel", "primitives", "repeat")): r for r in csv.DictReader(before.splitlines())}
    new = {tuple(r[c] for c in ("kernel", "primitives", "repeat")): r for r in _read_csv(tmp_path / "scaling.csv")}
    assert new["math", "512", "1"] == old["math", "512", "1"]  # reused rows are unchanged
    assert new["-", "512", "0"]["status"] == "ok"

    f = fake()
    report = run_scaling(_config(tmp_path, primitives=(256, 512, 1024)))  # a larger size: only it runs
    assert {s.primitives for s in f.calls} == {1024} and len(f.calls) == 6 and report.reused == 12
    f = fake()
    run_scaling(_config(tmp_path, overwrite=True, primitives=(256,), repeats=1))
    assert len(f.calls) == 3 and len(_read_csv(tmp_path / "scaling.csv")) == 3


def test_rerun_with_other_settings_is_refused(tmp_path, fake, monkeypatch):
    monkeypatch.setattr(scaling, "plot_scaling", lambda *a, **k: None)
    fake()
    run_scaling(_config(tmp_path, models=("lte",)))
    with pytest.raises(UsageError, match="other settings \\(queries 64 -> 128\\).*--overwrite"):
        run_scaling(_config(tmp_path, models=("lte",), queries=128))
    (tmp_path / "scaling.json").unlink()
    with pytest.raises(UsageError, match="scaling.json is missing or damaged.*--overwrite"):
        run_scaling(_config(tmp_path, models=("lte",)))


def test_cmd_scaling_prints_a_table_and_the_paths(tmp_path, fake, capsys):
    fake(fail={("math", 512): "oom"})
    rc = cli_scaling.run(_args(["--out", str(tmp_path), "--primitives", "256,512", "--queries", "64",
                                    "--repeats", "1", "--limit-gb", "1"]))
    out = capsys.readouterr().out
    assert rc == 0
    assert re.search(r"renderformer +math +512 +oom", out) and "ok 1/1" in out
    assert str(tmp_path / "scaling.png") in out and "memory limit 1.00 GiB" in out


def test_module_top_level_is_stdlib_only():
    code = ("import sys, gi_bench.benchmark.scaling as s; "
            "print([m for m in ('torch', 'numpy', 'matplotlib', 'psutil') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_real_sweep_in_fresh_processes_with_an_oom_curve(tmp_path):
    # real subprocesses: the constant model twice (a spread), RenderFormer under a limit below a torch process's RSS
    ok = run_scaling(ScalingConfig(out=str(tmp_path / "ok"), models=("constant",), primitives=(256,), queries=64,
                                   repeats=2, limit_bytes=4 * 2**30))
    assert [r["status"] for r in ok.rows] == ["ok", "ok"], ok.rows
    assert all(r["seconds"] > 0 and r["peak_bytes"] >= 0 for r in ok.rows)
    oom = run_scaling(ScalingConfig(out=str(tmp_path / "oom"), models=("renderformer",), kernels=("math",),
                                    primitives=(256, 512), queries=64, repeats=2, limit_bytes=20 * 2**20))
    assert [r["status"] for r in oom.rows] == ["oom", "skipped", "skipped", "skipped"] and oom.measured == 1
    assert (tmp_path / "oom" / "scaling.png").stat().st_size > 0
