"""Where everything of a dataset lives on disk (the "Dataset layout" of DESIGN.md).

```
DIR/manifest.json                   content description + sha256 of every content file
DIR/run.json                        run records: wall times, host, dates, workers (not content)
DIR/scenes/<scene_id>/scene.usdc
                     /scene_points.parquet
                     /queries.parquet
                     /meta.json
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

MANIFEST_NAME = "manifest.json"
RUN_LOG_NAME = "run.json"
SCENES_DIR_NAME = "scenes"
LOCK_NAME = ".gi-bench.lock"

SCENE_USD_NAME = "scene.usdc"
SCENE_POINTS_NAME = "scene_points.parquet"
QUERIES_NAME = "queries.parquet"
META_NAME = "meta.json"
GROUND_TRUTH_NAME = "ground_truth.parquet"  # present when references were rendered (and not withheld)
# Every file of a complete scene folder, in a fixed order.
SCENE_FILES: tuple[str, ...] = (SCENE_USD_NAME, SCENE_POINTS_NAME, QUERIES_NAME, META_NAME)

TEMP_PREFIX = ".tmp-"
TRASH_PREFIX = ".trash-"

_SCENE_ID_RE = re.compile(r"^(train|val|test)_(\d{7,})$")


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
