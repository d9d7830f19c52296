"""`generate_dataset`: write a whole dataset folder (scenes, point sets, manifest), resumably.

What it produces is the dataset layout of docs/data-format.md (see `gi_bench.dataset.layout`).
Scene `i` is a pure function of (preset, seed, i): the bytes of its files do not depend on
the number of scenes, the worker count or the order in which workers finish, so the
manifest (which holds only content and sha256s) is byte-identical across such runs.
Timings, host, dates and worker count go to ``run.json`` only.

Crash safety and resume:

- Each scene is written into ``scenes/.tmp-<scene_id>-<token>/`` by one task and renamed
  to ``scenes/<scene_id>/`` only when all its files are written and flushed, so a folder
  with a final name is always complete, whenever the process is killed.
- A rerun takes the folder's lock, removes scratch (dot-named) folders of earlier runs,
  keeps every complete scene after a cheap check (meta.json readable, same preset, seed
  and versions, every file present with its recorded size; no regeneration, no hashing
  of the big files), redoes the missing or damaged ones, and writes ``manifest.json`` via a
  temporary file and a rename at the end. Any run that has scenes to write first removes
  an existing manifest, so a manifest on disk always describes complete content.
- A folder holding a dataset of another preset, seed, format or gi-bench version, or
  scenes outside this run's plan, is refused unless ``overwrite`` is set (the CLI's
  ``--overwrite``); a non-empty folder that holds no gi-bench dataset is always refused.

Overwrite: all checks (arguments, writability, the lock) pass first; only then, when the
new run starts writing, the old manifest is removed and the old ``scenes/`` folder is
renamed aside and deleted. A kill in between leaves a folder that the next run (with or
without ``--overwrite``) recognises and cleans; the old data is not recoverable after the
new run has started, by design (an overwrite of a large dataset must not need twice the
disk space). ``run.json`` is kept and gets a new record.
"""

from __future__ import annotations

import dataclasses
import errno
import os
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gi_bench import __version__
from gi_bench.dataset.layout import (
    LOCK_NAME,
    MANIFEST_NAME,
    META_NAME,
    RUN_LOG_NAME,
    SCENES_DIR_NAME,
    DatasetLayout,
    is_scratch_name,
    scene_id,
)
from gi_bench.dataset.manifest import (
    FileRecord,
    Manifest,
    PointStats,
    RunLog,
    RunRecord,
    SceneMeta,
    SceneRun,
    plain,
    references_summary,
)
from gi_bench.dataset.schema import FORMAT_VERSION
from gi_bench.errors import GiBenchError, UsageError
from gi_bench.files import (
    DirectoryLock,
    atomic_write_text,
    check_writable_location,
    commit_dir,
    discard,
    make_temp_dir,
    new_token,
    sha256_file,
)
from gi_bench.generators.indoor import generate_scene, scene_rng, scene_seed_sequence
from gi_bench.generators.presets import SPLIT_SETTING_FIELDS, SPLITS, UnknownPresetError, get_preset
from gi_bench.pipeline.executors import EXECUTORS, check_dask_address, make_executor, parent_alive
from gi_bench.pipeline.views import (
    ViewSettings,
    render_scene_views,
    summarize_views,
    view_meta,
    view_rows,
    view_timings,
)
from gi_bench.points import sample_query_points, sample_scene_points
from gi_bench.progress import Progress, auto_progress
from gi_bench.render.backend import RENDER_DEVICES, content_renderer, set_render_device
from gi_bench.render.ground_truth import ReferenceSettings, query_ground_truth
from gi_bench.render.mitsuba_scene import needs_centring, to_mitsuba
from gi_bench.render.views import place_cameras
from gi_bench.scene import LIGHT_KINDS
from gi_bench.timestamps import utc_now
from gi_bench.values import is_int

# How often (seconds) run.json is rewritten while scenes complete, so that a killed run
# still leaves most of its timings behind without rewriting the log once per scene.
RUN_LOG_INTERVAL_S = 2.0


