"""gi-bench leaderboard: the static site, unit-tested here and loaded in real headless Chromium.

The browser test drives Debian's `chromium` through the Chrome DevTools Protocol over
``--remote-debugging-pipe`` (file descriptors 3 and 4, NUL-separated JSON), so it needs no Python
package beyond the standard library and never touches the network. Without a chromium binary it
fails with a clear message, unless GI_BENCH_SKIP_BROWSER=1 (then it is skipped).
"""

from __future__ import annotations

import base64
import copy
import json
import os
import queue
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from gi_bench.benchmark import leaderboard as lb
from gi_bench.benchmark.submission import validate_results_document
from gi_bench.cli import build_parser
from gi_bench.cli import leaderboard as cli_leaderboard
from gi_bench.errors import GiBenchError, UsageError

REPO = Path(__file__).resolve().parents[2]
MANIFEST_A = "a" * 64
MANIFEST_B = "b" * 64
SCENES = ("val_1000000", "val_1000001")

METRIC_INFO = {
    "relmse": {"higher_is_better": False, "description": "relative MSE", "unit": "", "kind": "query"},
    "psnr_log1p": {"higher_is_better": True, "description": "PSNR of log1p", "unit": "dB", "kind": "query"},
    "ssim_tonemapped": {"higher_is_better": True, "description": "SSIM after tone mapping", "unit": "",
                        "kind": "view"},
}


# --- synthetic inputs ----------------------------------------------------------------------------


