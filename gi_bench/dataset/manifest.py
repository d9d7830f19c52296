"""Typed, versioned JSON records of a dataset folder.

- `Manifest` (``DIR/manifest.json``): what the dataset is (format and gi-bench versions,
  preset name and full config, seed, splits), the sha256 of every content file, and
  ``inputs_sha256``, one sha256 over the inputs a model sees (`inputs_sha256`): the identity
  submissions name, the same on every machine that regenerates the dataset (references may
  differ between machines within their error bars, so the manifest's own sha256 may not). It
  holds nothing about how or when it was made, so two runs of the same (preset, seed, scenes)
  produce byte-identical manifests.
- `SceneMeta` (``DIR/scenes/<scene_id>/meta.json``): content statistics of one scene and
  the sha256 and size of its other files (what lets a rerun recognise a complete scene
  without hashing it again).
- `RunLog` (``DIR/run.json``): one `RunRecord` per run of `generate`: dates, host, worker
  count, per-scene wall times. Not content; never hashed.

Every record has `to_json()` (sorted keys, so the bytes are reproducible), `from_json()`
(raises `UsageError` when the text is not such a record at all) and `validate()`, which
returns every problem found, not just the first.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import statistics
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gi_bench.dataset.layout import (
    GROUND_TRUTH_NAME,
    META_NAME,
    QUERIES_NAME,
    SCENE_FILES,
    SCENE_POINTS_NAME,
    SCENE_USD_NAME,
    SCENES_DIR_NAME,
    DatasetLayout,
    expected_view_files,
    is_scratch_name,
    is_view_id,
    parse_scene_id,
    scene_id,
)
from gi_bench.dataset.schema import FORMAT_VERSION
from gi_bench.errors import UsageError
from gi_bench.files import sha256_file

MANIFEST_KIND = "gi-bench-dataset"
RUN_LOG_KIND = "gi-bench-run-log"
RUN_LOG_VERSION = "1"
SPLIT_NAMES: tuple[str, ...] = ("train", "val", "test")
GROUND_TRUTH_STATES: tuple[str, ...] = ("included", "none", "withheld")
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys, two-space indent and a final newline; NaN/inf are refused."""
    return json.dumps(obj, sort_keys=True, indent=2, allow_nan=False) + "\n"


def plain(obj: Any) -> Any:
    """`obj` as JSON would give it back (tuples become lists), for comparisons."""
    return json.loads(json.dumps(obj))


def _read_text(path: Path, fix: str) -> str:
    """A record file's text, or a one-line `UsageError` naming the file and the fix."""
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read {str(path)!r} ({exc}); {fix}") from None


def _load_object(text: str, what: str, source: str) -> dict:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UsageError(f"{source} is not valid JSON ({exc}); regenerate the {what}") from None
    except (ValueError, RecursionError) as exc:  # an integer too long to parse, nesting too deep
        raise UsageError(f"{source} is not a readable {what} ({type(exc).__name__}: {str(exc)[:120]}); "
                         f"regenerate the {what}") from None
    if not isinstance(data, dict):
        raise UsageError(f"{source} is not a {what} (not a JSON object); regenerate it")
    return data


def _take(cls, data: dict, what: str, source: str, defaults: dict | None = None):
    names = [f.name for f in dataclasses.fields(cls)]
    defaults = defaults or {}
    missing = [n for n in names if n not in data and n not in defaults]
    if missing:
        raise UsageError(f"{source} is not a {what}: missing {', '.join(missing)}; regenerate it")
    return cls(**{n: data.get(n, defaults.get(n)) for n in names})


# the files of a scene that a model sees (no references: ground truth and views are left out)
INPUT_FILE_NAMES: tuple[str, ...] = (SCENE_USD_NAME, SCENE_POINTS_NAME, QUERIES_NAME)