@dataclass(frozen=True)
class GenerateConfig:
    """Everything `generate_dataset` needs; picklable, so scene tasks take it as is."""

    out: Path
    preset: str = "tiny"
    num_scenes: int | None = None  # None: the preset's num_scenes (with `split`: that split's scenes of it)
    split: str | None = None  # only this split's scenes (its first num_scenes), the same as a full run's
    seed: int = 0
    workers: int = 1
    overwrite: bool = False
    executor: str = "local"
    dask_address: str | None = None  # tcp://HOST:PORT of a running scheduler (executor "dask")
    references: bool = True  # render Mitsuba ground truth for the query points (--no-references: skip)
    render_device: str = "auto"  # Mitsuba variant of the workers: auto (CUDA if usable) | cpu (LLVM) | cuda
    # {split: {SplitSettings field: value}} laid over the preset's split settings (--split-setting);
    # recorded in the dataset's preset_config, so a resume must pass the same
    split_settings: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))

    def resolved_preset(self):
        """The preset this run renders: the named one with `split_settings` laid over its own
        (UnknownPresetError, or ValueError for a bad override)."""
        preset = get_preset(self.preset)
        return preset.with_split_settings(self.split_settings) if self.split_settings else preset

    def validate(self) -> list[str]:
        """Every problem of the arguments, each as "problem; fix". Touches no file."""
        problems: list[str] = []
        preset = None
        try:
            preset = get_preset(self.preset)
        except UnknownPresetError as exc:
            problems.append(str(exc))
        if preset is not None and self.split_settings:
            try:
                preset = self.resolved_preset()
            except ValueError as exc:
                problems.append(f"--split-setting: {exc}; pass SPLIT.FIELD=VALUE with SPLIT one of "
                                f"{', '.join(SPLITS)} and FIELD one of {', '.join(SPLIT_SETTING_FIELDS)}")
                preset = None
        if self.split is not None and self.split not in SPLITS:
            problems.append(f"unknown split {self.split!r}; pass --split with one of {', '.join(SPLITS)}")
        elif self.num_scenes is not None and (not is_int(self.num_scenes) or self.num_scenes < 1):
            problems.append(f"--num-scenes must be at least 1, got {self.num_scenes!r}; pass a positive count")
        elif preset is not None:
            try:
                self.scene_indices(preset)
            except ValueError as exc:
                problems.append(f"{exc}; pass a smaller --num-scenes")
        if not is_int(self.seed) or self.seed < 0:
            problems.append(f"--seed must be an integer >= 0, got {self.seed!r}; pass a non-negative seed")
        if not is_int(self.workers) or self.workers < 1:
            problems.append(f"--workers must be at least 1, got {self.workers!r}; pass a positive count")
        if self.render_device not in RENDER_DEVICES:
            problems.append(f"unknown render device {self.render_device!r}; choose one of: {', '.join(RENDER_DEVICES)}")
        if self.executor not in EXECUTORS:
            problems.append(f"unknown executor {self.executor!r}; choose one of: {', '.join(EXECUTORS)}")
        if self.dask_address is not None:
            if self.executor != "dask":
                problems.append(f"--dask-address needs --executor dask (this run: --executor {self.executor}); "
                                "add --executor dask or drop --dask-address")
            problem = check_dask_address(self.dask_address)
            if problem:
                problems.append(problem)
        return problems

    def executor_options(self) -> dict[str, Any]:
        """Keyword arguments of `make_executor` beyond the name and worker count."""
        return {"address": self.dask_address} if self.dask_address is not None else {}

    def resolved_num_scenes(self, preset) -> int:
        return preset.num_scenes if self.num_scenes is None else int(self.num_scenes)

    def scene_indices(self, preset) -> list[tuple[str, int]]:
        """(split, global index) of the scenes this run makes (ValueError when there are too few)."""
        if self.split is not None:
            return preset.split_scene_indices(self.split, self.num_scenes)
        return preset.scene_indices(self.resolved_num_scenes(preset))


@dataclass(frozen=True)
class PlannedScene:
    split: str
    index: int
    scene_id: str


def plan_scenes(config: GenerateConfig) -> tuple[Any, list[PlannedScene]]:
    """(preset, scenes in split order) of a valid config; UsageError listing every problem."""
    problems = config.validate()
    if problems:
        raise UsageError(" / ".join(problems))
    preset = config.resolved_preset()
    pairs = config.scene_indices(preset)
    return preset, [PlannedScene(s, i, scene_id(s, i)) for s, i in pairs]


def dataset_identity(preset, seed: int, references: bool = True) -> dict:
    """What must agree between a dataset folder and a run that resumes into it."""
    return {
        "format_version": FORMAT_VERSION,
        "gi_bench_version": __version__,
        "preset": preset.name,
        "preset_config": plain(preset.to_dict()),
        "seed": int(seed),
        "ground_truth": "included" if references else "none",
    }


