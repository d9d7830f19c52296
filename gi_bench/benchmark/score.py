"""`gi-bench score SUBMISSION_DIR --data DIR --out results.json`: score a valid submission.

The submission is validated first (`gi_bench.benchmark.submission.validate_submission`, with the
dataset); an invalid one is refused with its first problem and the count. Then, per scene of the
split:

- Query metrics (`gi_bench.metrics.query`) on the sampled surface queries (``view_id == -1``) —
  linear HDR irradiance against ``ground_truth.parquet`` — with their noise floors from the
  references' own standard error (`gi_bench.metrics.noise`, Monte Carlo floors seeded by
  ``NOISE_SEED`` and the scene id, so a re-score is bit-identical), and ``relmse_corrected``, relMSE with
  that floor taken out.
- View metrics (`gi_bench.metrics.image`) on every view: the predicted shaded radiance is
  ``beauty + albedo · (E_pred − E_ref) / π`` at the view's query pixels — algebraically
  ``albedo · E_pred / π + emission``, written relative to the reference so that the oracle's image
  is the reference bit for bit — scored on the query pixels (``pixel_class == query``) only.
  Their floors: the same metrics of ``max(E_ref + σ·z, 0)`` shaded the same way (``VIEW_FLOOR_DRAWS``
  draws; HDR-FLIP and SSIM included, LPIPS not).
- The split's value of every metric is the mean over scenes (`gi_bench.metrics.aggregate`), with its 95 %
  interval by bootstrap over scenes (`gi_bench.metrics.intervals`; ``ci95`` beside each ``mean``, and how it
  was made in the ``bootstrap`` block).

results.json follows ``leaderboard_schema/results.schema.json``; values are numbers, ``"inf"``/
``"-inf"`` for infinite ones and ``null`` where a scene cannot have the metric. With ``images``,
PNGs of the tone-mapped reference, the prediction and a relative-error map of every view are written
to a folder ``<results stem>_images-<token>/`` beside results.json (for the leaderboard's drill-down),
a new one per scoring: it is complete before results.json (written atomically) names it, and the
folders of earlier scorings are removed only after, so a crash at any moment leaves a results.json whose
images are its own.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gi_bench import __version__
from gi_bench.benchmark.submission import (
    IRRADIANCE_COLUMNS,
    SUBMISSION_NAME,
    read_json_document,
    validate_results_document,
    validate_submission,
)
from gi_bench.dataset.align import align_query_ids
from gi_bench.dataset.exr import read_exr
from gi_bench.dataset.layout import GROUND_TRUTH_NAME, QUERIES_NAME, DatasetLayout, view_file_names, view_id
from gi_bench.errors import UsageError
from gi_bench.files import (
    atomic_write_text,
    commit_dir,
    discard,
    make_temp_dir,
    new_token,
    scratch_owner_alive,
    sha256_file,
)
from gi_bench.metrics.aggregate import (
    AGGREGATED_QUERY_METRICS,
    SCORED_METRICS,
    aggregate_queries,
    aggregate_views,
    mean_over_scenes,
    scene_seed,
)
from gi_bench.metrics.image import IMAGE_METRICS, score_view, tonemap, tonemap_exposure
from gi_bench.metrics.intervals import bootstrap_settings, ci_over_scenes
from gi_bench.render.views import PIXEL_QUERY
from gi_bench.timestamps import utc_now

NOISE_SEED = 0
VIEW_FLOOR_DRAWS = 4
IMAGES_SUFFIX = "_images"


@dataclass
class ScoreConfig:
    submission: str | os.PathLike
    data: str | os.PathLike
    out: str | os.PathLike
    images: bool = True
    overwrite: bool = False


@dataclass
class ScoreReport:
    out: Path
    results: dict

    def table(self) -> str:
        return results_table([self.results])

    def summary_line(self) -> str:
        return f"gi-bench: scores of {self.results['model']['name']!r} written to {str(self.out)!r}"


def json_value(x) -> float | str | None:
    """A score as results.json holds it: a finite float, "inf"/"-inf", or None for NaN."""
    if x is None:
        return None
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def value_of(v) -> float:
    """The inverse of `json_value` (None -> NaN)."""
    if v is None:
        return math.nan
    if isinstance(v, str):
        return math.inf if v == "inf" else -math.inf
    return float(v)


def _values(d: dict) -> dict:
    return {k: json_value(v) for k, v in d.items()}


def _read_scene(data: Path, sid: str, pred_qid: np.ndarray, pred_irr: np.ndarray):
    """(the scene's query table, and aligned to its rows: reference irradiance, its standard error, the
    predicted irradiance); `UsageError` when the references or the predictions lack some query id."""
    from gi_bench.dataset.io import read_ground_truth, read_query_table

    layout = DatasetLayout(data)
    table = read_query_table(layout.scene_file(sid, QUERIES_NAME))
    gt_path = layout.scene_file(sid, GROUND_TRUTH_NAME)
    if not gt_path.is_file():
        raise UsageError(f"scene {sid} has no {GROUND_TRUTH_NAME}; score against the dataset with references "
                         "(a published copy has none)")
    gt = read_ground_truth(gt_path)
    gt_rows = _align(gt["query_id"], table.query_id, sid, "ground truth")
    pred_rows = _align(pred_qid, table.query_id, sid, "predictions")
    return table, gt["irradiance"][gt_rows], gt["stderr"][gt_rows], pred_irr[pred_rows]


def _align(source_ids: np.ndarray, wanted: np.ndarray, sid: str, what: str) -> np.ndarray:
    return align_query_ids(source_ids, wanted, f"scene {sid}: the {what} lack some query ids of queries.parquet; "
                                               f"regenerate the scene or rewrite the {what}")


def _view_inputs(data: Path, sid: str, table, pred: np.ndarray, gt: np.ndarray, sigma: np.ndarray):
    """{view_id: (pred image, reference image, mask, albedo, (rows' py, px), gt rows, sigma rows)}."""
    layout = DatasetLayout(data)
    out = {}
    for k in np.unique(table.view_id[table.view_id >= 0]):
        vid = view_id(int(k))
        exr_path = layout.scene_dir(sid) / view_file_names(vid)["exr"]
        if not exr_path.is_file():
            raise UsageError(f"scene {sid} has view rows for {vid} but no {view_file_names(vid)['exr']}; regenerate "
                             "the scene")
        layers = read_exr(exr_path)
        beauty = layers["beauty"].astype(np.float64)
        albedo = layers["albedo"].astype(np.float64)
        rows = np.flatnonzero(table.view_id == k)
        py, px = table.py[rows], table.px[rows]
        mask = np.zeros(beauty.shape[:2], bool)
        mask[py, px] = True
        mask &= layers["pixel_class"] == PIXEL_QUERY
        image = beauty.copy()
        image[py, px] += albedo[py, px] * (pred[rows].astype(np.float64) - gt[rows].astype(np.float64)) / math.pi
        out[vid] = (np.maximum(image, 0.0).astype(np.float32), beauty.astype(np.float32), mask, albedo, (py, px),
                    gt[rows], sigma[rows])
    return out


def _view_floors(views: dict, rng: np.random.Generator) -> dict[str, float]:
    """Mean over views of each image metric of a noisy reference against the reference (VIEW_FLOOR_DRAWS draws)."""
    per_view = {}
    for vid, (_pred, ref, mask, albedo, (py, px), g, s) in views.items():
        draws = []
        for _ in range(VIEW_FLOOR_DRAWS):
            noisy = np.maximum(g + s * rng.standard_normal(g.shape), 0.0)
            image = ref.astype(np.float64).copy()
            image[py, px] += albedo[py, px] * (noisy - g) / math.pi
            values, _ = score_view(np.maximum(image, 0.0).astype(np.float32), ref, mask)
            draws.append(values)
        per_view[vid] = {name: float(np.mean([d[name] for d in draws])) for name in draws[0]}
        per_view[vid] = {n: v for n, v in per_view[vid].items() if n in IMAGE_METRICS}
    means, _ = mean_over_scenes(per_view, IMAGE_METRICS)
    return means


def _write_images(folder: Path, sid: str, views: dict) -> dict:
    import matplotlib
    from PIL import Image

    matplotlib.use("Agg")
    from matplotlib import colormaps

    out = {}
    (folder / sid).mkdir(parents=True, exist_ok=True)
    for vid, (pred, ref, mask, *_rest) in views.items():
        k = tonemap_exposure(ref, mask if mask.any() else None)
        rel = np.abs(pred.astype(np.float64) - ref) / (np.abs(ref) + 0.01)
        err = np.where(mask, np.clip(rel.mean(axis=2), 0.0, 1.0), 0.0)
        rgb_err = colormaps["magma"](err)[:, :, :3]
        rgb_err[~mask] = 0.35  # pixels that are not scored: grey
        names = {}
        for kind, img in (("reference", tonemap(ref, k)), ("prediction", tonemap(pred, k)), ("error", rgb_err)):
            name = f"{sid}/{vid}_{kind}.png"
            Image.fromarray(np.round(np.clip(img, 0, 1) * 255).astype(np.uint8)).save(folder / name)
            names[kind] = name
        out[vid] = names
    return out


def _predictions_by_scene(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{scene id: (query ids [M] uint32, irradiance [M, 3] float32)} of a predictions file, in file order."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    scenes = table.column("scene_id").combine_chunks()
    if not hasattr(scenes, "indices"):
        scenes = pc.dictionary_encode(scenes)
    codes = scenes.indices.to_numpy(zero_copy_only=False)
    names = scenes.dictionary.to_pylist()
    qid = table.column("query_id").to_numpy().astype(np.uint32)
    irr = np.stack([table.column(c).to_numpy() for c in IRRADIANCE_COLUMNS], axis=1).astype(np.float32)
    order = np.argsort(codes, kind="stable")
    bounds = np.searchsorted(codes[order], np.arange(len(names) + 1))
    return {names[i]: (qid[order[bounds[i]:bounds[i + 1]]], irr[order[bounds[i]:bounds[i + 1]]])
            for i in range(len(names))}


@dataclass
class _Scores:
    """What scoring the scenes of the split produced, before the split's means."""

    query_inputs: dict = field(default_factory=dict)  # {scene: (pred, gt, sigma)} of its sampled surface queries
    view_scores: dict = field(default_factory=dict)  # {scene: {image metric: mean over its views}}
    view_floors: dict = field(default_factory=dict)  # {scene: {image metric: its noise floor}}
    absent: dict = field(default_factory=dict)  # metrics a scene cannot have, and why
    images: dict = field(default_factory=dict)  # {scene: {view: {kind: PNG path in the images folder}}}


def score_submission(config: ScoreConfig) -> ScoreReport:
    """Validate and score the submission against the dataset; write results.json (and view PNGs)."""
    sub_dir = Path(config.submission)
    data = Path(config.data).expanduser().absolute()
    out = Path(config.out)
    _check_out(out, config.overwrite)
    sub, info = _open_valid_submission(sub_dir, data)
    preds = _predictions_by_scene(sub_dir / sub["predictions"]["file"])
    images_dir = out.with_name(f"{out.stem}{IMAGES_SUFFIX}-{new_token()}")
    img_tmp = None
    try:
        if config.images:
            img_tmp = _images_scratch(out)
        scores = _score_scenes(data, info.scene_ids, preds, img_tmp)
        doc = _results_document(sub_dir, sub, info, scores, images_dir)
        if img_tmp is not None:
            commit_dir(img_tmp, images_dir)
            img_tmp = None
        _write_results(out, doc, images_dir)
    finally:
        if img_tmp is not None:
            discard(img_tmp)
    return ScoreReport(out=out, results=doc)


def _check_out(out: Path, overwrite: bool) -> None:
    """Refuse an existing results file (unless `overwrite`) and a name that is not ``*.json``."""
    if out.exists() and not overwrite:
        raise UsageError(f"{str(out)!r} already exists; pass --overwrite to replace it or choose another --out")
    if out.suffix != ".json":
        raise UsageError(f"--out {str(out)!r} must be a .json file name, e.g. results.json")


def _open_valid_submission(sub_dir: Path, data: Path):
    """Validate the submission against the dataset (refused with its first problem and the count), then return
    (its submission.json, the split it was made for, opened with its ground truth)."""
    from gi_bench.dataset.torch_data import open_split

    problems = validate_submission(sub_dir, data)
    if problems:
        raise UsageError(f"{str(sub_dir)!r} is not a valid submission ({len(problems)} problem(s), first: "
                         f"{problems[0].code}: {problems[0].message}); run gi-bench validate {sub_dir} --data {data} "
                         "to see them all")
    sub, _ = read_json_document(sub_dir / SUBMISSION_NAME, SUBMISSION_NAME)
    info = open_split(data, sub["dataset"]["split"], require_ground_truth=True, purpose="score against")
    return sub, info


def _images_scratch(out: Path) -> Path:
    """A fresh scratch folder for the view PNGs beside `out`, after removing the scratch of killed scorings
    (those whose process is gone)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    for stale in out.parent.glob(".tmp-images-*"):
        if not scratch_owner_alive(stale.name):
            discard(stale)
    return make_temp_dir(out.parent, "images")


def _score_scenes(data: Path, scene_ids: list[str], preds: dict, img_tmp: Path | None) -> _Scores:
    """Per scene: align the predictions and the references to its queries, keep the sampled surface queries
    for the query metrics, score every view with its noise floors, and (with `img_tmp`) write its PNGs."""
    scores = _Scores()
    for sid in scene_ids:
        table, gt, sigma, pred = _read_scene(data, sid, *preds[sid])
        surface = table.surface
        if surface.any():
            scores.query_inputs[sid] = (pred[surface], gt[surface], sigma[surface])
        views = _view_inputs(data, sid, table, pred, gt, sigma)
        if views:
            agg = aggregate_views({sid: {v: (p, r, m) for v, (p, r, m, *_x) in views.items()}})
            scores.view_scores[sid] = agg["per_scene"][sid]
            scores.absent.update(agg["absent"])
            scores.view_floors[sid] = _view_floors(views, scene_seed(NOISE_SEED + 1, sid))
            if img_tmp is not None:
                scores.images[sid] = _write_images(img_tmp, sid, views)
    return scores


def _ci_block(per_scene: dict) -> dict:
    """``ci95`` of a block: {metric: [lo, hi]} of the bootstrap over scenes (null bounds below 2 scenes)."""
    cis = ci_over_scenes(per_scene, SCORED_METRICS)
    return {name: [json_value(lo), json_value(hi)] for name, (lo, hi) in cis.items()}


def _metric_blocks(scores: _Scores, scene_ids: list[str]) -> tuple[dict, dict, dict]:
    """results.json's ``metrics`` and ``noise_floors`` (per scene, the split's means and their bootstrap
    intervals: the query metrics with their Monte Carlo floors, then the view metrics) and ``metric_info``
    of every metric present."""
    q = aggregate_queries(scores.query_inputs, seed=NOISE_SEED) if scores.query_inputs else None
    raw, raw_floors = {}, {}  # per scene, as floats
    for sid in scene_ids:
        raw[sid] = {**(q["per_scene"].get(sid, {}) if q else {}), **scores.view_scores.get(sid, {})}
        raw_floors[sid] = {**(q["per_scene_noise_floor"].get(sid, {}) if q else {}), **scores.view_floors.get(sid, {})}
    per_scene = {sid: _values(v) for sid, v in raw.items()}
    floors = {sid: _values(v) for sid, v in raw_floors.items()}
    means = {**(q["mean"] if q else {}),
             **(mean_over_scenes(scores.view_scores, IMAGE_METRICS)[0] if scores.view_scores else {})}
    floor_means = {**(q["noise_floor"] if q else {}),
                   **(mean_over_scenes(scores.view_floors, IMAGE_METRICS)[0] if scores.view_floors else {})}
    info_block = {}
    for kind, registry in (("query", AGGREGATED_QUERY_METRICS), ("view", IMAGE_METRICS)):
        for name, spec in registry.items():
            if name in means:
                info_block[name] = {"higher_is_better": bool(spec.higher_is_better),
                                    "description": spec.description, "unit": spec.unit, "kind": kind}
    return ({"per_scene": per_scene, "mean": _values(means), "ci95": _ci_block(raw)},
            {"per_scene": floors, "mean": _values(floor_means), "ci95": _ci_block(raw_floors)}, info_block)


def _submission_block(sub: dict, scenes: int) -> dict:
    """results.json's ``submission``: the hardware, the timings, the training data and the model's speed."""
    timings = sub["timings"]
    queries = int(sum(int(t.get("queries", 0)) for t in timings["scenes"].values())) \
        or int(sub["predictions"]["rows"])
    model_s = float(timings["total"]["encoder_s"]) + float(timings["total"]["decoder_s"])
    return {
        "hardware": sub["hardware"],
        "timings": {"total": timings["total"],
                    "scenes": {s: {k: t[k] for k in ("encoder_s", "decoder_s", "peak_memory_bytes", "queries")
                                   if k in t} for s, t in timings["scenes"].items()}},
        "training_data": sub["training_data"],
        "queries": queries,
        "seconds_per_scene": model_s / max(1, scenes),
        "seconds_per_megaquery": model_s / (queries / 1e6) if queries else None,
    }


def _results_document(sub_dir: Path, sub: dict, info, scores: _Scores, images_dir: Path) -> dict:
    """The results.json document, checked against its schema (an invalid one is gi-bench's bug: RuntimeError)."""
    metrics, noise_floors, metric_info = _metric_blocks(scores, info.scene_ids)
    doc = {
        "schema_version": "1.0", "kind": "gi-bench-results", "gi_bench_version": __version__,
        "created_utc": utc_now(precise=False),
        "submission_sha256": sha256_file(sub_dir / SUBMISSION_NAME),
        "dataset": {"format_version": info.manifest.format_version, **info.hashes(),
                    "preset": info.manifest.preset, "seed": int(info.manifest.seed), "split": sub["dataset"]["split"],
                    "scenes": len(info.scene_ids)},
        "model": dict(sub["model"]),
        "metrics": metrics,
        "noise_floors": noise_floors,
        "bootstrap": bootstrap_settings(),
        "metric_info": metric_info,
        "absent": scores.absent,
        "submission": _submission_block(sub, len(info.scene_ids)),
    }
    if scores.images:
        doc["images"] = {sid: {vid: {k: f"{images_dir.name}/{p}" for k, p in names.items()}
                               for vid, names in v.items()} for sid, v in scores.images.items()}
    bad = validate_results_document(doc, "results.json")
    if bad:
        raise RuntimeError(f"gi-bench built invalid results ({len(bad)} problems, first: {bad[0]})")
    return doc


def _write_results(out: Path, doc: dict, images_dir: Path) -> None:
    """Write results.json atomically, then remove the images folders of earlier scorings (and orphans), so that
    a crash at any moment leaves a results.json whose images are its own."""
    atomic_write_text(out, json.dumps(doc, indent=1) + "\n")
    for old in out.parent.glob(f"{out.stem}{IMAGES_SUFFIX}*"):
        if old.is_dir() and old.name != images_dir.name:
            discard(old)


# --- printing ------------------------------------------------------------------------------------

TABLE_METRICS = ("relmse", "relmse_corrected", "smape", "log_l1", "psnr_log1p", "psnr_tonemapped", "ssim_tonemapped",
                 "hdr_flip")


def _fmt(v) -> str:
    x = value_of(v)
    if math.isnan(x):
        return "-"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.4g}"


def _fmt_ci(ci) -> str:
    """`` [lo, hi]`` of a ``ci95`` entry, or "" when there is none (older results files, fewer than 2 scenes)."""
    if not isinstance(ci, list) or len(ci) != 2:
        return ""
    lo, hi = value_of(ci[0]), value_of(ci[1])
    if math.isnan(lo) or math.isnan(hi):
        return ""
    return f" [{lo:.3g}, {hi:.3g}]"


def results_table(results: list[dict]) -> str:
    """A plain-text table: one row per results document, metric means with their 95 % interval over scenes in
    square brackets and the noise floor in round ones: ``0.0437 [0.031, 0.058] (0.00126)``."""
    cols = [m for m in TABLE_METRICS if any(m in r["metrics"]["mean"] for r in results)]
    head = ["method", *[f"{m}{'↑' if r_info(results, m) else '↓'}" for m in cols], "s/scene", "peak MiB"]
    rows = []
    for r in results:
        mean, floor = r["metrics"]["mean"], r["noise_floors"]["mean"]
        ci = r["metrics"].get("ci95", {})
        cells = [f"{r['model']['name']} {r['model'].get('version', '')}".strip()]
        for m in cols:
            cell = _fmt(mean.get(m)) + (_fmt_ci(ci.get(m)) if m in mean else "")
            if m in floor:
                cell += f" ({_fmt(floor[m])})"
            cells.append(cell)
        s = r.get("submission", {})
        cells.append(f"{s.get('seconds_per_scene', math.nan):.3g}")
        peak = s.get("timings", {}).get("total", {}).get("peak_memory_bytes")
        cells.append(f"{peak / 2**20:.1f}" if peak is not None else "-")
        rows.append(cells)
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows, strict=True)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(line, widths, strict=True)).rstrip() for line in [head, *rows]]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines.append("[95 % interval of the mean, bootstrap over scenes; none below 2 scenes] (noise floor of the "
                 "references: no model can be told apart from exact below it)")
    return "\n".join(lines)


def r_info(results: list[dict], metric: str) -> bool:
    for r in results:
        mi = r.get("metric_info", {}).get(metric)
        if mi:
            return bool(mi["higher_is_better"])

    spec = SCORED_METRICS.get(metric)
    return bool(spec and spec.higher_is_better)
