"""`gi-bench leaderboard`: a static leaderboard site built from scored results.

``build_leaderboard([results.json, ...], SITE_DIR)`` writes::

    SITE_DIR/index.html                  the page: header (dataset id, split), a sortable table, the
                                         trade-off and scaling plots, per-scene drill-down, method cards
    SITE_DIR/assets/<slug>/<scene>/...   the reference / prediction / error PNGs of each method
    SITE_DIR/assets/tradeoff.png, ...    copies of the plots and their CSV files
    SITE_DIR/gi-bench-leaderboard.json   a marker: only folders carrying it are ever replaced

The page needs no server and no network: CSS and JavaScript are inlined (sources in
``gi_bench/benchmark/site/``), images are local files, and the data is embedded as JSON in a
``<script type="application/json" id="leaderboard-data">`` block, which the sorting script reads
(so it works from ``file://`` without ``fetch``). The table's rows and formatted cells are written
here, so the page reads fine without JavaScript too; the script only reorders rows.

The HTML comes from Jinja2 templates (``gi_bench/benchmark/site/templates/*.html.j2``, package data)
rendered with autoescaping on and undefined names an error: this module builds plain values (view
models) and never markup, so a method name, description or CSV cell from a results file is text on
the page, whatever it holds. Only the package's own CSS/JS and the embedded JSON (`embed_json`) are
inserted unescaped.

Intervals and marks: where results.json has ``ci95`` blocks (gi-bench score writes them), each metric
cell shows the 95 % bootstrap interval of its mean under it; older files show none. ▲/▼ marks
compare a method scene by scene (`gi_bench.metrics.intervals.paired_difference`, over the scenes
both have, at least 2) with the best constant-baseline entry of that metric ("C") and with the
method directly above it in the default ranking ("A"); a mark appears where the paired 95 %
interval of the mean difference excludes 0. See docs/metrics.md, "Intervals and significance marks".

Sorting: numbers numerically, ``"inf"`` as +infinity, ``"-inf"`` as -infinity, ``null`` always last;
the first click on a header puts the best first (respecting ``higher_is_better``), a second click
reverses. The page opens ranked by the first metric.

The site is built in a scratch sibling folder and renamed into place in one step, so SITE_DIR is
either the old site or the new one, never half of either.

At module level only the standard library, Jinja2 and light gi-bench helpers are imported (no numpy:
the interval code is imported where the marks are computed).
"""

from __future__ import annotations

import csv
import functools
import json
import math
import os
import re
import shutil
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from jinja2 import Environment, PackageLoader, StrictUndefined
from markupsafe import Markup

from gi_bench import __version__
from gi_bench.errors import UsageError
from gi_bench.files import (
    check_writable_location,
    commit_dir,
    discard,
    exchange_dirs,
    fsync_dir,
    fsync_file,
    make_temp_dir,
    new_token,
)
from gi_bench.timestamps import utc_now
from gi_bench.values import nested_get

INDEX_NAME = "index.html"
ASSETS_NAME = "assets"
MARKER_NAME = "gi-bench-leaderboard.json"
MARKER_KIND = "gi-bench-leaderboard"
MARKER_VERSION = 1
DATA_ELEMENT_ID = "leaderboard-data"
TABLE_ELEMENT_ID = "leaderboard"
PAGE_TEMPLATE = "page.html.j2"  # in gi_bench/benchmark/site/templates/, with the partials it includes
# `gi_bench.baselines.constant.MODEL_NAME`, the name `gi-bench evaluate --model constant` writes (not imported: that
# module needs torch); the built-in constant's description starts with _CONSTANT_DESCRIPTION (a test checks both)
CONSTANT_MODEL_NAME = "constant"
_CONSTANT_DESCRIPTION = "built-in anchor: irradiance"

TRADEOFF_FILES = ("tradeoff.json", "tradeoff.csv", "tradeoff.png")
SCALING_FILES = ("scaling.csv", "scaling.png")
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_IMAGE_ROLES = ("reference", "prediction", "error")
_CSV_ROWS_SHOWN = 200

# Display names and defaults for the metrics gi-bench computes; others are shown by their key.
METRIC_LABELS = {
    "relmse": "relMSE",
    "relmse_corrected": "relMSE corrected",
    "smape": "SMAPE",
    "log_l1": "log-L1",
    "log_rmse": "RMSE log1p",
    "psnr_log1p": "PSNR log1p",
    "psnr_tonemapped": "PSNR tone-mapped",
    "ssim_tonemapped": "SSIM tone-mapped",
    "hdr_flip": "HDR-FLIP",
    "lpips": "LPIPS",
}
_DEFAULT_HIGHER_IS_BETTER = {
    "relmse": False, "relmse_corrected": False, "smape": False, "log_l1": False, "log_rmse": False, "psnr_log1p": True,
    "psnr_tonemapped": True, "ssim_tonemapped": True, "hdr_flip": False, "lpips": False,
}
_TRADEOFF_COLUMNS = {  # known keys of a tradeoff.json model entry, in display order
    "time_s": "Time (s)",
    "encoder_s": "Encoder (s)",
    "decoder_s": "Decoder (s)",
    "error": "Error",
    "equal_error_speedup": "Equal-error speedup vs path tracing",
    "equal_time_pt_error": "Path-tracing error at equal time",
    "notes": "Notes",
}


# --- small helpers -------------------------------------------------------------------------------


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _score(value: Any) -> float | None:
    """A score as a float for sorting: numbers, "inf"/"-inf" as infinities; anything else None."""
    if value == "inf":
        return math.inf
    if value == "-inf":
        return -math.inf
    return float(value) if _is_number(value) else None


def fmt_value(value: Any) -> str:
    """A score as text: 4 significant digits, ∞ for "inf", an em dash for missing."""
    if value is None:
        return "—"
    if value == "inf":
        return "∞"
    if value == "-inf":
        return "−∞"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return f"{value:,}" if abs(value) >= 10000 else str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return "∞" if value > 0 else ("−∞" if value < 0 else "—")
        return "0" if value == 0 else f"{value:.4g}"
    if isinstance(value, str):
        return value
    return json.dumps(value, sort_keys=True, separators=(", ", ": "))[:300]