# --- one scene ---------------------------------------------------------------------------------


@dataclass
class SceneResult:
    scene_id: str
    split: str
    index: int
    meta: SceneMeta
    wall_s: float
    reference_timing: dict | None = None  # seconds, paths, paths/s of the references (run.json only)
    view_timing: list[dict] | None = None  # per view: raster, ground truth, path-traced wall times (run.json)
    started_utc: str | None = None  # when the task began and ended, on the worker's clock (run.json)
    finished_utc: str | None = None
    worker: str | None = None  # "host:pid" of the process that ran the task (run.json)
    renderer: dict | None = None  # the worker's Mitsuba backend with its CPU/GPU name (run.json only)


def scene_meta_from(scene, preset, seed: int, split: str, index: int, scene_points, queries,
                    files: dict[str, FileRecord], references: dict | None = None,
                    views: list[dict] | None = None) -> SceneMeta:
    """The content statistics of one generated scene."""
    import numpy as np

    lo, hi = scene.bounds()
    lights = {kind: 0 for kind in LIGHT_KINDS}
    for light in scene.lights:
        lights[light.kind] += 1
    emissive = sum(
        1 for m in scene.meshes if m.material in scene.materials and scene.materials[m.material].is_emissive
    )
    room_lights = [
        {
            "room": int(room.index),
            "kind": str(room.kind),
            "lights_on": bool(room.lights_on),
            "lights": sum(1 for lt in scene.lights if lt.room == room.index),
        }
        for room in scene.rooms
    ]

    def stats(ps) -> PointStats:
        source = np.asarray(ps.source)
        on_lights = int(np.count_nonzero(source < 0))
        return PointStats(count=int(len(ps.values)), drawn=int(ps.drawn), rejected=int(ps.rejected),
                          on_meshes=int(source.size - on_lights), on_lights=on_lights)

    return SceneMeta(
        scene_id=scene_id(split, index),
        split=split,
        index=int(index),
        preset=preset.name,
        seed=int(seed),
        gi_bench_version=__version__,
        format_version=FORMAT_VERSION,
        rooms=len(scene.rooms),
        triangles=int(scene.num_triangles),
        meshes=len(scene.meshes),
        lights=lights,
        emissive_meshes=int(emissive),
        any_glossy=bool(scene.any_glossy),
        bounds={"min": [float(v) for v in lo], "max": [float(v) for v in hi]},
        scene_points=stats(scene_points),
        queries=stats(queries),
        room_lights=room_lights,
        files=files,
        references=references,
        views=views,
    )


def _references(scene, preset, split: str, seed: int, index: int, queries):
    """Mitsuba ground truth of the query points, with the reference settings of the preset's `split`."""
    render_seed = int(scene_seed_sequence(preset.name, seed, index, "references").generate_state(1)[0])
    split_settings = preset.settings(split)
    settings = ReferenceSettings(target_rel_error=split_settings.target_rel_error,
                                 min_spp=split_settings.min_spp, max_spp=split_settings.max_spp,
                                 seed=render_seed)
    return query_ground_truth(scene, queries, settings)


def _reference_meta(gt) -> dict:
    """Reference statistics for meta.json: content only (timings go to run.json). The
    renderer is named (variant, versions, device kind) but not the host's CPU name or paths
    (those are in run.json: `SceneRun.renderer`)."""
    stats = {k: v for k, v in gt.stats.items() if k not in ("timing", "backend")}
    stats["renderer"] = content_renderer(gt.stats.get("backend", {}))
    return plain(stats)


def view_settings(preset, split: str) -> ViewSettings:
    """The views of the preset's `split`, rendered at that split's reference settings."""
    st = preset.settings(split)
    return ViewSettings(views=int(st.views), width=int(st.view_width), height=int(st.view_height),
                        pt_spp=int(st.view_pt_spp), target_rel_error=float(st.target_rel_error),
                        min_spp=int(st.min_spp), max_spp=int(st.max_spp))


