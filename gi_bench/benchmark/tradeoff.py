"""`gi-bench tradeoff`: run time against error, Mitsuba path tracing against each model, on the views of a split.

What it produces (``gi-bench tradeoff --data DIR --split val --out OUT [SUBMISSION_DIR ...]``), in OUT:

``tradeoff_views.csv``
    One row per method x setting x view: method, kind (``path_tracing`` | ``model``), spp, scene_id,
    view_id, pixels, time_s, encoder_s, decoder_s, time_source, relmse, psnr_tonemapped,
    noise_floor_relmse, compiled_kernels.
``tradeoff.csv``
    The same aggregated over the split: time_s (and encoder_s, decoder_s) = sum over views, errors =
    mean over views (PSNR capped at `PSNR_CAP_DB` before the mean, as in the leaderboard).
``tradeoff.json``
    ``{"metric": "relmse", "split", "dataset": {manifest_sha256, inputs_sha256, preset, seed}, "machine", "settings",
    "path_tracing": [{spp, time_s, relmse, psnr_tonemapped}], "noise_floor_relmse", "models": {name:
    {time_s, encoder_s, decoder_s, relmse, psnr_tonemapped, time_source, equal_error_speedup,
    equal_error_bound, equal_time_pt_error, equal_time_bound}}, "notes"}``. Infinities are the strings
    ``"inf"``/``"-inf"`` (JSON has no infinity).
``tradeoff.png`` (and ``tradeoff.svg``)
    Log-log plot: x = time per split (s), y = relMSE; path tracing as a line labelled with its spp, each
    model as a marker, the reference's noise floor dashed. A zero error (the oracle) is drawn at the
    bottom edge as a downward triangle.

Error of an image: on the query pixels of a view only (``pixel_class == 1`` of the view's EXR, which are
exactly the view's rows of queries.parquet): relMSE of shaded radiance (`gi_bench.metrics.query.relmse`
on the [K, 3] masked pixels, ε = 0.01) and `gi_bench.metrics.psnr_tonemapped` with that mask.

The reference: at query pixels ``albedo · E_gt / π + emission`` with E_gt from ground_truth.parquet, the
albedo of queries.parquet and the emission layer of the view's EXR -- the very formula a model's image is
made with, so that predicting the ground truth scores exactly 0. It is checked against the EXR's beauty
layer (float32 rounding only; a larger difference is refused as an inconsistent dataset). Its noise
floor: relMSE floor ``mean(σ_L² / (L² + ε))`` with ``σ_L = albedo · σ_E / π``
(`gi_bench.metrics.noise.relmse_floor`).

Path tracing
------------
Mitsuba's ``path`` integrator (max_depth -1, ``independent`` sampler), the same one the dataset's
``view_XX_pt.exr`` uses, at spp = 1, 2, 4, ... up to ``max_spp``. Default ``max_spp``: the reference's
own budget, the largest over the split's views of its estimator's mean samples per query pixel
(``ground_truth.spp_mean`` of view_XX.json, else ``paths / pixels_query``), rounded up to a power of 2.
One estimator sample is one path, as one PT sample is, so the PT curve ends at roughly the reference's
cost.

Pixel sampling (``pixel_sampling``): the reference is the radiance along the ray through the pixel
*centre*; ``mi.render`` with a box filter (`gi_bench.render.views.render_path_traced`) estimates the
*area average* over the pixel instead, which differs wherever geometry, shadow edges or a sub-pixel light
fall inside a pixel. That bias does not shrink with spp (on the tiny preset one scene stays at relMSE ≈ 4
from 8 to 256 spp because of eight pixels next to a small bright light). So the default, ``"centre"``,
traces every sample through the pixel centre (`pixel_directions`, the reference's own rays) with the
same integrator: an unbiased estimator of the reference's quantity. ``"box"`` runs
`render_path_traced` as is.

Timing: wall time of the render of one view (after a Dr.Jit sync; scene loading and BVH build are not
counted -- `convert_s` in the JSON records them). Before the timed renders of a scene, one warm-up render
per resolution compiles the kernels (Dr.Jit's LLVM backend compiles on first use and caches kernels in
memory and on disk); the spp is passed as an opaque value, so later renders reuse them.
``compiled_kernels`` counts kernels compiled during a timed render (from Dr.Jit's kernel history, -1
when unavailable): 0 means no compile time in the number. With ``repeats`` > 1 each render is repeated
with the same seed and the median time kept. The sampler seed of (spp, scene, view) is derived from
``seed``, fixed per spp.

Models: a submission folder of `gi-bench evaluate` (submission.json + predictions). The predicted image
of view k: ``albedo · E_pred / π + emission`` at the rows with ``view_id == k`` (matched on query_id),
the reference elsewhere (masked out). Model time of a view = the scene's ``encoder_s`` + the view's own
``timings.scenes[sid].views[view_id].decoder_s`` when recorded (``time_source`` "measured"), else
``encoder_s + decoder_s × view rows / scene queries`` ("prorated"). The encoder is counted once per view:
a view is rendered from the scene's encoding, as path tracing needs the scene's BVH.

Equal-error speedup and equal-time error (`equal_error_time`, `equal_time_error`): path tracing's curve
is made monotone first: points sorted by time, the error replaced by its running minimum (the best error
reachable within that time budget). Between two points it is interpolated linearly in log(time) against
log(error). ``equal_error_speedup = t_PT(e_model) / t_model``. Bounds: ``"lower"`` when the model's error
is below PT's best (PT does not reach it within ``max_spp``: the speedup is at least the value, computed
with PT's largest time); ``"upper"`` when the model's error is above PT's 1-spp error (PT is that good
already at 1 spp: the speedup is at most the value). ``equal_time_pt_error``: PT's error at t_model;
below PT's 1-spp time the 1-spp error (``"lower"``: PT could not do better), above the largest time the
last error (``"upper"``).

Atomicity: everything is computed first, then written into a scratch folder ``.tmp-tradeoff-<token>``
beside OUT and renamed into place; OUT is either as before or complete. An existing non-empty OUT is
refused unless ``overwrite``, and even then only a folder holding nothing but this command's files is
replaced.

Imports: this module's top level imports only the standard library and `gi_bench.errors`, so the CLI
can import it at start-up; numpy, pyarrow, Mitsuba and matplotlib are imported inside functions.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gi_bench.errors import UsageError

METRIC = "relmse"
RELMSE_EPS = 0.01  # the ε of gi_bench.metrics.query.relmse (checked against it in the tests)
PIXEL_SAMPLING = ("centre", "box")
VIEWS_CSV = "tradeoff_views.csv"
TABLE_CSV = "tradeoff.csv"
JSON_NAME = "tradeoff.json"
PNG_NAME = "tradeoff.png"
SVG_NAME = "tradeoff.svg"
OUTPUT_FILES = (VIEWS_CSV, TABLE_CSV, JSON_NAME, PNG_NAME, SVG_NAME)
KIND_PT = "path_tracing"
KIND_MODEL = "model"
VIEW_COLUMNS = ("method", "kind", "spp", "scene_id", "view_id", "pixels", "time_s", "encoder_s", "decoder_s",
                "time_source", "relmse", "psnr_tonemapped", "noise_floor_relmse", "compiled_kernels")
TABLE_COLUMNS = ("method", "kind", "spp", "views", "time_s", "encoder_s", "decoder_s", "time_source", "relmse",
                 "psnr_tonemapped", "noise_floor_relmse")
PIXEL_QUERY = 1  # gi_bench.render.views.PIXEL_QUERY (not imported: that module imports numpy)
BEAUTY_RTOL = 1e-4  # recomputed reference vs the EXR's float32 beauty
MAX_SAMPLES_PER_PASS = 1 << 24  # camera samples traced in one Dr.Jit launch (memory bound)


@dataclass(frozen=True)
class TradeoffConfig:
    """Everything `run_tradeoff` needs (see the module docstring)."""

    data: Path
    out: Path
    split: str = "val"
    submissions: tuple[Path, ...] = ()
    max_spp: int | None = None  # None: the reference's budget, rounded up to a power of 2
    repeats: int = 1
    seed: int = 0
    overwrite: bool = False
    pixel_sampling: str = "centre"

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", Path(self.data))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "submissions", tuple(Path(s) for s in self.submissions))

    def validate(self) -> list[str]:
        """Every problem of the arguments, each as "problem; fix". Touches no file."""
        from gi_bench.values import is_int  # this module's top level stays standard-library only (CLI start-up)

        problems = []
        if self.max_spp is not None and (not is_int(self.max_spp) or self.max_spp < 1):
            problems.append(f"--max-spp must be an integer >= 1, got {self.max_spp!r}; pass e.g. 256")
        if not is_int(self.repeats) or self.repeats < 1:
            problems.append(f"--repeats must be an integer >= 1, got {self.repeats!r}; pass e.g. 3")
        if not is_int(self.seed) or not 0 <= self.seed < 2**63:
            problems.append(f"--seed must be an integer in [0, 2^63), got {self.seed!r}; pass a non-negative seed")
        if self.pixel_sampling not in PIXEL_SAMPLING:
            problems.append(f"--pt-pixels must be one of {', '.join(PIXEL_SAMPLING)}, got {self.pixel_sampling!r}")
        if not str(self.out) or str(self.out) == ".":
            problems.append("--out must name the folder to create; pass a new folder path")
        return problems


@dataclass
class TradeoffReport:
    """What `run_tradeoff` wrote and found."""

    out: Path
    summary: dict  # the content of tradeoff.json
    table: str  # the printed table

    @property
    def path_tracing(self) -> list[dict]:
        return self.summary["path_tracing"]

    @property
    def models(self) -> dict[str, dict]:
        return self.summary["models"]


# --- pure functions on the PT curve ---------------------------------------------------------------


def spp_settings(max_spp: int) -> list[int]:
    """1, 2, 4, ... up to max_spp (max_spp itself appended when it is not a power of 2)."""
    out, s = [], 1
    while s <= max_spp:
        out.append(s)
        s *= 2
    if out[-1] != max_spp:
        out.append(int(max_spp))
    return out


def budget_spp(spp_mean: float) -> int:
    """The smallest power of 2 >= spp_mean (at least 1)."""
    return 1 << max(0, math.ceil(math.log2(max(float(spp_mean), 1.0)) - 1e-9))


def monotone_curve(times, errors) -> tuple[list[float], list[float]]:
    """PT's points sorted by time with the error replaced by its running minimum (best error within time t)."""
    pts = sorted(zip((float(t) for t in times), (float(e) for e in errors), strict=True))
    if not pts:
        raise ValueError("the path-tracing curve has no points")
    ts, es, best = [], [], math.inf
    for t, e in pts:
        best = min(best, e)
        ts.append(t)
        es.append(best)
    return ts, es


