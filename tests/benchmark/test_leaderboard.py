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

    monkeypatch.setattr(lb, "_tradeoff_html", boom)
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


def test_page_in_headless_chromium(tmp_path, three_results, browser):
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
