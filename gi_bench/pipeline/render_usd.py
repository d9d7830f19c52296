"""`render_usd`: any USD scene -> one gi-bench scene folder with Mitsuba ground truth.

What it produces (``gi-bench render SCENE.usd --out DIR``) is one scene folder of the
dataset layout (docs/data-format.md, `gi_bench.dataset.layout`), written straight into DIR:

``scene.usdc``
    The scene as gi-bench read it (`gi_bench.usd.read_usd`: canonical frame, Z up, metres,
    triangles), written with `write_usd`. Its provenance (root layer customLayerData) names
    the source file, the sha256 of its root layer, the gi-bench version and every setting.
``scene_points.parquet``, ``queries.parquet``, ``ground_truth.parquet``
    The data-contract files. Query points the probe check rejects (and, with
    ``--lambertian-only``, points on glossy surfaces) are dropped from both ``queries.parquet``
    and ``ground_truth.parquet``; their ids stay unused and they are counted per reason.
``views/<view_id>.json``, ``.exr``, ``.png``, ``_pt.exr``, ``_pt.png``
    ``--views K`` (default 1) cameras at ``--resolution WxH`` (default 256x256): each pixel's
    primary hit on a surface (Lambertian or not, as the surface queries) is a query point
    appended to queries.parquet after the sampled ones (``view_id`` = the view's index,
    ``px``/``py`` its pixel, query ids continuing) with its reference in ground_truth.parquet,
    at the same estimator settings; the shaded raster with AOVs (EXR), a PNG preview and a
    conventional ``mi.render`` image at ``--pt-spp`` (default 64; 0 skips it). Cameras: the
    stage's own perspective ``UsdGeom.Camera`` prims first, in stage order (pinhole: their
    transform and vertical field of view, clipped to their ``clippingRange``; an aperture
    aspect ratio unlike ``--resolution``'s is warned, the vertical field of view kept;
    ``--no-stage-cameras`` ignores them); the rest `place_cameras` in the rooms of a gi-bench
    scene; a scene without rooms (any third-party USD) gets cameras around its bounds looking
    at the centre, or inside it when the outside shows no surface fronts
    (`place_cameras_without_rooms`). Rejected pixels are absent and counted in the view JSON.
``meta.json``
    Content statistics (`RenderedSceneMeta`): triangles, meshes, lights by kind, glossiness,
    bounds, how the point sets were drawn, reference statistics with the dropped queries per
    reason, reader and conversion warnings, sha256 and size of every other file. No timings.
``run.json``
    Timings of this run (stages, renderer throughput, dates, host): not content.

Random streams: purpose ``k`` draws from ``np.random.default_rng(SeedSequence([seed, k]))``
with k = 0 scene points, 1 query points, 2 the renderer's seed, 3 the cameras, 4 the views'
estimator seeds; so the queries do not change when ``--scene-points`` or ``--views`` do,
and a run is a pure function of (file, settings).

Query points
------------
Sampled (``--num-queries``, default 65536): area-uniform over the exposed faces of every
mesh (`gi_bench.points.sample_query_points`; UsdLux lights are not meshes and carry no
queries). Irradiance does not depend on the surface's BSDF: points on Lambertian surfaces are
estimated by the probe-ray estimator (``E = π (Lo − Le) / ρ``), points on any other surface
(third-party USD often leaves UsdPreviewSurface's default roughness 0.5) by the BSDF-independent
gather estimator (`gi_bench.render.estimator`); meta.json counts the kept queries per estimator
(``references.estimators``). ``--lambertian-only`` samples on Lambertian meshes only and drops
any other query (reason ``glossy``), as gi-bench did before the gather estimator was used here.

From a file (``--queries FILE.parquet``): columns ``x y z nx ny nz`` (any float or integer
type, gi-bench's canonical frame), optionally ``albedo_r albedo_g albedo_b`` (all three,
in [0, 1]) and ``query_id`` (integers in the uint32 range, unique; else 0..M−1). Normals
within 1 % of unit length are normalized; shorter or longer ones are refused. Every problem
of the file is reported in one `UsageError` before anything is rendered.

Albedo taken from the scene, and glossy surfaces: every query (sampled or not) is looked up
on the surface it lies on with the probe estimator's own geometry: a ray from 1 mm above
the point (`PROBE_OFFSET`) along −normal, at most 2 mm long, is cast into the Mitsuba
scene; the hit triangle is mapped back to its source mesh and face
(`MitsubaScene.source_faces`), whose albedo is `Mesh.albedo_per_face` (the same value the
sampled points carry: the surface's diffuse colour, glossy or not). Queries that hit nothing
are left to the probe check, which drops them (``missed``, ``occluded``, ...). A file's
own albedo columns, when present, are kept as given.

Atomicity: everything is read, sampled and rendered in memory first; the files are then
written into a scratch folder ``.tmp-<name>-<token>`` beside DIR and renamed into place, so
DIR is either absent (or as before) or complete, whatever fails. A non-empty DIR is refused
unless ``overwrite``; even then only a folder that holds nothing but files this command
writes is replaced (it is renamed aside, the new folder renamed in, the old one deleted).
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import socket
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gi_bench import __version__
from gi_bench.dataset.layout import (
    GROUND_TRUTH_NAME,
    META_NAME,
    QUERIES_NAME,
    RUN_LOG_NAME,
    SCENE_POINTS_NAME,
    SCENE_USD_NAME,
    TRASH_PREFIX,
    VIEWS_DIR_NAME,
    is_view_id,
)
from gi_bench.dataset.manifest import FileRecord, PointStats, canonical_json, plain
from gi_bench.dataset.schema import FORMAT_VERSION
from gi_bench.errors import UsageError
from gi_bench.files import (
    atomic_write_text,
    check_writable_location,
    discard,
    fsync_dir,
    fsync_file,
    make_temp_dir,
    new_token,
    sha256_file,
)
from gi_bench.pipeline.scene_files import read_scene_file
from gi_bench.pipeline.views import ViewSettings, render_scene_views, view_meta, view_rows, view_timings
from gi_bench.points import sample_query_points, sample_scene_points
from gi_bench.render.backend import RENDER_DEVICES, content_renderer, load_mitsuba, set_render_device
from gi_bench.render.estimator import PROBE_OFFSET
from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth
from gi_bench.render.mitsuba_scene import ConversionWarning, needs_centring, to_mitsuba
from gi_bench.render.views import place_cameras
from gi_bench.scene import LIGHT_KINDS
from gi_bench.timestamps import utc_now
from gi_bench.usd import DEFAULT_SUBDIVISION_LEVEL, MAX_SUBDIVISION_LEVEL, UsdReadWarning
from gi_bench.values import is_integer, is_real

DEFAULT_NUM_QUERIES = 65536
DEFAULT_SCENE_POINTS = 20000
MAX_QUERIES = 2**32  # query ids are uint32

# purposes of the random streams: SeedSequence([seed, purpose])
PURPOSE_SCENE_POINTS = 0
PURPOSE_QUERIES = 1
PURPOSE_REFERENCES = 2
PURPOSE_CAMERAS = 3
PURPOSE_VIEW_SEEDS = 4

DEFAULT_VIEWS = 1
DEFAULT_RESOLUTION = (256, 256)
DEFAULT_PT_SPP = 64
MAX_VIEWS = 64

NORMAL_ZERO = 1e-6  # a normal shorter than this has no direction
NORMAL_TOLERANCE = 1e-2  # |length - 1| up to this is normalized silently

META_KIND = "gi-bench-rendered-scene"
RUN_KIND = "gi-bench-render-run"
# Every file this command writes into DIR; --overwrite replaces only folders holding nothing else.
RENDER_FILES: tuple[str, ...] = (SCENE_USD_NAME, SCENE_POINTS_NAME, QUERIES_NAME, GROUND_TRUTH_NAME,
                                 META_NAME, RUN_LOG_NAME)
RENDER_DIRS: tuple[str, ...] = (VIEWS_DIR_NAME,)  # holding only view files (`is_view_file_name`)
POSITION_COLUMNS: tuple[str, ...] = ("x", "y", "z", "nx", "ny", "nz")
ALBEDO_COLUMNS: tuple[str, ...] = ("albedo_r", "albedo_g", "albedo_b")

DROP_GLOSSY = "glossy"


@dataclass(frozen=True)
class RenderConfig:
    """Everything `render_usd` needs."""

    scene: Path
    out: Path
    num_queries: int | None = None  # None: DEFAULT_NUM_QUERIES, unless queries_file is given
    queries_file: Path | None = None
    scene_points: int = DEFAULT_SCENE_POINTS
    target_rel_error: float = 0.02
    min_spp: int = 32
    max_spp: int = 4096
    seed: int = 0
    allow_dark: bool = False
    overwrite: bool = False
    views: int = DEFAULT_VIEWS
    width: int = DEFAULT_RESOLUTION[0]
    height: int = DEFAULT_RESOLUTION[1]
    pt_spp: int = DEFAULT_PT_SPP
    render_device: str = "auto"  # Mitsuba variant: auto (CUDA if usable) | cpu (LLVM) | cuda
    lambertian_only: bool = False  # queries and view pixels on Lambertian surfaces only (module docstring)
    subdivision_level: int = DEFAULT_SUBDIVISION_LEVEL  # refinements of USD subdivision surfaces (0: the cages)
    stage_cameras: bool = True  # the stage's own cameras make the first views (module docstring)

    def __post_init__(self) -> None:
        object.__setattr__(self, "scene", Path(self.scene))
        object.__setattr__(self, "out", Path(self.out))
        if self.queries_file is not None:
            object.__setattr__(self, "queries_file", Path(self.queries_file))

    @property
    def resolved_num_queries(self) -> int | None:
        """Queries to sample; None when they come from `queries_file`."""
        if self.queries_file is not None:
            return None
        return DEFAULT_NUM_QUERIES if self.num_queries is None else int(self.num_queries)

    def validate(self) -> list[str]:
        """Every problem of the arguments, each as "problem; fix". Touches no file."""
        problems: list[str] = []
        if self.num_queries is not None and self.queries_file is not None:
            problems.append("--num-queries and --queries exclude each other; pass one of them")
        if self.num_queries is not None and (not is_integer(self.num_queries)
                                             or not 1 <= self.num_queries <= MAX_QUERIES):
            problems.append(f"--num-queries must be an integer in [1, {MAX_QUERIES}], got {self.num_queries!r}; "
                            "pass a positive count")
        if not is_integer(self.scene_points) or self.scene_points < 1:
            problems.append(f"--scene-points must be an integer >= 1, got {self.scene_points!r}; "
                            "pass a positive count")
        if not is_real(self.target_rel_error) or not 0 < self.target_rel_error < 1:
            problems.append(f"--target-rel-error must be in (0, 1), got {self.target_rel_error!r}; "
                            "pass e.g. 0.02 for 2 %")
        if not is_integer(self.min_spp) or self.min_spp < 2:
            problems.append(f"--min-spp must be an integer >= 2 (a standard error needs two samples), "
                            f"got {self.min_spp!r}; pass 2 or more")
        if not is_integer(self.max_spp) or self.max_spp < 2:
            problems.append(f"--max-spp must be an integer >= 2, got {self.max_spp!r}; pass 2 or more")
        elif is_integer(self.min_spp) and self.max_spp < self.min_spp:
            problems.append(f"--max-spp ({self.max_spp}) is below --min-spp ({self.min_spp}); "
                            "raise --max-spp or lower --min-spp")
        if not is_integer(self.seed) or not 0 <= self.seed < 2**63:
            problems.append(f"--seed must be an integer in [0, 2^63), got {self.seed!r}; pass a non-negative seed")
        if not str(self.out) or str(self.out) == ".":
            problems.append("--out must name the folder to create; pass a new folder path")
        if self.render_device not in RENDER_DEVICES:
            problems.append(f"--render-device must be one of {', '.join(RENDER_DEVICES)}, got {self.render_device!r}; "
                            "pass one of them")
        if not is_integer(self.views) or not 0 <= self.views <= MAX_VIEWS:
            problems.append(f"--views must be an integer in [0, {MAX_VIEWS}], got {self.views!r}; pass e.g. 1")
        if not (is_integer(self.width) and is_integer(self.height) and 1 <= self.width <= 8192
                and 1 <= self.height <= 8192):
            problems.append(f"--resolution must be WxH with 1 <= W, H <= 8192, got {self.width!r}x{self.height!r}; "
                            "pass e.g. 256x256")
        if not is_integer(self.subdivision_level) or not 0 <= self.subdivision_level <= MAX_SUBDIVISION_LEVEL:
            problems.append(f"--subdivision-level must be an integer in [0, {MAX_SUBDIVISION_LEVEL}], got "
                            f"{self.subdivision_level!r}; pass e.g. {DEFAULT_SUBDIVISION_LEVEL} (0 reads the cages)")
        if not is_integer(self.pt_spp) or self.pt_spp < 0:
            problems.append(f"--pt-spp must be an integer >= 0, got {self.pt_spp!r}; pass e.g. 64 (0 skips the image)")
        return problems

    def settings(self) -> dict:
        """The settings that determine the content (for provenance and meta.json)."""
        return {
            "num_queries": self.resolved_num_queries,
            "queries_file": None if self.queries_file is None else str(self.queries_file.absolute()),
            "scene_points": int(self.scene_points),
            "target_rel_error": float(self.target_rel_error),
            "min_spp": int(self.min_spp),
            "max_spp": int(self.max_spp),
            "seed": int(self.seed),
            "allow_dark": bool(self.allow_dark),
            "views": int(self.views),
            "resolution": [int(self.width), int(self.height)],
            "pt_spp": int(self.pt_spp),
            "lambertian_only": bool(self.lambertian_only),
            "subdivision_level": int(self.subdivision_level),
            "stage_cameras": bool(self.stage_cameras),
        }


def purpose_rng(seed: int, purpose: int) -> np.random.Generator:
    """The generator of one purpose (PURPOSE_*) of a run with `seed`."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(purpose)]))


