"""The views of one scene as dataset content: rendered, turned into query rows, written, recorded.

Shared by `gi-bench generate` (`gi_bench.pipeline.generate`) and `gi-bench render`
(`gi_bench.pipeline.render_usd`), so both write views the same way:

- `render_scene_views` renders each camera with `gi_bench.render.views.render_view` (raster
  query points with their ground truth by the probe-ray estimator, shaded EXR + AOVs, PNG
  preview, an ``mi.render`` image) on one converted Mitsuba scene.
- `view_rows` turns the kept raster pixels of all views into rows for queries.parquet and
  ground_truth.parquet: they follow the sampled surface queries, with query ids continuing
  from `first_query_id` (view 0's pixels in row-major order, then view 1's, ...), the view's
  integer index in ``view_id`` and the pixel in ``px`` (column from the left) and ``py`` (row
  from the top). Rejected pixels are absent; each view's JSON counts them per class.
- `write_scene_views` writes ``views/<view_id>.json|.exr|.png|_pt.exr|_pt.png`` and returns
  their `FileRecord`s; `view_meta` is what meta.json lists per view (content only) and
  `view_timings` what run.json records (wall times of raster, ground truth and the
  path-traced image, with its spp: what later comparisons at equal time need).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gi_bench.dataset.exr import channel_names, write_exr, write_png_preview
from gi_bench.dataset.layout import view_file_names, view_id
from gi_bench.dataset.manifest import FileRecord
from gi_bench.files import atomic_write_text, sha256_file
from gi_bench.render.backend import content_renderer
from gi_bench.render.emitters import DEFAULT_EMITTER_SAMPLING
from gi_bench.render.views import PIXEL_CLASSES, PT_MAX_DEPTH, ViewResult, render_view

VIEW_FORMAT_VERSION = 1


@dataclass(frozen=True)
class ViewSettings:
    """How the views of a scene are rendered."""

    views: int
    width: int
    height: int
    pt_spp: int
    target_rel_error: float
    min_spp: int
    max_spp: int
    emitter_sampling: str = DEFAULT_EMITTER_SAMPLING  # the raster queries' emitter selection (render.emitters)
    lambertian_only: bool = False  # glossy pixels are no query candidates (render.views.render_view)

    def validate(self) -> list[str]:
        problems = []
        if self.views < 0:
            problems.append(f"views must be >= 0, got {self.views}")
        if self.width < 1 or self.height < 1:
            problems.append(f"view resolution must be at least 1x1, got {self.width}x{self.height}")
        if self.pt_spp < 0:
            problems.append(f"path-traced spp must be >= 0, got {self.pt_spp}")
        return problems


@dataclass
class ViewRows:
    """Rows the views add to queries.parquet / ground_truth.parquet (P rows in all)."""

    query_id: np.ndarray  # [P] uint32
    values: np.ndarray  # [P, 9] float32
    view_id: np.ndarray  # [P] int16
    px: np.ndarray  # [P] int32
    py: np.ndarray  # [P] int32
    irradiance: np.ndarray  # [P, 3] float32
    stderr: np.ndarray  # [P, 3] float32
    spp: np.ndarray  # [P] uint32


def render_scene_views(converted, cameras, settings: ViewSettings, seeds: list[int], scene=None,
                       clips: list | None = None) -> list:
    """One `ViewResult` per camera, view ids ``view_00``, ``view_01``, ... (estimator seed per view).
    `scene`: the `Scene` that `converted` was made from, for room-aware emitter selection. `clips`: per camera,
    None or its (near, far) clipping range (`gi_bench.render.views.render_view`)."""
    if len(seeds) != len(cameras):
        raise ValueError(f"need one seed per camera, got {len(seeds)} for {len(cameras)}")
    clips = [None] * len(cameras) if clips is None else list(clips)
    return [render_view(converted, cam, settings.width, settings.height, view_id=view_id(k),
                        target_rel_error=settings.target_rel_error, min_spp=settings.min_spp,
                        max_spp=settings.max_spp, seed=int(s), pt_spp=settings.pt_spp,
                        emitter_sampling=settings.emitter_sampling, scene=scene,
                        lambertian_only=settings.lambertian_only, clip=clip)
            for k, (cam, s, clip) in enumerate(zip(cameras, seeds, clips, strict=True))]


def view_rows(results: list, first_query_id: int) -> ViewRows:
    """The query/ground-truth rows of `results` (module docstring); ids start at `first_query_id`."""
    total = sum(len(r.queries) for r in results)
    if first_query_id + total > 2**32:
        raise ValueError(f"query ids would pass the uint32 range ({first_query_id} + {total} view rows)")
    if not results:
        return ViewRows(np.zeros(0, np.uint32), np.zeros((0, 9), np.float32), np.zeros(0, np.int16),
                        np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros((0, 3), np.float32),
                        np.zeros((0, 3), np.float32), np.zeros(0, np.uint32))
    return ViewRows(
        query_id=np.arange(first_query_id, first_query_id + total, dtype=np.uint32),
        values=np.concatenate([r.queries for r in results]).astype(np.float32),
        view_id=np.concatenate([np.full(len(r.queries), k, np.int16) for k, r in enumerate(results)]),
        px=np.concatenate([r.px.astype(np.int32) for r in results]),
        py=np.concatenate([r.py.astype(np.int32) for r in results]),
        irradiance=np.concatenate([r.irradiance for r in results]).astype(np.float32),
        stderr=np.concatenate([r.stderr for r in results]).astype(np.float32),
        spp=np.concatenate([r.spp for r in results]).astype(np.uint32),
    )


def write_scene_views(folder: str | Path, results: list) -> dict[str, FileRecord]:
    """Write every view's files under ``folder/views/``; {scene-relative name: FileRecord}."""
    folder = Path(folder)
    files: dict[str, FileRecord] = {}
    for k, r in enumerate(results):
        for path in write_view(folder, r, view_index=k).values():
            name = path.relative_to(folder).as_posix()
            files[name] = FileRecord(sha256=sha256_file(path), bytes=path.stat().st_size)
    return dict(sorted(files.items()))