def fmt_bytes(value: Any) -> str:
    if not _is_number(value):
        return "—"
    size = float(value)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(size) < 1024 or unit == "TiB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.3g} {unit}"
        size /= 1024
    return f"{size:.3g} TiB"  # pragma: no cover - loop always returns


def fmt_count(value: Any) -> str:
    if not _is_number(value):
        return "—"
    v = float(value)
    for factor, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(v) >= factor:
            return f"{v / factor:.3g} {suffix}"
    return f"{v:.0f}"


def fmt_seconds(value: Any) -> str:
    if not _is_number(value):
        return fmt_value(value)
    return f"{float(value):.3g} s"


def _slugify(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:60] or "method"


def _is_png(path: Path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(8) == _PNG_SIGNATURE
    except OSError:
        return False


def embed_json(data: Any) -> str:
    """JSON text that is safe inside a <script> element (no "<", ">" or "&" characters) and parses back
    to `data` unchanged."""
    text = json.dumps(data, ensure_ascii=False, allow_nan=False, sort_keys=False)
    return text.replace("&", "\\u0026").replace("<", "\\u003c").replace(">", "\\u003e")


def read_embedded_data(index_html: str) -> Any:
    """The JSON data embedded in a leaderboard page (the inverse of what `build_leaderboard` writes)."""
    match = re.search(
        rf'<script type="application/json" id="{DATA_ELEMENT_ID}">(.*?)</script>', index_html, flags=re.S
    )
    if match is None:
        raise UsageError(f"no <script id={DATA_ELEMENT_ID!r}> block in the page; rebuild it with gi-bench leaderboard")
    return json.loads(match.group(1))


def _site_asset(name: str) -> str:
    text = resources.files("gi_bench.benchmark").joinpath("site", name).read_text(encoding="utf-8")
    if "</" in text and re.search(r"</(script|style)", text, flags=re.I):
        raise RuntimeError(f"site asset {name} contains a closing tag and cannot be inlined")
    return text


# --- reading the inputs --------------------------------------------------------------------------


@dataclass
class _Entry:
    path: Path
    doc: dict
    label: str = ""
    slug: str = ""


def _load_results(paths: list[Path]) -> list[_Entry]:
    from gi_bench.benchmark.submission import read_json_document, validate_results_document

    if not paths:
        raise UsageError("no results files given; pass one or more results.json files written by gi-bench score")
    seen: dict[Path, Path] = {}
    entries = []
    for path in paths:
        path = Path(path)
        if not path.is_file():
            what = "is a folder, not a file" if path.is_dir() else "does not exist"
            raise UsageError(f"results file {str(path)!r} {what}; pass the results.json written by gi-bench score")
        resolved = path.resolve()
        if resolved in seen:
            raise UsageError(f"results file {str(path)!r} is given twice (also as {str(seen[resolved])!r}); "
                             "pass each results.json once")
        seen[resolved] = path
        doc, problem = read_json_document(path, "results file")
        problems = [problem] if problem is not None else validate_results_document(doc, str(path))
        if problems:
            more = f" (and {len(problems) - 1} more problem{'s' if len(problems) > 2 else ''})" if len(
                problems) > 1 else ""
            raise UsageError(f"results file {str(path)!r} is not valid: {problems[0].message}{more}; "
                             "rewrite it with gi-bench score")
        entries.append(_Entry(path=path, doc=doc))

    field_name = dataset_identity_field([e.doc for e in entries])
    identities = {}
    for entry in entries:
        key = (entry.doc["dataset"][field_name], entry.doc["dataset"]["split"])
        identities.setdefault(key, []).append(entry.path)
    if len(identities) > 1:
        what = "inputs" if field_name == "inputs_sha256" else "manifest"
        groups = "; ".join(
            f"{', '.join(repr(p.name if p.name != 'results.json' else str(p)) for p in group)} "
            f"({what} {sha[:12]}…, split {split})"
            for (sha, split), group in identities.items()
        )
        raise UsageError(f"the results are for different datasets or splits: {groups}; "
                         "build one leaderboard per dataset and split")

    _label_entries(entries)
    return entries


def dataset_identity_field(docs: list[dict]) -> str:
    """Which `dataset` field says that results files are of the same dataset: "inputs_sha256" (machine-independent)
    when every file has it, else "manifest_sha256" (older files have only that; it also changes with the machine
    that generated the dataset, so results of one dataset made on two machines group only by inputs_sha256)."""
    has_inputs = all(isinstance(nested_get(d, "dataset", "inputs_sha256"), str) for d in docs)
    return "inputs_sha256" if docs and has_inputs else "manifest_sha256"


def _label_entries(entries: list[_Entry]) -> None:
    """Unique display labels (name; name (version) where names repeat; then #k) and unique slugs."""
    names = [str(e.doc["model"]["name"]) for e in entries]
    labels = []
    for entry, name in zip(entries, names, strict=True):
        if names.count(name) > 1:
            labels.append(f"{name} ({entry.doc['model']['version']})")
        else:
            labels.append(name)
    counts: dict[str, int] = {}
    repeated = {label for label in labels if labels.count(label) > 1}
    for i, label in enumerate(labels):
        if label in repeated:
            counts[label] = counts.get(label, 0) + 1
            labels[i] = f"{label} #{counts[label]}"
    slugs: set[str] = set()
    for entry, label in zip(entries, labels, strict=True):
        base = slug = _slugify(label)
        k = 2
        while slug in slugs:
            slug, k = f"{base}-{k}", k + 1
        slugs.add(slug)
        entry.label, entry.slug = label, slug


def _check_folder(folder: Path | None, option: str, command: str) -> Path | None:
    if folder is None:
        return None
    folder = Path(folder)
    if not folder.exists():
        raise UsageError(f"{option} folder {str(folder)!r} does not exist; pass the --out folder of {command}")
    if not folder.is_dir():
        raise UsageError(f"{option} {str(folder)!r} is a file, not a folder; pass the --out folder of {command}")
    return folder


def _read_csv(path: Path, option: str) -> tuple[list[str], list[list[str]], int]:
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise UsageError(f"{option} file {str(path)!r} is not a readable UTF-8 CSV ({exc}); "
                         "rewrite it with the command that made it") from None
    if not rows:
        return [], [], 0
    return rows[0], rows[1 : 1 + _CSV_ROWS_SHOWN], len(rows) - 1


# --- the page model ------------------------------------------------------------------------------


def _metric_columns(entries: list[_Entry]) -> list[dict]:
    from_results: dict[str, dict] = {}
    present: list[str] = []
    for entry in entries:
        for name in entry.doc["metrics"]["mean"]:
            if name not in present:
                present.append(name)
        for name, info in (entry.doc.get("metric_info") or {}).items():
            from_results.setdefault(name, info if isinstance(info, dict) else {})
    order = list(METRIC_LABELS)
    present.sort(key=lambda m: (order.index(m) if m in order else len(order), m))
    columns = []
    for name in present:
        info = from_results.get(name, {})
        hib = info.get("higher_is_better", _DEFAULT_HIGHER_IS_BETTER.get(name))
        columns.append({
            "key": f"metric:{name}", "metric": name, "label": METRIC_LABELS.get(name, name),
            "type": "number", "higher_is_better": hib if isinstance(hib, bool) else None,
            "description": str(info.get("description", "")), "unit": str(info.get("unit", "")),
            "kind": str(info.get("kind", "")), "best": True,
        })
    return columns


_OTHER_COLUMNS = [
    {"key": "time_per_scene", "label": "Time / scene", "type": "number", "higher_is_better": False,
     "description": "Encoder + decoder wall time per scene, in seconds", "unit": "s", "best": True},
    {"key": "time_per_megaquery", "label": "Time / megapixel", "type": "number", "higher_is_better": False,
     "description": "Seconds per million decoded queries (one view pixel is one query)", "unit": "s", "best": True},
    {"key": "peak_memory", "label": "Peak memory", "type": "number", "higher_is_better": False,
     "description": "Peak memory during evaluation (CUDA peak on a GPU, else peak RSS above baseline)",
     "unit": "bytes", "best": True},
    {"key": "hardware", "label": "Hardware", "type": "text", "higher_is_better": None,
     "description": "The device the submission was timed on", "unit": "", "best": False},
    {"key": "parameters", "label": "Parameters", "type": "number", "higher_is_better": None,
     "description": "Number of trainable parameters", "unit": "", "best": False},
]


def _cells(entry: _Entry, metric_columns: list[dict]) -> dict:
    doc = entry.doc
    mean = doc["metrics"]["mean"]
    cells: dict[str, Any] = {"method": entry.label}
    for col in metric_columns:
        cells[col["key"]] = mean.get(col["metric"])
    sub = doc.get("submission") if isinstance(doc.get("submission"), dict) else {}
    for key, value in (("time_per_scene", nested_get(sub, "seconds_per_scene")),
                       ("time_per_megaquery", nested_get(sub, "seconds_per_megaquery")),
                       ("peak_memory", nested_get(sub, "timings", "total", "peak_memory_bytes")),
                       ("parameters", nested_get(doc, "model", "parameters"))):
        cells[key] = value if _is_number(value) or value in ("inf", "-inf") else None
    name = nested_get(sub, "hardware", "name")
    cells["hardware"] = str(name) if isinstance(name, str) and name else None
    return cells


def _rank_key(cells: dict, col: dict, index: int):
    value = cells.get(col["key"])
    if col["type"] == "text":
        return (value is None, str(value or "").lower(), index)
    score = _score(value)
    if score is None:
        return (True, 0.0, index)
    return (False, -score if col.get("higher_is_better") is True else score, index)


def _best_slugs(rows: list[dict], col: dict) -> set[str]:
    if not col.get("best") or col.get("higher_is_better") is None:
        return set()
    scored = [(r["slug"], _score(r["cells"].get(col["key"]))) for r in rows]
    scored = [(s, v) for s, v in scored if v is not None]
    if len(scored) < 2:
        return set()
    best = max(v for _, v in scored) if col["higher_is_better"] else min(v for _, v in scored)
    return {s for s, v in scored if v == best}


# --- intervals and paired comparisons ------------------------------------------------------------
#
# results.json (gi-bench score) may carry, beside each `mean`, a `ci95` {metric: [lo, hi]}: the percentile-bootstrap
# 95 % interval of the mean over scenes (its `bootstrap` block says how it was made). Older files have none; their
# cells show no interval. The marks compare two methods scene by scene with
# `gi_bench.metrics.intervals.paired_difference` (imported where used: it needs numpy, and this module stays light).


def is_constant_baseline(model: Any) -> bool:
    """Whether a results file's `model` block is gi-bench's constant baseline: the built-in anchor of
    `gi-bench evaluate --model constant` (named `CONSTANT_MODEL_NAME`, also when renamed with --name: its description
    says so) or a checkpoint of the constant model (description "... (model 'constant')")."""
    if not isinstance(model, dict):
        return False
    desc = model.get("description")
    desc = desc if isinstance(desc, str) else ""
    return (model.get("name") == CONSTANT_MODEL_NAME or desc.startswith(_CONSTANT_DESCRIPTION)
            or desc.endswith(f"(model {CONSTANT_MODEL_NAME!r})"))


def _ci(block: Any, metric: str) -> tuple[float, float] | None:
    """The `ci95` interval of `metric` in a `metrics` / `noise_floors` block: (lo, hi), or None when the file has
    none (older files), it is null (fewer than 2 scenes) or it is not two finite numbers in order."""
    value = nested_get(block, "ci95", metric) if isinstance(block, dict) else None
    if isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value) and value[0] <= value[1]:
        return float(value[0]), float(value[1])
    return None