def reference_seed(seed: int) -> int:
    """The renderer's seed of a run with `seed` (a uint32 drawn from its own stream)."""
    return int(np.random.SeedSequence([int(seed), PURPOSE_REFERENCES]).generate_state(1, np.uint32)[0])


# --- the queries file ------------------------------------------------------------------------


@dataclass
class QueryFile:
    """A validated queries file. values: [M, 9] float32 (albedo NaN when `has_albedo` is False)."""

    path: Path
    sha256: str
    query_id: np.ndarray  # [M] uint32
    values: np.ndarray  # [M, 9] float32
    has_albedo: bool
    normalized: int  # normals that were slightly off unit length and normalized


def read_query_file(path: str | os.PathLike) -> QueryFile:
    """Read and validate a user's queries file; `UsageError` listing every problem found."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    label = f"queries file {str(path)!r}"
    if not path.exists():
        raise UsageError(f"{label} does not exist; check the path")
    if not path.is_file():
        raise UsageError(f"{label} is not a file; pass a .parquet file")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        reason = " ".join(str(exc).split())
        reason = reason if len(reason) <= 160 else reason[:157].rstrip() + "..."
        raise UsageError(f"{label} is not a readable Parquet file ({reason}); "
                         "write it with pyarrow or pandas .to_parquet") from None

    names = table.schema.names
    problems: list[str] = []
    missing = [c for c in POSITION_COLUMNS if c not in names]
    if missing:
        problems.append(f"missing column(s) {', '.join(missing)} (has {', '.join(names) or 'none'})")
    albedo_present = [c for c in ALBEDO_COLUMNS if c in names]
    if albedo_present and len(albedo_present) != 3:
        problems.append(f"has {', '.join(albedo_present)} but not all of {', '.join(ALBEDO_COLUMNS)} "
                        "(give all three albedo columns or none)")
    has_albedo = len(albedo_present) == 3
    float_cols = [c for c in POSITION_COLUMNS if c in names] + (list(ALBEDO_COLUMNS) if has_albedo else [])

    def numeric(t) -> bool:
        return pa.types.is_floating(t) or pa.types.is_integer(t)

    wrong = [f"{c} is {table.schema.field(c).type} (needs numbers)"
             for c in float_cols if not numeric(table.schema.field(c).type)]
    if "query_id" in names and not pa.types.is_integer(table.schema.field("query_id").type):
        wrong.append(f"query_id is {table.schema.field('query_id').type} (needs integers)")
    if wrong:
        problems.append(f"wrong column type(s): {'; '.join(wrong)}")
    if problems:
        raise UsageError(f"{label}: {' / '.join(problems)}; write float columns {' '.join(POSITION_COLUMNS)}, "
                         "optional albedo_r albedo_g albedo_b and an optional integer query_id")
    m = table.num_rows
    if m == 0:
        raise UsageError(f"{label} has no rows; give at least one query point")
    if m > MAX_QUERIES:
        raise UsageError(f"{label} has {m} rows, more than uint32 query ids allow; split it")

    nulls = [c for c in [*float_cols, *(["query_id"] if "query_id" in names else [])]
             if table.column(c).null_count]
    if nulls:
        raise UsageError(f"{label} has null values in {', '.join(nulls)}; write every value")

    cols = {c: table.column(c).to_numpy().astype(np.float64) for c in float_cols}
    nonfinite = [f"{c} ({int((~np.isfinite(v)).sum())} row(s))" for c, v in cols.items() if not np.isfinite(v).all()]
    if nonfinite:
        problems.append(f"NaN or infinite values in {', '.join(nonfinite)}")
    else:
        n = np.stack([cols["nx"], cols["ny"], cols["nz"]], axis=1)
        length = np.linalg.norm(n, axis=1)
        zero = length < NORMAL_ZERO
        off = ~zero & (np.abs(length - 1.0) > NORMAL_TOLERANCE)
        if zero.any():
            problems.append(f"{int(zero.sum())} zero-length normal(s) (first at row {int(np.flatnonzero(zero)[0])})")
        if off.any():
            k = int(np.flatnonzero(off)[0])
            problems.append(f"{int(off.sum())} normal(s) not of unit length (first at row {k}: length "
                            f"{length[k]:.4g}; within {NORMAL_TOLERANCE:g} of 1 is normalized)")
        if has_albedo:
            albedo = np.stack([cols[c] for c in ALBEDO_COLUMNS], axis=1)
            outside = ((albedo < 0) | (albedo > 1)).any(axis=1)
            if outside.any():
                problems.append(f"{int(outside.sum())} albedo value(s) outside [0, 1] "
                                f"(first at row {int(np.flatnonzero(outside)[0])})")

    query_id = np.arange(m, dtype=np.uint32)
    if "query_id" in names:
        raw = table.column("query_id").to_numpy()
        negative = raw.dtype.kind == "i" and bool((raw < 0).any())
        if negative or int(raw.max()) > np.iinfo(np.uint32).max:
            problems.append("query_id values outside the uint32 range [0, 4294967295]")
        else:
            query_id = raw.astype(np.uint32)
            unique, counts = np.unique(query_id, return_counts=True)
            if len(unique) != m:
                dup = unique[counts > 1]
                problems.append(f"{int((counts - 1).sum())} duplicate query_id value(s) (e.g. {int(dup[0])})")
    if problems:
        raise UsageError(f"{label}: {' / '.join(problems)}; fix the file")

    values = np.full((m, 9), np.nan, np.float32)
    pos = np.stack([cols[c] for c in ("x", "y", "z")], axis=1)
    n = np.stack([cols["nx"], cols["ny"], cols["nz"]], axis=1)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    normalized = int((np.abs(length[:, 0] - 1.0) > 1e-6).sum())
    values[:, 0:3] = pos
    values[:, 3:6] = n / length
    if has_albedo:
        values[:, 6:9] = np.stack([cols[c] for c in ALBEDO_COLUMNS], axis=1)
    return QueryFile(path=path, sha256=sha256_file(path), query_id=query_id, values=values,
                     has_albedo=has_albedo, normalized=normalized)


# --- surfaces under the queries --------------------------------------------------------------


@dataclass
class SurfaceLookup:
    """What lies under each query point (see the module docstring)."""

    mesh: np.ndarray  # [M] int64 index into Scene.meshes, -1 where no mesh was hit
    albedo: np.ndarray  # [M, 3] float32 albedo of the hit face (0 where no mesh was hit)
    glossy: np.ndarray  # [M] bool: the hit face's material is glossy


def lookup_surfaces(converted, scene, points: np.ndarray, normals: np.ndarray,
                    batch: int = 1 << 20) -> SurfaceLookup:
    """Cast the probe ray of every query into `converted` (a `MitsubaScene` of `scene`)."""
    mi, dr, _ = load_mitsuba()
    p = np.asarray(points, np.float64)
    n = np.asarray(normals, np.float64)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    m = len(p)
    mesh = np.full(m, -1, np.int64)
    face = np.full(m, -1, np.int64)

    def vec(cls, a):
        return cls(*(mi.Float(np.ascontiguousarray(a[:, k], np.float32)) for k in range(3)))

    for start in range(0, m, batch):
        sl = slice(start, min(m, start + batch))
        ray = mi.Ray3f(vec(mi.Point3f, converted.to_local(p[sl] + PROBE_OFFSET * n[sl])), vec(mi.Vector3f, -n[sl]))
        ray.maxt = mi.Float(2 * PROBE_OFFSET)
        si = converted.mi_scene.ray_intersect(ray)
        group = converted.group_index(si)
        prim = si.prim_index
        dr.eval(group, prim)
        mesh[sl], face[sl] = converted.source_faces(np.asarray(group.numpy()), np.asarray(prim.numpy()))

    albedo = np.zeros((m, 3), np.float32)
    glossy = np.zeros(m, bool)
    for k in np.unique(mesh[mesh >= 0]):
        sel = np.flatnonzero(mesh == k)
        source = scene.meshes[int(k)]
        material = scene.materials[source.material]
        albedo[sel] = np.asarray(source.albedo_per_face(material), np.float32)[face[sel]]
        glossy[sel] = material.is_glossy
    return SurfaceLookup(mesh=mesh, albedo=albedo, glossy=glossy)


# --- meta.json and the report ----------------------------------------------------------------


@dataclass
class RenderedSceneMeta:
    """Content statistics of a folder written by `render_usd` (``meta.json``; no timings)."""

    gi_bench_version: str
    format_version: str
    source: dict  # {"path": absolute path, "sha256": of the root layer file}
    settings: dict  # RenderConfig.settings()
    triangles: int
    meshes: int
    materials: int
    lights: dict[str, int]  # by kind
    emissive_meshes: int
    any_glossy: bool
    bounds: dict[str, list[float]]  # {"min": [x, y, z], "max": [x, y, z]} metres, Z up
    scene_points: PointStats
    # {"source": "sampled" | "file", "count": queries before any drop, "kept", and either
    #  drawn/rejected/on_meshes/on_lights (sampled) or path/sha256/albedo/normalized (file)}
    queries: dict
    references: dict  # reference statistics, "dropped" per reason (probe check + "glossy")
    reader_warnings: list[str]
    conversion_warnings: list[str]
    files: dict[str, FileRecord]  # every file but meta.json and run.json
    kind: str = META_KIND
    views: list[dict] = field(default_factory=list)  # `gi_bench.pipeline.views.view_meta` per view

    def to_json(self) -> str:
        return canonical_json(plain(dataclasses.asdict(self)))

    @classmethod
    def from_json(cls, text: str, source: str = META_NAME) -> RenderedSceneMeta:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise UsageError(f"{source} is not valid JSON ({exc})") from None
        names = [f.name for f in dataclasses.fields(cls)]
        optional = {"views": []}  # absent in folders of format 1.0
        missing = [n for n in names if n not in data and n not in optional] if isinstance(data, dict) else names
        if missing:
            raise UsageError(f"{source} is not a gi-bench rendered scene meta: missing {', '.join(missing)}")
        meta = cls(**{n: data.get(n, optional.get(n)) for n in names})
        meta.scene_points = PointStats(**meta.scene_points)
        meta.files = {k: FileRecord(**v) for k, v in meta.files.items()}
        return meta


@dataclass
class RenderReport:
    out: Path
    scene_points: int
    queries_in: int
    queries_kept: int
    dropped: dict[str, int]
    spp_median: float
    rel_error_p95: float
    warnings: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    views: int = 0
    view_queries: int = 0  # view raster pixels kept as query points
    pt_s: float = 0.0  # wall seconds of the views' path-traced images

    def summary_line(self) -> str:
        dropped = sum(self.dropped.values())
        reasons = ", ".join(f"{v} {k}" for k, v in sorted(self.dropped.items()) if v)
        views = (f"; {self.views} view(s), {self.view_queries} pixel queries, path-traced in {self.pt_s:.2f} s"
                 if self.views else "")
        return (f"rendered {self.queries_kept} of {self.queries_in} queries into {str(self.out)!r} "
                f"({dropped} dropped{': ' + reasons if reasons else ''}; median {self.spp_median:.0f} spp, "
                f"p95 relative error {100 * self.rel_error_p95:.2f}%; {self.scene_points} scene points; "
                f"{len(self.warnings)} reader warning(s){views}) in {self.wall_s:.1f} s")


def _stderr_warning(text: str) -> None:
    print(f"gi-bench: warning: {text}", file=sys.stderr, flush=True)


# --- the output folder -----------------------------------------------------------------------


def _check_out(config: RenderConfig) -> None:
    out = config.out
    problem = check_writable_location(out)
    if problem:
        raise UsageError(problem)
    if out.is_dir():
        entries = sorted(p.name for p in out.iterdir())
        if entries and not config.overwrite:
            raise UsageError(f"--out {str(out)!r} is not empty ({len(entries)} entries); "
                             "pass --overwrite to replace a folder gi-bench render wrote, or choose a new folder")
        foreign = [name for name in entries if not _own_entry(out / name)]
        if foreign:
            shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise UsageError(f"--out {str(out)!r} holds {len(foreign)} entries that gi-bench render does not write "
                             f"({shown}); --overwrite replaces only a folder of its own files, choose another --out")


def _own_entry(path: Path) -> bool:
    """Whether `path` (an entry of --out) is something gi-bench render writes."""
    if path.is_symlink():
        return False
    if path.name in RENDER_FILES:
        return path.is_file()
    if path.name in RENDER_DIRS and path.is_dir():
        return all(p.is_file() and not p.is_symlink() and is_view_file_name(p.name) for p in path.iterdir())
    return False


def is_view_file_name(name: str) -> bool:
    """A file name `write_view` writes: ``view_NN`` + ``.json``/``.exr``/``.png``/``_pt.exr``/``_pt.png``."""
    for suffix in ("_pt.exr", "_pt.png", ".json", ".exr", ".png"):
        if name.endswith(suffix) and is_view_id(name[: -len(suffix)]):
            return True
    return False


def _commit(tmp: Path, final: Path) -> None:
    """Rename the complete scratch folder `tmp` to `final` (replacing an empty or, after
    `_check_out` allowed it, a previous render folder)."""
    for p in sorted(tmp.rglob("*")):
        if p.is_file():
            fsync_file(p)
        elif p.is_dir():
            fsync_dir(p)
    fsync_dir(tmp)
    aside: Path | None = None
    if final.is_dir():
        if any(final.iterdir()):
            aside = final.with_name(f"{TRASH_PREFIX}{final.name}-{new_token()}")
            os.rename(final, aside)
        else:
            os.rmdir(final)
    try:
        os.rename(tmp, final)
    except OSError as exc:
        if aside is not None:
            os.rename(aside, final)
        if exc.errno in (errno.EEXIST, errno.ENOTEMPTY):
            raise UsageError(f"--out {str(final)!r} was created by someone else meanwhile; "
                             "make sure one command at a time writes it, then rerun") from None
        raise
    fsync_dir(final.parent)
    if aside is not None:
        discard(aside)


# --- the whole command -----------------------------------------------------------------------


def _sampling_error(config: RenderConfig, what: str, exc: ValueError) -> UsageError:
    return UsageError(f"cannot sample {what} on {str(config.scene)!r}: {exc}")


class _Stages:
    """Wall seconds per named stage of one run (for run.json)."""

    def __init__(self) -> None:
        self.t0 = self.last = time.perf_counter()
        self.timing: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.timing[name] = round(now - self.last, 4)
        self.last = now

    def wall(self) -> float:
        return time.perf_counter() - self.t0


@dataclass
class _Inputs:
    """The scene as read and converted, with what the reader and the conversion warned about."""

    scene: Any  # gi_bench.scene.Scene
    converted: Any  # gi_bench.render.mitsuba_scene.MitsubaScene
    source_sha: str
    reader_warnings: list[str]
    conversion_warnings: list[str]


@dataclass
class _Queries:
    """The query points before the probe check (sampled or from the file) and the surfaces under them."""

    values: np.ndarray  # [M, 9] float32
    query_id: np.ndarray  # [M] uint32
    sampled: Any  # gi_bench.points.PointSet when sampled, else None
    surfaces: SurfaceLookup


@dataclass
class _References:
    """Ground truth of the surface queries that passed the probe check (`kept` indexes `_Queries`)."""

    kept: np.ndarray  # [K] int64
    irradiance: np.ndarray  # [K, 3]
    stderr: np.ndarray  # [K, 3]
    spp: np.ndarray  # [K]
    dropped: dict[str, int]  # per reason
    rendered: int  # queries handed to the estimator
    stats: dict  # the estimator's statistics (timing and backend included)


def _check_inputs(config: RenderConfig) -> QueryFile | None:
    """Every check that can fail before the scene is read: settings, --out, the queries file, the device."""
    problems = config.validate()
    if problems:
        raise UsageError(" / ".join(problems))
    _check_out(config)
    qfile = read_query_file(config.queries_file) if config.queries_file is not None else None
    set_render_device(config.render_device)
    load_mitsuba()  # a missing device or libLLVM fails here, before anything is written
    return qfile


def _read_and_convert(config: RenderConfig, warn: Callable[[str], None], stages: _Stages) -> _Inputs:
    """Read the USD stage into a `Scene` and convert it to Mitsuba, passing on every warning."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UsdReadWarning)  # reported from the scene's metadata below
        scene = read_scene_file(config.scene, emit_warnings=False, subdivision_level=int(config.subdivision_level))
    reader_warnings = [str(w) for w in scene.metadata.get("reader_warnings", [])]
    for w in reader_warnings:
        warn(w)
    source_sha = sha256_file(config.scene)
    stages.lap("read_s")

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConversionWarning)  # listed in stats["warnings"]
        try:
            converted = to_mitsuba(scene, allow_dark=config.allow_dark, centre=needs_centring(scene))
        except UsageError as exc:
            raise UsageError(f"{str(config.scene)!r}: {exc}") from None
    conversion_warnings = [str(w) for w in converted.stats.get("warnings", [])]
    for w in conversion_warnings:
        warn(f"mitsuba conversion: {w}")
    return _Inputs(scene, converted, source_sha, reader_warnings, conversion_warnings)