def inputs_sha256(files: Any, splits: Any) -> str | None:
    """The dataset identity that holds across machines: sha256 of the UTF-8 text of one line
    ``<sha256>  <path>\n`` (sha256sum's format) per input file ``scenes/<scene_id>/<name>``
    (`INPUT_FILE_NAMES`) of every scene that `splits` lists, in byte order of the path, with the
    sha256 that `files` (a manifest's ``files``) records. None when `files` or `splits` is
    malformed or lacks an input's hash."""
    if not isinstance(files, dict) or not isinstance(splits, dict):
        return None
    ids = [sid for v in splits.values() if isinstance(v, list) for sid in v]
    if not all(isinstance(sid, str) for sid in ids) or any(not isinstance(v, list) for v in splits.values()):
        return None
    lines = []
    for rel in sorted({DatasetLayout.relative_scene_file(sid, name) for sid in ids for name in INPUT_FILE_NAMES}):
        digest = files.get(rel)
        if not isinstance(digest, str) or not _HEX64.match(digest):
            return None
        lines.append(f"{digest}  {rel}\n")
    return hashlib.sha256("".join(lines).encode("utf-8")).hexdigest()


REFERENCE_SUMMARY_KEYS: tuple[str, ...] = ("settings", "scenes", "queries", "samples", "rel_error_median",
                                           "rel_error_p95", "rel_error_p95_max")


def references_summary(settings: dict, scene_references: list[dict]) -> dict:
    """One split's entry of `Manifest.references`: the settings its scenes were rendered at and,
    over its scenes' ``meta.json`` reference statistics, the surface queries with references, the
    samples they took, the median of the scenes' median relative standard errors, the median and
    the largest of their 95th percentiles."""
    p95 = [float(r["rel_error_p95"]) for r in scene_references]
    return {
        "settings": dict(settings),
        "scenes": len(scene_references),
        "queries": int(sum(int(r["queries_kept"]) for r in scene_references)),
        "samples": int(sum(int(r["spp_total"]) for r in scene_references)),
        "rel_error_median": float(statistics.median(float(r["rel_error_median"]) for r in scene_references))
        if scene_references else 0.0,
        "rel_error_p95": float(statistics.median(p95)) if p95 else 0.0,
        "rel_error_p95_max": max(p95) if p95 else 0.0,
    }