def _scene_values(per_scene: dict, metric: str) -> dict:
    return {sid: scores.get(metric) for sid, scores in per_scene.items() if isinstance(scores, dict)}


def _paired(row: dict, other: dict, col: dict) -> dict | None:
    """`row` against `other` on `col`'s metric over the scenes both have: the paired difference (row − other), with
    `better` True/False where it is significant (by the column's direction), None where not; None when fewer than
    2 common scenes have a value in both."""
    from gi_bench.metrics.intervals import paired_difference
    from gi_bench.metrics.query import MetricInputError

    metric = col["metric"]
    a, b = _scene_values(row["per_scene"], metric), _scene_values(other["per_scene"], metric)
    try:
        result = paired_difference(a, b, metric=metric)
    except MetricInputError:  # fewer than 2 scenes with a value in both
        return None
    except UsageError:  # a metric gi-bench does not know: only infinite values are clipped
        try:
            result = paired_difference(a, b)
        except MetricInputError:
            return None
    better = None
    if result["significant"]:
        better = result["mean_diff"] > 0 if col["higher_is_better"] else result["mean_diff"] < 0
    return {"against": other["label"], "slug": other["slug"], "mean_diff": result["mean_diff"],
            "ci95": list(result["ci95"]), "scenes": result["scenes"], "significant": result["significant"],
            "better": better}