def _views(scene, preset, split: str, seed: int, index: int) -> tuple[list, str | None]:
    """(ViewResults, None) of the `split`'s cameras in the scene, or ([], why) when no camera fits.

    Cameras draw from the scene's "cameras" stream; each view's estimator seed is a child of
    its "references" stream, so views never change the query points' references.
    """
    import numpy as np

    settings = view_settings(preset, split)
    if settings.views == 0:
        return [], None
    try:
        cameras = place_cameras(scene, settings.views, scene_rng(preset.name, seed, index, "cameras"))
    except ValueError as exc:
        return [], str(exc)
    children = scene_seed_sequence(preset.name, seed, index, "references").spawn(len(cameras))
    seeds = [int(c.generate_state(1, np.uint32)[0]) for c in children]
    return render_scene_views(to_mitsuba(scene, centre=needs_centring(scene)), cameras, settings, seeds,
                              scene=scene), None


def generate_scene_task(config: GenerateConfig, split: str, index: int) -> SceneResult:
    """Generate scene (split, index) of `config` and commit its folder. One executor task.

    Takes only picklable arguments and depends on nothing but them, so any executor
    (local processes, Dask) can run it anywhere the dataset folder is visible.
    """
    import numpy as np

    from gi_bench.pipeline.scene_folder import SceneContent, SurfaceReferences, write_scene_files

    t0 = time.perf_counter()
    started = utc_now()
    if config.references:
        set_render_device(config.render_device)  # before this process first loads Mitsuba
    preset = config.resolved_preset()
    layout = DatasetLayout(config.out)
    sid = scene_id(split, index)
    seed = int(config.seed)

    scene = generate_scene(preset, seed, index)
    scene_points = sample_scene_points(scene, preset.scene_points, scene_rng(preset.name, seed, index, "scene_points"))
    split_settings = preset.settings(split)
    queries = sample_query_points(scene, split_settings.query_points,
                                  scene_rng(preset.name, seed, index, "query_points"))
    query_id = np.arange(len(queries.values), dtype=np.uint32)
    gt = None
    views: list = []
    views_problem = None
    if config.references:
        gt = _references(scene, preset, split, seed, index, queries.values)
        # queries the probe check rejects are dropped from both files (their ids stay unused)
        query_id = query_id[gt.keep]
        views, views_problem = _views(scene, preset, split, seed, index)
    # view raster rows follow the surface queries, ids continuing after every drawn one
    rows = view_rows(views, first_query_id=len(queries.values))
    provenance = {
        "gi_bench_version": __version__,
        "format_version": FORMAT_VERSION,
        "preset": preset.name,
        "seed": seed,
        "scene_index": int(index),
        "split": split,
        "scene_id": sid,
        "preset_config": preset.to_dict(),
    }

    tmp = make_temp_dir(layout.scenes_dir, sid)
    try:
        surface_refs = None if gt is None else SurfaceReferences(gt.irradiance, gt.stderr, gt.spp)
        files = write_scene_files(tmp, SceneContent(scene, provenance, scene_points.values, queries.values[query_id],
                                                    query_id, views, rows, surface_refs))
        references = None
        if gt is not None:
            references = _reference_meta(gt)
            references["views_requested"] = int(split_settings.views)
            references["split_settings"] = dataclasses.asdict(split_settings)
            if views_problem is not None:
                references["views_problem"] = views_problem
        meta = scene_meta_from(scene, preset, seed, split, index, scene_points, queries, files,
                               references=references, views=None if gt is None else view_meta(views, rows))
        (tmp / META_NAME).write_text(meta.to_json(), encoding="utf-8")
        if not parent_alive():
            raise GiBenchError("the process that started this worker has gone; not committing the scene")
        try:
            commit_dir(tmp, layout.scene_dir(sid))
        except OSError as exc:
            # Another attempt of this task committed first (a retry after a worker died
            # between commit and report, or a duplicate run of it): keep that folder.
            if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY) or not layout.scene_dir(sid).is_dir():
                raise
            _check_same_scene(layout.scene_dir(sid), tmp, meta)
            discard(tmp)
    except GiBenchError as exc:
        discard(tmp)
        raise type(exc)(f"scene {sid}: {exc}") from None
    except BaseException:
        discard(tmp)
        raise
    return SceneResult(sid, split, int(index), meta, time.perf_counter() - t0,
                       reference_timing=None if gt is None else gt.stats.get("timing"),
                       view_timing=None if gt is None else view_timings(views),
                       started_utc=started, finished_utc=utc_now(), worker=f"{socket.gethostname()}:{os.getpid()}",
                       renderer=None if gt is None else plain(gt.stats.get("backend")))