def _scene_points(config: RenderConfig, scene):
    try:
        return sample_scene_points(scene, config.scene_points, purpose_rng(config.seed, PURPOSE_SCENE_POINTS))
    except ValueError as exc:
        raise _sampling_error(config, "scene points", exc) from None


def _queries(config: RenderConfig, inputs: _Inputs, qfile: QueryFile | None) -> _Queries:
    """Sample the query points on the meshes (Lambertian ones only with ``lambertian_only``; or take the
    file's) and look up the surfaces under them; a file without albedo columns takes the scene's."""
    scene = inputs.scene
    sampled = None
    if qfile is None:
        meshes = scene.meshes
        if config.lambertian_only:
            meshes = [m for m in scene.meshes
                      if m.material in scene.materials and not scene.materials[m.material].is_glossy]
        try:
            sampled = sample_query_points(dataclasses.replace(scene, meshes=meshes),
                                          config.resolved_num_queries, purpose_rng(config.seed, PURPOSE_QUERIES))
        except ValueError as exc:
            if config.lambertian_only and not meshes and scene.meshes:
                raise UsageError(f"cannot place query points on {str(config.scene)!r} with --lambertian-only: "
                                 "every material is glossy; drop --lambertian-only (glossy surfaces are "
                                 "estimated by the BSDF-independent estimator)") from None
            raise _sampling_error(config, "query points", exc) from None
        values = sampled.values
        query_id = np.arange(len(values), dtype=np.uint32)
    else:
        values = qfile.values.copy()
        query_id = qfile.query_id
    surfaces = lookup_surfaces(inputs.converted, scene, values[:, 0:3], values[:, 3:6])
    if qfile is not None and not qfile.has_albedo:
        values[:, 6:9] = surfaces.albedo
    return _Queries(values, query_id, sampled, surfaces)


