"""Where everything of a dataset lives on disk (the dataset layout of docs/data-format.md).

```
DIR/manifest.json                   content description + sha256 of every content file
DIR/run.json                        run records: wall times, host, dates, workers (not content)
DIR/scenes/<scene_id>/scene.usdc
                     /scene_points.parquet
                     /queries.parquet
                     /ground_truth.parquet          (with references; absent once published)
                     /meta.json
                     /views/<view_id>.json          camera, resolution, counts, settings (with references)
                     /views/<view_id>.exr, .png     shaded raster + AOVs, preview (withheld by publish)
                     /views/<view_id>_pt.exr, _pt.png
                                                    the mi.render image of the view (withheld by publish)
DIR/scenes/.tmp-<scene_id>-<token>  a scene being written (renamed to <scene_id> when complete)
DIR/.trash-<token>, DIR/scenes/.trash-<token>
                                    folders being deleted (renamed aside first, so a
                                    half-deleted folder never carries a final name)
DIR/.gi-bench.lock                  advisory lock held by the one process writing DIR
```

A folder under ``scenes/`` whose name does not start with a dot is complete by
construction: it only ever gets that name by an atomic rename after all its files were
written. Dot-names are scratch and may be removed by the next run.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from gi_bench.files import TEMP_PREFIX, TRASH_PREFIX

MANIFEST_NAME = "manifest.json"
RUN_LOG_NAME = "run.json"
SCENES_DIR_NAME = "scenes"
LOCK_NAME = ".gi-bench.lock"

SCENE_USD_NAME = "scene.usdc"
SCENE_POINTS_NAME = "scene_points.parquet"
QUERIES_NAME = "queries.parquet"
META_NAME = "meta.json"
GROUND_TRUTH_NAME = "ground_truth.parquet"  # present when references were rendered (and not withheld)
# Every file of a complete scene folder, in a fixed order (views add `view_file_names`).
SCENE_FILES: tuple[str, ...] = (SCENE_USD_NAME, SCENE_POINTS_NAME, QUERIES_NAME, META_NAME)
VIEWS_DIR_NAME = "views"
# The files of one view, by kind; every kind but "json" shows ground truth and is withheld by publish.
VIEW_FILE_KINDS: tuple[str, ...] = ("json", "exr", "png", "pt_exr", "pt_png")
VIEW_GROUND_TRUTH_KINDS: tuple[str, ...] = ("exr", "png", "pt_exr", "pt_png")
_VIEW_ID_RE = re.compile(r"^view_\d{2,}$")


_SCENE_ID_RE = re.compile(r"^(train|val|test)_(\d{7,})$")


def view_id(index: int) -> str:
    """The file-name id of view `index` of a scene: ``view_00``, ``view_01``, ..."""
    return f"view_{int(index):02d}"


def is_view_id(text: str) -> bool:
    return isinstance(text, str) and bool(_VIEW_ID_RE.match(text))


def view_file_names(vid: str) -> dict[str, str]:
    """{kind: name relative to the scene folder} of the files of view `vid` (`VIEW_FILE_KINDS`)."""
    return {"json": f"{VIEWS_DIR_NAME}/{vid}.json", "exr": f"{VIEWS_DIR_NAME}/{vid}.exr",
            "png": f"{VIEWS_DIR_NAME}/{vid}.png", "pt_exr": f"{VIEWS_DIR_NAME}/{vid}_pt.exr",
            "pt_png": f"{VIEWS_DIR_NAME}/{vid}_pt.png"}


def expected_view_files(view_ids, ground_truth: bool, path_traced: bool = True) -> set[str]:
    """The scene-relative names the views `view_ids` must have: every kind with ground truth
    (the path-traced pair only when `path_traced`), the JSON alone once it is withheld."""
    kinds = [k for k in VIEW_FILE_KINDS if k == "json" or (ground_truth and (path_traced or not k.startswith("pt_")))]
    return {view_file_names(v)[k] for v in view_ids for k in kinds}


def scene_id(split: str, index: int) -> str:
    """The folder name of scene `index` of `split`: ``f"{split}_{index:07d}"``."""
    return f"{split}_{int(index):07d}"


def parse_scene_id(name: str) -> tuple[str, int] | None:
    """(split, index) of a scene folder name, or None when `name` is not one."""
    m = _SCENE_ID_RE.match(name)
    if m is None:
        return None
    return m.group(1), int(m.group(2))


def is_scratch_name(name: str) -> bool:
    """Dot-names are temporary (being written or being deleted), never content."""
    return name.startswith(".")


@dataclass(frozen=True)
class DatasetLayout:
    """Paths of one dataset folder. Pure path arithmetic: touches nothing on disk."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST_NAME

    @property
    def run_log_path(self) -> Path:
        return self.root / RUN_LOG_NAME

    @property
    def scenes_dir(self) -> Path:
        return self.root / SCENES_DIR_NAME

    @property
    def lock_path(self) -> Path:
        return self.root / LOCK_NAME

    def scene_dir(self, sid: str) -> Path:
        return self.scenes_dir / sid

    def scene_file(self, sid: str, name: str) -> Path:
        return self.scenes_dir / sid / name

    @staticmethod
    def relative_scene_file(sid: str, name: str) -> str:
        """The manifest key of a scene file: a POSIX path relative to the dataset root."""
        return f"{SCENES_DIR_NAME}/{sid}/{name}"

    def complete_scene_names(self) -> list[str]:
        """Sorted names of the non-scratch entries under scenes/ (empty when none)."""
        if not self.scenes_dir.is_dir():
            return []
        return sorted(p.name for p in self.scenes_dir.iterdir() if not is_scratch_name(p.name))

    def scratch_entries(self) -> list[Path]:
        """Leftover temporary and trash folders of earlier (killed) runs."""
        out: list[Path] = []
        for parent in (self.root, self.scenes_dir):
            if parent.is_dir():
                out.extend(
                    p for p in parent.iterdir()
                    if p.name.startswith((TEMP_PREFIX, TRASH_PREFIX))
                )
        return sorted(out)