def _png(path: Path, seed: int, size: tuple[int, int] = (16, 12)) -> None:
    from PIL import Image

    rng = np.random.default_rng(seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(rng.integers(0, 256, size=(size[1], size[0], 3), dtype=np.uint8)).save(path, format="PNG")


def write_results(folder: Path, name: str, *, relmse, psnr, ssim, version: str = "1", parameters: int = 1000,
                  seconds_per_scene: float = 1.0, peak: int = 1 << 20, manifest: str = MANIFEST_A,
                  split: str = "val", images: bool = True, seed: int = 0) -> Path:
    """A schema-valid results.json in `folder` (with small PNGs when `images`); returns its path."""
    folder.mkdir(parents=True, exist_ok=True)
    mean = {"relmse": relmse, "psnr_log1p": psnr, "ssim_tonemapped": ssim}
    per_scene = {sid: dict(mean) for sid in SCENES}
    if isinstance(relmse, float):  # make the per-scene values differ but average to the mean
        per_scene[SCENES[0]]["relmse"], per_scene[SCENES[1]]["relmse"] = relmse * 0.5, relmse * 1.5
    floors = {"relmse": 0.0009, "psnr_log1p": 61.5}
    doc = {
        "schema_version": "1.0", "kind": "gi-bench-results", "gi_bench_version": "0.1.0",
        "created_utc": "2026-01-02T03:04:05Z", "submission_sha256": "c" * 64,
        "dataset": {"format_version": "1.0", "manifest_sha256": manifest, "preset": "tiny", "seed": 0,
                    "split": split, "scenes": len(SCENES)},
        "model": {"name": name, "version": version, "parameters": parameters, "description": f"the {name} model"},
        "metrics": {"per_scene": per_scene, "mean": mean},
        "noise_floors": {"per_scene": {sid: dict(floors) for sid in SCENES}, "mean": floors},
        "metric_info": METRIC_INFO,
        "absent": {"lpips": "no offline LPIPS weights"},
        "submission": {
            "hardware": {"device": "cpu", "name": "Test CPU (2 cores)", "memory_bytes": 8 << 30},
            "timings": {"total": {"encoder_s": 0.1, "decoder_s": seconds_per_scene * len(SCENES),
                                  "wall_s": 3.0, "peak_memory_bytes": peak},
                        "scenes": {sid: {"encoder_s": 0.05, "decoder_s": seconds_per_scene, "peak_memory_bytes": peak,
                                         "queries": 3072} for sid in SCENES}},
            "queries": 6144, "seconds_per_scene": seconds_per_scene,
            "seconds_per_megaquery": seconds_per_scene / 3072 * 1e6,
        },
    }
    if images:
        doc["images"] = {}
        for k, sid in enumerate(SCENES):
            roles = {role: f"images/{sid}/view_00_{role}.png" for role in ("reference", "prediction", "error")}
            for j, rel in enumerate(roles.values()):
                _png(folder / rel, seed * 100 + k * 10 + j)
            doc["images"][sid] = {"view_00": roles}
    assert validate_results_document(doc) == [], validate_results_document(doc)
    path = folder / "results.json"
    path.write_text(json.dumps(doc, indent=1), encoding="utf-8")
    return path


@pytest.fixture()
def three_results(tmp_path) -> list[Path]:
    return [
        write_results(tmp_path / "lte", "lte", relmse=0.05, psnr=31.2, ssim=0.91, parameters=1_200_000,
                      seconds_per_scene=0.8, peak=300 << 20, seed=1),
        write_results(tmp_path / "constant", "constant", relmse=0.9, psnr=12.5, ssim=0.2, parameters=0,
                      seconds_per_scene=0.01, peak=1 << 20, seed=2),
        write_results(tmp_path / "oracle", "oracle", relmse=0.0, psnr="inf", ssim=None, parameters=0,
                      seconds_per_scene=0.2, peak=5 << 20, seed=3),
    ]


def write_plot_folders(tmp_path: Path) -> tuple[Path, Path]:
    tradeoff, scaling = tmp_path / "tradeoff", tmp_path / "scaling"
    _png(tradeoff / "tradeoff.png", 7, (80, 60))
    (tradeoff / "tradeoff.csv").write_text("method,spp,time_s,error\npath_tracing,1,0.5,0.8\nlte,,0.8,0.05\n")
    (tradeoff / "tradeoff.json").write_text(json.dumps({
        "metric": "relmse", "reference_spp": 64,
        "models": {"lte": {"time_s": 0.8, "error": 0.05, "equal_error_speedup": 12.5, "equal_time_pt_error": 0.4,
                           "notes": "interpolated", "surprise_key": [1, 2]}},
    }))
    _png(scaling / "scaling.png", 8, (90, 50))
    (scaling / "scaling.csv").write_text("model,primitives,peak_memory_bytes,status\nlte,1000,1048576,ok\n")
    return tradeoff, scaling


# --- unit tests (no browser) ---------------------------------------------------------------------


def test_builds_site_with_embedded_data_that_round_trips(tmp_path, three_results):
    tradeoff, scaling = write_plot_folders(tmp_path)
    out = tmp_path / "site"
    report = lb.build_leaderboard(three_results, out, tradeoff=tradeoff, scaling=scaling)
    assert report.index == out / "index.html" and report.index.is_file()
    assert str(report.index) in report.summary_line()
    assert report.images == 3 * len(SCENES) * 3 and report.missing_images == 0
    assert report.plots == ["tradeoff", "scaling"]
    page = report.index.read_text(encoding="utf-8")
    data = lb.read_embedded_data(page)
    # the embedded copy holds the exact inputs
    by_label = {m["label"]: m for m in data["methods"]}
    for path in three_results:
        doc = json.loads(path.read_text())
        m = by_label[doc["model"]["name"]]
        assert m["per_scene"] == doc["metrics"]["per_scene"]
        assert m["noise_floor"] == doc["noise_floors"]["mean"]
        assert m["mean"] == doc["metrics"]["mean"]
    assert data["dataset"]["manifest_sha256"] == MANIFEST_A and data["dataset"]["split"] == "val"
    # ranked by relMSE (lower is better): oracle (0), lte, constant
    assert [r["cells"]["method"] for r in data["table"]["rows"]] == ["oracle", "lte", "constant"]
    # copied assets exist and nothing references the network
    for m in data["methods"]:
        for views in m["images"].values():
            for roles in views.values():
                for item in roles.values():
                    assert (out / item["src"]).is_file()
    assert (out / "assets" / "tradeoff.png").is_file() and (out / "assets" / "scaling.png").is_file()
    assert "http://" not in page and "https://" not in page and "fetch(" not in page
    assert "equal" in page.lower() and "12.5×" in page and "surprise_key" in page
    assert json.loads((out / lb.MARKER_NAME).read_text())["kind"] == lb.MARKER_KIND
    assert not [p for p in tmp_path.iterdir() if p.name.startswith((".tmp-", ".trash-"))]


def test_embed_json_escapes_script_breakers():
    tricky = {"name": "</script><script>alert(1)</script> & <!--", "v": ["inf", None, 1.5e-7]}
    text = lb.embed_json(tricky)
    assert "<" not in text and ">" not in text and "&" not in text
    assert json.loads(text) == tricky


def test_method_names_are_escaped_and_disambiguated(tmp_path):
    paths = [
        write_results(tmp_path / "a", "<b>evil</b>", version="1", relmse=0.1, psnr=20.0, ssim=0.5, images=False),
        write_results(tmp_path / "b", "<b>evil</b>", version="2", relmse=0.2, psnr=19.0, ssim=0.4, images=False),
        write_results(tmp_path / "c", "same", version="1", relmse=0.3, psnr=18.0, ssim=0.3, images=False),
        write_results(tmp_path / "d", "same", version="1", relmse=0.4, psnr=17.0, ssim=0.2, images=False),
    ]
    report = lb.build_leaderboard(paths, tmp_path / "site")
    assert report.methods == ["<b>evil</b> (1)", "<b>evil</b> (2)", "same (1) #1", "same (1) #2"]
    page = report.index.read_text()
    assert "<b>evil</b>" not in page.split('<script type="application/json"')[0]
    assert "&lt;b&gt;evil&lt;/b&gt;" in page
    slugs = [m["slug"] for m in lb.read_embedded_data(page)["methods"]]
    assert len(set(slugs)) == 4


def test_invalid_json_is_refused(tmp_path, three_results):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(UsageError, match=r"bad\.json.*not valid.*gi-bench score"):
        lb.build_leaderboard([three_results[0], bad], tmp_path / "site")
    assert not (tmp_path / "site").exists()


def test_schema_violation_is_refused_with_count(tmp_path, three_results):
    doc = json.loads(three_results[0].read_text())
    del doc["model"]
    doc["kind"] = "something-else"
    bad = tmp_path / "bad" / "results.json"
    bad.parent.mkdir()
    bad.write_text(json.dumps(doc))
    with pytest.raises(UsageError) as info:
        lb.build_leaderboard([bad], tmp_path / "site")
    message = str(info.value)
    assert str(bad) in message and "and 1 more problem" in message and "\n" not in message
    assert not (tmp_path / "site").exists()


def test_missing_results_file_is_refused(tmp_path):
    with pytest.raises(UsageError, match="does not exist"):
        lb.build_leaderboard([tmp_path / "nope.json"], tmp_path / "site")
    with pytest.raises(UsageError, match="no results files"):
        lb.build_leaderboard([], tmp_path / "site")


def test_same_file_twice_is_refused(tmp_path, three_results):
    with pytest.raises(UsageError, match="given twice"):
        lb.build_leaderboard([three_results[0], three_results[0]], tmp_path / "site")


@pytest.mark.parametrize("change", ["manifest", "split"])
def test_mixed_datasets_are_refused(tmp_path, three_results, change):
    kwargs = {"manifest": MANIFEST_B} if change == "manifest" else {"split": "test"}
    other = write_results(tmp_path / "other", "other", relmse=0.1, psnr=20.0, ssim=0.5, images=False, **kwargs)
    with pytest.raises(UsageError, match="different datasets or splits") as info:
        lb.build_leaderboard([*three_results, other], tmp_path / "site")
    assert ("bbbbbbbbbbbb" in str(info.value)) == (change == "manifest")
    assert "split test" in str(info.value) or change == "manifest"
    assert not (tmp_path / "site").exists()


def test_overwrite_rules(tmp_path, three_results):
    out = tmp_path / "site"
    lb.build_leaderboard(three_results[:1], out)
    first = lb.read_embedded_data((out / "index.html").read_text())
    with pytest.raises(UsageError, match="pass --overwrite"):
        lb.build_leaderboard(three_results, out)
    assert lb.read_embedded_data((out / "index.html").read_text()) == first  # untouched
    lb.build_leaderboard(three_results, out, overwrite=True)
    assert len(lb.read_embedded_data((out / "index.html").read_text())["methods"]) == 3
    # a folder that is not a leaderboard is never replaced, even with --overwrite
    other = tmp_path / "mine"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    with pytest.raises(UsageError, match="not a gi-bench leaderboard"):
        lb.build_leaderboard(three_results, other, overwrite=True)
    assert (other / "thesis.tex").read_text() == "precious"
    # a file in the way
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(UsageError, match="not a folder"):
        lb.build_leaderboard(three_results, blocker)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith((".tmp-", ".trash-"))]


