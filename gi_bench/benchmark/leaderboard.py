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

Sorting: numbers numerically, ``"inf"`` as +infinity, ``"-inf"`` as -infinity, ``null`` always last;
the first click on a header puts the best first (respecting ``higher_is_better``), a second click
reverses. The page opens ranked by the first metric.

The site is built in a scratch sibling folder and renamed into place in one step, so SITE_DIR is
either the old site or the new one, never half of either.

Only the standard library and `gi_bench.errors` are imported at module level: the CLI imports
this module at start-up.
"""

from __future__ import annotations

import csv
import html
import json
import math
import os
import re
import shutil
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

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

TRADEOFF_FILES = ("tradeoff.json", "tradeoff.csv", "tradeoff.png")
SCALING_FILES = ("scaling.csv", "scaling.png")
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_IMAGE_ROLES = ("reference", "prediction", "error")
_CSV_ROWS_SHOWN = 200

# Display names and defaults for the metrics gi-bench computes; others are shown by their key.
METRIC_LABELS = {
    "relmse": "relMSE",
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
    "relmse": False, "smape": False, "log_l1": False, "log_rmse": False, "psnr_log1p": True,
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


def _esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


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

    identities = {}
    for entry in entries:
        key = (entry.doc["dataset"]["manifest_sha256"], entry.doc["dataset"]["split"])
        identities.setdefault(key, []).append(entry.path)
    if len(identities) > 1:
        groups = "; ".join(
            f"{', '.join(repr(p.name if p.name != 'results.json' else str(p)) for p in group)} "
            f"(manifest {sha[:12]}…, split {split})"
            for (sha, split), group in identities.items()
        )
        raise UsageError(f"the results are for different datasets or splits: {groups}; "
                         "build one leaderboard per dataset and split")

    _label_entries(entries)
    return entries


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


# --- HTML ----------------------------------------------------------------------------------------


def _header_cell(col: dict, index: int, sort_dir: str | None) -> str:
    hib = col.get("higher_is_better")
    arrow = ""
    if hib is True:
        arrow = '<span class="dir" title="higher is better">↑</span>'
    elif hib is False:
        arrow = '<span class="dir" title="lower is better">↓</span>'
    tip = col.get("description") or ""
    if hib is not None:
        tip = f"{tip} ({'higher' if hib else 'lower'} is better)".strip()
    unit = col.get("unit") or ""
    unit_html = f'<span class="unit">{_esc(unit)}</span>' if unit not in ("", "1", "bytes", "s") else ""
    cls = "sortable" + (" text" if col["type"] == "text" else "")
    aria = f' aria-sort="{sort_dir}"' if sort_dir else ""
    return (f'<th scope="col" class="{cls}" data-col="{index}" data-key="{_esc(col["key"])}" tabindex="0" '
            f'title="{_esc(tip)}"{aria}>{_esc(col["label"])}{arrow}<span class="sort-mark"></span>{unit_html}</th>')


def _metric_cell(value: Any, floor: Any, best: bool, key: str) -> str:
    classes = [c for c, on in (("best", best), ("missing", value is None)) if on]
    floor_html = f'<span class="floor">(floor {_esc(fmt_value(floor))})</span>' if floor is not None else ""
    cls = f' class="{" ".join(classes)}"' if classes else ""
    return f'<td{cls} data-key="{_esc(key)}"><span class="num">{_esc(fmt_value(value))}</span>{floor_html}</td>'


def _main_table(rows: list[dict], columns: list[dict], sort_col: int | None, sort_dir: str | None) -> str:
    parts = ['<div class="table-wrap"><table id="leaderboard" class="leaderboard">', "<thead><tr>"]
    for i, col in enumerate(columns):
        parts.append(_header_cell(col, i, sort_dir if i == sort_col else None))
    parts.append("</tr></thead><tbody>")
    best = {col["key"]: _best_slugs(rows, col) for col in columns}
    for order, row in enumerate(rows):
        cells, slug = row["cells"], row["slug"]
        parts.append(f'<tr data-slug="{_esc(slug)}" data-order="{order}">')
        for col in columns:
            key = col["key"]
            value = cells.get(key)
            is_best = slug in best[key]
            if key == "method":
                version = _esc(row["version"])
                parts.append(f'<th scope="row" class="text" data-key="method"><a href="#method-{_esc(slug)}">'
                             f'{_esc(row["label"])}</a><span class="version">{version}</span></th>')
            elif key.startswith("metric:"):
                parts.append(_metric_cell(value, row["floors"].get(col["metric"]), is_best, key))
            elif key == "hardware":
                device = row.get("device")
                dev = f'<span class="hw-device">{_esc(device)}</span>' if device else ""
                parts.append(f'<td class="text" data-key="hardware">{_esc(value or "—")}{dev}</td>')
            else:
                text = {"peak_memory": fmt_bytes, "parameters": fmt_count}.get(key, fmt_seconds)(value)
                classes = " ".join(c for c, on in (("best", is_best), ("missing", value is None)) if on)
                cls = f' class="{classes}"' if classes else ""
                parts.append(f'<td{cls} data-key="{_esc(key)}"><span class="num">{_esc(text)}</span></td>')
        parts.append("</tr>")
    parts.append("</tbody></table></div>")
    return "".join(parts)


def _simple_table(header: list[str], rows: list[list[str]], cls: str = "") -> str:
    head = "".join(f'<th scope="col"{" class=text" if i == 0 else ""}>{h}</th>' for i, h in enumerate(header))
    body = "".join("<tr>" + "".join(f'<td{" class=text" if i == 0 else ""}>{c}</td>' for i, c in enumerate(r))
                   + "</tr>" for r in rows)
    return f'<div class="table-wrap"><table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody>' \
           f"</table></div>"


def _notes_html(notes: list[str]) -> str:
    return "".join(f'<p class="note">{_esc(n)}</p>' for n in notes)


def _csv_details(info: dict, name: str) -> str:
    if not info.get("csv"):
        return ""
    header, rows, total = info.get("csv_header", []), info.get("csv_rows", []), info.get("csv_total_rows", 0)
    shown = f" (first {len(rows)} of {total})" if total > len(rows) else ""
    table = _simple_table([_esc(h) for h in header], [[_esc(c) for c in r] for r in rows], "data") if header else ""
    plural = "s" if total != 1 else ""
    return (f'<details><summary>Data: <a href="{_esc(info["csv"])}">{_esc(name)}</a>, {total} row{plural}{shown}'
            f"</summary>{table}</details>")


def _tradeoff_html(info: dict | None) -> str:
    if info is None:
        return ""
    parts = ['<section id="tradeoff"><h2>Run time against error</h2>']
    summary = info.get("summary")
    metric = nested_get(summary, "metric") if isinstance(summary, dict) else None
    metric_label = METRIC_LABELS.get(str(metric), str(metric)) if metric else "error"
    if info["plot"]:
        parts.append(
            f'<figure class="plot"><img id="tradeoff-plot" src="{_esc(info["plot"])}" alt="Run time against '
            f'{_esc(metric_label)}, path tracing and models"><figcaption><b>Run time against error.</b> Mitsuba path '
            f"tracing of the split's views at 1, 2, 4, … samples per pixel up to the reference's budget (wall time, "
            f"{_esc(metric_label)} against the reference), and each model's inference time (encoder + decoder) "
            "against its error; log-log axes, lower left is better.</figcaption></figure>")
    parts.append(_notes_html(info["notes"]))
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
            labels = {**_TRADEOFF_COLUMNS, "error": f"Error ({metric_label})"}
            header = ["Model"] + [_esc(labels.get(k, k)) for k in keys]
            rows = []
            for name, entry in models.items():
                row = [_esc(name)]
                for k in keys:
                    v = entry.get(k)
                    text = fmt_value(v)
                    if k == "equal_error_speedup" and _is_number(v):
                        text = f"{v:.3g}×"
                    elif k.endswith("_s") and _is_number(v):
                        text = fmt_seconds(v)
                    row.append(f'<span class="num">{_esc(text)}</span>' if _score(v) is not None or v is None
                               else _esc(text))
                rows.append(row)
            parts.append('<h3>Against path tracing</h3><p class="hint">Equal-error speedup: how much faster the model '
                         "is than path tracing that reaches the model's error. Equal-time error: the error path "
                         "tracing reaches in the model's run time.</p>")
            parts.append(_simple_table(header, rows, "tradeoff-summary"))
        elif models is not None:
            parts.append(f'<p class="note">tradeoff.json "models" has an unexpected shape; shown as is.</p>'
                         f"<pre>{_esc(json.dumps(models, indent=1)[:4000])}</pre>")
        extra = {k: v for k, v in summary.items() if k not in ("models",)}
        if extra:
            parts.append('<dl class="facts">' + "".join(
                f"<dt>{_esc(k)}</dt><dd><code>{_esc(fmt_value(v))}</code></dd>" for k, v in extra.items()) + "</dl>")
    parts.append(_csv_details(info, "tradeoff.csv"))
    parts.append("</section>")
    return "".join(parts)


def _scaling_html(info: dict | None) -> str:
    if info is None:
        return ""
    parts = ['<section id="scaling"><h2>Memory scaling</h2>']
    if info["plot"]:
        parts.append(
            f'<figure class="plot"><img id="scaling-plot" src="{_esc(info["plot"])}" alt="Peak memory and time '
            'against the number of primitives"><figcaption><b>Memory scaling.</b> Peak memory and time of one '
            "forward pass (or training step) against the number of scene primitives, each point measured in a fresh "
            "process, log axes, one line per model and attention kernel; out-of-memory points are marked."
            "</figcaption></figure>")
    parts.append(_notes_html(info["notes"]))
    parts.append(_csv_details(info, "scaling.csv"))
    parts.append("</section>")
    return "".join(parts)


def _scene_html(sid: str, rows: list[dict], metric_columns: list[dict], images: dict) -> str:
    parts = [f'<section class="scene" id="scene-{_esc(sid)}"><h3>Scene <code>{_esc(sid)}</code></h3>']
    arrows = {True: " ↑", False: " ↓", None: ""}
    header = ["Method"] + [f'{_esc(c["label"])}{arrows[c["higher_is_better"]]}' for c in metric_columns]
    header += ["Time (s)", "Peak memory"]
    body = []
    for row in rows:
        per_scene = row["per_scene"].get(sid)
        if per_scene is None:
            body.append([_esc(row["label"])] + ['<span class="missing-text">not scored</span>']
                        + [""] * (len(header) - 2))
            continue
        floors = row["floors_per_scene"].get(sid, {})
        line = [_esc(row["label"])]
        for col in metric_columns:
            value, floor = per_scene.get(col["metric"]), floors.get(col["metric"])
            floor_html = f'<span class="floor">(floor {_esc(fmt_value(floor))})</span>' if floor is not None else ""
            line.append(f'<span class="num">{_esc(fmt_value(value))}</span>{floor_html}')
        timing = row["scene_timings"].get(sid) or {}
        enc, dec = timing.get("encoder_s"), timing.get("decoder_s")
        total = (enc or 0) + (dec or 0) if _is_number(enc) or _is_number(dec) else None
        line.append(f'<span class="num">{_esc(fmt_value(total))}</span>')
        line.append(f'<span class="num">{_esc(fmt_bytes(timing.get("peak_memory_bytes")))}</span>')
        body.append(line)
    parts.append(_simple_table(header, body, "scene-metrics"))
    for row in rows:
        views = images.get(row["slug"], {}).get(sid)
        if not views:
            continue
        for view, roles in views.items():
            parts.append(f'<div class="method-views"><h4>{_esc(row["label"])} · {_esc(view)}</h4><div class="images">')
            for role in _IMAGE_ROLES:
                item = roles[role]
                caption = {"reference": "Reference (tone-mapped)", "prediction": "Prediction (tone-mapped)",
                           "error": "Error"}[role]
                if item["src"]:
                    parts.append(f'<figure><img class="drill" data-role="{role}" src="{_esc(item["src"])}" '
                                 f'alt="{_esc(caption)}, {_esc(row["label"])}, {_esc(sid)} {_esc(view)}">'
                                 f"<figcaption>{caption}</figcaption></figure>")
                else:
                    parts.append(f'<figure><div class="missing-image" data-role="{role}">{_esc(role)} image '
                                 f'{_esc(item["problem"])}: <code>{_esc(item["file"])}</code></div>'
                                 f"<figcaption>{caption}</figcaption></figure>")
            parts.append("</div></div>")
    parts.append("</section>")
    return "".join(parts)


def _method_card(row: dict) -> str:
    model = row["model"]
    facts = [("Name", model.get("name")), ("Version", model.get("version")),
             ("Parameters", fmt_count(model.get("parameters"))), ("Results file", row["source"]),
             ("Scored", row.get("created_utc")), ("gi-bench", row.get("gi_bench_version")),
             ("Submission sha256", row.get("submission_sha256")), ("Hardware", row["cells"].get("hardware")),
             ("Device", row.get("device")), ("Device memory", fmt_bytes(row.get("device_memory")))]
    dl = "".join(f"<dt>{_esc(k)}</dt><dd>{_esc(fmt_value(v))}</dd>" for k, v in facts if v not in (None, "—"))
    desc = model.get("description")
    desc_html = f"<p>{_esc(desc)}</p>" if isinstance(desc, str) and desc else ""
    url = model.get("url")
    url_html = (f'<p><a href="{_esc(url)}" rel="noopener">{_esc(url)}</a></p>'
                if isinstance(url, str) and re.match(r"^https?://", url) else "")
    absent = "".join(f"<li><code>{_esc(k)}</code>: {_esc(v)}</li>" for k, v in row["absent"].items())
    absent_html = f'<p class="hint">Not computed:</p><ul class="hint">{absent}</ul>' if absent else ""
    return (f'<article class="method" id="method-{_esc(row["slug"])}"><h3>{_esc(row["label"])}</h3>{desc_html}'
            f'{url_html}<dl class="facts">{dl}</dl>{absent_html}</article>')


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="gi-bench {version}">
<title>gi-bench leaderboard · {title}</title>
<style>
{css}
dl.facts {{ display: grid; grid-template-columns: max-content 1fr; gap: 2px 16px; font-size: 13px; }}
dl.facts dt {{ color: var(--muted); }}
dl.facts dd {{ margin: 0; font-family: var(--mono); word-break: break-all; }}
article.method {{ border-top: 1px solid var(--line); padding-top: 4px; }}
details {{ margin: 10px 0; font-size: 14px; }}
details table.data td, details table.data th {{ font-size: 12px; padding: 4px 8px; }}
pre {{ font-family: var(--mono); font-size: 12px; overflow-x: auto; }}
</style>
</head>
<body>
<header class="page"><div class="inner">
<h1>gi-bench leaderboard</h1>
<p class="sub">Neural global illumination: irradiance at query points and shaded views, scored against Mitsuba \
references.</p>
<dl>{facts}</dl>
<nav class="toc">{nav}</nav>
</div></header>
<main>
<section id="ranking">
<h2>Results</h2>
<p class="lead">Mean over the {scenes} scenes of the <b>{split}</b> split. Beside each score, in grey: the noise \
floor, what the reference's own standard error implies for that metric; differences below it are noise. Click a column \
header to sort; click again to reverse.</p>
{table}
<p class="legend"><span class="swatch"></span>best in its column · ↓ lower is better · ↑ higher is better · \
∞ a perfect score (e.g. PSNR of an exact prediction) · — not available</p>
{absent}
</section>
{tradeoff}
{scaling}
<section id="scenes">
<h2>Per-scene drill-down</h2>
<p class="lead">Every method's scores on each scene, with the tone-mapped reference, the prediction and the error \
image of each view where the results provide them.</p>
{scene_sections}
</section>
<section id="methods">
<h2>Methods</h2>
{method_cards}
</section>
<footer>Built by gi-bench {version} on {created}. The data behind this page is embedded in it as JSON \
(<code>&lt;script id="{data_id}"&gt;</code>). Opens from disk; no server or network needed.</footer>
</main>
<script type="application/json" id="{data_id}">{data}</script>
<script>
{js}
</script>
</body>
</html>
"""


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