def _check_same_scene(final: Path, tmp: Path, meta: SceneMeta) -> None:
    """Raise unless the committed folder `final` holds exactly what `tmp` holds."""
    try:
        same = (final / META_NAME).read_bytes() == (tmp / META_NAME).read_bytes() and all(
            sha256_file(final / name) == rec.sha256 for name, rec in meta.files.items()
        )
    except OSError:
        same = False
    if not same:
        raise GiBenchError(f"{str(final)!r} was written meanwhile with other content; "
                           "make sure one gi-bench run at a time writes this folder, then rerun")


# --- the existing folder -----------------------------------------------------------------------


@dataclass
class ExistingState:
    """What a dataset folder already holds, relative to one run's plan."""

    differences: list[str] = field(default_factory=list)  # blockers unless overwrite
    complete: dict[str, SceneMeta] = field(default_factory=dict)  # planned, complete, same dataset
    damaged: list[str] = field(default_factory=list)  # planned folders to redo
    has_dataset: bool = False


def _scene_state(layout: DatasetLayout, sid: str, identity: dict) -> tuple[SceneMeta | None, str | None]:
    """(meta, None) for a complete scene of this dataset, (None, difference) for a scene of
    another dataset, (None, None) for a damaged folder."""
    folder = layout.scene_dir(sid)
    if not folder.is_dir():
        return None, None
    try:
        meta = SceneMeta.load(folder / META_NAME)
    except UsageError:
        return None, None
    mine = {
        "format_version": meta.format_version,
        "gi_bench_version": meta.gi_bench_version,
        "preset": meta.preset,
        "seed": meta.seed,
        "ground_truth": "none" if meta.references is None else "included",
    }
    diffs = [f"{k} {mine[k]!r} (this run: {identity[k]!r})" for k in mine if mine[k] != identity[k]]
    if diffs:
        return None, f"scene {sid} has " + ", ".join(diffs)
    if meta.validate() or meta.scene_id != sid:
        return None, None
    for name, rec in meta.files.items():
        path = folder / name
        try:
            if path.stat().st_size != rec.bytes:
                return None, None
        except OSError:
            return None, None
    return meta, None


def inspect_existing(layout: DatasetLayout, identity: dict, plan: list[PlannedScene]) -> ExistingState:
    """Read-only survey of `layout.root` against a run's identity and plan."""
    state = ExistingState()
    root = layout.root
    if not root.is_dir():
        return state
    entries = [p.name for p in root.iterdir()]
    markers = {MANIFEST_NAME, RUN_LOG_NAME, SCENES_DIR_NAME}
    state.has_dataset = any(name in markers for name in entries)
    others = [n for n in entries if n not in markers and not is_scratch_name(n) and n != LOCK_NAME]
    if not state.has_dataset:
        if others:
            shown = ", ".join(sorted(others)[:3]) + (", ..." if len(others) > 3 else "")
            raise UsageError(
                f"--out {str(root)!r} is not empty and holds no gi-bench dataset ({shown}); "
                "choose a new or empty folder"
            )
        return state

    made_with = ""
    if layout.manifest_path.exists():
        try:
            manifest = Manifest.load(layout.manifest_path)
            made_with = f"; it was made with --num-scenes {manifest.num_scenes}"
            theirs = {
                "format_version": manifest.format_version,
                "gi_bench_version": manifest.gi_bench_version,
                "preset": manifest.preset,
                "preset_config": plain(manifest.preset_config),
                "seed": manifest.seed,
                "ground_truth": manifest.ground_truth,
            }
            for key, value in theirs.items():
                if value != identity[key]:
                    if key == "preset_config":
                        state.differences.append(f"a different definition of preset {identity['preset']!r}")
                    else:
                        state.differences.append(f"{key} {value!r} (this run: {identity[key]!r})")
        except UsageError:
            state.differences.append("an unreadable manifest.json")

    planned = {p.scene_id for p in plan}
    outside: list[str] = []
    scene_diffs: list[str] = []
    for name in layout.complete_scene_names():
        if name not in planned:
            outside.append(name)
            continue
        meta, diff = _scene_state(layout, name, identity)
        if diff is not None:
            scene_diffs.append(diff)
        elif meta is not None:
            state.complete[name] = meta
        else:
            state.damaged.append(name)
    if outside:
        shown = ", ".join(outside[:2]) + (", ..." if len(outside) > 2 else "")
        state.differences.append(f"{len(outside)} scene(s) this run would not produce ({shown}{made_with})")
    if scene_diffs and not state.differences:
        state.differences.append(scene_diffs[0] + (f" and {len(scene_diffs) - 1} more" if len(scene_diffs) > 1
                                                   else ""))
    return state