def _comparisons(rows: list[dict], metric_columns: list[dict], ranked: bool) -> None:
    """Set each row's `vs_constant` and `vs_above`: {metric: `_paired` result or None}.

    vs_constant: against the best constant entry of that metric (by its mean; none for that entry itself);
    vs_above: against the row directly above in `rows`' order, when `ranked` (the page's default ranking)."""
    constants = [r for r in rows if r["is_constant"]]
    for row in rows:
        row["vs_constant"], row["vs_above"] = {}, {}
    for col in metric_columns:
        if col["higher_is_better"] is None:
            continue
        metric, key = col["metric"], col["key"]
        scored = [(i, r) for i, r in enumerate(constants) if _score(r["cells"].get(key)) is not None]
        best = min(scored, key=lambda ir: _rank_key(ir[1]["cells"], col, ir[0]))[1] if scored else None
        for i, row in enumerate(rows):
            if best is not None and row is not best:
                row["vs_constant"][metric] = _paired(row, best, col)
            if ranked and i > 0:
                row["vs_above"][metric] = _paired(row, rows[i - 1], col)


def _fmt_diff(value: float) -> str:
    return "0" if value == 0 else f"{value:+.3g}"


def _marks(row: dict, metric: str, ranked_by: str) -> list[dict]:
    """The ▲/▼ marks of one metric cell: one per significant comparison."""
    marks = []
    for against, tag, role in (("vs_constant", "C", "the best constant entry"),
                               ("vs_above", "A", f"the method above in the ranking by {ranked_by}")):
        cmp = row[against].get(metric)
        if cmp is None or cmp["better"] is None:
            continue
        lo, hi = cmp["ci95"]
        word = "better" if cmp["better"] else "worse"
        title = (f"significantly {word} than {cmp['against']} ({role}): mean difference {_fmt_diff(cmp['mean_diff'])}"
                 f" [{_fmt_diff(lo)}, {_fmt_diff(hi)}] over {cmp['scenes']} scenes")
        marks.append({"symbol": "▲" if cmp["better"] else "▼", "tag": tag, "title": title,
                      "classes": ["mark", word, "vs-constant" if tag == "C" else "vs-above"]})
    return marks


def _interval_text(ci: tuple[float, float] | None) -> str | None:
    return None if ci is None else f"[{fmt_value(ci[0])}, {fmt_value(ci[1])}]"


def _bootstrap_text(entries: list[_Entry]) -> str | None:
    """How the intervals were made, from the first results file with a `bootstrap` block."""
    block = next((e.doc["bootstrap"] for e in entries if isinstance(e.doc.get("bootstrap"), dict)), None)
    if block is None:
        return None
    level = block.get("level")
    level_text = f", level {fmt_value(level)}" if _is_number(level) and level != 0.95 else ""
    return (f"{block.get('method', 'percentile')} bootstrap over {block.get('unit', 'scene')}s, "
            f"{fmt_value(block.get('resamples'))} resamples, seed {fmt_value(block.get('seed'))}{level_text}")



# --- assets --------------------------------------------------------------------------------------


@dataclass
class _Assets:
    root: Path  # the scratch site folder
    copied: int = 0
    images: int = 0
    missing: int = 0

    def copy(self, src: Path, rel: str) -> str:
        dest = self.root / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        try:
            shutil.copyfile(src, dest)
        except OSError as exc:
            raise UsageError(f"cannot copy {str(src)!r} into the site ({exc.strerror or exc}); "
                             "check the file and the --out folder") from None
        self.copied += 1
        return rel


def _collect_images(entry: _Entry, assets: _Assets) -> dict:
    """{scene: {view: {role: {"src": rel or None, "file": original, "problem": str or None}}}}"""
    images = entry.doc.get("images") or {}
    base = entry.path.parent
    out: dict = {}
    for sid in sorted(images):
        for view in sorted(images[sid]):
            roles = {}
            for role in _IMAGE_ROLES:
                rel = images[sid][view][role]
                src = base / rel
                item = {"src": None, "file": rel, "problem": None}
                if not src.is_file():
                    item["problem"] = "missing"
                elif not _is_png(src):
                    item["problem"] = "not a PNG"
                else:
                    item["src"] = assets.copy(src, f"{ASSETS_NAME}/{entry.slug}/{sid}/{view}-{role}.png")
                    assets.images += 1
                if item["problem"]:
                    assets.missing += 1
                roles[role] = item
            out.setdefault(sid, {})[view] = roles
    return out