def test_failure_midway_leaves_no_half_site(tmp_path, three_results, monkeypatch):
    out = tmp_path / "site"
    lb.build_leaderboard(three_results[:1], out)
    before = (out / "index.html").read_text()

    def boom(*args, **kwargs):
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(lb, "_tradeoff_view", boom)
    with pytest.raises(RuntimeError):
        lb.build_leaderboard(three_results, out, overwrite=True)
    assert (out / "index.html").read_text() == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith((".tmp-", ".trash-"))]


def test_plot_folders_missing_or_incomplete(tmp_path, three_results):
    with pytest.raises(UsageError, match="--tradeoff folder .* does not exist"):
        lb.build_leaderboard(three_results, tmp_path / "site", tradeoff=tmp_path / "nowhere")
    with pytest.raises(UsageError, match="--scaling .* is a file"):
        lb.build_leaderboard(three_results, tmp_path / "site", scaling=three_results[0])
    empty_tradeoff, scaling_csv_only = tmp_path / "t", tmp_path / "s"
    empty_tradeoff.mkdir()
    scaling_csv_only.mkdir()
    (scaling_csv_only / "scaling.csv").write_text("model,primitives\nlte,1000\n")
    report = lb.build_leaderboard(three_results, tmp_path / "site", tradeoff=empty_tradeoff, scaling=scaling_csv_only)
    assert report.plots == []
    page = report.index.read_text()
    assert "holds none of tradeoff.json" in page and "no scaling.png" in page
    assert any("scaling.png" in n for n in report.notes)
    bad = tmp_path / "badjson"
    bad.mkdir()
    (bad / "tradeoff.json").write_text("[1, 2")
    with pytest.raises(UsageError, match="tradeoff"):
        lb.build_leaderboard(three_results, tmp_path / "site2", tradeoff=bad)


def test_missing_images_are_reported_on_the_page(tmp_path, three_results):
    (three_results[0].parent / "images" / SCENES[0] / "view_00_prediction.png").unlink()
    (three_results[0].parent / "images" / SCENES[1] / "view_00_error.png").write_text("not a png")
    report = lb.build_leaderboard(three_results, tmp_path / "site")
    assert report.missing_images == 2
    page = report.index.read_text()
    assert "prediction image missing" in page and "error image not a PNG" in page


def test_sort_semantics_match_between_python_ranking_and_values():
    col = {"key": "k", "type": "number", "higher_is_better": True}
    cells = [{"k": 3.0}, {"k": "inf"}, {"k": None}, {"k": -1.0}, {"k": "-inf"}]
    order = sorted(range(len(cells)), key=lambda i: lb._rank_key(cells[i], col, i))
    assert order == [1, 0, 3, 4, 2]  # best first, missing last
    col["higher_is_better"] = False
    order = sorted(range(len(cells)), key=lambda i: lb._rank_key(cells[i], col, i))
    assert order == [4, 3, 0, 1, 2]


def test_formatting():
    assert lb.fmt_value("inf") == "∞" and lb.fmt_value(None) == "—" and lb.fmt_value(0.012345) == "0.01235"
    assert lb.fmt_bytes(300 << 20) == "300 MiB" and lb.fmt_count(1_200_000) == "1.2 M"


def test_parser_and_command(tmp_path, three_results, capsys):
    args = build_parser().parse_args(["leaderboard", *map(str, three_results), "--out", str(tmp_path / "site")])
    assert args.func is cli_leaderboard.run and args.overwrite is False
    assert args.func(args) == 0
    assert str(tmp_path / "site" / "index.html") in capsys.readouterr().out


def _cli(argv: list[str]) -> subprocess.CompletedProcess:
    """`gi-bench leaderboard ...` in a subprocess (the installed script, else ``python -m gi_bench.cli``)."""
    gi_bench = REPO / ".venv" / "bin" / "gi-bench"
    cmd = [str(gi_bench)] if gi_bench.exists() else [sys.executable, "-m", "gi_bench.cli"]
    return subprocess.run([*cmd, "leaderboard", *argv], capture_output=True, text=True, timeout=120)


def test_cli_exit_codes(tmp_path, three_results):
    ok = _cli([*map(str, three_results), "--out", str(tmp_path / "site")])
    assert ok.returncode == 0, ok.stderr
    assert str(tmp_path / "site" / "index.html") in ok.stdout
    bad = tmp_path / "bad.json"
    bad.write_text("[]")
    fail = _cli([str(bad), "--out", str(tmp_path / "site2")])
    assert fail.returncode == 2
    lines = fail.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.json" in lines[0] and lines[0].startswith("gi-bench: error:")
    again = _cli([*map(str, three_results), "--out", str(tmp_path / "site")])
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert not (tmp_path / "site2").exists()