# --- report ------------------------------------------------------------------------------------


@dataclass
class SceneRow:
    scene_id: str
    split: str
    rooms: int
    triangles: int
    lights: int
    scene_points: int
    queries: int
    time_s: float | None  # from run.json: the wall time of the run that generated it
    dropped: int | None = None  # queries the reference's probe check dropped (None: no references)
    spp_median: float | None = None  # reference samples per query point
    target_rel_error: float | None = None  # the split's reference target (relative standard error)
    rel_error_median: float | None = None  # median of the references' relative standard error
    rel_error_p95: float | None = None  # 95th percentile of the references' relative standard error
    views: int | None = None  # views rendered (None: no references)
    view_queries: int | None = None  # view raster pixels kept as query points (with ground truth)
    pt_spp: int | None = None  # samples per pixel of the views' path-traced images
    pt_s: float | None = None  # from run.json: wall seconds of those images, all views together


@dataclass
class GenerateReport:
    out: Path
    preset: str
    seed: int
    rows: list[SceneRow]
    generated: int
    skipped: int
    wall_s: float

    def summary_line(self) -> str:
        return (f"{len(self.rows)} scenes of preset {self.preset!r} (seed {self.seed}) in {str(self.out)!r}: "
                f"{self.generated} generated, {self.skipped} already complete, {self.wall_s:.1f} s")

    def table(self) -> str:
        """A text table: scene, split, rooms, triangles, lights, scene points, queries, and, with
        references, queries dropped by the probe check, median samples per query, the split's
        reference target, the median and 95th percentile of the references' relative standard
        error, the views, their raster pixels
        kept as queries, and the spp and wall time of their path-traced images; then the time (s)."""
        refs = any(r.spp_median is not None for r in self.rows)
        header = ["scene", "split", "rooms", "triangles", "lights", "scene points", "queries"]
        header += ["dropped", "ref spp", "ref target", "ref err med", "ref err p95", "views", "view px", "pt spp",
                   "pt (s)"] if refs else []
        header += ["time (s)"]

        def fmt_time(t: float | None) -> str:
            return "-" if t is None else f"{t:.2f}"

        def ref_cells(r: SceneRow) -> list[str]:
            if not refs:
                return []
            if r.spp_median is None:
                return ["-"] * 9

            def pct(v: float | None) -> str:
                return "-" if v is None else f"{100 * v:.2f}%"

            return [str(r.dropped), f"{r.spp_median:.0f}", pct(r.target_rel_error), pct(r.rel_error_median),
                    pct(r.rel_error_p95),
                    "-" if r.views is None else str(r.views), "-" if r.view_queries is None else str(r.view_queries),
                    "-" if r.pt_spp is None else str(r.pt_spp), fmt_time(r.pt_s)]

        body = [
            [r.scene_id, r.split, str(r.rooms), str(r.triangles), str(r.lights), str(r.scene_points),
             str(r.queries), *ref_cells(r), fmt_time(r.time_s)]
            for r in self.rows
        ]
        times = [r.time_s for r in self.rows if r.time_s is not None]
        total = [
            "total", "", *(str(sum(getattr(r, k) for r in self.rows))
                           for k in ("rooms", "triangles", "lights", "scene_points", "queries")),
        ]
        if refs:
            pt_times = [r.pt_s for r in self.rows if r.pt_s is not None]
            total += [str(sum(r.dropped or 0 for r in self.rows)), "", "", "", "",
                      str(sum(r.views or 0 for r in self.rows)), str(sum(r.view_queries or 0 for r in self.rows)), "",
                      fmt_time(sum(pt_times) if pt_times else None)]
        total += [fmt_time(sum(times) if times else None)]
        grid = [header, *body, total]
        widths = [max(len(row[c]) for row in grid) for c in range(len(header))]

        def line(row: list[str]) -> str:
            cells = [row[c].ljust(widths[c]) if c < 2 else row[c].rjust(widths[c]) for c in range(len(row))]
            return "  ".join(cells).rstrip()

        rule = "  ".join("-" * w for w in widths)
        return "\n".join([line(header), rule, *(line(r) for r in body), rule, line(total)])