def _collect_plot_folder(folder: Path | None, names: tuple[str, ...], option: str, command: str,
                         assets: _Assets) -> dict | None:
    folder = _check_folder(folder, option, command)
    if folder is None:
        return None
    info: dict[str, Any] = {"folder": str(folder), "plot": None, "csv": None, "notes": []}
    png_name = next(n for n in names if n.endswith(".png"))
    csv_name = next(n for n in names if n.endswith(".csv"))
    png = folder / png_name
    if png.is_file() and _is_png(png):
        info["plot"] = assets.copy(png, f"{ASSETS_NAME}/{png_name}")
    elif png.is_file():
        info["notes"].append(f"{png_name} in {folder} is not a PNG file; rerun {command}")
    else:
        info["notes"].append(f"no {png_name} in {folder}; run {command} to make the plot")
    csv_path = folder / csv_name
    if csv_path.is_file():
        header, rows, total = _read_csv(csv_path, option)
        info["csv"] = assets.copy(csv_path, f"{ASSETS_NAME}/{csv_name}")
        info["csv_header"], info["csv_rows"], info["csv_total_rows"] = header, rows, total
    return info


def _collect_tradeoff(folder: Path | None, assets: _Assets) -> dict | None:
    info = _collect_plot_folder(folder, TRADEOFF_FILES, "--tradeoff", "gi-bench tradeoff", assets)
    if info is None:
        return None
    path = Path(folder) / "tradeoff.json"
    info["summary"] = None
    if path.is_file():
        from gi_bench.benchmark.submission import read_json_document

        doc, problem = read_json_document(path, "--tradeoff file")
        if problem is not None:
            raise UsageError(f"{problem.message.split('; ')[0]}; rerun gi-bench tradeoff")
        if not isinstance(doc, dict):
            raise UsageError(f"--tradeoff file {str(path)!r} holds a JSON {type(doc).__name__}, not an object; "
                             "rerun gi-bench tradeoff")
        info["summary"] = doc
    elif info["plot"] is None and info["csv"] is None:
        info["notes"] = [f"{folder} holds none of {', '.join(TRADEOFF_FILES)}; run gi-bench tradeoff --out "
                         f"{folder}"]
    return info


# --- HTML: view models for the templates in site/templates/ -------------------------------------
#
# The page is rendered by Jinja2 with autoescaping on for every template, so any text from a results file (method
# names, descriptions, scene ids, CSV cells) is escaped where it is written; nothing here builds markup. The only
# values marked safe are the package's own CSS and JavaScript (checked to hold no closing tag) and the embedded
# JSON (`embed_json`: no "<", ">" or "&").


@dataclass
class _Cell:
    """A cell of a plain table: `text` as is, `num` in a number span, `missing` greyed; `floor` under it."""

    text: str | None = None
    num: str | None = None
    missing: str | None = None
    floor: str | None = None


def _cell_classes(best: bool, missing: bool) -> list[str]:
    return [c for c, on in (("best", best), ("missing", missing)) if on]


def _table_view(rows: list[dict], columns: list[dict], sort_col: int | None, sort_dir: str | None) -> dict:
    ranked_by = columns[sort_col]["label"] if sort_col is not None else None
    headers = []
    for i, col in enumerate(columns):
        hib = col.get("higher_is_better")
        tip = col.get("description") or ""
        if hib is not None:
            tip = f"{tip} ({'higher' if hib else 'lower'} is better)".strip()
        unit = col.get("unit") or ""
        headers.append({"index": i, "key": col["key"], "label": col["label"], "hib": hib, "tip": tip,
                        "unit": unit if unit not in ("", "1", "bytes", "s") else "", "text": col["type"] == "text",
                        "sort": sort_dir if i == sort_col else None})
    best = {col["key"]: _best_slugs(rows, col) for col in columns}
    body = []
    for order, row in enumerate(rows):
        cells, slug = row["cells"], row["slug"]
        out = []
        for col in columns:
            key = col["key"]
            value = cells.get(key)
            is_best = slug in best[key]
            if key == "method":
                out.append({"kind": "method"})
            elif key.startswith("metric:"):
                metric = col["metric"]
                floor, ci, floor_ci = row["floors"].get(metric), row["ci95"][metric], row["floor_ci95"][metric]
                n = sum(1 for v in _scene_values(row["per_scene"], metric).values() if v is not None)
                out.append({"kind": "metric", "key": key, "num": fmt_value(value),
                            "classes": _cell_classes(is_best, value is None),
                            "floor": fmt_value(floor) if floor is not None else None,
                            "floor_title": None if floor_ci is None else
                            f"noise floor {fmt_value(floor)}, 95 % interval {_interval_text(floor_ci)}",
                            "ci": _interval_text(ci),
                            "ci_title": None if ci is None else
                            f"95 % interval of the mean over {n} scenes (bootstrap): {_interval_text(ci)}",
                            "marks": _marks(row, metric, ranked_by or "")})
            elif key == "hardware":
                out.append({"kind": "hardware", "text": value or "—", "device": row.get("device")})
            else:
                text = {"peak_memory": fmt_bytes, "parameters": fmt_count}.get(key, fmt_seconds)(value)
                out.append({"kind": "number", "key": key, "num": text,
                            "classes": _cell_classes(is_best, value is None), "floor": None, "floor_title": None,
                            "ci": None, "ci_title": None, "marks": []})
        body.append({"slug": slug, "order": order, "label": row["label"], "version": row["version"], "cells": out})
    return {"headers": headers, "rows": body}


def _csv_view(info: dict, name: str) -> dict | None:
    if not info.get("csv"):
        return None
    header, rows = info.get("csv_header", []), info.get("csv_rows", [])
    return {"href": info["csv"], "name": name, "total": info.get("csv_total_rows", 0), "header": list(header),
            "rows": [[_Cell(text=c) for c in r] for r in rows]}