def test_module_imports_only_stdlib_at_top_level():
    code = ("import sys; import gi_bench.benchmark.leaderboard; "
            "bad = [m for m in ('numpy', 'PIL', 'jsonschema', 'matplotlib', 'torch', 'pyarrow') if m in sys.modules]; "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == ""


# --- templates, intervals and significance marks -------------------------------------------------

FROZEN = REPO / "tests" / "benchmark" / "data" / "frozen" / "results.json"
MANY_SCENES = tuple(f"val_{1000000 + i}" for i in range(6))
HOSTILE = ("<img src=x onerror=alert(1)>", "</script><script>alert(2)</script>")


def write_scored(folder: Path, name: str, relmse, *, version: str = "1", description: str | None = None,
                 intervals: bool = True) -> Path:
    """A results.json shaped like the frozen one (written by gi-bench score) over the scenes of `relmse`
    ({scene: value}, or a list over MANY_SCENES): relMSE as given, PSNR log1p = 30 - 20 relMSE, noise floors, and,
    with `intervals`, the `ci95` blocks and `bootstrap` block of gi-bench score (made by gi_bench.metrics.intervals)."""
    from gi_bench.metrics.intervals import bootstrap_ci, bootstrap_settings

    doc = json.loads(FROZEN.read_text(encoding="utf-8"))
    if not isinstance(relmse, dict):
        relmse = dict(zip(MANY_SCENES, relmse, strict=True))
    per_scene = {sid: {"relmse": float(v), "psnr_log1p": 30.0 - 20.0 * float(v)} for sid, v in relmse.items()}
    floors = {sid: {"relmse": 0.001 * (1 + k % 2), "psnr_log1p": 60.0 + k} for k, sid in enumerate(relmse)}
    metrics = ("relmse", "psnr_log1p")
    doc["model"] = {"name": name, "version": version, "parameters": 0}
    if description is not None:
        doc["model"]["description"] = description
    doc["dataset"]["scenes"] = len(per_scene)
    doc["metric_info"] = {m: doc["metric_info"][m] for m in metrics}
    for block, values in (("metrics", per_scene), ("noise_floors", floors)):
        doc[block] = {"per_scene": values,
                      "mean": {m: float(np.mean([v[m] for v in values.values()])) for m in metrics}}
        if intervals:
            doc[block]["ci95"] = {m: list(bootstrap_ci([v[m] for v in values.values()], metric=m)) for m in metrics}
    doc["submission"]["timings"]["scenes"] = {}
    if intervals:
        doc["bootstrap"] = bootstrap_settings()
    assert validate_results_document(doc) == [], validate_results_document(doc)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "results.json"
    path.write_text(json.dumps(doc, indent=1), encoding="utf-8")
    return path


@pytest.fixture()
def compared(tmp_path) -> list[Path]:
    """Six scenes: lte clearly better than the constant on every scene; twin-a and twin-b nearly equal (their per-scene
    differences change sign, mean ~0); a hostile name; two constant entries (the 1.0 one is the better)."""
    base = np.array([0.20, 0.35, 0.25, 0.40, 0.30, 0.22])
    wiggle = np.array([0.004, -0.005, 0.003, -0.004, 0.005, -0.002])
    tmp_path = tmp_path / "compared"
    return [
        write_scored(tmp_path / "lte", "lte", list(base * 0.2)),
        write_scored(tmp_path / "twin-a", "twin-a", list(base * 0.6)),
        write_scored(tmp_path / "twin-b", "twin-b", list(base * 0.6 + wiggle)),
        write_scored(tmp_path / "hostile", HOSTILE[0] + HOSTILE[1], list(base * 0.8)),
        write_scored(tmp_path / "constant", "constant", list(base + 0.5), version="1",
                     description="built-in anchor: irradiance 1 W/m^2 in every channel at every query"),
        write_scored(tmp_path / "constant-dim", "constant", list(base + 0.9), version="0.5",
                     description="built-in anchor: irradiance 0.5 W/m^2 in every channel at every query"),
    ]


def _cell(page: str, slug: str, metric: str) -> str:
    """The HTML of one metric cell of the ranking table."""
    row = page.split(f'<tr data-slug="{slug}"', 1)[1].split("</tr>", 1)[0]
    return row.split(f'data-key="metric:{metric}">', 1)[1].split("</td>", 1)[0]


def test_templates_autoescape_and_refuse_undefined_names():
    env = lb._environment()
    assert env.autoescape is True
    with pytest.raises(Exception, match="'nope' is undefined"):
        env.from_string("{{ nope }}").render()
    assert env.from_string("{{ name }}").render(name=HOSTILE[0]) == "&lt;img src=x onerror=alert(1)&gt;"
    # every template ships as package data (pyproject's globs cover the site folder)
    import tomllib
    from fnmatch import fnmatch

    globs = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]["gi_bench"]
    site = REPO / "gi_bench" / "benchmark" / "site"
    shipped = [p for p in site.rglob("*") if p.is_file() and "__pycache__" not in p.parts]
    assert any(p.suffix == ".j2" for p in shipped) and (site / "templates" / lb.PAGE_TEMPLATE).is_file()
    for p in shipped:
        rel = p.relative_to(REPO / "gi_bench").as_posix()
        assert any(fnmatch(rel, g) and rel.count("/") == g.count("/") for g in globs), f"{rel} is not package data"


def test_hostile_method_name_stays_text(tmp_path, compared):
    from html.parser import HTMLParser

    report = lb.build_leaderboard(compared, tmp_path / "site")
    page = report.index.read_text(encoding="utf-8")
    name = HOSTILE[0] + HOSTILE[1]
    assert name in report.methods
    assert HOSTILE[0] not in page and "</script><script>alert" not in page
    assert "&lt;img src=x onerror=alert(1)&gt;&lt;/script&gt;&lt;script&gt;alert(2)&lt;/script&gt;" in page
    assert any(m["label"] == name for m in lb.read_embedded_data(page)["methods"])

    class Tags(HTMLParser):
        def __init__(self):
            super().__init__()
            self.tags, self.texts = [], []

        def handle_starttag(self, tag, attrs):
            self.tags.append((tag, dict(attrs)))

        def handle_data(self, data):
            self.texts.append(data)

    parsed = Tags()
    parsed.feed(page)
    assert [t for t, _ in parsed.tags].count("script") == 2  # the data block and the sorting script
    assert not [a for t, a in parsed.tags if t == "img" and a.get("src") == "x"]
    assert not [a for _, a in parsed.tags if "onerror" in a]
    assert sum(name in t for t in parsed.texts) >= 3  # table, drill-down rows and method card, as text


