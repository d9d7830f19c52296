"""Helpers shared by the dataset tests: run the CLI, hash scene folders, list scratch."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from gi_bench.dataset.layout import DatasetLayout
from gi_bench.files import sha256_file

SCRIPT = Path(sys.executable).with_name("gi-bench")
GI = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "gi_bench.cli"]


def gi(*args, timeout=600, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*GI, *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)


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