def _loglog(x: float, x0: float, x1: float, y0: float, y1: float) -> float:
    """y at x on the straight line through (x0, y0), (x1, y1) in log-log (all > 0)."""
    if x1 == x0:
        return y0
    f = (math.log(x) - math.log(x0)) / (math.log(x1) - math.log(x0))
    return math.exp(math.log(y0) + f * (math.log(y1) - math.log(y0)))


def equal_error_time(times, errors, error: float) -> tuple[float, str | None]:
    """(PT time to reach `error`, bound): None exact (interpolated), "lower" when PT never reaches it (the
    time is PT's largest, the true one is longer), "upper" when PT's cheapest point is already as good (the
    time is PT's smallest, the true one is shorter or equal)."""
    ts, es = monotone_curve(times, errors)
    if error >= es[0]:
        return ts[0], (None if error == es[0] else "upper")
    if error < es[-1]:
        return ts[-1], "lower"
    for i in range(len(ts) - 1):
        e0, e1 = es[i], es[i + 1]
        if e1 <= error < e0:
            if e1 <= 0.0 or ts[i] <= 0.0:  # log undefined: the first time that reaches it
                return ts[i + 1], None
            return _loglog(error, e0, e1, ts[i], ts[i + 1]), None
    return ts[-1], None  # error == es[-1] reached on a flat tail