def view_meta(results: list, rows: ViewRows) -> list[dict]:
    """Per view, for meta.json: ids, resolution, camera room, pixels kept and rejected, query-id
    range, whether it has a path-traced image, its file names. No timings."""
    out = []
    for k, r in enumerate(results):
        ids = rows.query_id[rows.view_id == k]
        names = view_file_names(r.view_id)
        out.append({
            "view_id": r.view_id, "view_index": k, "width": int(r.width), "height": int(r.height),
            "room": int(r.camera.room), "queries": int(len(r.queries)),
            "query_id_first": int(ids[0]) if len(ids) else None, "query_id_last": int(ids[-1]) if len(ids) else None,
            "pixels": int(r.counts["pixels"]), "pixels_by_class": {c: int(r.counts[f"pixels_{c}"]) for c in
                                                                   PIXEL_CLASSES},
            "path_traced": r.pt_image is not None, "pt_spp": int(r.pt_spp),
            "files": sorted(names[kind] for kind in (("json", "exr", "png", "pt_exr", "pt_png")
                                                     if r.pt_image is not None else ("json", "exr", "png"))),
        })
    return out


def view_timings(results: list) -> list[dict]:
    """Per view, for run.json: wall seconds of raster, ground truth and the path-traced image."""
    out = []
    for r in results:
        sec = r.stats.get("seconds", {})
        out.append({"view_id": r.view_id, "pixels": int(r.counts["pixels"]), "queries": int(len(r.queries)),
                    "raster_s": round(float(sec.get("raster", 0.0)), 4),
                    "ground_truth_s": round(float(sec.get("ground_truth", 0.0)), 4),
                    "ground_truth_paths": int(r.stats.get("paths", 0)),
                    "path_traced_s": round(float(r.pt_seconds), 4), "pt_spp": int(r.pt_spp),
                    "pt_pixels": int(r.width * r.height) if r.pt_image is not None else 0})
    return out