def _tradeoff_view(info: dict | None) -> dict | None:
    if info is None:
        return None
    summary = info.get("summary")
    metric = nested_get(summary, "metric") if isinstance(summary, dict) else None
    view: dict[str, Any] = {
        "plot": info["plot"], "notes": info["notes"], "models": None, "unexpected": None, "extra": [],
        "metric_label": METRIC_LABELS.get(str(metric), str(metric)) if metric else "error",
        "csv": _csv_view(info, "tradeoff.csv"),
    }
    if isinstance(summary, dict):
        models = summary.get("models")
        if isinstance(models, list) and all(isinstance(m, dict) and "name" in m for m in models):
            models = {str(m["name"]): {k: v for k, v in m.items() if k != "name"} for m in models}
        if isinstance(models, dict) and models and all(isinstance(v, dict) for v in models.values()):
            keys: list[str] = []
            for entry in models.values():
                keys.extend(k for k in entry if k not in keys)
            known = list(_TRADEOFF_COLUMNS)
            keys.sort(key=lambda k: (known.index(k) if k in known else len(known), k))
            labels = {**_TRADEOFF_COLUMNS, "error": f"Error ({view['metric_label']})"}
            rows = []
            for name, entry in models.items():
                row = [_Cell(text=name)]
                for k in keys:
                    v = entry.get(k)
                    text = fmt_value(v)
                    if k == "equal_error_speedup" and _is_number(v):
                        text = f"{v:.3g}×"
                    elif k.endswith("_s") and _is_number(v):
                        text = fmt_seconds(v)
                    row.append(_Cell(num=text) if _score(v) is not None or v is None else _Cell(text=text))
                rows.append(row)
            view["models"] = {"header": ["Model"] + [labels.get(k, k) for k in keys], "rows": rows}
        elif models is not None:
            view["unexpected"] = json.dumps(models, indent=1)[:4000]
        view["extra"] = [(k, fmt_value(v)) for k, v in summary.items() if k != "models"]
    return view


def _scaling_view(info: dict | None) -> dict | None:
    if info is None:
        return None
    return {"plot": info["plot"], "notes": info["notes"], "csv": _csv_view(info, "scaling.csv")}


def _stress_view(info: dict | None) -> dict | None:
    if info is None:
        return None
    axes: dict[str, list[dict]] = {}
    for c in info["checks"]:
        axes.setdefault(str(c.get("axis")), []).append(c)
    rows = []
    for axis, checks in axes.items():
        failed = [c for c in checks if not c.get("passed") and not c.get("known")]
        known = [c for c in checks if not c.get("passed") and c.get("known")]
        first = f'{failed[0].get("case")}: {failed[0].get("quantity")} = {failed[0].get("value")}' if failed else "–"
        rows.append({"axis": axis, "checks": len(checks), "passed": len(checks) - len(failed) - len(known),
                     "failed": len(failed), "known": len(known), "first": first})
    meta = {k: str(info["meta"].get(k)) for k in ("profile", "created_utc", "machine", "passed", "total")}
    return {"axes": rows, "meta": meta, "html": info["html"], "notes": info["notes"]}


_CAPTIONS = {"reference": "Reference (tone-mapped)", "prediction": "Prediction (tone-mapped)", "error": "Error"}


def _scene_view(sid: str, rows: list[dict], metric_columns: list[dict], images: dict) -> dict:
    arrows = {True: " ↑", False: " ↓", None: ""}
    header = ["Method"] + [f'{c["label"]}{arrows[c["higher_is_better"]]}' for c in metric_columns]
    header += ["Time (s)", "Peak memory"]
    body = []
    for row in rows:
        per_scene = row["per_scene"].get(sid)
        if per_scene is None:
            body.append([_Cell(text=row["label"]), _Cell(missing="not scored")]
                        + [_Cell(text="") for _ in range(len(header) - 2)])
            continue
        floors = row["floors_per_scene"].get(sid, {})
        line = [_Cell(text=row["label"])]
        for col in metric_columns:
            value, floor = per_scene.get(col["metric"]), floors.get(col["metric"])
            line.append(_Cell(num=fmt_value(value), floor=fmt_value(floor) if floor is not None else None))
        timing = row["scene_timings"].get(sid) or {}
        enc, dec = timing.get("encoder_s"), timing.get("decoder_s")
        total = (enc or 0) + (dec or 0) if _is_number(enc) or _is_number(dec) else None
        line.append(_Cell(num=fmt_value(total)))
        line.append(_Cell(num=fmt_bytes(timing.get("peak_memory_bytes"))))
        body.append(line)
    views = []
    for row in rows:
        for view, roles in (images.get(row["slug"], {}).get(sid) or {}).items():
            views.append({"label": row["label"], "view": view, "images": [
                {"role": role, "caption": _CAPTIONS[role], **roles[role]} for role in _IMAGE_ROLES]})
    return {"id": sid, "header": header, "rows": body, "views": views}


def _method_view(row: dict) -> dict:
    model = row["model"]
    facts = [("Name", model.get("name")), ("Version", model.get("version")),
             ("Parameters", fmt_count(model.get("parameters"))), ("Results file", row["source"]),
             ("Scored", row.get("created_utc")), ("gi-bench", row.get("gi_bench_version")),
             ("Submission sha256", row.get("submission_sha256")), ("Hardware", row["cells"].get("hardware")),
             ("Device", row.get("device")), ("Device memory", fmt_bytes(row.get("device_memory")))]
    desc, url = model.get("description"), model.get("url")
    return {
        "slug": row["slug"], "label": row["label"],
        "facts": [(k, fmt_value(v)) for k, v in facts if v not in (None, "—")],
        "description": desc if isinstance(desc, str) and desc else None,
        "url": url if isinstance(url, str) and re.match(r"^https?://", url) else None,
        "absent": [(k, str(v)) for k, v in row["absent"].items()],
    }


@functools.cache
def _environment() -> Environment:
    """The Jinja2 environment of the page: templates from the package, autoescaping on, undefined names an error."""
    return Environment(loader=PackageLoader("gi_bench.benchmark", "site/templates"), autoescape=True,
                       undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)


def render_page(context: dict) -> str:
    """The page (templates/page.html.j2) for `context`; see `_write_site` for its keys."""
    return _environment().get_template(PAGE_TEMPLATE).render(context)


# --- the build -----------------------------------------------------------------------------------


@dataclass
class LeaderboardReport:
    """What `build_leaderboard` wrote."""

    out: Path
    index: Path
    methods: list[str]
    split: str
    scenes: int
    images: int = 0
    missing_images: int = 0
    plots: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def summary_line(self) -> str:
        plots = f", plots: {', '.join(self.plots)}" if self.plots else ""
        missing = f" ({self.missing_images} missing)" if self.missing_images else ""
        methods = f"{len(self.methods)} method{'s' if len(self.methods) != 1 else ''}"
        scenes = f"{self.scenes} scene{'s' if self.scenes != 1 else ''}"
        return (f"leaderboard: {methods} on the {self.split} split ({scenes}), {self.images} images{missing}{plots} "
                f"-> {self.index}")