def _surface_references(config: RenderConfig, scene, queries: _Queries, from_file: bool) -> _References:
    """Render the references of the queries (with ``lambertian_only``, not of those on glossy surfaces); drop
    what the probe check rejects (counted per reason). Refuses a run where no query is left."""
    values, surfaces = queries.values, queries.surfaces
    # --lambertian-only: queries on glossy surfaces are dropped before rendering
    render_mask = ~surfaces.glossy if config.lambertian_only else np.ones(len(values), bool)
    settings = ReferenceSettings(target_rel_error=float(config.target_rel_error), min_spp=int(config.min_spp),
                                 max_spp=int(config.max_spp), seed=reference_seed(config.seed),
                                 allow_dark=bool(config.allow_dark))
    gt = None
    if render_mask.any():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConversionWarning)  # the same scene converted again
            gt = query_ground_truth(scene, values[render_mask], settings,
                                    glossy="reject" if config.lambertian_only else "estimate")
    rendered = np.flatnonzero(render_mask)
    kept = rendered[gt.keep] if gt is not None else rendered[:0]
    dropped = dict(gt.stats["dropped"]) if gt is not None else {}
    dropped[DROP_GLOSSY] = int((~render_mask).sum()) + int(dropped.get(DROP_GLOSSY, 0))
    if gt is not None:
        irradiance, stderr, spp = gt.irradiance, gt.stderr, gt.spp
        # Kept queries always lie on a mesh (a probe that hits a light's black surface is
        # dropped as "black"); the guard keeps a taken-from-the-scene albedo defined.
        on_mesh = surfaces.mesh[kept] >= 0
        if not on_mesh.all():
            dropped["missed"] = dropped.get("missed", 0) + int((~on_mesh).sum())
            kept, irradiance, stderr, spp = kept[on_mesh], irradiance[on_mesh], stderr[on_mesh], spp[on_mesh]
    if len(kept) == 0:
        reasons = ", ".join(f"{v} {k}" for k, v in sorted(dropped.items()) if v)
        hint = ("check that the positions are in gi-bench's canonical frame (Z up, metres, as `gi-bench inspect` "
                "reports the bounds) and lie on surfaces" if from_file else "check the scene's geometry")
        raise UsageError(f"none of the {len(values)} query points of {str(config.scene)!r} passed the probe check "
                         f"(dropped: {reasons}); {hint}")
    return _References(kept, irradiance, stderr, spp, dropped, int(render_mask.sum()), gt.stats)