def summarize_views(meta_views: list[dict] | None) -> dict:
    """{"views", "view_queries", "pt_spp"} of a scene's meta views (None values when none)."""
    if not meta_views:
        return {"views": 0 if meta_views is not None else None, "view_queries": 0 if meta_views is not None else None,
                "pt_spp": None}
    spps = {v.get("pt_spp") for v in meta_views}
    return {"views": len(meta_views), "view_queries": int(sum(v["queries"] for v in meta_views)),
            "pt_spp": spps.pop() if len(spps) == 1 else None}


EXR_LAYERS: tuple[str, ...] = ("beauty", "albedo", "normal", "position", "depth", "emission", "irradiance",
                               "stderr", "spp", "pixel_class")


def write_view(folder: str | Path, result: ViewResult, view_index: int | None = None) -> dict[str, Path]:
    """Write a view's files under ``folder/views/`` (names: `view_file_names`); returns the paths.

    view_index: the integer the view's raster rows carry in the ``view_id`` column of
    queries.parquet (recorded beside the file-name id). The JSON holds content only (camera,
    resolution, counts, estimator settings and noise statistics, path-traced spp and seed,
    the renderer's variant, versions and device kind) and no wall times, thread counts, host
    paths or CPU/GPU names, so reruns on any executor and machine write the same bytes;
    `ViewResult.stats["seconds"]` and `ViewResult.pt_seconds` are for the caller's run log. The
    JSON is written last, so a view whose JSON exists has all its files.
    """
    folder = Path(folder)
    names = view_file_names(result.view_id)
    (folder / "views").mkdir(parents=True, exist_ok=True)
    paths = {k: folder / v for k, v in names.items()}
    layers = {k: result.layers[k] for k in EXR_LAYERS if k in result.layers}
    write_exr(paths["exr"], layers)
    exposure = write_png_preview(paths["png"], result.layers["beauty"])
    files = {"exr": names["exr"], "png": names["png"]}
    if result.pt_image is not None:
        write_exr(paths["pt_exr"], {"beauty": result.pt_image})
        write_png_preview(paths["pt_png"], result.pt_image, exposure=exposure)
        files.update(pt_exr=names["pt_exr"], pt_png=names["pt_png"])
    else:
        del paths["pt_exr"], paths["pt_png"]
    record = {
        "format_version": VIEW_FORMAT_VERSION,
        "view_id": result.view_id,
        "view_index": None if view_index is None else int(view_index),
        "camera": {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(result.camera).items()},
        "resolution": {"width": result.width, "height": result.height},
        "pixel_convention": ("pinhole, vertical fov; px = column from the left, py = row from the top; one ray "
                             "through the pixel centre ((px + 0.5) / width, (py + 0.5) / height)"),
        "pixel_classes": list(PIXEL_CLASSES),
        "counts": result.counts,
        "ground_truth": {k: v for k, v in result.stats.items() if k not in ("seconds", "backend")},
        "path_traced": None if result.pt_image is None else {
            "integrator": "path", "max_depth": PT_MAX_DEPTH, "sampler": "independent", "pixel_filter": "box",
            "spp": result.pt_spp, "seed": result.pt_seed},
        "renderer": content_renderer(result.stats.get("backend", {})),
        "files": files,
        "exr_layers": {k: list(channel_names(k, 1 if v.ndim == 2 else v.shape[2])) for k, v in layers.items()},
        "png_exposure": exposure,
    }
    atomic_write_text(paths["json"], json.dumps(record, indent=2, sort_keys=False) + "\n")
    return paths


__all__ = ["ViewRows", "ViewSettings", "render_scene_views", "summarize_views", "view_meta", "view_rows",
           "view_timings", "write_scene_views", "write_view"]