def test_intervals_shown_when_the_results_have_them(tmp_path, compared):
    report = lb.build_leaderboard(compared[:2], tmp_path / "site")
    page = report.index.read_text(encoding="utf-8")
    doc = json.loads(compared[0].read_text())
    lo, hi = doc["metrics"]["ci95"]["relmse"]
    cell = _cell(page, "lte", "relmse")
    assert f'<span class="ci" title="95 % interval of the mean over 6 scenes (bootstrap): [{lb.fmt_value(lo)}, ' \
           f'{lb.fmt_value(hi)}]">[{lb.fmt_value(lo)}, {lb.fmt_value(hi)}]</span>' in cell
    assert lo < doc["metrics"]["mean"]["relmse"] < hi
    flo, fhi = doc["noise_floors"]["ci95"]["relmse"]
    assert f"noise floor {lb.fmt_value(doc['noise_floors']['mean']['relmse'])}, 95 % interval " \
           f"[{lb.fmt_value(flo)}, {lb.fmt_value(fhi)}]" in cell
    assert 'id="legend-intervals"' in page and "percentile bootstrap over scenes, 2000 resamples, seed 0" in page
    data = lb.read_embedded_data(page)
    assert data["methods"][0]["ci95"] == doc["metrics"]["ci95"] and data["bootstrap"] == doc["bootstrap"]


def test_results_without_intervals_render_without_them(tmp_path, compared):
    old = write_scored(tmp_path / "old", "old", [0.3, 0.2, 0.4, 0.3, 0.2, 0.3], intervals=False)
    frozen = lb.build_leaderboard([FROZEN], tmp_path / "frozen-site").index.read_text()
    mixed = lb.build_leaderboard([compared[0], old], tmp_path / "site").index.read_text()
    for page in (frozen, lb.build_leaderboard([old], tmp_path / "old-site").index.read_text()):
        assert 'class="ci"' not in page and 'id="legend-intervals"' not in page
    assert 'class="ci"' in _cell(mixed, "lte", "relmse") and 'class="ci"' not in _cell(mixed, "old", "relmse")
    assert "ci95" not in lb.read_embedded_data(mixed)["methods"][1] or \
        lb.read_embedded_data(mixed)["methods"][1]["ci95"] == {}


def test_significance_marks(tmp_path, compared):
    from gi_bench.metrics.intervals import paired_difference

    report = lb.build_leaderboard(compared, tmp_path / "site")
    page = report.index.read_text(encoding="utf-8")
    data = lb.read_embedded_data(page)
    order = [m["slug"] for m in data["methods"]]
    assert order[:3] == ["lte", "twin-a", "twin-b"] and order[-2:] == ["constant-1", "constant-0-5"]
    by_slug = {m["slug"]: m for m in data["methods"]}
    assert by_slug["constant-1"]["is_constant"] and not by_slug["lte"]["is_constant"]

    # lte is better than the best constant (the 1.0 one) on every scene: ▲C, with the paired difference in its title
    cmp = by_slug["lte"]["vs_best_constant"]["relmse"]
    expected = paired_difference({s: v["relmse"] for s, v in by_slug["lte"]["per_scene"].items()},
                                 {s: v["relmse"] for s, v in by_slug["constant-1"]["per_scene"].items()},
                                 metric="relmse")
    assert cmp["against"] == "constant (1)" and cmp["better"] is True and cmp["scenes"] == 6
    assert cmp["mean_diff"] == pytest.approx(expected["mean_diff"]) and cmp["ci95"] == expected["ci95"]
    lo, hi = cmp["ci95"]
    title = (f"significantly better than constant (1) (the best constant entry): mean difference "
             f"{lb._fmt_diff(cmp['mean_diff'])} [{lb._fmt_diff(lo)}, {lb._fmt_diff(hi)}] over 6 scenes")
    cell = _cell(page, "lte", "relmse")
    mark = f'<span class="mark better vs-constant" role="img" title="{title}" aria-label="{title}">▲<sub>C</sub>'
    assert mark in cell
    assert 'class="mark better vs-constant"' in _cell(page, "lte", "psnr_log1p")  # higher is better there: still ▲
    # the worse constant is worse than the best one; the best constant gets no constant mark
    assert 'class="mark worse vs-constant"' in _cell(page, "constant-0-5", "relmse")
    assert "vs-constant" not in _cell(page, "constant-1", "relmse")
    assert by_slug["constant-1"]["vs_best_constant"] == {}

    # twin-b against twin-a directly above it: nearly equal, no mark; twin-a is significantly worse than lte above it
    assert by_slug["twin-b"]["vs_above"]["relmse"]["significant"] is False
    assert "vs-above" not in _cell(page, "twin-b", "relmse") and "vs-above" not in _cell(page, "twin-b", "psnr_log1p")
    assert 'class="mark worse vs-above"' in _cell(page, "twin-a", "relmse")
    assert "vs-above" not in _cell(page, "lte", "relmse")  # the first has nothing above it
    assert 'id="legend-marks"' in page and "default ranking (by relMSE" in page