def _check_out(out: Path, overwrite: bool) -> bool:
    """True when `out` exists and is to be replaced; raises UsageError when it may not be written."""
    if out.exists() or out.is_symlink():
        if out.is_symlink() or not out.is_dir():
            raise UsageError(f"--out {str(out)!r} exists and is not a folder; choose a new folder path")
        if not any(out.iterdir()):
            return True  # an empty folder: nothing to lose
        if not overwrite:
            raise UsageError(f"--out {str(out)!r} already exists; pass --overwrite to replace it (only a previous "
                             "gi-bench leaderboard is ever replaced)")
        marker = out / MARKER_NAME
        try:
            kind = json.loads(marker.read_text(encoding="utf-8")).get("kind")
        except (OSError, ValueError, AttributeError):
            kind = None
        if kind != MARKER_KIND:
            raise UsageError(f"--out {str(out)!r} is not a gi-bench leaderboard (no {MARKER_NAME}), so --overwrite "
                             "will not replace it; choose another --out")
        return True
    problem = check_writable_location(out)
    if problem:
        raise UsageError(problem)
    return False


def build_leaderboard(results: list[Path], out: Path, tradeoff: Path | None = None, scaling: Path | None = None,
                      overwrite: bool = False, stress: Path | None = None) -> LeaderboardReport:
    """Build the static leaderboard site of `results` (results.json files of one dataset and split) in `out`.

    `tradeoff` / `scaling`: the --out folders of `gi-bench tradeoff` / `gi-bench scaling`, whose plots (and
    summaries) go under the table; `stress`: the --out folder of `gi-bench stress`, whose checks are summarised
    per axis (and its full report linked). Raises UsageError (one line: the problem and the fix) on bad input; `out`
    then is left as it was.
    """
    out = Path(out)
    entries = _load_results([Path(p) for p in results])
    _check_folder(tradeoff, "--tradeoff", "gi-bench tradeoff")
    _check_folder(scaling, "--scaling", "gi-bench scaling")
    _check_folder(stress, "--stress", "gi-bench stress")
    replace = _check_out(out, overwrite)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(out.parent, "leaderboard")
    try:
        report = _write_site(tmp, out, entries, tradeoff, scaling, __version__, stress)
        if replace and _swap_in(tmp, out):  # atomic: the old site or the new one is in place at every moment
            discard(tmp)  # now the old site
            return report
        aside = None
        if replace:  # no atomic exchange here: two renames, with a short window without a site
            aside = out.with_name(f".trash-{out.name}-{new_token()}")
            os.rename(out, aside)
        try:
            commit_dir(tmp, out)
        except BaseException:
            if aside is not None and not out.exists():
                os.rename(aside, out)
            raise
        if aside is not None:
            discard(aside)
    except FileExistsError:
        discard(tmp)
        raise UsageError(f"--out {str(out)!r} appeared while the site was being built; rerun the command") from None
    except BaseException:
        discard(tmp)
        raise
    return report


def _collect_stress(folder: Path | None, assets: _Assets) -> dict | None:
    """The stress report's checks (stress.json) and a copy of its stress.html, or None without --stress."""
    if folder is None:
        return None
    path = folder / "stress.json"
    if not path.is_file():
        return {"checks": [], "notes": [f"{str(folder)!r} has no stress.json (run gi-bench stress --out DIR)"],
                "html": None, "meta": {}}
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        checks = [c for c in doc["checks"] if isinstance(c, dict)]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise UsageError(f"--stress: {str(path)!r} is not a gi-bench stress report ({exc}); rerun gi-bench "
                         "stress") from None
    html_name = None
    if (folder / "stress.html").is_file():
        html_name = assets.copy(folder / "stress.html", "assets/stress.html")
    meta = {k: doc.get(k) for k in ("profile", "created_utc", "machine", "seconds", "total", "passed")}
    return {"checks": checks, "notes": [], "html": html_name, "meta": meta}


def _swap_in(tmp: Path, out: Path) -> bool:
    for p in sorted(tmp.rglob("*")):
        if p.is_file():
            fsync_file(p)
    fsync_dir(tmp)
    return exchange_dirs(tmp, out)