def _reference_columns(meta: SceneMeta) -> dict:
    ref = meta.references
    if ref is None:
        return {}
    target = (ref.get("split_settings") or ref.get("settings") or {}).get("target_rel_error")
    return {"dropped": int(sum(ref.get("dropped", {}).values())), "spp_median": ref.get("spp_median"),
            "target_rel_error": target, "rel_error_median": ref.get("rel_error_median"),
            "rel_error_p95": ref.get("rel_error_p95")}


def _view_columns(meta: SceneMeta, run: SceneRun | None) -> dict:
    if meta.references is None:
        return {}
    out = summarize_views(meta.views)
    timings = (run.views if run is not None else None) or []
    out["pt_s"] = round(sum(v.get("path_traced_s", 0.0) for v in timings), 4) if run is not None and \
        run.views is not None else None
    return out


# --- the dataset -------------------------------------------------------------------------------


def _build_manifest(layout: DatasetLayout, preset, seed: int, references: bool, plan: list[PlannedScene],
                    metas: dict[str, SceneMeta]) -> Manifest:
    splits: dict[str, list[str]] = {}
    files: dict[str, str] = {}
    for p in plan:
        splits.setdefault(p.split, []).append(p.scene_id)
        meta = metas[p.scene_id]
        for name, rec in meta.files.items():
            files[DatasetLayout.relative_scene_file(p.scene_id, name)] = rec.sha256
        files[DatasetLayout.relative_scene_file(p.scene_id, META_NAME)] = sha256_file(
            layout.scene_file(p.scene_id, META_NAME)
        )
    return Manifest(
        format_version=FORMAT_VERSION,
        gi_bench_version=__version__,
        preset=preset.name,
        preset_config=plain(preset.to_dict()),
        seed=int(seed),
        num_scenes=len(plan),
        splits=splits,
        files=dict(sorted(files.items())),
        ground_truth="included" if references else "none",
        views={p.scene_id: [v["view_id"] for v in metas[p.scene_id].views]
               for p in plan if metas[p.scene_id].views},
        references={split: references_summary(dataclasses.asdict(preset.settings(split)),
                                              [metas[sid].references for sid in ids])
                    for split, ids in splits.items()} if references else {},
    )


def _refuse_differences(root: Path, differences: list[str]) -> None:
    raise UsageError(
        f"--out {str(root)!r} holds a different dataset: {'; '.join(differences)}; "
        "pass --overwrite to replace it, or choose another --out"
    )


class _RunLogWriter:
    def __init__(self, layout: DatasetLayout, record: RunRecord) -> None:
        self.path = layout.run_log_path
        try:
            self.log = RunLog.load(self.path)
        except UsageError:
            # run.json holds no content; a damaged one is set aside, not fatal.
            os.replace(self.path, self.path.with_name(f"{RUN_LOG_NAME}.damaged-{new_token()}"))
            self.log = RunLog()
        # We hold the folder's lock, so a run still marked running was killed.
        for old in self.log.runs:
            if old.status == "running":
                old.status = "aborted"
        self.log.runs.append(record)
        self.last = 0.0

    def write(self, force: bool = True) -> None:
        now = time.monotonic()
        if force or now - self.last >= RUN_LOG_INTERVAL_S:
            atomic_write_text(self.path, self.log.to_json())
            self.last = now


