"""`read_mesh_file(path)`: a glTF 2.0, OBJ or PLY file -> Scene, by its extension (rules in `gi_bench.meshfiles`)."""

from __future__ import annotations

from pathlib import Path

from gi_bench.errors import UsageError
from gi_bench.meshfiles.common import WarningLog
from gi_bench.meshfiles.gltf import read_gltf
from gi_bench.meshfiles.obj import read_obj
from gi_bench.meshfiles.ply import read_ply
from gi_bench.scene import Scene

MESH_SUFFIXES: tuple[str, ...] = (".gltf", ".glb", ".obj", ".ply")
# The up axis each format is read with: glTF declares +Y up; OBJ has no declared axis and is read like glTF (the
# common export convention); PLY has none either and is read as Z up (scans and most PLY writers).
UP_AXIS: dict[str, str] = {".gltf": "y", ".glb": "y", ".obj": "y", ".ply": "z"}
_FORMAT = {".gltf": "gltf", ".glb": "glb", ".obj": "obj", ".ply": "ply"}


def read_mesh_file(path: str | Path) -> Scene:
    """Read a .gltf/.glb/.obj/.ply file into a `Scene` (Z up, metres; see `gi_bench.meshfiles`).

    Warnings (``"<element>: <what>"``) are emitted as `MeshFileWarning` and collected in
    ``scene.metadata["reader_warnings"]``. Raises `UsageError` (one line naming the file, the problem and the fix)
    for a missing file, a directory, an empty or corrupt file, or another extension.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise UsageError(f"cannot read {path}: extension {suffix or '(none)'!r} is not a mesh file format; pass a "
                         f"{'/'.join(MESH_SUFFIXES)} file")
    if not path.exists():
        raise UsageError(f"cannot read {path}: no such file; check the path")
    if path.is_dir():
        raise UsageError(f"cannot read {path}: it is a directory; pass the {suffix} file itself")
    if path.stat().st_size == 0:
        raise UsageError(f"cannot read {path}: the file is empty; re-export or re-download it")
    log = WarningLog()
    up = UP_AXIS[suffix]
    if suffix in (".gltf", ".glb"):
        scene = read_gltf(path, log)
    elif suffix == ".obj":
        scene = _wrapped(read_obj, path, log, up, "OBJ")
    else:
        scene = _wrapped(read_ply, path, log, up, "PLY")
    scene.metadata = {
        "source_file": str(path),
        "source_format": _FORMAT[suffix],
        "source_up_axis": up.upper(),
        "source_meters_per_unit": 1.0,
        **scene.metadata,
        "reader_warnings": list(log.messages),
    }
    return scene


def _wrapped(reader, path: Path, log: WarningLog, up: str, label: str) -> Scene:
    try:
        return reader(path, log, up)
    except UsageError:
        raise
    except (TypeError, ValueError, LookupError, ArithmeticError) as exc:
        msg = " ".join(str(exc).split())[:200] or "no message"
        raise UsageError(f"cannot read {path}: its {label} content cannot be interpreted ({type(exc).__name__}: "
                         f"{msg}); check the file or re-export it") from exc