def test_best_constant_is_chosen_per_metric_and_marks_need_two_common_scenes(tmp_path):
    scenes = MANY_SCENES
    # constant A is better on relMSE, constant B on PSNR log1p (B's PSNR is raised by a different relation)
    a = write_scored(tmp_path / "a", "constant", [0.5] * 6, version="a",
                     description="built-in anchor: irradiance 1 W/m^2 in every channel at every query")
    b_path = write_scored(tmp_path / "b", "constant-default", [0.6] * 6, version="b",
                          description="gi-bench checkpoint constant.pt (model 'constant')")
    b = json.loads(b_path.read_text())
    for sid in scenes:
        b["metrics"]["per_scene"][sid]["psnr_log1p"] = 40.0
    b["metrics"]["mean"]["psnr_log1p"] = 40.0
    b_path.write_text(json.dumps(b))
    lonely = write_scored(tmp_path / "lonely", "lonely", {scenes[0]: 0.01, "val_2000000": 0.02})
    model = write_scored(tmp_path / "m", "model", [0.1, 0.12, 0.09, 0.11, 0.1, 0.13])
    data = lb.read_embedded_data(lb.build_leaderboard([a, b_path, lonely, model], tmp_path / "site")
                                 .index.read_text())
    by_label = {m["label"]: m for m in data["methods"]}
    assert by_label["constant-default"]["is_constant"] and by_label["constant"]["is_constant"]
    vs = by_label["model"]["vs_best_constant"]
    assert vs["relmse"]["against"] == "constant" and vs["psnr_log1p"]["against"] == "constant-default"
    assert vs["psnr_log1p"]["better"] is False  # 40 dB beats the model's ~28 dB on every scene
    assert by_label["lonely"]["vs_best_constant"] == {"relmse": None, "psnr_log1p": None}  # one common scene


def test_constant_baseline_is_recognised_as_evaluate_names_it():
    from gi_bench.baselines.constant import MODEL_NAME
    from gi_bench.benchmark.evaluate import _ConstantRunner

    assert lb.CONSTANT_MODEL_NAME == MODEL_NAME
    block = _ConstantRunner(0.5).model_block()
    assert lb.is_constant_baseline(block)
    assert lb.is_constant_baseline({**block, "name": "my anchor"})  # renamed with evaluate --name
    assert lb.is_constant_baseline({"name": "x", "version": "1", "description": "gi-bench checkpoint c.pt "
                                                                                  "(model 'constant')"})
    assert not lb.is_constant_baseline({"name": "lte", "version": "1", "description": "the constant-time lte"})
    assert not lb.is_constant_baseline("constant")


def test_dataset_identity_prefers_inputs_sha256():
    new = [{"dataset": {"manifest_sha256": m, "inputs_sha256": "f" * 64}} for m in (MANIFEST_A, MANIFEST_B)]
    old = {"dataset": {"manifest_sha256": MANIFEST_A}}
    assert lb.dataset_identity_field(new) == "inputs_sha256"  # one dataset generated on two machines
    assert lb.dataset_identity_field([*new, old]) == "manifest_sha256"  # an older file: compare manifests
    assert lb.dataset_identity_field([old]) == "manifest_sha256"


def test_results_group_by_inputs_sha256(tmp_path):
    """Two results of one dataset generated on two machines (same inputs, different manifests) make one page; other
    inputs are refused."""
    paths = []
    for name, manifest, inputs in (("a", MANIFEST_A, "e" * 64), ("b", MANIFEST_B, "e" * 64),
                                   ("c", MANIFEST_A, "f" * 64)):
        path = write_results(tmp_path / name, name, relmse=0.1, psnr=20.0, ssim=0.5, images=False, manifest=manifest)
        doc = json.loads(path.read_text())
        doc["dataset"]["inputs_sha256"] = inputs
        path.write_text(json.dumps(doc))
        paths.append(path)
    page = lb.build_leaderboard(paths[:2], tmp_path / "site").index.read_text()
    assert '<dt>Inputs</dt><dd title="' + "e" * 64 + '">' in page
    with pytest.raises(UsageError, match=r"different datasets or splits: .*\(inputs ffffffffffff…, split val\)"):
        lb.build_leaderboard([paths[0], paths[2]], tmp_path / "site2")


# --- real headless Chromium ----------------------------------------------------------------------


