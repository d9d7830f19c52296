"""`read_scene_file(path)`: any scene file gi-bench reads -> Scene, the reader chosen by the file's extension.

``.usd .usda .usdc .usdz`` go to `gi_bench.usd.read_usd`; ``.gltf .glb .obj .ply`` to
`gi_bench.meshfiles.read_mesh_file`; any other extension is a `UsageError` naming it and the accepted ones. Both
readers put their warnings in ``scene.metadata["reader_warnings"]``.
"""

from __future__ import annotations

import functools
import warnings
from pathlib import Path

from gi_bench.errors import UsageError
from gi_bench.meshfiles import MESH_SUFFIXES, MeshFileWarning, read_mesh_file
from gi_bench.scene import Scene
from gi_bench.usd import DEFAULT_SUBDIVISION_LEVEL, UsdReadWarning, read_usd

USD_SUFFIXES: tuple[str, ...] = (".usd", ".usda", ".usdc", ".usdz")
SCENE_SUFFIXES: tuple[str, ...] = USD_SUFFIXES + MESH_SUFFIXES


def is_usd_file(path: str | Path) -> bool:
    """Whether `path` is read as OpenUSD (by its extension, case-insensitive)."""
    return Path(path).suffix.lower() in USD_SUFFIXES


def read_scene_file(path: str | Path, *, emit_warnings: bool = True,
                    subdivision_level: int = DEFAULT_SUBDIVISION_LEVEL) -> Scene:
    """Read a USD, glTF, OBJ or PLY file into a `Scene` (Z up, metres), choosing the reader by extension.

    emit_warnings: False keeps the readers' warnings (`UsdReadWarning`, `MeshFileWarning`) out of the `warnings`
    machinery; they are in ``scene.metadata["reader_warnings"]`` either way.
    subdivision_level: refinements of USD subdivision surfaces (`read_usd`; 0 reads the control cages).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in USD_SUFFIXES:
        reader = functools.partial(read_usd, subdivision_level=subdivision_level)
    elif suffix in MESH_SUFFIXES:
        reader = read_mesh_file
    else:
        raise UsageError(f"cannot read {path}: extension {suffix or '(none)'!r} is not a scene format gi-bench reads; "
                         f"pass a {' '.join(SCENE_SUFFIXES)} file")
    if emit_warnings:
        return reader(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UsdReadWarning)
        warnings.simplefilter("ignore", MeshFileWarning)
        return reader(path)
