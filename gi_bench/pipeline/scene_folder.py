"""The one writer of a scene folder's content files: scene.usdc, scene_points.parquet, queries.parquet,
ground_truth.parquet and views/, with a `FileRecord` (sha256, bytes) for each.

`gi-bench generate` and `gi-bench render` both build a `SceneContent` and call `write_scene_files` on a
scratch folder; each then adds its own meta.json (and run log) and commits the folder its way.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gi_bench.dataset.io import write_ground_truth, write_queries, write_scene_points
from gi_bench.dataset.layout import GROUND_TRUTH_NAME, QUERIES_NAME, SCENE_POINTS_NAME, SCENE_USD_NAME
from gi_bench.dataset.manifest import FileRecord
from gi_bench.dataset.schema import NOT_A_VIEW
from gi_bench.files import sha256_file
from gi_bench.pipeline.views import ViewRows, write_scene_views
from gi_bench.scene import Scene
from gi_bench.usd import write_usd


@dataclass
class SurfaceReferences:
    """Ground truth of the surface queries, row for row (Q rows)."""

    irradiance: np.ndarray  # [Q, 3] float32
    stderr: np.ndarray  # [Q, 3] float32
    spp: np.ndarray  # [Q] uint32


@dataclass
class SceneContent:
    """Everything a scene folder holds but its meta.json."""

    scene: Scene
    provenance: dict  # written into the USD layer's customLayerData
    scene_points: np.ndarray  # [N, 12] float32
    queries: np.ndarray  # [Q, 9] float32: the surface queries kept
    query_id: np.ndarray  # [Q] uint32
    views: list  # `gi_bench.render.views.ViewResult` per view
    view_rows: ViewRows  # the views' raster rows, ids following the surface queries'
    references: SurfaceReferences | None  # None: a dataset generated without references


def _record(path: Path) -> FileRecord:
    return FileRecord(sha256=sha256_file(path), bytes=path.stat().st_size)


def write_scene_files(folder: str | Path, content: SceneContent) -> dict[str, FileRecord]:
    """Write the content files of one scene into `folder` (surface query rows first, then the views'
    raster rows, in queries.parquet and ground_truth.parquet alike); {scene-relative name: FileRecord}."""
    folder = Path(folder)
    rows = content.view_rows
    n = len(content.query_id)
    write_usd(content.scene, folder / SCENE_USD_NAME, content.provenance)
    write_scene_points(folder / SCENE_POINTS_NAME, content.scene_points)
    query_id = np.concatenate([content.query_id, rows.query_id])
    write_queries(folder / QUERIES_NAME, np.concatenate([content.queries, rows.values]), query_id,
                  view_id=np.concatenate([np.full(n, NOT_A_VIEW, np.int16), rows.view_id]),
                  px=np.concatenate([np.full(n, NOT_A_VIEW, np.int32), rows.px]),
                  py=np.concatenate([np.full(n, NOT_A_VIEW, np.int32), rows.py]))
    names = [SCENE_USD_NAME, SCENE_POINTS_NAME, QUERIES_NAME]
    refs = content.references
    if refs is not None:
        write_ground_truth(folder / GROUND_TRUTH_NAME, query_id, np.concatenate([refs.irradiance, rows.irradiance]),
                           np.concatenate([refs.stderr, rows.stderr]), np.concatenate([refs.spp, rows.spp]))
        names.append(GROUND_TRUTH_NAME)
    files = {name: _record(folder / name) for name in names}
    files.update(write_scene_views(folder, content.views))
    return files
