"""Helpers shared by the dataset tests: run the CLI, hash scene folders, list scratch."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from gi_bench.dataset.atomic import sha256_file
from gi_bench.dataset.layout import DatasetLayout

SCRIPT = Path(sys.executable).with_name("gi-bench")
GI = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "gi_bench.cli"]


def gi(*args, timeout=120, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*GI, *map(str, args)], capture_output=True, text=True, timeout=timeout, **kw)


def scene_hashes(root: Path) -> dict[str, str]:
    """sha256 of every file in every complete (non-dot) scene folder."""
    out = {}
    for sid in DatasetLayout(root).complete_scene_names():
        for p in sorted((root / "scenes" / sid).iterdir()):
            out[f"scenes/{sid}/{p.name}"] = sha256_file(p)
    return out


def scratch(root: Path) -> list[str]:
    return [p.name for p in DatasetLayout(root).scratch_entries()]