def _views(config: RenderConfig, inputs: _Inputs, query_id: np.ndarray, warn: Callable[[str], None]):
    """The cameras (the stage's own first, then placed ones) and their views at the references' settings, with
    seeds of their own; their raster rows follow the surface queries' ids. Returns (view results, `ViewRows`)."""
    views: list = []
    if config.views > 0:
        scene = inputs.scene
        cameras = list(scene.cameras[:config.views]) if config.stage_cameras else []
        info = scene.metadata.get("stage_cameras", {}) if isinstance(scene.metadata, dict) else {}
        clips = []
        for cam in cameras:
            c = info.get(cam.name, {}) if isinstance(info, dict) else {}
            clips.append((float(c.get("near", 0.0)), c.get("far")) if c else None)
            aspect = c.get("aspect") if c else None
            if aspect and abs(aspect - config.width / config.height) > 0.01 * aspect:
                warn(f"camera {cam.name!r}: its aperture's aspect ratio is {aspect:.4g} but --resolution "
                     f"{config.width}x{config.height} gives {config.width / config.height:.4g}; its vertical field "
                     "of view is kept")
        try:
            placed = place_cameras(scene, int(config.views) - len(cameras),
                                   purpose_rng(config.seed, PURPOSE_CAMERAS), inputs.converted)
            cameras += placed
            clips += [None] * len(placed)
        except ValueError as exc:
            raise UsageError(f"cannot place {config.views} camera(s) in {str(config.scene)!r}: {exc}; "
                             "pass --views 0 to render no views") from None
        view_seeds = [int(s) for s in np.random.SeedSequence([int(config.seed), PURPOSE_VIEW_SEEDS])
                      .generate_state(len(cameras), np.uint32)]
        view_config = ViewSettings(views=int(config.views), width=int(config.width), height=int(config.height),
                                   pt_spp=int(config.pt_spp), target_rel_error=float(config.target_rel_error),
                                   min_spp=int(config.min_spp), max_spp=int(config.max_spp),
                                   lambertian_only=bool(config.lambertian_only))
        views = render_scene_views(inputs.converted, cameras, view_config, view_seeds, scene=scene, clips=clips)
    try:
        rows = view_rows(views, first_query_id=int(query_id.max()) + 1 if len(query_id) else 0)
    except ValueError as exc:
        raise UsageError(f"no room for the views' query ids: {exc}; pass --views 0 or use smaller query_id "
                         "values in the queries file") from None
    return views, rows