def equal_time_error(times, errors, time_s: float) -> tuple[float, str | None]:
    """(PT error at `time_s`, bound): None interpolated, "lower" below PT's 1-spp time (PT's error there is
    at least this), "upper" beyond PT's largest time (PT would get lower with more samples)."""
    ts, es = monotone_curve(times, errors)
    if time_s < ts[0]:
        return es[0], "lower"
    if time_s > ts[-1]:
        return es[-1], "upper"
    for i in range(len(ts) - 1):
        if ts[i] <= time_s <= ts[i + 1]:
            if es[i + 1] <= 0.0 or ts[i] <= 0.0:
                return (es[i] if time_s < ts[i + 1] else es[i + 1]), None
            return _loglog(time_s, ts[i], ts[i + 1], es[i], es[i + 1]), None
    return es[-1], None


def equal_error_speedup(times, errors, model_time: float, model_error: float) -> tuple[float, str | None]:
    """``t_PT(e_model) / t_model`` and its bound (see `equal_error_time`); inf for a zero model time."""
    t_pt, bound = equal_error_time(times, errors, model_error)
    if model_time <= 0.0:
        return math.inf, bound
    return t_pt / model_time, bound


# --- the dataset side -----------------------------------------------------------------------------


@dataclass
class _View:
    scene_id: str
    view_id: str  # "view_00"
    index: int
    camera: Any  # gi_bench.scene.Camera
    width: int
    height: int
    mask: Any  # [H, W] bool: query pixels
    reference: Any  # [H, W, 3] float64: beauty, recomputed at query pixels
    emission: Any  # [H, W, 3]
    query_id: Any  # [K] uint32, in mask order (row-major)
    albedo: Any  # [K, 3] float64
    floor: float
    spp_budget: float


@dataclass
class _Scene:
    scene_id: str
    views: list[_View] = field(default_factory=list)
    queries: int = 0


def _read_json(path: Path, what: str, fix: str) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UsageError(f"{what} {str(path)!r} does not exist; {fix}") from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise UsageError(f"{what} {str(path)!r} is not readable JSON ({exc}); {fix}") from None


def _open_dataset(root: Path, split: str) -> tuple[dict, str, list[str]]:
    from gi_bench.dataset.torch_data import open_split

    info = open_split(root, split, require_ground_truth=True, purpose="compare path tracing against models on")
    identity = {**info.hashes(), "preset": info.manifest.preset,
                "seed": info.manifest.seed, "format_version": info.manifest.format_version}
    return identity, identity["manifest_sha256"], [str(s) for s in info.scene_ids]