def _stress_html(info: dict | None) -> str:
    if info is None:
        return ""
    parts = ['<section id="stress"><h2>Numerical stability</h2>']
    meta = info["meta"]
    if info["checks"]:
        parts.append(f'<p class="lead">The stress suite ({_esc(meta.get("profile"))} profile, run '
                     f'{_esc(meta.get("created_utc"))} on {_esc(meta.get("machine"))}): references, models and '
                     'metrics at the edges — light over 10 decades, far-away and rescaled scenes, degenerate '
                     'geometry, extreme materials and lights, model numerics, metric edge cases. '
                     f'{_esc(meta.get("passed"))} of {_esc(meta.get("total"))} checks passed.</p>')
        axes: dict[str, list[dict]] = {}
        for c in info["checks"]:
            axes.setdefault(str(c.get("axis")), []).append(c)
        rows = []
        for axis, checks in axes.items():
            failed = [c for c in checks if not c.get("passed") and not c.get("known")]
            known = [c for c in checks if not c.get("passed") and c.get("known")]
            first = (f'{_esc(failed[0].get("case"))}: {_esc(failed[0].get("quantity"))} = '
                     f'{_esc(failed[0].get("value"))}') if failed else "–"
            rows.append(f"<tr><td><code>{_esc(axis)}</code></td><td class=\"num\">{len(checks)}</td>"
                        f"<td class=\"num\">{len(checks) - len(failed) - len(known)}</td>"
                        f"<td class=\"num\">{len(failed)}</td><td class=\"num\">{len(known)}</td>"
                        f"<td>{first}</td></tr>")
        parts.append('<table class="data"><thead><tr><th>Axis</th><th>Checks</th><th>Passed</th><th>Failed</th>'
                     '<th>Known limitations</th><th>First failure</th></tr></thead><tbody>' + "".join(rows)
                     + "</tbody></table>")
    if info["html"]:
        parts.append(f'<p><a id="stress-report" href="{_esc(info["html"])}">Every check, with its measured value '
                     "and tolerance</a></p>")
    parts.append(_notes_html(info["notes"]))
    parts.append("</section>")
    return "".join(parts)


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
            "images": images[r["slug"]],
        } for r in rows],
        "tradeoff": None if tradeoff_info is None else {
            "plot": tradeoff_info["plot"], "csv": tradeoff_info["csv"], "summary": tradeoff_info["summary"],
            "notes": tradeoff_info["notes"]},
        "scaling": None if scaling_info is None else {
            "plot": scaling_info["plot"], "csv": scaling_info["csv"], "notes": scaling_info["notes"]},
    }

    sha = str(dataset.get("manifest_sha256", ""))
    facts = [("Dataset", f"{dataset.get('preset', '?')} · seed {dataset.get('seed', '?')} · format "
                         f"{dataset.get('format_version')}"),
             ("Manifest", sha[:16] + "…"), ("Split", dataset["split"]), ("Scenes", str(len(scenes))),
             ("Methods", str(len(rows))), ("Built", created)]
    facts_html = "".join(
        f'<div class="field"><dt>{_esc(k)}</dt><dd title="{_esc(sha if k == "Manifest" else v)}">{_esc(v)}</dd></div>'
        for k, v in facts)
    nav = [("#ranking", "Results")]
    if tradeoff_info is not None:
        nav.append(("#tradeoff", "Run time against error"))
    if scaling_info is not None:
        nav.append(("#scaling", "Memory scaling"))
    if stress_info is not None:
        nav.append(("#stress", "Numerical stability"))
    nav += [("#scenes", "Per-scene"), ("#methods", "Methods")]
    absent_html = ""
    if absent_all:
        absent_html = '<p class="hint">Not computed: ' + "; ".join(
            f"<code>{_esc(k)}</code> ({_esc(v)})" for k, v in absent_all.items()) + "</p>"
    scene_links = " · ".join(f'<a href="#scene-{_esc(s)}"><code>{_esc(s)}</code></a>' for s in scenes)

    page = _PAGE.format(
        version=_esc(version), title=_esc(f"{dataset.get('preset', 'dataset')} {dataset['split']}"),
        css=_site_asset("leaderboard.css"), js=_site_asset("leaderboard.js"), facts=facts_html,
        nav="".join(f'<a href="{h}">{_esc(t)}</a>' for h, t in nav), scenes=len(scenes), split=_esc(dataset["split"]),
        table=_main_table(rows, columns, sort_col, sort_dir), absent=absent_html,
        tradeoff=_tradeoff_html(tradeoff_info), scaling=_scaling_html(scaling_info) + _stress_html(stress_info),
        scene_sections=(f'<p class="hint">{scene_links}</p>' if scenes else "")
        + "".join(_scene_html(s, rows, metric_columns, images) for s in scenes),
        method_cards="".join(_method_card(r) for r in rows), created=_esc(created), data_id=DATA_ELEMENT_ID,
        data=embed_json(data),
    )
    (site / INDEX_NAME).write_text(page, encoding="utf-8")
    marker = {"kind": MARKER_KIND, "version": MARKER_VERSION, "gi_bench_version": version, "created_utc": created,
              "index": INDEX_NAME, "methods": [r["label"] for r in rows], "dataset": dataset}
    (site / MARKER_NAME).write_text(json.dumps(marker, indent=2) + "\n", encoding="utf-8")

    notes = [*(tradeoff_info or {}).get("notes", []), *(scaling_info or {}).get("notes", [])]
    plots = [name for name, info in (("tradeoff", tradeoff_info), ("scaling", scaling_info)) if info and info["plot"]]
    return LeaderboardReport(out=out, index=out / INDEX_NAME, methods=[r["label"] for r in rows],
                             split=str(dataset["split"]), scenes=len(scenes), images=assets.images,
                             missing_images=assets.missing, plots=plots, notes=notes)
