"""Torch-side reading of a gi-bench dataset split: per-step batches of scenes and query chunks.

`TrainBatches.batch(step)` returns what one training step of one (DDP) rank consumes: a list
of `SceneBatch` (scene points [N, 12], a chunk of query points [q, 9], their ground-truth
irradiance [q, 3]). Which scenes and which queries a step gets is a pure function of
(seed, step), never of the history, so a resumed run sees exactly the batches the
uninterrupted run would have seen, and the data of a step is the same whatever the number
of ranks:

- the train scenes are visited in epochs; epoch e is a permutation of the split seeded by
  (seed, e); global step k takes the `scenes_per_step` consecutive slots starting at
  k·scenes_per_step of that endless sequence;
- rank r of W takes the slots j with j mod W == r, so ranks read disjoint scenes within a
  step and, over an epoch, every scene is read by exactly one rank;
- the queries of slot j of step k are drawn without replacement, seeded by (seed, k, j)
  (a scene with fewer queries than asked gives all of them, shuffled).

Which queries: by default only the sampled surface queries (rows with `view_id` == -1, or every
row when the column is absent). View raster rows (view_id >= 0, one per pixel of a camera) are
skipped: they are camera-dependent, concentrated on the surfaces one view sees, and are what the
benchmark scores images on, while the published model trains on queries spread uniformly over
all surfaces. ``include_views=True`` (``gi-bench train --include-views``) adds them to the pool.
Evaluation (`eval_scenes`) uses the surface queries unless asked otherwise. Memory stays light: one
scene's arrays are read at a time into a small LRU cache (`cache_scenes`).
`StepStream` wraps the batches as an `IterableDataset` for a `DataLoader` with worker
processes (workers take steps round-robin, which the DataLoader hands out in step order).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import torch

from gi_bench.dataset.align import align_query_ids
from gi_bench.dataset.io import read_ground_truth, read_queries, read_scene_points
from gi_bench.dataset.layout import GROUND_TRUTH_NAME, QUERIES_NAME, SCENE_POINTS_NAME, DatasetLayout
from gi_bench.dataset.manifest import SPLIT_NAMES, Manifest
from gi_bench.errors import UsageError

_STREAM_SCENES = 0
_STREAM_QUERIES = 1
_STREAM_EVAL = 2
EVAL_SEED = 20240  # fixed, so that evaluation subsets are the same for every training run


@dataclass
class SplitInfo:
    """A dataset folder's manifest and the scene ids of one split."""

    root: Path
    split: str
    manifest: Manifest
    manifest_sha256: str
    scene_ids: list[str]

    def hashes(self) -> dict:
        """The dataset's hashes for submission and results records: ``manifest_sha256`` (this copy's
        manifest.json bytes) and ``inputs_sha256`` (what a model sees of this split's scenes, the same on
        every machine that regenerates them and in a dataset of this split alone; left out when the
        manifest lacks an input's hash)."""
        out = {"manifest_sha256": self.manifest_sha256}
        digest = self.manifest.split_inputs_sha256.get(self.split)
        if digest is not None:
            out["inputs_sha256"] = digest
        return out

    def identity(self) -> dict:
        """What identifies the data a model was trained on (for the checkpoint's `training` record)."""
        return {"path": str(self.root), **self.hashes(), "preset": self.manifest.preset,
                "seed": self.manifest.seed, "num_scenes": self.manifest.num_scenes,
                "format_version": self.manifest.format_version}


def open_split(root: str | Path, split: str, require_ground_truth: bool = True, purpose: str = "train on") -> SplitInfo:
    """The scenes of `split` of the dataset at `root`, checked enough to train on or evaluate (the manifest is read,
    the scene files are not hashed). `purpose` words the fix of a missing ground truth ("train on", "score", ...)."""
    root = Path(root).expanduser().absolute()
    layout = DatasetLayout(root)
    if not root.is_dir():
        raise UsageError(f"dataset folder {str(root)!r} does not exist; make one with gi-bench generate --out DIR")
    if not layout.manifest_path.is_file():
        raise UsageError(f"{str(root)!r} has no manifest.json, so it is not a gi-bench dataset; "
                         "make one with gi-bench generate --out DIR")
    raw = layout.manifest_path.read_bytes()
    manifest = Manifest.from_json(raw.decode("utf-8", errors="replace"), source=str(layout.manifest_path))
    if split not in SPLIT_NAMES:
        raise UsageError(f"unknown split {split!r}; choose one of {', '.join(SPLIT_NAMES)}")
    ids = manifest.splits.get(split) if isinstance(manifest.splits, dict) else None
    if not ids:
        have = ", ".join(sorted(s for s, v in (manifest.splits or {}).items() if v)) if isinstance(
            manifest.splits, dict) else ""
        raise UsageError(f"dataset {str(root)!r} has no {split} scenes (it has: {have or 'none'}); choose one of "
                         "those splits or generate more scenes (gi-bench generate --num-scenes N)")
    if require_ground_truth and manifest.ground_truth != "included":
        why = ("its references were withheld by gi-bench publish" if manifest.ground_truth == "withheld"
               else "it was generated with --no-references")
        raise UsageError(f"dataset {str(root)!r} has no ground truth ({why}); {purpose} a dataset generated "
                         "with references")
    return SplitInfo(root=root, split=split, manifest=manifest,
                     manifest_sha256=hashlib.sha256(raw).hexdigest(), scene_ids=list(ids))