def generate_dataset(config: GenerateConfig, progress: Progress | None = None) -> GenerateReport:
    """Generate (or resume, or with `overwrite` regenerate) the dataset `config` describes.

    Checks everything before it creates anything: the arguments, that `config.out` can be
    written, and that it holds no other dataset. Raises `UsageError` for any of those.
    """
    preset, plan = plan_scenes(config)
    layout = DatasetLayout(config.out)
    problem = check_writable_location(layout.root)
    if problem:
        raise UsageError(problem)
    identity = dataset_identity(preset, config.seed, config.references)
    state = inspect_existing(layout, identity, plan)
    if state.differences and not config.overwrite:
        _refuse_differences(layout.root, state.differences)
    if config.references and config.render_device != "auto" and config.dask_address is None:
        # the workers run on this machine: a device it lacks fails here, before anything is written
        from gi_bench.render.backend import load_mitsuba

        load_mitsuba(config.render_device)
    executor = make_executor(config.executor, config.workers, **config.executor_options())
    progress = progress if progress is not None else auto_progress()

    t0 = time.perf_counter()
    try:
        executor.start()  # e.g. reach the Dask scheduler: fails before anything is written
        layout.root.mkdir(parents=True, exist_ok=True)
    except BaseException:
        executor.close(cancel=True)
        raise
    # (closing twice is harmless: the inner `with executor` closes it after the last scene)
    with executor, DirectoryLock(layout.lock_path):
        # Again under the lock: another process may have written meanwhile.
        state = inspect_existing(layout, identity, plan)
        if state.differences and not config.overwrite:
            _refuse_differences(layout.root, state.differences)
        record = RunRecord(
            run_id=new_token(), started_utc=utc_now(), finished_utc=None, status="running",
            host=socket.gethostname(), pid=os.getpid(), executor=config.executor, workers=int(config.workers),
            preset=preset.name, seed=int(config.seed), num_scenes=len(plan), overwrite=bool(config.overwrite),
            gi_bench_version=__version__,
        )
        run_log = _RunLogWriter(layout, record)
        try:
            if config.overwrite:
                layout.manifest_path.unlink(missing_ok=True)
                discard(layout.scenes_dir)
                state = ExistingState()
            for scratch in layout.scratch_entries():
                discard(scratch)
            for sid in state.damaged:
                discard(layout.scene_dir(sid))
            todo = [p for p in plan if p.scene_id not in state.complete]
            if todo:
                layout.manifest_path.unlink(missing_ok=True)
            layout.scenes_dir.mkdir(exist_ok=True)
            run_log.write()

            skipped = [p.scene_id for p in plan if p.scene_id in state.complete]
            for sid in skipped:
                record.scenes[sid] = SceneRun("skipped", 0.0)
            metas = dict(state.complete)
            progress.start(len(plan), skipped)
            done = len(skipped)
            # Tasks may run in other processes or on other machines (with another cwd).
            task_config = dataclasses.replace(config, out=layout.root.absolute())
            with executor:
                tasks = [(task_config, p.split, p.index) for p in todo]
                for _, result in executor.map_unordered(generate_scene_task, tasks):
                    metas[result.scene_id] = result.meta
                    record.scenes[result.scene_id] = SceneRun("generated", round(result.wall_s, 4),
                                                             references=result.reference_timing,
                                                             views=result.view_timing,
                                                             started_utc=result.started_utc,
                                                             finished_utc=result.finished_utc,
                                                             worker=result.worker, renderer=result.renderer)
                    done += 1
                    progress.scene_done(result.scene_id, "generated", result.wall_s, done, len(plan))
                    run_log.write(force=False)
            # Every task has finished; scratch left now is from workers that died mid-scene.
            for leftover in layout.scratch_entries():
                discard(leftover)

            manifest = _build_manifest(layout, preset, config.seed, config.references, plan, metas)
            atomic_write_text(layout.manifest_path, manifest.to_json())
            wall = time.perf_counter() - t0
            record.status, record.finished_utc, record.wall_s = "completed", utc_now(), round(wall, 4)
            run_log.write()
        except KeyboardInterrupt:
            record.status, record.finished_utc = "interrupted", utc_now()
            run_log.write()
            progress.close()
            raise
        except BaseException:
            record.status, record.finished_utc = "failed", utc_now()
            run_log.write()
            progress.close()
            raise

    times = run_log.log.scene_times()
    runs = run_log.log.latest_generated()
    rows = [
        SceneRow(
            scene_id=p.scene_id, split=p.split, rooms=metas[p.scene_id].rooms,
            triangles=metas[p.scene_id].triangles, lights=metas[p.scene_id].num_lights,
            scene_points=metas[p.scene_id].scene_points.count,
            queries=(metas[p.scene_id].references or {}).get("queries_kept", metas[p.scene_id].queries.count),
            time_s=times.get(p.scene_id), **_reference_columns(metas[p.scene_id]),
            **_view_columns(metas[p.scene_id], runs.get(p.scene_id)),
        )
        for p in plan
    ]
    report = GenerateReport(
        out=layout.root, preset=preset.name, seed=int(config.seed), rows=rows,
        generated=len(todo), skipped=len(skipped), wall_s=time.perf_counter() - t0,
    )
    progress.finish(report)
    return report


__all__ = [
    "GenerateConfig",
    "GenerateReport",
    "SceneResult",
    "SceneRow",
    "generate_dataset",
    "generate_scene_task",
    "inspect_existing",
]