def _load_scene(root: Path, sid: str) -> _Scene:
    import numpy as np

    from gi_bench.dataset.align import align_query_ids
    from gi_bench.dataset.exr import read_exr
    from gi_bench.dataset.io import read_ground_truth, read_query_table
    from gi_bench.dataset.layout import GROUND_TRUTH_NAME, QUERIES_NAME, VIEWS_DIR_NAME, DatasetLayout, view_id
    from gi_bench.metrics.noise import relmse_floor
    from gi_bench.scene import Camera

    layout = DatasetLayout(root)
    gt_path = layout.scene_file(sid, GROUND_TRUTH_NAME)
    if not gt_path.is_file():
        raise UsageError(f"scene {sid} has no {GROUND_TRUTH_NAME}; the trade-off needs references "
                         "(regenerate the scene with references)")
    table = read_query_table(layout.scene_file(sid, QUERIES_NAME))
    gt = read_ground_truth(gt_path)
    scene = _Scene(sid, queries=len(table.query_id))
    for k in sorted(int(v) for v in np.unique(table.view_id) if v >= 0):
        vid = view_id(k)
        folder = layout.scene_dir(sid) / VIEWS_DIR_NAME
        meta = _read_json(folder / f"{vid}.json", "view file", "regenerate the scene (gi-bench generate resumes)")
        try:
            c = meta["camera"]
            camera = Camera(name=str(c.get("name", vid)), position=tuple(float(v) for v in c["position"]),
                            target=tuple(float(v) for v in c["target"]),
                            up=tuple(float(v) for v in c.get("up", (0.0, 0.0, 1.0))), fov_deg=float(c["fov_deg"]))
            width, height = int(meta["resolution"]["width"]), int(meta["resolution"]["height"])
        except (KeyError, TypeError, ValueError) as exc:
            raise UsageError(f"{sid}/{vid}.json lacks a camera or resolution ({exc!r}); regenerate the scene") from None
        stats = meta.get("ground_truth") or {}
        spp_mean = stats.get("spp_mean")
        if not isinstance(spp_mean, (int, float)):
            pixels = (meta.get("counts") or {}).get("pixels_query")
            paths = stats.get("paths")
            spp_mean = paths / pixels if isinstance(paths, (int, float)) and pixels else None
        if spp_mean is None:
            raise UsageError(f"{sid}/{vid}.json has no ground-truth statistics (ground_truth.spp_mean); "
                             "pass --max-spp N or regenerate the scene")
        exr = read_exr(folder / f"{vid}.exr")
        missing = [n for n in ("beauty", "emission", "pixel_class") if n not in exr]
        if missing:
            raise UsageError(f"{sid}/{vid}.exr lacks layer(s) {', '.join(missing)}; regenerate the scene")
        if exr["beauty"].shape[:2] != (height, width):
            raise UsageError(f"{sid}/{vid}.exr is {exr['beauty'].shape[1]}x{exr['beauty'].shape[0]} but its JSON "
                             f"says {width}x{height}; regenerate the scene")
        rows = np.flatnonzero(table.view_id == k)
        px, py = table.px[rows], table.py[rows]
        mask = np.zeros((height, width), bool)
        mask[py, px] = True
        cls_mask = np.asarray(exr["pixel_class"]).reshape(height, width) == PIXEL_QUERY
        if not np.array_equal(mask, cls_mask):
            raise UsageError(f"scene {sid} {vid}: the query pixels of the EXR ({int(cls_mask.sum())}) are not the "
                             f"view's rows of queries.parquet ({len(rows)}); regenerate the scene")
        rows = rows[np.lexsort((px, py))]  # row-major: the order of image[mask]
        qid = table.query_id[rows]
        gt_rows = align_query_ids(gt["query_id"], qid,
                                  f"scene {sid} {vid}: some view queries have no ground-truth row; regenerate the "
                                  "scene")
        irr = gt["irradiance"][gt_rows].astype(np.float64)
        sig = gt["stderr"][gt_rows].astype(np.float64)
        albedo = table.values[rows, 6:9].astype(np.float64)
        emission = np.asarray(exr["emission"], np.float64)
        reference = np.asarray(exr["beauty"], np.float64).copy()
        recomputed = albedo * irr / math.pi + emission[mask]
        if not np.allclose(recomputed, reference[mask], rtol=BEAUTY_RTOL, atol=1e-6):
            raise UsageError(f"scene {sid} {vid}: the EXR's beauty does not match albedo·E/π + emission from "
                             "ground_truth.parquet; the dataset is inconsistent, regenerate the scene")
        reference[mask] = recomputed
        floor = relmse_floor(recomputed, albedo * sig / math.pi)
        scene.views.append(_View(sid, vid, k, camera, width, height, mask, reference, emission, qid, albedo,
                                 floor, float(spp_mean)))
    return scene


def _errors(image, view: _View) -> tuple[float, float]:
    import numpy as np

    from gi_bench.metrics import psnr_tonemapped, relmse

    pred = np.maximum(np.asarray(image, np.float64), 0.0)
    return relmse(pred[view.mask], view.reference[view.mask]), psnr_tonemapped(pred, view.reference, view.mask)


# --- submissions ----------------------------------------------------------------------------------


@dataclass
class _Model:
    name: str
    folder: Path
    rows: list[dict]