def _reference_stats(queries: _Queries, refs: _References) -> dict:
    """meta.json's ``references``: the estimator's statistics, the renderer, the counts and drops."""
    stats = {k: v for k, v in refs.stats.items() if k not in ("timing", "backend")}
    stats["renderer"] = content_renderer(refs.stats.get("backend", {}))  # the CPU name: run.json only
    stats["queries_in"] = int(len(queries.values))
    stats["queries_rendered"] = refs.rendered
    stats["queries_kept"] = int(len(refs.kept))
    stats["dropped"] = dict(sorted(refs.dropped.items()))
    return stats


def _queries_meta(config: RenderConfig, queries: _Queries, refs: _References, qfile: QueryFile | None) -> dict:
    """meta.json's ``queries``: where the query points came from and how many were kept."""
    n, kept = int(len(queries.values)), int(len(refs.kept))
    if qfile is None:
        source = np.asarray(queries.sampled.source)
        return {"source": "sampled", "count": n, "kept": kept,
                "drawn": int(queries.sampled.drawn), "rejected": int(queries.sampled.rejected),
                "on_meshes": int((source >= 0).sum()), "on_lights": int((source < 0).sum()),
                "surfaces": "lambertian meshes" if config.lambertian_only else "all meshes"}
    return {"source": "file", "count": n, "kept": kept,
            "path": str(qfile.path.absolute()), "sha256": qfile.sha256,
            "albedo": "file" if qfile.has_albedo else "scene", "normalized_normals": qfile.normalized}