@dataclass
class Manifest:
    """The content description of a dataset folder."""

    format_version: str
    gi_bench_version: str
    preset: str
    preset_config: dict
    seed: int
    num_scenes: int
    splits: dict[str, list[str]]
    files: dict[str, str]  # POSIX path relative to the dataset root -> sha256 hex
    kind: str = MANIFEST_KIND
    # "included": every scene has ground_truth.parquet; "none": made with --no-references;
    # "withheld": references were rendered but `gi-bench publish` left them out
    ground_truth: str = "none"
    # {scene_id: [view_id, ...]}: the views each scene has (scenes without views are not
    # listed); each view's files are `expected_view_files` of the ground-truth state
    views: dict[str, list[str]] = field(default_factory=dict)
    # {split: summary}: per split with references, the settings its scenes were rendered at and
    # the noise they reached (`references_summary`); empty without references
    references: dict[str, dict] = field(default_factory=dict)
    # `inputs_sha256(files, splits)`: filled in when not given, so manifests written before it
    # existed get it on read; None when `files` lacks an input's hash
    inputs_sha256: str | None = None
    # {split: inputs_sha256 of that split's scenes alone}: what a submission for the split names, so
    # that a dataset of one split (`generate --split`) and a full one agree on it; filled in like
    # inputs_sha256 (splits whose hashes are missing are left out)
    split_inputs_sha256: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.inputs_sha256 is None:
            self.inputs_sha256 = inputs_sha256(self.files, self.splits)
        if not self.split_inputs_sha256:
            self.split_inputs_sha256 = self._split_inputs()

    def _split_inputs(self) -> dict[str, str]:
        if not isinstance(self.splits, dict):
            return {}
        out = {}
        for split, ids in sorted(self.splits.items()):
            digest = inputs_sha256(self.files, {split: ids}) if ids else None
            if digest is not None:
                out[split] = digest
        return out

    def to_json(self) -> str:
        return canonical_json(plain(dataclasses.asdict(self)))

    @classmethod
    def from_json(cls, text: str, source: str = "manifest.json") -> Manifest:
        data = _load_object(text, "gi-bench manifest", source)
        return _take(cls, data, "gi-bench manifest", source,
                     defaults={"kind": None, "ground_truth": "none", "views": {}, "references": {},
                               "inputs_sha256": None, "split_inputs_sha256": {}})

    @classmethod
    def load(cls, path: str | Path) -> Manifest:
        path = Path(path)
        return cls.from_json(_read_text(path, "check the dataset path"), source=str(path))

    def scene_ids(self) -> list[str]:
        return [sid for split in SPLIT_NAMES for sid in self.splits.get(split, [])]

    def validate(self, root: str | Path | None = None) -> list[str]:
        """Every problem of this manifest; with `root`, also of the files on disk.

        With `root` every listed file must exist and match its sha256, and every content
        file under scenes/ must be listed (scratch dot-names are ignored).
        """
        problems: list[str] = []
        if self.kind != MANIFEST_KIND:
            problems.append(f"kind is {self.kind!r}, expected {MANIFEST_KIND!r}")
        if self.format_version != FORMAT_VERSION:
            problems.append(
                f"format version {self.format_version!r} is not the one this gi-bench writes ({FORMAT_VERSION!r})"
            )
        if not isinstance(self.gi_bench_version, str) or not self.gi_bench_version:
            problems.append("gi_bench_version must be a non-empty string")
        if not isinstance(self.preset, str) or not self.preset:
            problems.append("preset must be a non-empty string")
        if not isinstance(self.preset_config, dict):
            problems.append("preset_config must be an object")
        elif self.preset_config.get("name") != self.preset:
            problems.append(f"preset_config names preset {self.preset_config.get('name')!r}, not {self.preset!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            problems.append(f"seed must be an integer >= 0, got {self.seed!r}")

        listed: list[str] = []
        if not isinstance(self.splits, dict):
            problems.append("splits must be an object {split: [scene_id, ...]}")
        else:
            for split, ids in sorted(self.splits.items()):
                if split not in SPLIT_NAMES:
                    problems.append(f"unknown split {split!r}; expected one of {', '.join(SPLIT_NAMES)}")
                if not isinstance(ids, list):
                    problems.append(f"split {split!r} must list scene ids")
                    continue
                for sid in ids:
                    parsed = parse_scene_id(sid) if isinstance(sid, str) else None
                    if parsed is None:
                        problems.append(f"split {split!r} lists {sid!r}, which is not a scene id")
                    elif parsed[0] != split:
                        problems.append(f"scene {sid!r} is listed under split {split!r}")
                    listed.append(sid)
            dupes = sorted({s for s in listed if listed.count(s) > 1})
            if dupes:
                problems.append(f"scene ids listed more than once: {', '.join(dupes)}")
        if isinstance(self.num_scenes, int) and not isinstance(self.num_scenes, bool):
            if self.num_scenes != len(listed):
                problems.append(f"num_scenes is {self.num_scenes} but splits list {len(listed)} scenes")
        else:
            problems.append(f"num_scenes must be an integer, got {self.num_scenes!r}")

        if not isinstance(self.files, dict):
            problems.append("files must be an object {relative path: sha256}")
            return problems
        for rel, digest in sorted(self.files.items()):
            parts = rel.split("/") if isinstance(rel, str) else []
            if not parts or rel.startswith("/") or ".." in parts or "\\" in rel:
                problems.append(f"file path {rel!r} is not a relative POSIX path inside the dataset")
            if not isinstance(digest, str) or not _HEX64.match(digest):
                problems.append(f"sha256 of {rel!r} is not 64 lowercase hex digits: {digest!r}")
        if self.ground_truth not in GROUND_TRUTH_STATES:
            problems.append(f"ground_truth is {self.ground_truth!r}, expected one of {', '.join(GROUND_TRUTH_STATES)}")
        names = SCENE_FILES + ((GROUND_TRUTH_NAME,) if self.ground_truth == "included" else ())
        expected = {DatasetLayout.relative_scene_file(sid, name) for sid in listed for name in names}
        views = self.views if isinstance(self.views, dict) else {}
        if not isinstance(self.views, dict):
            problems.append("views must be an object {scene_id: [view_id, ...]}")
        for sid, vids in sorted(views.items()):
            if sid not in listed:
                problems.append(f"views lists scene {sid!r}, which no split lists")
            if not isinstance(vids, list) or not all(is_view_id(v) for v in vids) or len(set(vids)) != len(vids):
                problems.append(f"views of {sid!r} must be distinct view ids like 'view_00', got {vids!r}")
                continue
            if self.ground_truth == "none" and vids:
                problems.append(f"scene {sid!r} has views but ground_truth is 'none' (views are references)")
            expected |= {DatasetLayout.relative_scene_file(sid, name) for name in
                         expected_view_files(vids, ground_truth=self.ground_truth == "included",
                                             path_traced=self._path_traced(sid))}
        problems.extend(self._check_references(listed))
        computed = inputs_sha256(self.files, self.splits)
        if computed is not None and self.inputs_sha256 != computed:
            problems.append(f"inputs_sha256 is {self.inputs_sha256!r} but the inputs' hashes in files give {computed}")
        if self.split_inputs_sha256 != self._split_inputs():
            problems.append("split_inputs_sha256 does not match the inputs' hashes in files")
        for rel in sorted(expected - set(self.files)):
            problems.append(f"no sha256 for {rel}")
        for rel in sorted(set(self.files) - expected):
            problems.append(f"{rel} is not a file of a listed scene")

        if root is not None:
            problems.extend(self._check_files(Path(root)))
        return problems

    def _check_references(self, listed: list[str]) -> list[str]:
        refs = self.references
        if not isinstance(refs, dict):
            return ["references must be an object {split: summary}"]
        problems = []
        if self.ground_truth == "none" and refs:
            problems.append("references summarizes splits but ground_truth is 'none'")
        splits = self.splits if isinstance(self.splits, dict) else {}
        for split, summary in sorted(refs.items()):
            if split not in splits:
                problems.append(f"references summarizes split {split!r}, which splits does not list")
                continue
            missing = [k for k in REFERENCE_SUMMARY_KEYS if not isinstance(summary, dict) or k not in summary]
            if missing:
                problems.append(f"references of split {split!r} lacks {', '.join(missing)}")
            elif summary["scenes"] != len(splits[split]):
                problems.append(f"references of split {split!r} counts {summary['scenes']!r} scenes, "
                                f"splits lists {len(splits[split])}")
        return problems

    def _path_traced(self, sid: str) -> bool:
        """Whether the views of scene `sid` have path-traced images: its split's ``view_pt_spp`` (the preset's,
        or the split's override) is positive."""
        config = self.preset_config
        if not isinstance(config, dict):
            return True
        parsed = parse_scene_id(sid)
        overrides = config.get("split_settings") or {}
        split = overrides.get(parsed[0], {}) if parsed is not None and isinstance(overrides, dict) else {}
        value = split.get("view_pt_spp", config.get("view_pt_spp", 1)) if isinstance(split, dict) else 1
        return int(value or 0) > 0

    def _check_files(self, root: Path) -> list[str]:
        problems: list[str] = []
        for rel, digest in sorted(self.files.items()):
            path = root / rel
            if not path.is_file():
                problems.append(f"{rel} is missing")
                continue
            actual = sha256_file(path)
            if actual != digest:
                problems.append(f"{rel} has sha256 {actual}, manifest says {digest} (file changed)")
        scenes = root / SCENES_DIR_NAME
        if scenes.is_dir():
            for scene_dir in sorted(scenes.iterdir()):
                if is_scratch_name(scene_dir.name):
                    continue
                if not scene_dir.is_dir():
                    problems.append(f"{SCENES_DIR_NAME}/{scene_dir.name} is not a scene folder")
                    continue
                for p in sorted(scene_dir.rglob("*")):
                    rel = p.relative_to(root).as_posix()
                    if p.is_file() and rel not in self.files:
                        problems.append(f"{rel} is on disk but not in the manifest")
        return problems


@dataclass
class FileRecord:
    sha256: str
    bytes: int


@dataclass
class PointStats:
    """How a point set was drawn: `count` kept of `drawn` candidates, `rejected` dropped;
    `on_meshes` / `on_lights`: how many of the kept points lie on meshes / light surfaces."""

    count: int
    drawn: int
    rejected: int
    on_meshes: int
    on_lights: int


@dataclass
class SceneMeta:
    """Content statistics of one scene folder (no timings, hosts or dates)."""

    scene_id: str
    split: str
    index: int
    preset: str
    seed: int
    gi_bench_version: str
    format_version: str
    rooms: int
    triangles: int
    meshes: int
    lights: dict[str, int]  # by kind
    emissive_meshes: int
    any_glossy: bool
    bounds: dict[str, list[float]]  # {"min": [x, y, z], "max": [x, y, z]}
    scene_points: PointStats
    queries: PointStats
    room_lights: list[dict]  # [{"room", "kind", "lights_on", "lights"}]
    files: dict[str, FileRecord]  # every scene file but meta.json itself
    # reference statistics (queries dropped by the probe check per reason, samples, noise,
    # settings, renderer); None when made with --no-references. "withheld": True after publish.
    references: dict | None = None
    # one record per view (`gi_bench.pipeline.views.view_meta`: view_id, view_index,
    # resolution, queries kept, query-id range, pixels by class, path-traced spp, file
    # names); None when made with --no-references
    views: list[dict] | None = None

    def to_json(self) -> str:
        return canonical_json(plain(dataclasses.asdict(self)))

    @classmethod
    def from_json(cls, text: str, source: str = META_NAME) -> SceneMeta:
        data = _load_object(text, "gi-bench scene meta", source)
        meta = _take(cls, data, "gi-bench scene meta", source, defaults={"references": None, "views": None})
        try:
            meta.scene_points = PointStats(**meta.scene_points)
            meta.queries = PointStats(**meta.queries)
            meta.files = {k: FileRecord(**v) for k, v in meta.files.items()}
        except (TypeError, AttributeError) as exc:
            raise UsageError(f"{source} has malformed point or file records ({exc}); regenerate the scene") from None
        return meta

    @classmethod
    def load(cls, path: str | Path) -> SceneMeta:
        path = Path(path)
        return cls.from_json(_read_text(path, "regenerate the scene"), source=str(path))

    @property
    def num_lights(self) -> int:
        return int(sum(self.lights.values()))

    def validate(self) -> list[str]:
        problems: list[str] = []
        if self.format_version != FORMAT_VERSION:
            problems.append(f"format version {self.format_version!r} is not {FORMAT_VERSION!r}")
        if self.split not in SPLIT_NAMES:
            problems.append(f"unknown split {self.split!r}")
        if not isinstance(self.index, int) or self.index < 0:
            problems.append(f"index must be an integer >= 0, got {self.index!r}")
        elif self.split in SPLIT_NAMES and scene_id(self.split, self.index) != self.scene_id:
            problems.append(f"scene_id {self.scene_id!r} does not match split {self.split!r} index {self.index}")
        for name in ("rooms", "triangles", "meshes", "emissive_meshes"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 0:
                problems.append(f"{name} must be an integer >= 0, got {value!r}")
        for label, stats in (("scene_points", self.scene_points), ("queries", self.queries)):
            if (stats.count < 0 or stats.drawn < stats.count or stats.rejected < 0
                    or stats.on_meshes + stats.on_lights != stats.count):
                problems.append(f"{label} counts are inconsistent: {stats}")
        expected = set(SCENE_FILES) - {META_NAME}
        withheld = self.references is not None and bool(self.references.get("withheld", False))
        if self.references is not None and not withheld:
            expected.add(GROUND_TRUTH_NAME)
        if self.views is not None:
            if self.references is None:
                problems.append("views are listed but there are no references (views are part of them)")
            if not isinstance(self.views, list):
                problems.append("views must be a list of view records")
            else:
                for k, view in enumerate(self.views):
                    vid = view.get("view_id") if isinstance(view, dict) else None
                    if not is_view_id(vid) or view.get("view_index") != k:
                        problems.append(f"view record {k} must have view_id like 'view_00' and view_index {k}")
                        continue
                    expected |= expected_view_files([vid], ground_truth=not withheld,
                                                    path_traced=bool(view.get("path_traced", True)))
        if set(self.files) != expected:
            problems.append(f"files must describe exactly {', '.join(sorted(expected))}")
        for name, rec in self.files.items():
            if not _HEX64.match(str(rec.sha256)):
                problems.append(f"sha256 of {name} is not 64 lowercase hex digits")
            if not isinstance(rec.bytes, int) or rec.bytes < 0:
                problems.append(f"size of {name} must be an integer >= 0")
        return problems


@dataclass
class SceneRun:
    """What one run did with one scene."""

    status: str  # "generated" | "skipped"
    wall_s: float
    references: dict | None = None  # {"seconds", "paths", "paths_per_s"} of the Mitsuba references
    # per view: raster_s, ground_truth_s, path_traced_s, pt_spp, pixels, ... (what the pipeline records per view)
    views: list[dict] | None = None
    # when the task began and ended on the worker's clock, and which process ran it ("host:pid");
    # absent from run logs written before 2026-12-16 and for skipped scenes
    started_utc: str | None = None
    finished_utc: str | None = None
    worker: str | None = None
    # the renderer the worker ran (variant, versions, device with its CPU or GPU name, libLLVM,
    # threads): host facts that content files leave out; absent from older run logs and without references
    renderer: dict | None = None


@dataclass
class RunRecord:
    """One invocation of generate: everything that is not content."""

    run_id: str
    started_utc: str
    finished_utc: str | None
    status: str  # "running" | "completed" | "failed" | "interrupted" (Ctrl-C) | "aborted" (killed)
    host: str
    pid: int
    executor: str
    workers: int
    preset: str
    seed: int
    num_scenes: int
    overwrite: bool
    gi_bench_version: str
    wall_s: float | None = None
    scenes: dict[str, SceneRun] = field(default_factory=dict)


@dataclass
class RunLog:
    """The run records of a dataset folder, oldest first."""

    runs: list[RunRecord] = field(default_factory=list)
    kind: str = RUN_LOG_KIND
    version: str = RUN_LOG_VERSION

    def to_json(self) -> str:
        return canonical_json(plain(dataclasses.asdict(self)))

    @classmethod
    def from_json(cls, text: str, source: str = "run.json") -> RunLog:
        data = _load_object(text, "gi-bench run log", source)
        log = _take(cls, data, "gi-bench run log", source, defaults={"kind": None, "version": None})
        try:
            runs = []
            for raw in log.runs:
                rec = _take(RunRecord, raw, "run record", source, defaults={"wall_s": None, "scenes": {}})
                rec.scenes = {k: SceneRun(**v) for k, v in rec.scenes.items()}
                runs.append(rec)
        except (TypeError, AttributeError) as exc:
            raise UsageError(f"{source} has malformed run records ({exc}); delete it (it holds no content)") from None
        log.runs = runs
        return log

    @classmethod
    def load(cls, path: str | Path) -> RunLog:
        """The run log at `path`; an empty one when the file is missing."""
        path = Path(path)
        if not path.exists():
            return cls()
        return cls.from_json(_read_text(path, "delete it (it holds no content)"), source=str(path))

    def validate(self) -> list[str]:
        problems: list[str] = []
        if self.kind != RUN_LOG_KIND:
            problems.append(f"kind is {self.kind!r}, expected {RUN_LOG_KIND!r}")
        if self.version != RUN_LOG_VERSION:
            problems.append(f"run log version {self.version!r} is not {RUN_LOG_VERSION!r}")
        for k, rec in enumerate(self.runs):
            if rec.status not in ("running", "completed", "failed", "interrupted", "aborted"):
                problems.append(f"run {k}: unknown status {rec.status!r}")
            for sid, sr in rec.scenes.items():
                if sr.status not in ("generated", "skipped"):
                    problems.append(f"run {k}: scene {sid}: unknown status {sr.status!r}")
        return problems

    def latest_generated(self) -> dict[str, SceneRun]:
        """The record of the latest run that generated each scene."""
        out: dict[str, SceneRun] = {}
        for rec in self.runs:
            for sid, sr in rec.scenes.items():
                if sr.status == "generated":
                    out[sid] = sr
        return out

    def scene_times(self) -> dict[str, float]:
        """Wall seconds of the latest run that generated each scene."""
        out: dict[str, float] = {}
        for rec in self.runs:
            for sid, sr in rec.scenes.items():
                if sr.status == "generated":
                    out[sid] = float(sr.wall_s)
        return out