def _load_submission(folder: Path, data: Path, split: str, identity: dict, scenes: list[_Scene]) -> tuple[dict, Any]:
    """(submission.json, {scene_id: (sorted query ids, irradiance [M, 3])}) after every check."""
    import numpy as np
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from gi_bench.benchmark.submission import (
        IRRADIANCE_COLUMNS,
        SUBMISSION_NAME,
        identity_problem,
        validate_submission,
    )

    if not folder.is_dir():
        raise UsageError(f"submission folder {str(folder)!r} does not exist; make one with gi-bench evaluate")
    sub = _read_json(folder / SUBMISSION_NAME, "submission manifest", "make the folder with gi-bench evaluate")
    ds = sub.get("dataset") if isinstance(sub, dict) else None
    ds = ds if isinstance(ds, dict) else {}
    digest = ds.get("manifest_sha256")
    named = digest is not None or ds.get("inputs_sha256") is not None
    why = identity_problem(ds, identity["manifest_sha256"], identity.get("inputs_sha256"), repr(str(data)))
    if named and why is not None:  # the same rule as gi-bench validate: inputs_sha256 decides, else manifest_sha256
        raise UsageError(f"submission {str(folder)!r} is for another dataset: {why}")
    if not named and (ds.get("preset"), ds.get("seed")) != (identity["preset"], identity["seed"]):
        raise UsageError(f"submission {str(folder)!r} is for dataset preset/seed {ds.get('preset')!r}/"
                         f"{ds.get('seed')!r}, not {identity['preset']!r}/{identity['seed']!r}; evaluate the model "
                         f"on {str(data)!r}")
    if ds.get("split") != split:
        raise UsageError(f"submission {str(folder)!r} is for split {ds.get('split')!r}, not {split!r}; pass "
                         f"--split {ds.get('split')} or evaluate the model on split {split}")
    problems = validate_submission(folder, data)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise UsageError(f"submission {str(folder)!r} is not valid: {problems[0]}{more}; "
                         f"run gi-bench validate {folder} --data {data}")
    table = pq.read_table(folder / sub["predictions"]["file"], columns=["scene_id", "query_id", *IRRADIANCE_COLUMNS])
    per_scene = {}
    for scene in scenes:
        part = table.filter(pc.equal(table.column("scene_id"), scene.scene_id))
        qid = part.column("query_id").to_numpy().astype(np.uint32)
        irr = np.stack([part.column(c).to_numpy().astype(np.float64) for c in IRRADIANCE_COLUMNS], axis=1)
        order = np.argsort(qid, kind="stable")
        per_scene[scene.scene_id] = (qid[order], irr[order])
    return sub, per_scene


def _model_rows(name: str, sub: dict, preds: dict, scenes: list[_Scene]) -> list[dict]:
    from gi_bench.dataset.align import align_query_ids

    timed = sub["timings"]["scenes"]
    rows = []
    for scene in scenes:
        t = timed.get(scene.scene_id)
        if not isinstance(t, dict):
            raise UsageError(f"submission of {name!r} has no timings for scene {scene.scene_id}; "
                             "re-run gi-bench evaluate")
        qid, irr = preds[scene.scene_id]
        for view in scene.views:
            where = f"{scene.scene_id} {view.view_id}"
            pos = align_query_ids(qid, view.query_id,
                                  lambda n, where=where: f"submission of {name!r} lacks predictions for {n} pixels of "
                                                         f"{where}; predict every query of the split (gi-bench "
                                                         "evaluate does)")
            image = view.reference.copy()
            image[view.mask] = view.albedo * irr[pos] / math.pi + view.emission[view.mask]
            rel, psnr = _errors(image, view)
            enc = float(t["encoder_s"])
            per_view = (t.get("views") or {}).get(view.view_id)
            if isinstance(per_view, dict) and "decoder_s" in per_view:
                dec, source = float(per_view["decoder_s"]), "measured"
            else:
                queries = t.get("queries") or scene.queries
                dec, source = float(t["decoder_s"]) * len(view.query_id) / max(int(queries), 1), "prorated"
            rows.append({"method": name, "kind": KIND_MODEL, "spp": "", "scene_id": scene.scene_id,
                         "view_id": view.view_id, "pixels": int(view.mask.sum()), "time_s": enc + dec,
                         "encoder_s": enc, "decoder_s": dec, "time_source": source, "relmse": rel,
                         "psnr_tonemapped": psnr, "noise_floor_relmse": view.floor, "compiled_kernels": ""})
    return rows


def _model_names(subs: list[dict]) -> list[str]:
    names = [str(s["model"]["name"]) for s in subs]
    out = []
    for s, n in zip(subs, names, strict=True):
        out.append(f"{n} {s['model'].get('version', '')}".strip() if names.count(n) > 1 else n)
    seen: dict[str, int] = {}
    final = []
    for n in out:
        seen[n] = seen.get(n, 0) + 1
        final.append(n if seen[n] == 1 else f"{n} #{seen[n]}")
    return final


# --- path tracing ---------------------------------------------------------------------------------


def _spp_seed(seed: int, spp: int, scene_index: int, view_index: int) -> int:
    import numpy as np

    return int(np.random.SeedSequence([int(seed), int(spp), int(scene_index), int(view_index)])
               .generate_state(1, np.uint32)[0])