def _write_site(site: Path, out: Path, entries: list[_Entry], tradeoff: Path | None, scaling: Path | None,
                version: str, stress: Path | None = None) -> LeaderboardReport:
    assets = _Assets(site)
    dataset = entries[0].doc["dataset"]
    metric_columns = _metric_columns(entries)
    method_col = {"key": "method", "label": "Method", "type": "text", "higher_is_better": None,
                  "description": "Model name (version)", "unit": "", "best": False}
    columns = [method_col, *metric_columns, *_OTHER_COLUMNS]

    rows, images = [], {}
    for entry in entries:
        doc = entry.doc
        sub = doc.get("submission") if isinstance(doc.get("submission"), dict) else {}
        scene_timings = nested_get(sub, "timings", "scenes")
        rows.append({
            "slug": entry.slug, "label": entry.label, "version": str(doc["model"]["version"]),
            "source": str(entry.path), "model": doc["model"], "cells": _cells(entry, metric_columns),
            "floors": doc["noise_floors"]["mean"], "per_scene": doc["metrics"]["per_scene"],
            "floors_per_scene": doc["noise_floors"]["per_scene"],
            "scene_timings": scene_timings if isinstance(scene_timings, dict) else {},
            "device": nested_get(sub, "hardware", "device"),
            "device_memory": nested_get(sub, "hardware", "memory_bytes"),
            "absent": doc.get("absent") or {}, "created_utc": doc.get("created_utc"),
            "gi_bench_version": doc.get("gi_bench_version"), "submission_sha256": doc.get("submission_sha256"),
            "is_constant": is_constant_baseline(doc["model"]),
            "ci95": {c["metric"]: _ci(doc["metrics"], c["metric"]) for c in metric_columns},
            "floor_ci95": {c["metric"]: _ci(doc["noise_floors"], c["metric"]) for c in metric_columns},
        })
        images[entry.slug] = _collect_images(entry, assets)

    # open ranked by the first metric with a known direction (else the first metric, else as given)
    sort_col = next((i for i, c in enumerate(columns) if c["key"].startswith("metric:")
                     and c["higher_is_better"] is not None), None)
    sort_dir = None
    if sort_col is not None:
        col = columns[sort_col]
        rows = [r for _, r in sorted(enumerate(rows), key=lambda ir: _rank_key(ir[1]["cells"], col, ir[0]))]
        sort_dir = "descending" if col["higher_is_better"] else "ascending"
    ranked_by = columns[sort_col]["label"] if sort_col is not None else None
    _comparisons(rows, metric_columns, ranked=sort_col is not None)

    tradeoff_info = _collect_tradeoff(tradeoff, assets)
    scaling_info = _collect_plot_folder(scaling, SCALING_FILES, "--scaling", "gi-bench scaling", assets)
    stress_info = _collect_stress(stress, assets)

    scenes = sorted({sid for r in rows for sid in r["per_scene"]})
    absent_all: dict[str, str] = {}
    for r in rows:
        for k, v in r["absent"].items():
            absent_all.setdefault(k, str(v))
    created = utc_now(precise=False)

    data = {
        "kind": MARKER_KIND, "version": MARKER_VERSION, "gi_bench_version": version, "created_utc": created,
        "dataset": dataset, "scenes": scenes,
        "table": {"columns": columns, "rows": [{"slug": r["slug"], "cells": r["cells"]} for r in rows]},
        "methods": [{
            "slug": r["slug"], "label": r["label"], "model": r["model"], "source": r["source"],
            "mean": {c["metric"]: r["cells"][c["key"]] for c in metric_columns}, "noise_floor": r["floors"],
            "per_scene": r["per_scene"], "noise_floor_per_scene": r["floors_per_scene"], "absent": r["absent"],
            "images": images[r["slug"]], "is_constant": r["is_constant"],
            "ci95": {m: list(v) for m, v in r["ci95"].items() if v is not None},
            "noise_floor_ci95": {m: list(v) for m, v in r["floor_ci95"].items() if v is not None},
            "vs_best_constant": r["vs_constant"], "vs_above": r["vs_above"],
        } for r in rows],
        "ranking": None if sort_col is None else {"key": columns[sort_col]["key"], "direction": sort_dir},
        "bootstrap": next((e.doc["bootstrap"] for e in entries if isinstance(e.doc.get("bootstrap"), dict)), None),
        "tradeoff": None if tradeoff_info is None else {
            "plot": tradeoff_info["plot"], "csv": tradeoff_info["csv"], "summary": tradeoff_info["summary"],
            "notes": tradeoff_info["notes"]},
        "scaling": None if scaling_info is None else {
            "plot": scaling_info["plot"], "csv": scaling_info["csv"], "notes": scaling_info["notes"]},
    }

    sha = str(dataset.get("manifest_sha256", ""))
    facts = [("Dataset", f"{dataset.get('preset', '?')} · seed {dataset.get('seed', '?')} · format "
                         f"{dataset.get('format_version')}", None),
             ("Manifest", sha[:16] + "…", sha)]
    inputs = dataset.get("inputs_sha256")
    if isinstance(inputs, str):
        facts.append(("Inputs", inputs[:16] + "…", inputs))
    facts += [("Split", dataset["split"], None), ("Scenes", str(len(scenes)), None),
("Methods", str(len(rows)), None),
              ("Built", created, None)]
    nav = [("#ranking", "Results")]
    if tradeoff_info is not None:
        nav.append(("#tradeoff", "Run time against error"))
    if scaling_info is not None:
        nav.append(("#scaling", "Memory scaling"))
    if stress_info is not None:
        nav.append(("#stress", "Numerical stability"))
    nav += [("#scenes", "Per-scene"), ("#methods", "Methods")]

    page = render_page({
        "version": version, "title": f"{dataset.get('preset', 'dataset')} {dataset['split']}",
        "css": Markup(_site_asset("leaderboard.css")), "js": Markup(_site_asset("leaderboard.js")),
        "facts": [{"name": k, "value": str(v), "title": str(t if t is not None else v)} for k, v, t in facts],
        "nav": nav, "scenes": scenes, "split": str(dataset["split"]),
        "table": _table_view(rows, columns, sort_col, sort_dir), "absent": list(absent_all.items()),
        "intervals": _bootstrap_text(entries) if any(v for r in rows for v in r["ci95"].values()) else None,
        "ranked_by": ranked_by if len(rows) > 1 else None,
        "tradeoff": _tradeoff_view(tradeoff_info), "scaling": _scaling_view(scaling_info),
        "stress": _stress_view(stress_info),
        "scene_views": [_scene_view(s, rows, metric_columns, images) for s in scenes],
        "method_cards": [_method_view(r) for r in rows], "created": created, "data_id": DATA_ELEMENT_ID,
        "data_json": Markup(embed_json(data)),  # safe: embed_json leaves no "<", ">" or "&"
    })
    (site / INDEX_NAME).write_text(page, encoding="utf-8")
    marker = {"kind": MARKER_KIND, "version": MARKER_VERSION, "gi_bench_version": version, "created_utc": created,
              "index": INDEX_NAME, "methods": [r["label"] for r in rows], "dataset": dataset}
    (site / MARKER_NAME).write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")

    notes = [*(tradeoff_info or {}).get("notes", []), *(scaling_info or {}).get("notes", [])]
    plots = [name for name, info in (("tradeoff", tradeoff_info), ("scaling", scaling_info)) if info and info["plot"]]
    return LeaderboardReport(out=out, index=out / INDEX_NAME, methods=[r["label"] for r in rows],
                             split=str(dataset["split"]), scenes=len(scenes), images=assets.images,
                             missing_images=assets.missing, plots=plots, notes=notes)