def _scene_meta(config: RenderConfig, inputs: _Inputs, scene_points, queries_meta: dict, stats: dict,
                files: dict[str, FileRecord], views: list, rows) -> RenderedSceneMeta:
    """The folder's meta.json (content statistics only)."""
    scene = inputs.scene
    sp_source = np.asarray(scene_points.source)
    sp_stats = PointStats(count=len(scene_points), drawn=int(scene_points.drawn), rejected=int(scene_points.rejected),
                          on_meshes=int((sp_source >= 0).sum()), on_lights=int((sp_source < 0).sum()))
    lights = {kind: 0 for kind in LIGHT_KINDS}
    for light in scene.lights:
        lights[light.kind] += 1
    lo, hi = scene.bounds()
    emissive = sum(1 for m in scene.meshes if m.material in scene.materials and scene.materials[m.material].is_emissive)
    return RenderedSceneMeta(
        gi_bench_version=__version__, format_version=FORMAT_VERSION,
        source={"path": str(config.scene.absolute()), "sha256": inputs.source_sha},
        settings=config.settings(), triangles=int(scene.num_triangles), meshes=len(scene.meshes),
        materials=len(scene.materials), lights=lights, emissive_meshes=int(emissive),
        any_glossy=bool(scene.any_glossy), bounds={"min": [float(v) for v in lo], "max": [float(v) for v in hi]},
        scene_points=sp_stats, queries=queries_meta, references=plain(stats), reader_warnings=inputs.reader_warnings,
        conversion_warnings=inputs.conversion_warnings, files=files, views=view_meta(views, rows),
    )