def render_path_traced_centre(converted, camera, width: int, height: int, spp: int, seed: int = 0):
    """([H, W, 3] float32, wall seconds): ``path`` integrator (max_depth -1, independent sampler) with every
    camera sample through the pixel centre (the reference's rays, `pixel_directions`), averaged per pixel."""
    import time

    import numpy as np

    from gi_bench.render.backend import load_mitsuba
    from gi_bench.render.estimator import aligned_f32
    from gi_bench.render.views import PT_MAX_DEPTH, pixel_directions

    mi, dr, _ = load_mitsuba()
    pixels = int(width) * int(height)
    per_pass = max(1, min(int(spp), MAX_SAMPLES_PER_PASS // max(pixels, 1)))
    integrator = mi.load_dict({"type": "path", "max_depth": PT_MAX_DEPTH})
    dr.sync_thread()
    start = time.perf_counter()
    dirs = pixel_directions(camera, int(width), int(height))
    d_all = [mi.Float(aligned_f32(dirs[:, k])) for k in range(3)]
    origin = mi.Point3f(*(dr.opaque(mi.Float, float(v)) for v in converted.to_local(camera.position)))
    total = np.zeros((pixels, 3), np.float64)
    done, pass_index = 0, 0
    while done < spp:
        n_spp = min(per_pass, int(spp) - done)
        n = pixels * n_spp
        sampler = mi.load_dict({"type": "independent", "sample_count": n_spp})
        sampler.seed(dr.opaque(mi.UInt32, (int(seed) + 0x9E3779B1 * pass_index) & 0xFFFFFFFF), n)
        pixel = dr.arange(mi.UInt32, n) // dr.opaque(mi.UInt32, n_spp)  # opaque: no recompile per spp
        ray = mi.Ray3f(origin, mi.Vector3f(*(dr.gather(mi.Float, d, pixel) for d in d_all)))
        radiance, valid = integrator.sample(converted.mi_scene, sampler, ray)[:2]
        acc = [dr.zeros(mi.Float, pixels) for _ in range(3)]
        for k in range(3):
            dr.scatter_reduce(dr.ReduceOp.Add, acc[k], dr.select(valid, radiance[k], 0.0), pixel)
        dr.eval(*acc)
        total += np.stack([np.asarray(a.numpy(), np.float64) for a in acc], axis=1)
        done += n_spp
        pass_index += 1
    dr.sync_thread()
    seconds = time.perf_counter() - start
    image = (total / float(spp)).astype(np.float32).reshape(int(height), int(width), 3)
    return image, seconds


class _KernelCounter:
    """Kernels Dr.Jit compiled (not found in its cache) during a block; -1 when the history is unavailable."""

    def __init__(self, dr) -> None:
        self.dr = dr
        self.count = -1

    def __enter__(self):
        try:
            self.dr.set_flag(self.dr.JitFlag.KernelHistory, True)
            self.dr.kernel_history()  # clears it
            self.ok = True
        except Exception:  # noqa: BLE001 - diagnostics only
            self.ok = False
        return self

    def __exit__(self, *exc) -> None:
        if not self.ok:
            return
        try:
            history = self.dr.kernel_history()
            self.count = sum(1 for h in history if not (h.get("cache_hit", 1) or h.get("cache_disk", 0)))
            self.dr.set_flag(self.dr.JitFlag.KernelHistory, False)
        except Exception:  # noqa: BLE001
            self.count = -1


def _path_tracing_rows(config: TradeoffConfig, scenes: list[_Scene], spps: list[int]) -> tuple[list[dict], dict]:
    import time

    from gi_bench.machine import cpu_description
    from gi_bench.render.backend import load_mitsuba
    from gi_bench.render.mitsuba_scene import needs_centring, to_mitsuba
    from gi_bench.render.views import render_path_traced
    from gi_bench.usd import read_usd

    _, dr, info = load_mitsuba()
    render = render_path_traced_centre if config.pixel_sampling == "centre" else render_path_traced
    rows, convert_s = [], {}
    for si, scene in enumerate(scenes):
        from gi_bench.dataset.layout import SCENE_USD_NAME, DatasetLayout

        t0 = time.perf_counter()
        source = read_usd(DatasetLayout(config.data).scene_file(scene.scene_id, SCENE_USD_NAME))
        converted = to_mitsuba(source, allow_dark=True, centre=needs_centring(source))
        convert_s[scene.scene_id] = time.perf_counter() - t0
        warmed = set()
        for view in scene.views:
            if (view.width, view.height) not in warmed:  # compile the kernels outside the timed renders
                render(converted, view.camera, view.width, view.height, 1, 0)
                warmed.add((view.width, view.height))
        for spp in spps:
            for view in scene.views:
                seed = _spp_seed(config.seed, spp, si, view.index)
                times = []
                with _KernelCounter(dr) as kernels:
                    for _ in range(config.repeats):
                        image, seconds = render(converted, view.camera, view.width, view.height, spp, seed)
                        times.append(seconds)
                rel, psnr = _errors(image, view)
                rows.append({"method": "path tracing", "kind": KIND_PT, "spp": spp, "scene_id": scene.scene_id,
                             "view_id": view.view_id, "pixels": int(view.mask.sum()),
                             "time_s": statistics.median(times), "encoder_s": "", "decoder_s": "",
                             "time_source": "measured", "relmse": rel, "psnr_tonemapped": psnr,
                             "noise_floor_relmse": view.floor, "compiled_kernels": kernels.count})
    machine = {"cpu": cpu_description(), "renderer_device": info.device, "variant": info.variant,
               "mitsuba_version": info.mitsuba_version, "threads": info.threads}
    return rows, {"convert_s": convert_s, "machine": machine}


# --- aggregation, table, files --------------------------------------------------------------------


def _aggregate(rows: list[dict], key) -> dict:
    from gi_bench.metrics.aggregate import PSNR_CAP_DB

    groups: dict[Any, list[dict]] = {}
    for r in rows:
        groups.setdefault(key(r), []).append(r)
    out = {}
    for k, rs in groups.items():
        def total(c, rs=rs):
            return sum(float(r[c]) for r in rs) if all(r[c] != "" for r in rs) else ""

        sources = sorted({r["time_source"] for r in rs})
        out[k] = {"method": rs[0]["method"], "kind": rs[0]["kind"], "spp": rs[0]["spp"], "views": len(rs),
                  "time_s": total("time_s"), "encoder_s": total("encoder_s"), "decoder_s": total("decoder_s"),
                  "time_source": "+".join(sources),
                  "relmse": statistics.fmean(r["relmse"] for r in rs),
                  "psnr_tonemapped": statistics.fmean(min(r["psnr_tonemapped"], PSNR_CAP_DB) for r in rs),
                  "noise_floor_relmse": statistics.fmean(r["noise_floor_relmse"] for r in rs)}
    return out


def _json_number(x):
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if isinstance(x, float) and math.isnan(x):
        return None
    return x


def _csv_text(rows: list[dict], columns: tuple[str, ...]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({c: (repr(float(r[c])) if isinstance(r[c], float) else r[c]) for c in columns})
    return buf.getvalue()


def _fmt(x, digits=4) -> str:
    if x is None or x == "":
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return f"{x:.{digits}g}" if isinstance(x, float) else str(x)


def format_table(summary: dict) -> str:
    """The printed table: PT per spp, then each model with its equal-error speedup and equal-time PT error."""
    lines = [f"{'method':<28} {'time_s':>10} {'relmse':>10} {'psnr_tm':>8} {'speedup@err':>14} {'PT err@time':>14}"]
    for p in summary["path_tracing"]:
        lines.append(f"{'path tracing ' + str(p['spp']) + ' spp':<28} {_fmt(p['time_s']):>10} "
                     f"{_fmt(p['relmse']):>10} {_fmt(p['psnr_tonemapped']):>8} {'':>14} {'':>14}")
    mark = {None: "", "lower": ">=", "upper": "<="}
    for name, m in summary["models"].items():
        sp = mark.get(m["equal_error_bound"], "?") + _fmt(m["equal_error_speedup"], 3) + "x"
        et = mark.get(m["equal_time_bound"], "?") + _fmt(m["equal_time_pt_error"])
        lines.append(f"{name[:28]:<28} {_fmt(m['time_s']):>10} {_fmt(m['relmse']):>10} "
                     f"{_fmt(m['psnr_tonemapped']):>8} {sp:>14} {et:>14}")
    lines.append(f"noise floor of the reference (relmse): {_fmt(summary['noise_floor_relmse'])}")
    return "\n".join(lines)


def _plot(summary: dict, png: Path, svg: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pt = summary["path_tracing"]
    models = summary["models"]
    t_pt = [p["time_s"] for p in pt]
    e_pt = [p["relmse"] for p in pt]
    positive = [e for e in e_pt + [m["relmse"] for m in models.values()] + [summary["noise_floor_relmse"]] if e > 0]
    y_low = min(positive) / 3 if positive else 1e-6
    tpos = [t for t in t_pt + [m["time_s"] for m in models.values()] if t > 0]
    x_low = min(tpos) / 3 if tpos else 1e-6
    with plt.rc_context({"font.family": "serif", "font.size": 9, "axes.linewidth": 0.8,
                         "xtick.direction": "in", "ytick.direction": "in"}):
        fig, ax = plt.subplots(figsize=(4.6, 3.4), dpi=150)
        ax.plot([max(t, x_low) for t in t_pt], [max(e, y_low) for e in e_pt], "-o", color="black", ms=3.5, lw=1.2,
                label="path tracing (Mitsuba)")
        for p in pt:
            ax.annotate(f"{p['spp']}", (max(p["time_s"], x_low), max(p["relmse"], y_low)), textcoords="offset points",
                        xytext=(3, 3), fontsize=6.5, color="0.3")
        if summary["noise_floor_relmse"] > 0:
            ax.axhline(summary["noise_floor_relmse"], ls="--", lw=0.9, color="0.45", label="reference noise floor")
        markers = "sD^PXv*h"
        for i, (name, m) in enumerate(models.items()):
            e = m["relmse"]
            ax.plot([max(m["time_s"], x_low)], [max(e, y_low)], ls="none", marker="v" if e <= 0 else markers[i % 8],
                    ms=6, label=name + (" (error 0)" if e <= 0 else ""), clip_on=False)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylim(bottom=y_low)
        n_views = summary["views"]
        ax.set_xlabel(f"time per split ({summary['split']}, {n_views} view{'s' if n_views != 1 else ''}) [s]")
        ax.set_ylabel("relMSE of shaded radiance")
        ax.grid(True, which="major", lw=0.3, color="0.85")
        ax.legend(fontsize=6.5, frameon=False, loc="best")
        fig.tight_layout()
        fig.savefig(png)
        fig.savefig(svg)
        plt.close(fig)


def _prepare_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file; pass a folder path")
    if out.is_dir() and any(out.iterdir()):
        if not overwrite:
            raise UsageError(f"--out {str(out)!r} is not empty; pass --overwrite to replace it or choose a new folder")
        foreign = sorted(p.name for p in out.iterdir() if p.name not in OUTPUT_FILES)
        if foreign:
            raise UsageError(f"--out {str(out)!r} holds files this command did not write ({', '.join(foreign[:3])}); "
                             "refusing to replace it, choose a new folder")


def _commit(files: dict[str, bytes | str], out: Path, write_plot) -> None:
    from gi_bench.files import TRASH_PREFIX, discard, fsync_dir, make_temp_dir, new_token

    out = out.absolute()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(out.parent, "tradeoff")
    try:
        for name, content in files.items():
            (tmp / name).write_text(content, encoding="utf-8")
        write_plot(tmp / PNG_NAME, tmp / SVG_NAME)
        fsync_dir(tmp)
        if out.exists():
            aside = out.with_name(f"{TRASH_PREFIX}{out.name}-{new_token()}")
            os.rename(out, aside)
            os.rename(tmp, out)
            discard(aside)
        else:
            os.rename(tmp, out)
        fsync_dir(out.parent)
    except OSError as exc:
        discard(tmp)
        raise UsageError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}; check free space and "
                         "permissions, then rerun") from None
    except BaseException:
        discard(tmp)
        raise


def run_tradeoff(config: TradeoffConfig) -> TradeoffReport:
    """Run the study of the module docstring and write OUT; returns the summary and the printed table."""
    problems = config.validate()
    if problems:
        raise UsageError("; ".join(problems) if len(problems) == 1 else " / ".join(problems))
    _prepare_out(config.out, config.overwrite)
    identity, _, scene_ids = _open_dataset(config.data, config.split)
    scenes = [s for s in (_load_scene(config.data, sid) for sid in scene_ids) if s.views]
    if not scenes:
        raise UsageError(f"no scene of split {config.split!r} in {str(config.data)!r} has views; generate the "
                         "dataset with views (gi-bench generate --views K)")
    views = [v for s in scenes for v in s.views]
    max_spp = config.max_spp if config.max_spp is not None else max(budget_spp(v.spp_budget) for v in views)

    # models first: a bad submission fails before minutes of rendering
    subs, preds = [], []
    for folder in config.submissions:
        sub, pred = _load_submission(folder, config.data, config.split, identity, scenes)
        subs.append(sub)
        preds.append(pred)
    names = _model_names(subs)
    model_rows = [r for n, s, p in zip(names, subs, preds, strict=True) for r in _model_rows(n, s, p, scenes)]

    spps = spp_settings(int(max_spp))
    pt_rows, extra = _path_tracing_rows(config, scenes, spps)
    pt_agg = _aggregate(pt_rows, key=lambda r: r["spp"])
    model_agg = _aggregate(model_rows, key=lambda r: r["method"])
    floor = statistics.fmean(v.floor for v in views)

    t_curve = [pt_agg[s]["time_s"] for s in spps]
    e_curve = [pt_agg[s]["relmse"] for s in spps]
    models = {}
    for name in names:
        m = model_agg[name]
        speedup, sbound = equal_error_speedup(t_curve, e_curve, m["time_s"], m["relmse"])
        pt_err, tbound = equal_time_error(t_curve, e_curve, m["time_s"])
        models[name] = {"time_s": m["time_s"], "encoder_s": m["encoder_s"], "decoder_s": m["decoder_s"],
                        "time_source": m["time_source"], "relmse": m["relmse"],
                        "psnr_tonemapped": m["psnr_tonemapped"], "equal_error_speedup": speedup,
                        "equal_error_bound": sbound, "equal_time_pt_error": pt_err, "equal_time_bound": tbound}
    summary = {
        "kind": "gi-bench-tradeoff", "metric": METRIC, "split": config.split,
        "dataset": {k: identity[k] for k in ("manifest_sha256", "inputs_sha256", "preset", "seed") if k in identity},
        "machine": extra["machine"], "views": len(views), "scenes": [s.scene_id for s in scenes],
        "settings": {"max_spp": int(max_spp), "spp": spps, "repeats": int(config.repeats), "seed": int(config.seed),
                     "pixel_sampling": config.pixel_sampling, "relmse_eps": RELMSE_EPS},
        "path_tracing": [{"spp": s, "time_s": pt_agg[s]["time_s"], "relmse": pt_agg[s]["relmse"],
                          "psnr_tonemapped": pt_agg[s]["psnr_tonemapped"]} for s in spps],
        "noise_floor_relmse": floor, "models": models, "convert_s": extra["convert_s"],
        "notes": ("time_s of path tracing: wall time of the renders, summed over the split's views, after one "
                  "warm-up render per scene and resolution (kernel compilation not counted; compiled_kernels in "
                  "tradeoff_views.csv); scene loading and BVH build not counted (convert_s). Model time: encoder_s "
                  "+ the view's decoder_s (measured or prorated by query count). Errors on query pixels only. "
                  "Equal-error/equal-time: PT curve made monotone (running minimum of error over time), "
                  "interpolated linearly in log-log; bound 'lower'/'upper' marks values outside PT's range."),
    }
    table = format_table(summary)
    rows_all = pt_rows + model_rows
    agg_rows = [pt_agg[s] for s in spps] + [model_agg[n] for n in names]
    json_text = json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n"
    files = {VIEWS_CSV: _csv_text(rows_all, VIEW_COLUMNS), TABLE_CSV: _csv_text(agg_rows, TABLE_COLUMNS),
             JSON_NAME: json_text}
    _commit(files, config.out, lambda png, svg: _plot(summary, png, svg))
    return TradeoffReport(out=config.out, summary=summary, table=table)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    return _json_number(obj)


__all__ = [
    "TradeoffConfig",
    "TradeoffReport",
    "budget_spp",
    "equal_error_speedup",
    "equal_error_time",
    "equal_time_error",
    "format_table",
    "monotone_curve",
    "render_path_traced_centre",
    "run_tradeoff",
    "spp_settings",
]