@dataclass
class SceneArrays:
    """One scene's arrays: scene points [N, 12], queries [M, 9] with ids [M], irradiance/stderr [M, 3]."""

    scene_id: str
    scene_points: np.ndarray
    query_id: np.ndarray
    queries: np.ndarray
    irradiance: np.ndarray | None
    stderr: np.ndarray | None


def _surface_rows(path: Path) -> np.ndarray | None:
    """Boolean mask of the sampled surface queries (view_id == -1), or None when there is no view_id column."""
    if "view_id" not in pq.read_schema(path).names:
        return None
    view_id = pq.read_table(path, columns=["view_id"]).column("view_id").to_numpy(zero_copy_only=False)
    return np.asarray(view_id) < 0


def load_scene(root: str | Path, sid: str, ground_truth: bool = True, include_views: bool = False) -> SceneArrays:
    """Read one scene folder; queries are the sampled surface ones unless `include_views`, and the
    ground truth (when asked) is aligned to them by query_id."""
    layout = DatasetLayout(Path(root))
    scene_points = read_scene_points(layout.scene_file(sid, SCENE_POINTS_NAME))
    qpath = layout.scene_file(sid, QUERIES_NAME)
    query_id, queries = read_queries(qpath)
    if not include_views:
        mask = _surface_rows(qpath)
        if mask is not None:
            query_id, queries = query_id[mask], queries[mask]
    irradiance = stderr = None
    if ground_truth:
        gt = read_ground_truth(layout.scene_file(sid, GROUND_TRUTH_NAME))
        rows = align_query_ids(gt["query_id"], query_id,
                               lambda n: f"scene {sid}: {n} queries have no ground truth row; regenerate the "
                                         "scene's references")
        irradiance, stderr = gt["irradiance"][rows], gt["stderr"][rows]
    if len(scene_points) == 0 or len(queries) == 0:
        raise UsageError(f"scene {sid} has no scene points or no surface queries; regenerate it")
    return SceneArrays(sid, scene_points, query_id, queries, irradiance, stderr)


@dataclass
class SceneBatch:
    """What a model consumes for one scene in one step (torch tensors, CPU float32)."""

    scene_id: str
    scene_points: torch.Tensor  # [N, 12]
    queries: torch.Tensor  # [q, 9]
    target: torch.Tensor  # [q, 3] irradiance
    query_id: torch.Tensor  # [q] int64

    def to(self, device) -> SceneBatch:
        return SceneBatch(self.scene_id, self.scene_points.to(device), self.queries.to(device),
                          self.target.to(device), self.query_id.to(device))


class _SceneCache:
    def __init__(self, root: Path, size: int, include_views: bool = False) -> None:
        self.root, self.size, self.include_views = root, max(1, int(size)), bool(include_views)
        self._items: OrderedDict[str, SceneArrays] = OrderedDict()

    def get(self, sid: str) -> SceneArrays:
        if sid in self._items:
            self._items.move_to_end(sid)
            return self._items[sid]
        arrays = load_scene(self.root, sid, include_views=self.include_views)
        self._items[sid] = arrays
        while len(self._items) > self.size:
            self._items.popitem(last=False)
        return arrays


def _rng(*words: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(w) for w in words]))


def _to_batch(arrays: SceneArrays, rows: np.ndarray) -> SceneBatch:
    return SceneBatch(
        scene_id=arrays.scene_id,
        scene_points=torch.from_numpy(arrays.scene_points),
        queries=torch.from_numpy(np.ascontiguousarray(arrays.queries[rows])),
        target=torch.from_numpy(np.ascontiguousarray(arrays.irradiance[rows])),
        query_id=torch.from_numpy(arrays.query_id[rows].astype(np.int64)),
    )


