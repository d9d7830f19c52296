"""Datasets for the tests: a synthetic one with the real layout (no Mitsuba: a few milliseconds per scene), the
session's real ``gi-bench generate --preset tiny`` one, and hashing/listing of scene folders."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gi_bench.dataset.io import write_ground_truth, write_queries, write_scene_points
from gi_bench.dataset.layout import DatasetLayout, scene_id
from gi_bench.dataset.manifest import Manifest
from gi_bench.dataset.schema import FORMAT_VERSION
from gi_bench.files import sha256_file


def synthetic_target(scene_index: int, query_id: np.ndarray) -> np.ndarray:
    """The irradiance the synthetic dataset stores for a query: a known function of (scene, query_id)."""
    base = (np.asarray(query_id, np.float64) % 7 + 1) * (1 + 0.1 * scene_index)
    return (base[:, None] * np.array([1.0, 0.5, 0.25])).astype(np.float32)


def write_synthetic_dataset(root: Path, n_train: int = 4, n_val: int = 1, scene_points: int = 48,
                            queries: int = 40, views: int = 0, ground_truth: str = "included",
                            seed: int = 0) -> Path:
    """A dataset folder with the real layout and files, random points and `synthetic_target` irradiance.

    Ground-truth rows are shuffled against the query rows (readers must align by query_id). With
    `views` > 0 the queries and ground truth get `views` extra raster rows (view_id >= 0, px, py) after
    the surface rows (view_id == -1)."""
    rng = np.random.default_rng(seed)
    layout = DatasetLayout(root)
    layout.scenes_dir.mkdir(parents=True)
    splits = {"train": [scene_id("train", i) for i in range(n_train)],
              "val": [scene_id("val", 1_000_000 + i) for i in range(n_val)]}
    for k, sid in enumerate(splits["train"] + splits["val"]):
        d = layout.scene_dir(sid)
        d.mkdir()
        write_scene_points(d / "scene_points.parquet", rng.random((scene_points, 12), dtype=np.float32))
        m = queries + views
        qvals = rng.random((m, 9), dtype=np.float32)
        qid = (np.arange(m, dtype=np.uint32) * 3 + 5).astype(np.uint32)  # not 0..m-1: ids are ids, not rows
        if views:
            table = pa.table({"query_id": pa.array(qid),
                              **{c: pa.array(qvals[:, j]) for j, c in enumerate(
                                  ["x", "y", "z", "nx", "ny", "nz", "albedo_r", "albedo_g", "albedo_b"])},
                              "view_id": pa.array(np.r_[np.full(queries, -1), np.zeros(views)].astype(np.int32)),
                              "px": pa.array(np.r_[np.full(queries, -1), np.arange(views)].astype(np.int32)),
                              "py": pa.array(np.zeros(m, np.int32))})
            pq.write_table(table, d / "queries.parquet")
        else:
            write_queries(d / "queries.parquet", qvals, qid)
        if ground_truth == "included":
            perm = rng.permutation(m)
            irr = synthetic_target(k, qid)
            write_ground_truth(d / "ground_truth.parquet", qid[perm], irr[perm], 0.01 * irr[perm],
                               np.full(m, 64, np.uint32))
    manifest = Manifest(format_version=FORMAT_VERSION, gi_bench_version="test", preset="synthetic",
                        preset_config={"name": "synthetic"}, seed=seed, num_scenes=n_train + n_val,
                        splits=splits, files={}, ground_truth=ground_truth)
    layout.manifest_path.write_text(manifest.to_json())
    return root


_TINY_DATASET: dict[str, Path] = {}


def tiny_dataset(tmp_path_factory) -> Path:
    """A real ``gi-bench generate --preset tiny`` dataset (2 train, 1 val, 1 test scene, with ground truth),
    made once per test session whichever module asks first (10-150 s depending on the machine's load); under
    pytest-xdist the workers share one copy (the first generates it under a file lock, the others wait).
    Read-only for the tests. GI_BENCH_TEST_TINY_DATASET may name an existing one to skip generation."""
    if "root" not in _TINY_DATASET:
        given = os.environ.get("GI_BENCH_TEST_TINY_DATASET")
        if given:
            root = Path(given)
        else:
            from filelock import FileLock

            from gi_bench.pipeline.generate import GenerateConfig, generate_dataset

            if os.environ.get("PYTEST_XDIST_WORKER"):
                shared = tmp_path_factory.getbasetemp().parent / "tiny-dataset"  # this session's, all workers
                shared.mkdir(exist_ok=True)
            else:
                shared = tmp_path_factory.mktemp("tiny-dataset")
            root = shared / "data"
            with FileLock(str(shared / ".lock")):
                if not (root / "manifest.json").is_file():
                    generate_dataset(GenerateConfig(out=root, preset="tiny", seed=0))
        _TINY_DATASET["root"] = root
    return _TINY_DATASET["root"]


def scene_hashes(root: Path) -> dict[str, str]:
    """sha256 of every file in every complete (non-dot) scene folder (views/ included)."""
    out = {}
    for sid in DatasetLayout(root).complete_scene_names():
        folder = root / "scenes" / sid
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                out[f"scenes/{sid}/{p.relative_to(folder).as_posix()}"] = sha256_file(p)
    return out


def scene_file_names(folder: Path) -> list[str]:
    """Sorted scene-relative names of the files in a scene folder (views/ included)."""
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def expected_scene_files(preset_name: str = "tiny") -> list[str]:
    """The files a scene of `preset_name` with references has: SCENE_FILES, ground truth, views."""
    from gi_bench.dataset.layout import GROUND_TRUTH_NAME, SCENE_FILES, expected_view_files, view_id
    from gi_bench.generators.presets import get_preset

    views = [view_id(k) for k in range(get_preset(preset_name).views)]
    return sorted({*SCENE_FILES, GROUND_TRUTH_NAME, *expected_view_files(views, ground_truth=True)})


def scratch(root: Path) -> list[str]:
    return [p.name for p in DatasetLayout(root).scratch_entries()]