def _chromium_binary() -> str | None:
    for name in (os.environ.get("GI_BENCH_CHROMIUM"), "chromium", "chromium-browser", "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


class Chromium:
    """A minimal Chrome DevTools Protocol client over --remote-debugging-pipe (stdlib only)."""

    def __init__(self, binary: str, profile: Path, width: int = 1280, height: int = 900) -> None:
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()
        flags = ["--headless=new", "--remote-debugging-pipe", "--no-sandbox", "--disable-gpu",
                 "--disable-dev-shm-usage", "--no-first-run", "--no-default-browser-check", "--disable-extensions",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--metrics-recording-only", "--mute-audio", f"--user-data-dir={profile}",
                 f"--window-size={width},{height}", "about:blank"]
        # the browser reads commands on fd 3 and writes replies on fd 4
        script = 'exec "$0" "$@" 3<&"$GI_R" 4>&"$GI_W"'
        env = {**os.environ, "GI_R": str(to_child_r), "GI_W": str(from_child_w)}
        self.proc = subprocess.Popen(["/bin/bash", "-c", script, binary, *flags], pass_fds=(to_child_r, from_child_w),
                                     env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        os.close(to_child_r)
        os.close(from_child_w)
        self._next_id = 0
        self._replies: dict[int, dict] = {}
        self._inbox: queue.Queue = queue.Queue()
        self.events: list[dict] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.session: str | None = None

    def _read(self) -> None:
        buf = b""
        while True:
            try:
                chunk = os.read(self._from_child, 1 << 16)
            except OSError:
                chunk = b""
            if not chunk:
                self._inbox.put(None)
                return
            buf += chunk
            while b"\0" in buf:
                msg, buf = buf.split(b"\0", 1)
                self._inbox.put(json.loads(msg))

    def _pump(self, deadline: float) -> bool:
        try:
            msg = self._inbox.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            return False
        if msg is None:
            raise RuntimeError(f"chromium exited: {self.proc.stderr.read().decode(errors='replace')[-2000:]}")
        if "id" in msg:
            self._replies[msg["id"]] = msg
        else:
            self.events.append(msg)
        return True

    def send(self, method: str, params: dict | None = None, session: bool = True, timeout: float = 30.0) -> dict:
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if session and self.session:
            msg["sessionId"] = self.session
        os.write(self._to_child, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while self._next_id not in self._replies:
            if time.monotonic() > deadline:
                raise TimeoutError(f"no reply to {method} within {timeout} s")
            self._pump(deadline)
        reply = self._replies.pop(self._next_id)
        if "error" in reply:
            raise RuntimeError(f"{method}: {reply['error']}")
        return reply.get("result", {})

    def wait_event(self, method: str, timeout: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout
        seen = 0
        while True:
            for event in self.events[seen:]:
                if event.get("method") == method:
                    return event
            seen = len(self.events)
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {method} event within {timeout} s")
            self._pump(deadline)

    def open_page(self) -> None:
        target = self.send("Target.createTarget", {"url": "about:blank"}, session=False)["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True},
                                 session=False)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.send(f"{domain}.enable")

    def navigate(self, url: str) -> None:
        self.events.clear()
        self.send("Page.navigate", {"url": url})
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str):
        result = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                                "awaitPromise": True})
        if "exceptionDetails" in result:
            raise RuntimeError(f"page script failed: {result['exceptionDetails']}")
        return result["result"].get("value")

    def click(self, selector: str) -> None:
        """A real mouse click (pressed + released) at the centre of the element."""
        box = self.evaluate(f"(() => {{ const e = document.querySelector({json.dumps(selector)}); "
                            "e.scrollIntoView({block: 'center'}); const r = e.getBoundingClientRect(); "
                            "return [r.x + r.width / 2, r.y + r.height / 2]; })()")
        for kind in ("mousePressed", "mouseReleased"):
            self.send("Input.dispatchMouseEvent", {"type": kind, "x": box[0], "y": box[1], "button": "left",
                                                   "clickCount": 1})

    def screenshot(self) -> bytes:
        data = self.send("Page.captureScreenshot", {"format": "png", "captureBeyondViewport": True})["data"]
        return base64.b64decode(data)

    def problems(self) -> list[str]:
        """Console errors, uncaught exceptions and failed loads seen since the last navigation."""
        found = []
        for event in self.events:
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.exceptionThrown":
                found.append(f"exception: {params.get('exceptionDetails', {}).get('text')} "
                             f"{params.get('exceptionDetails', {}).get('exception', {}).get('description', '')}")
            elif method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert", "warning"):
                found.append(f"console.{params['type']}: {[a.get('value') for a in params.get('args', [])]}")
            elif method == "Log.entryAdded" and params.get("entry", {}).get("level") in ("error", "warning"):
                found.append(f"log: {params['entry'].get('text')} {params['entry'].get('url', '')}")
            elif method == "Network.loadingFailed":
                found.append(f"load failed: {params.get('errorText')}")
        return found

    def requested_urls(self) -> list[str]:
        return [e["params"]["request"]["url"] for e in self.events if e.get("method") == "Network.requestWillBeSent"]

    def close(self) -> None:
        try:
            self.send("Browser.close", session=False, timeout=5)
        except Exception:  # noqa: BLE001 - closing a browser that already went away
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to_child)


@pytest.fixture()
def browser(tmp_path):
    binary = _chromium_binary()
    if binary is None:
        if os.environ.get("GI_BENCH_SKIP_BROWSER") == "1":
            pytest.skip("no chromium binary and GI_BENCH_SKIP_BROWSER=1")
        pytest.fail("no chromium binary on PATH: install Debian's browser with `apt-get install -y chromium` "
                    "(or set GI_BENCH_CHROMIUM=/path/to/chromium; GI_BENCH_SKIP_BROWSER=1 skips this test)")
    chrome = Chromium(binary, tmp_path / "profile")
    try:
        chrome.open_page()
        yield chrome
    finally:
        chrome.close()


_ROW_LABELS = "[...document.querySelectorAll('#leaderboard tbody tr')].map(r => r.querySelector('th a').textContent)"