class TrainBatches:
    """Per-step training batches of one rank (see the module docstring for the sampling rules)."""

    def __init__(self, root: str | Path, split: str = "train", scenes_per_step: int = 3,
                 queries_per_scene: int = 8192, seed: int = 0, rank: int = 0, world_size: int = 1,
                 cache_scenes: int = 4, info: SplitInfo | None = None, include_views: bool = False) -> None:
        if scenes_per_step < 1 or queries_per_scene < 1:
            raise UsageError("scenes per step and queries per scene must be at least 1")
        if world_size < 1 or not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} is not in [0, world_size={world_size})")
        if scenes_per_step % world_size:
            raise UsageError(f"{scenes_per_step} scenes per step cannot be split evenly over {world_size} "
                             f"processes; choose --scenes-per-step as a multiple of {world_size}")
        self.info = info or open_split(root, split)
        self.scene_ids = self.info.scene_ids
        self.scenes_per_step, self.queries_per_scene = int(scenes_per_step), int(queries_per_scene)
        self.seed, self.rank, self.world_size = int(seed), int(rank), int(world_size)
        self._cache = _SceneCache(self.info.root, cache_scenes, include_views)
        self._perm: tuple[int, np.ndarray] | None = None

    def _epoch_order(self, epoch: int) -> np.ndarray:
        if self._perm is None or self._perm[0] != epoch:
            self._perm = (epoch, _rng(self.seed, _STREAM_SCENES, epoch).permutation(len(self.scene_ids)))
        return self._perm[1]

    def global_scenes(self, step: int) -> list[str]:
        """The scene ids of every slot of global step `step` (all ranks)."""
        n = len(self.scene_ids)
        out = []
        for j in range(self.scenes_per_step):
            p = step * self.scenes_per_step + j
            out.append(self.scene_ids[int(self._epoch_order(p // n)[p % n])])
        return out

    def slots(self, step: int) -> list[int]:
        """The slots of step `step` this rank handles."""
        return list(range(self.rank, self.scenes_per_step, self.world_size))

    def batch(self, step: int) -> list[SceneBatch]:
        """This rank's scenes of global step `step`, each with its query chunk and targets."""
        if step < 0:
            raise ValueError(f"step must be >= 0, got {step}")
        sids = self.global_scenes(step)
        out = []
        for j in self.slots(step):
            arrays = self._cache.get(sids[j])
            m = len(arrays.queries)
            rng = _rng(self.seed, _STREAM_QUERIES, step, j)
            rows = rng.permutation(m) if m <= self.queries_per_scene else \
                rng.choice(m, size=self.queries_per_scene, replace=False)
            out.append(_to_batch(arrays, np.sort(rows) if m > self.queries_per_scene else rows))
        return out


class StepStream(torch.utils.data.IterableDataset):
    """`TrainBatches.batch(step)` for step in [start, stop), as an IterableDataset (use ``batch_size=None``).

    With DataLoader workers, worker w of K yields steps start+w, start+w+K, ...; the DataLoader takes
    from its workers round-robin, so the batches still arrive in step order."""

    def __init__(self, batches: TrainBatches, start: int, stop: int) -> None:
        super().__init__()
        self.batches, self.start, self.stop = batches, int(start), int(stop)

    def __iter__(self) -> Iterator[list[SceneBatch]]:
        info = torch.utils.data.get_worker_info()
        wid, nw = (0, 1) if info is None else (info.id, info.num_workers)
        for step in range(self.start + wid, self.stop, nw):
            yield self.batches.batch(step)


def eval_scenes(info: SplitInfo, max_queries: int | None = None, rank: int = 0, world_size: int = 1,
                include_views: bool = False) -> Iterator[SceneBatch]:
    """The scenes of a split for evaluation, rank r of W taking scenes r, r+W, ...; each with all its surface
    queries, or a fixed random subset of `max_queries` (seeded by `EVAL_SEED` and the scene's position, so
    every run evaluates the same points). One scene is in memory at a time."""
    for k in range(rank, len(info.scene_ids), world_size):
        sid = info.scene_ids[k]
        arrays = load_scene(info.root, sid, include_views=include_views)
        m = len(arrays.queries)
        if max_queries is None or m <= max_queries:
            rows = np.arange(m)
        else:
            rows = np.sort(_rng(EVAL_SEED, _STREAM_EVAL, k).choice(m, size=max_queries, replace=False))
        yield _to_batch(arrays, rows)