def _provenance(config: RenderConfig, inputs: _Inputs, qfile: QueryFile | None) -> dict:
    """What the written USD layer records about where it came from."""
    provenance = {
        "kind": "gi-bench render",
        "gi_bench_version": __version__,
        "format_version": FORMAT_VERSION,
        "source_path": str(config.scene.absolute()),
        "source_sha256": inputs.source_sha,
        "settings": config.settings(),
    }
    if qfile is not None:
        provenance["queries_sha256"] = qfile.sha256
    return provenance


def _write_folder(config: RenderConfig, write: Callable[[Path], None]) -> None:
    """Call `write(tmp)` on a scratch folder beside --out and commit it as --out; on any failure the
    scratch is removed and --out is as before."""
    out = config.out
    try:
        out.absolute().parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the parent of --out {str(out)!r}: {exc.strerror or exc}; "
                         "choose a writable location") from None
    tmp = make_temp_dir(out.absolute().parent, out.absolute().name)
    try:
        write(tmp)
        _commit(tmp, out)
    except OSError as exc:
        discard(tmp)
        raise UsageError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}; "
                         "check free space and permissions, then rerun") from None
    except BaseException:
        discard(tmp)
        raise


def render_usd(config: RenderConfig, warn: Callable[[str], None] | None = None) -> RenderReport:
    """Render the scene folder `config` describes (module docstring). Reader and conversion
    warnings go to `warn` (default: one ``gi-bench: warning:`` line each on stderr) as they
    occur. Raises `UsageError` for bad arguments, a bad queries file, an unreadable USD, a
    scene without emitters (unless ``allow_dark``) or an existing folder; nothing is written
    then."""
    from gi_bench.pipeline.scene_folder import SceneContent, SurfaceReferences, write_scene_files

    warn = warn or _stderr_warning
    started = utc_now()
    stages = _Stages()
    qfile = _check_inputs(config)
    stages.lap("check_s")
    inputs = _read_and_convert(config, warn, stages)
    scene_points = _scene_points(config, inputs.scene)
    queries = _queries(config, inputs, qfile)
    stages.lap("points_s")
    refs = _surface_references(config, inputs.scene, queries, from_file=qfile is not None)
    stages.lap("references_s")
    views, rows = _views(config, inputs, queries.query_id, warn)  # view ids follow every query id, kept or not
    stages.lap("views_s")
    stats = _reference_stats(queries, refs)

    def write(tmp: Path) -> None:
        content = SceneContent(inputs.scene, _provenance(config, inputs, qfile), scene_points.values,
                               queries.values[refs.kept], queries.query_id[refs.kept], views, rows,
                               SurfaceReferences(refs.irradiance, refs.stderr, refs.spp))
        files = write_scene_files(tmp, content)
        meta = _scene_meta(config, inputs, scene_points, _queries_meta(config, queries, refs, qfile), stats, files,
                           views, rows)
        (tmp / META_NAME).write_text(meta.to_json(), encoding="utf-8")
        stages.lap("write_s")
        run = {
            "kind": RUN_KIND, "gi_bench_version": __version__, "started_utc": started, "finished_utc": utc_now(),
            "host": socket.gethostname(), "pid": os.getpid(), "wall_s": round(stages.wall(), 4),
            "stages": stages.timing, "references": refs.stats.get("timing"), "views": view_timings(views),
            "renderer": refs.stats.get("backend", {}),
        }
        atomic_write_text(tmp / RUN_LOG_NAME, canonical_json(plain(run)))

    _write_folder(config, write)
    return RenderReport(out=config.out, scene_points=len(scene_points), queries_in=int(len(queries.values)),
                        queries_kept=int(len(refs.kept)), dropped=dict(sorted(refs.dropped.items())),
                        spp_median=float(stats.get("spp_median", 0.0)),
                        rel_error_p95=float(stats.get("rel_error_p95", 0.0)),
                        warnings=inputs.reader_warnings, wall_s=stages.wall(), views=len(views),
                        view_queries=int(len(rows.query_id)), pt_s=float(sum(r.pt_seconds for r in views)))


__all__ = [
    "DEFAULT_NUM_QUERIES",
    "DEFAULT_SCENE_POINTS",
    "QueryFile",
    "RenderConfig",
    "RenderReport",
    "RenderedSceneMeta",
    "SurfaceLookup",
    "lookup_surfaces",
    "purpose_rng",
    "read_query_file",
    "reference_seed",
    "render_usd",
]