def test_page_in_headless_chromium(tmp_path, three_results, compared, browser):
    tradeoff, scaling = write_plot_folders(tmp_path)
    report = lb.build_leaderboard(three_results, tmp_path / "site", tradeoff=tradeoff, scaling=scaling)
    browser.navigate(report.index.resolve().as_uri())
    assert browser.evaluate("document.documentElement.getAttribute('data-ready')") == "1"
    assert browser.problems() == []
    assert all(u.startswith(("file://", "data:")) for u in browser.requested_urls()), browser.requested_urls()

    # the rows: ranked by relMSE, lower is better
    assert browser.evaluate(_ROW_LABELS) == ["oracle", "lte", "constant"]
    header = "#leaderboard thead th[data-key='metric:psnr_log1p']"
    assert "higher is better" in browser.evaluate(f"document.querySelector(\"{header}\").title")

    # PSNR: higher is better, so the first click puts the best first; "inf" counts as +infinity
    browser.click(header)
    assert browser.evaluate(_ROW_LABELS) == ["oracle", "lte", "constant"]
    assert browser.evaluate(f"document.querySelector(\"{header}\").getAttribute('aria-sort')") == "descending"
    browser.click(header)
    assert browser.evaluate(_ROW_LABELS) == ["constant", "lte", "oracle"]
    # time per scene: lower is better (constant 0.01 s, oracle 0.2 s, lte 0.8 s); then reversed
    browser.click("#leaderboard thead th[data-key='time_per_scene']")
    assert browser.evaluate(_ROW_LABELS) == ["constant", "oracle", "lte"]
    browser.click("#leaderboard thead th[data-key='time_per_scene']")
    assert browser.evaluate(_ROW_LABELS) == ["lte", "oracle", "constant"]
    # SSIM: the oracle's null stays last in both directions
    ssim = "#leaderboard thead th[data-key='metric:ssim_tonemapped']"
    browser.click(ssim)
    assert browser.evaluate(_ROW_LABELS) == ["lte", "constant", "oracle"]
    browser.click(ssim)
    assert browser.evaluate(_ROW_LABELS) == ["constant", "lte", "oracle"]
    # the best cell of a column is marked; the oracle's relMSE 0 is best
    assert browser.evaluate("[...document.querySelectorAll(\"td.best[data-key='metric:relmse']\")]"
                            ".map(td => td.closest('tr').dataset.slug)") == ["oracle"]

    # every image (plots and drill-down) decoded
    images = browser.evaluate("[...document.images].map(i => [i.getAttribute('src'), i.complete, i.naturalWidth])")
    srcs = [src for src, _, _ in images]
    assert "assets/tradeoff.png" in srcs and "assets/scaling.png" in srcs
    assert sum(1 for s in srcs if s.startswith("assets/") and "/val_" in s) == 3 * len(SCENES) * 3
    assert all(complete and width > 0 for _, complete, width in images), images
    assert browser.evaluate("document.getElementById('tradeoff-plot').naturalWidth") == 80

    assert browser.problems() == []
    shot = browser.screenshot()
    path = tmp_path / "leaderboard.png"
    path.write_bytes(shot)
    assert shot.startswith(b"\x89PNG\r\n\x1a\n") and len(shot) > 10_000
    from PIL import Image

    with Image.open(path) as im:
        assert im.width >= 1000 and im.height > 900  # the full page, beyond the viewport
        assert np.unique(np.asarray(im.convert("L").resize((64, 64)))).size > 8  # not a blank page

    # a second page: intervals, significance marks and a hostile method name
    page = lb.build_leaderboard(compared, tmp_path / "compared-site").index
    browser.navigate(page.resolve().as_uri())
    assert browser.evaluate("document.documentElement.getAttribute('data-ready')") == "1"
    assert browser.problems() == []
    assert not [e for e in browser.events if e.get("method") == "Page.javascriptDialogOpening"]  # no alert() ran
    hostile = HOSTILE[0] + HOSTILE[1]
    assert browser.evaluate("document.scripts.length") == 2
    assert browser.evaluate("document.querySelectorAll('img, [onerror]').length") == 0
    assert hostile in browser.evaluate(_ROW_LABELS)
    assert browser.evaluate("document.querySelector('#method-' + CSS.escape("
                            f"{json.dumps(lb.read_embedded_data(page.read_text())['methods'][3]['slug'])}"
                            ") + ' h3').textContent") == hostile
    lte = "#leaderboard tr[data-slug='lte'] td[data-key='metric:relmse']"
    mark = browser.evaluate(f"(() => {{ const m = document.querySelector(\"{lte} .mark.vs-constant\"); "
                            "return [m.textContent, m.title, m.getAttribute('aria-label'), "
                            "m.getAttribute('role')]; })()")
    assert mark[0] == "▲C" and mark[1] == mark[2] and mark[3] == "img"
    assert mark[1].startswith("significantly better than constant (1) (the best constant entry): mean difference -")
    assert mark[1].endswith("over 6 scenes")
    ci = browser.evaluate(f"(() => {{ const c = document.querySelector(\"{lte} .ci\"); "
                          "return [c.textContent, c.getBoundingClientRect().height > 0]; })()")
    assert ci[0].startswith("[") and ci[1]
    assert browser.evaluate("document.querySelectorAll(\"tr[data-slug='twin-b'] .mark.vs-above\").length") == 0
    above = "#leaderboard tr[data-slug='twin-a'] td[data-key='metric:relmse'] .mark.vs-above"
    assert browser.evaluate(f"document.querySelector(\"{above}\").textContent") == "▼A"
    opacity = f"getComputedStyle(document.querySelector(\"{above}\")).opacity"
    default_order = "document.getElementById('leaderboard').getAttribute('data-default-order')"
    ranked = browser.evaluate(_ROW_LABELS)
    assert browser.evaluate(default_order) == "1" and browser.evaluate(opacity) == "1"
    relmse = "#leaderboard thead th[data-key='metric:relmse']"
    browser.click(relmse)  # was ascending (the default): now reversed; the "above" marks are greyed
    assert browser.evaluate(_ROW_LABELS) == ranked[::-1]
    assert browser.evaluate(default_order) == "0" and float(browser.evaluate(opacity)) < 0.5
    browser.click(relmse)
    assert browser.evaluate(_ROW_LABELS) == ranked
    assert browser.evaluate(default_order) == "1" and browser.evaluate(opacity) == "1"
    assert browser.problems() == []


def test_browser_reports_a_broken_page(tmp_path, browser):
    """The checks above can fail: a page with a script error and a missing image is caught."""
    page = tmp_path / "broken.html"
    page.write_text("<!DOCTYPE html><img src='nope.png'><script>undefinedFunction()</script>")
    browser.navigate(page.as_uri())
    problems = browser.problems()
    assert any("exception" in p for p in problems) and any("nope.png" in p or "load failed" in p for p in problems)
    assert browser.evaluate("document.images[0].naturalWidth") == 0


def test_results_written_by_gi_bench_score_build(tmp_path):
    """The frozen results.json of the scoring tests (written by gi-bench score) builds a page."""
    frozen = REPO / "tests" / "benchmark" / "data" / "frozen" / "results.json"
    if not frozen.is_file():
        pytest.skip("tests/benchmark/data/frozen/results.json is not there")
    report = lb.build_leaderboard([frozen], tmp_path / "site")
    data = lb.read_embedded_data(report.index.read_text())
    doc = json.loads(frozen.read_text())
    assert data["methods"][0]["mean"] == doc["metrics"]["mean"]
    assert [c["metric"] for c in data["table"]["columns"] if "metric" in c] == list(
        sorted(doc["metrics"]["mean"], key=lambda m: list(lb.METRIC_LABELS).index(m)))


def test_copy_of_results_keeps_the_input_unchanged(tmp_path, three_results):
    before = [copy.deepcopy(json.loads(p.read_text())) for p in three_results]
    lb.build_leaderboard(three_results, tmp_path / "site")
    assert [json.loads(p.read_text()) for p in three_results] == before


def test_gibench_error_is_the_base_of_refusals(tmp_path):
    with pytest.raises(GiBenchError):
        lb.build_leaderboard([tmp_path / "x.json"], tmp_path / "site")
