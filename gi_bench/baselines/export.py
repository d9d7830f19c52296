"""Standalone model files: `export_model` turns a gi-bench checkpoint into a torch.export program
(``.pt2``, or a traced TorchScript file where torch.export fails); `load_model_file` opens any of
the three model file kinds as one callable.

Every exported program has the standard signature of `gi_bench.baselines.common`:

    (scene_points [N, 12] float32, query_points [M, 9] float32) -> irradiance [M, 3] float32

with N and M dynamic. Input checks (`check_inputs`) are data-dependent (``bool(isfinite(x).all())``),
so they are switched off while the program is traced and are not inside it: `load_model_file` runs
them before calling it. A model whose config has ``query_chunk`` decodes its queries in a Python
loop over chunks, which torch.export specialises to the example M and tracing unrolls; the program
is therefore made from a copy with ``query_chunk`` = `PROGRAM_QUERY_CHUNK` (one chunk for any M;
queries are independent, so the values are the same, but memory grows with M: call the program on
chunks of queries to bound it). Each file carries a JSON record (``gi_bench.json``: model name and
config, export method, why a fallback was needed, the checkpoint's training record), and the export
is verified before the file is renamed into place (atomically): the loaded file must reproduce the
checkpoint model's predictions at the traced sizes, at a second, different (N, M), and, for chunked
models, at an M above the checkpoint's ``query_chunk``. A program that only works at the traced
sizes is refused, never written.

What exports with torch 2.13 (tested in tests/baselines/test_export.py):
- ``constant``: torch.export, N and M dynamic, identical predictions.
- ``renderformer``: torch.export fails (the decode loop over ``range(0, M, chunk)`` specialises M),
  so it is a traced TorchScript program, dynamic in N and M, equal to the checkpoint within
  float32 tolerance (rtol 1e-4, atol 1e-5).
- ``lte``: a traced TorchScript program, dynamic in N and M, equal to the checkpoint within float32
  rounding (shipped lte-tiny: max |difference| 2.4e-7 over the checked sizes, where the checkpoint decodes
  in two query chunks and the program in one; 0.0 at N=5000, M=8192; tested within rtol 1e-5, atol 1e-6).
  Its data-dependent steps (sampling, k nearest neighbours, voxel grid and serialization codes, patch
  layouts, sparse-conv neighbour tables, pooling cells) are the registered operators of
  `gi_bench.baselines.lte.ops`, which the eager model calls too; the trace records each as one
  ``gi_bench::*`` call instead of freezing its counts. Loading the file therefore needs gi_bench
  installed: its record lists ``requires: ["gi_bench.baselines.lte.ops"]`` and `load_model_file` imports
  that first (only gi_bench modules; a one-line `UsageError` if it cannot).
  Why not torch.export (tried with torch 2.13, strict and non-strict): the operators' unbacked sizes meet
  guards such as ``Eq(1, K)`` (patch size K) inside ``scaled_dot_product_attention``, and past those the
  decoder's Python loop ``for start in range(0, M, query_chunk)`` (decoder.py) specialises M. ``auto``
  therefore does not try it for lte (`AUTO_SKIPS_TORCH_EXPORT`, recorded as the fallback reason; an
  attempt took 15 s to fail); ``method="torch.export"`` still does. Tracing unrolls that loop to one slice
  ``query[0:2^30]``, valid for any M. Why tracing is safe here: everything outside the operators is shape
  arithmetic that tracing records (``tensor.shape`` is traced) and fixed per-model constants, and the
  verification below catches a frozen count (a test turns one operator back into plain Python and
  expects the refusal).

A model neither exporter can capture is refused with the reasons (UsageError); its checkpoint itself remains
a model file (`load_model_file` and evaluation accept it).
"""

from __future__ import annotations

import contextlib
import importlib
import json
import math
import os
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import torch
from torch import nn

from gi_bench.baselines import common
from gi_bench.baselines.checkpoint import load_checkpoint
from gi_bench.baselines.common import check_inputs
from gi_bench.baselines.registry import build_model
from gi_bench.errors import UsageError
from gi_bench.files import TEMP_PREFIX, fsync_dir, new_token

METADATA_NAME = "gi_bench.json"
EXPORT_FORMAT_VERSION = 1
METHODS = ("auto", "torch.export", "torchscript")
PROGRAM_QUERY_CHUNK = 1 << 30  # the query_chunk of the exported copy: every M is one chunk
# Modules whose import registers the custom operators a model's program calls (``gi_bench.json`` "requires").
PROGRAM_REQUIRES = {"lte": ("gi_bench.baselines.lte.ops",)}
# Models for which ``method="auto"`` does not try torch.export (it is known to fail, and trying costs 5-15 s of
# CPU): the reason goes into the file's record as the fallback reason. ``method="torch.export"`` still tries.
AUTO_SKIPS_TORCH_EXPORT = {
    "lte": "not tried: the operators' unbacked sizes meet guards in scaled_dot_product_attention (Eq(1, K)) and "
           "the decoder's loop over range(0, M, query_chunk) specialises M (torch 2.13)",
}


class StandardSignature(nn.Module):
    """Wraps a model as (scene_points, query_points) -> float32 [M, 3] (contiguous)."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, scene_points: torch.Tensor, query_points: torch.Tensor) -> torch.Tensor:
        return self.model(scene_points, query_points).float().contiguous()


def example_inputs(num_scene_points: int, num_queries: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """Plausible random inputs: points in a 4 × 4 × 3 m room, unit normals, albedo in [0.02, 0.9], 5 % of the
    scene points emissive (radiance up to 10)."""
    g = torch.Generator().manual_seed(seed)

    def points(n: int) -> torch.Tensor:
        pos = torch.rand(n, 3, generator=g) * torch.tensor([4.0, 4.0, 3.0])
        nrm = torch.nn.functional.normalize(torch.randn(n, 3, generator=g), dim=1)
        albedo = 0.02 + 0.88 * torch.rand(n, 3, generator=g)
        return torch.cat([pos, nrm, albedo], dim=1)

    scene = points(num_scene_points)
    emissive = (torch.rand(num_scene_points, 1, generator=g) < 0.05).float()
    scene = torch.cat([scene, emissive * 10.0 * torch.rand(num_scene_points, 3, generator=g)], dim=1)
    return scene.contiguous(), points(num_queries).contiguous()


@dataclass
class ExportReport:
    path: Path
    method: str  # "torch.export" | "torchscript"
    model_name: str
    max_abs_diff: float
    checked_sizes: list[tuple[int, int]]
    fallback_reason: str | None = None
    metadata: dict = field(default_factory=dict, repr=False)

    def summary_line(self) -> str:
        why = f" (why not torch.export: {self.fallback_reason})" if self.fallback_reason else ""
        sizes = ", ".join(f"N={n} M={m}" for n, m in self.checked_sizes)
        return (f"exported {self.model_name} as {self.method}{why} to {str(self.path)!r}; verified at {sizes}: "
                f"max |difference| {self.max_abs_diff:.3g}")


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return (text.splitlines()[0] if text else type(exc).__name__)[:300]


def _export_program(wrapper: nn.Module, example) -> torch.export.ExportedProgram:
    dyn = torch.export.Dim.DYNAMIC
    return torch.export.export(wrapper, example, dynamic_shapes={"scene_points": {0: dyn}, "query_points": {0: dyn}},
                               strict=False)


@contextlib.contextmanager
def _input_checks_off():
    """Skip gi_bench.baselines.common's data-dependent input checks while tracing (LoadedModel runs them)."""
    saved = common._check
    common._check = lambda *args, **kwargs: None
    try:
        yield
    finally:
        common._check = saved


def _program_copy(model: nn.Module, model_name: str) -> tuple[nn.Module, int | None]:
    """The model to trace: `model` itself, or for a chunked model an equal copy decoding in one chunk.
    Returns (module, the checkpoint's query_chunk or None)."""
    config = model.config.to_dict()
    chunk = config.get("query_chunk")
    if not isinstance(chunk, int) or chunk >= PROGRAM_QUERY_CHUNK:
        return model, None
    copy = build_model(model_name, config={**config, "query_chunk": PROGRAM_QUERY_CHUNK})
    copy.load_state_dict(model.state_dict(), strict=True)
    return copy.eval(), chunk


def _temp_sibling(path: Path) -> Path:
    # the suffix stays last: torch.export.load insists on a name ending in .pt2
    return path.with_name(f"{TEMP_PREFIX}{new_token()}-{path.name}")


@contextlib.contextmanager
def _quiet_tracer():
    """Silence TracerWarnings: whether the trace generalises is decided by the verification, not warnings."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        yield


def _max_diff(a: torch.Tensor, b: torch.Tensor) -> float:
    if a.shape != b.shape:
        return math.inf
    if a.numel() == 0:
        return 0.0
    return float((a.double() - b.double()).abs().max())


def export_model(checkpoint: str | os.PathLike, out: str | os.PathLike, method: str = "auto",
                 example_sizes: tuple[int, int] = (4096, 512), check_sizes: tuple[int, int] | None = None,
                 rtol: float = 1e-4, atol: float = 1e-5, overwrite: bool = False) -> ExportReport:
    """Export the checkpoint's model to `out` (see the module docstring). ``method="auto"`` tries
    torch.export first and falls back to TorchScript tracing, recording why."""
    if method not in METHODS:
        raise UsageError(f"unknown export method {method!r}; choose one of {', '.join(METHODS)}")
    out = Path(out)
    if out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a folder; give a file path such as {str(out / 'model.pt2')!r}")
    if out.exists() and not overwrite:
        raise UsageError(f"{str(out)!r} already exists; pass --overwrite to replace it")
    if not out.parent.is_dir():
        raise UsageError(f"the folder of --out {str(out)!r} does not exist; create it first")
    model, info = load_checkpoint(checkpoint)
    reference = StandardSignature(model).eval()
    program_model, chunk = _program_copy(model, info.model_name)
    wrapper = StandardSignature(program_model).eval()
    n, m = example_sizes
    check_sizes = check_sizes or (n + n // 2 + 7, max(1, m // 2 + 3))
    sizes = [(n, m), tuple(check_sizes)]
    if chunk is not None:
        sizes.append((max(16, n // 4), chunk + 5))  # more queries than one chunk of the checkpoint model
    inputs = [example_inputs(s_n, s_m, seed=k) for k, (s_n, s_m) in enumerate(sizes)]
    with torch.no_grad():
        expected = [reference(*x) for x in inputs]
    meta = {"kind": "gi-bench-model-file", "format_version": EXPORT_FORMAT_VERSION, "model_name": info.model_name,
            "model_config": info.model_config, "training": info.training, "torch_version": torch.__version__,
            "signature": "(scene_points [N,12] f32, query_points [M,9] f32) -> [M,3] f32",
            "program_query_chunk": None if chunk is None else PROGRAM_QUERY_CHUNK,
            "checked_sizes": [list(x) for x in sizes], "rtol": rtol, "atol": atol,
            "requires": list(PROGRAM_REQUIRES.get(info.model_name, ()))}

    attempts = ["torch.export", "torchscript"] if method == "auto" else [method]
    reasons: list[str] = []
    if method == "auto" and info.model_name in AUTO_SKIPS_TORCH_EXPORT:
        attempts.remove("torch.export")
        reasons.append(f"torch.export: {AUTO_SKIPS_TORCH_EXPORT[info.model_name]}")
    for attempt in attempts:
        try:
            if attempt == "torch.export":
                with _input_checks_off():
                    program = _export_program(wrapper, inputs[0])

                def write(tmp, program=program, attempt=attempt):
                    torch.export.save(program, tmp, extra_files={METADATA_NAME: json.dumps(
                        {**meta, "method": attempt, "fallback_reason": None})})
            else:
                with torch.no_grad(), _input_checks_off(), _quiet_tracer():
                    traced = torch.jit.trace(wrapper, inputs[0], check_trace=False)

                def write(tmp, traced=traced, attempt=attempt):
                    torch.jit.save(traced, str(tmp), _extra_files={METADATA_NAME: json.dumps(
                        {**meta, "method": attempt, "fallback_reason": "; ".join(reasons) or None})})
        except Exception as exc:  # noqa: BLE001 - any failure of one exporter means: try the next
            reasons.append(f"{attempt}: {type(exc).__name__}: {_first_line(exc)}")
            continue
        tmp = _temp_sibling(out)
        try:
            write(tmp)
            with open(tmp, "rb") as f:
                os.fsync(f.fileno())
            try:
                loaded = load_model_file(tmp)
                got = [loaded(*x) for x in inputs]
            except Exception as exc:  # noqa: BLE001
                reasons.append(f"{attempt}: the written file does not run ({type(exc).__name__}: "
                               f"{_first_line(exc)})")
                continue
            diffs = [_max_diff(g, e) for g, e in zip(got, expected, strict=True)]
            if not all(g.shape == e.shape and torch.allclose(g, e, rtol=rtol, atol=atol)
                       for g, e in zip(got, expected, strict=True)):
                reasons.append(f"{attempt}: predictions differ from the eager model (max |difference| "
                               f"{max(diffs):.3g} at sizes {sizes}; the program is specialised to the traced sizes)")
                continue
            os.replace(tmp, out)
        finally:
            tmp.unlink(missing_ok=True)
        fsync_dir(out.parent)
        return ExportReport(path=out, method=attempt, model_name=info.model_name, max_abs_diff=max(diffs),
                            checked_sizes=[tuple(s) for s in sizes],
                            fallback_reason="; ".join(reasons) or None, metadata=meta)
    raise UsageError(f"cannot export model {info.model_name!r}: {' | '.join(reasons)}; use the gi-bench "
                     "checkpoint itself as the model file")


# ----------------------------------------------------------------------------------------------
# loading any model file


def model_file_kind(path: str | os.PathLike) -> str:
    """"checkpoint", "torch.export" or "torchscript", judged by the zip members; `UsageError` otherwise."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"model file {str(path)!r} does not exist; check the path")
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
    except (zipfile.BadZipFile, OSError):
        raise UsageError(f"{str(path)!r} is not a model file (not a torch zip archive); give a gi-bench checkpoint, "
                         "a .pt2 from gi-bench export or a TorchScript file") from None
    tails = {n.split("/", 1)[-1] for n in names}
    if "archive_format" in tails or any(t.startswith("models/") for t in tails):
        return "torch.export"
    if "constants.pkl" in tails and any(t.startswith("code/") for t in tails):
        return "torchscript"
    if "data.pkl" in tails:
        return "checkpoint"
    raise UsageError(f"{str(path)!r} is a zip archive but no torch model file; give a gi-bench checkpoint, "
                     "a .pt2 or a TorchScript file")


class LoadedModel:
    """A model file opened as ``model(scene_points, query_points) -> [M, 3]`` float32 (no autograd), with the
    inputs checked against the contract first. `kind` is the file kind; `metadata` its gi-bench record."""

    def __init__(self, fn, kind: str, metadata: dict, device: torch.device, module: nn.Module | None = None) -> None:
        self._fn, self.kind, self.metadata, self.device, self.module = fn, kind, metadata, device, module

    @property
    def model_name(self) -> str | None:
        return self.metadata.get("model_name")

    def __call__(self, scene_points: torch.Tensor, query_points: torch.Tensor) -> torch.Tensor:
        check_inputs(scene_points, query_points)
        # TorchScript's profiling executor re-profiles every new input shape (each scene has its own N), which
        # made an lte program 2x slower than the eager model on its first calls; run it unoptimised instead.
        with torch.no_grad(), torch.jit.optimized_execution(self.kind != "torchscript"):
            out = self._fn(scene_points.to(self.device, torch.float32), query_points.to(self.device, torch.float32))
        if not isinstance(out, torch.Tensor) or tuple(out.shape) != (query_points.shape[0], 3):
            shape = list(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
            raise UsageError(f"the model file returned {shape}, not [{query_points.shape[0]}, 3]; it does not follow "
                             "the standard signature")
        return out.float()


def load_model_file(path: str | os.PathLike, device: str | torch.device = "cpu") -> LoadedModel:
    """Open a gi-bench checkpoint, a torch.export ``.pt2`` or a TorchScript file as one callable with the
    standard signature (see `LoadedModel`)."""
    path = Path(path)
    device = torch.device(device)
    kind = model_file_kind(path)
    if kind == "checkpoint":
        from gi_bench.baselines.checkpoint import load_checkpoint

        model, info = load_checkpoint(path, device=device)
        wrapper = StandardSignature(model).eval()
        meta = {"kind": "gi-bench-checkpoint", "model_name": info.model_name, "model_config": info.model_config,
                "training": info.training, "method": "checkpoint"}
        return LoadedModel(wrapper, kind, meta, device, module=model)
    _import_requirements(path)
    if kind == "torch.export":
        extra = {METADATA_NAME: ""}
        try:
            program = torch.export.load(path, extra_files=extra)
        except Exception as exc:  # noqa: BLE001 - any failure here means the file is unusable
            raise UsageError(f"{str(path)!r} is not a loadable torch.export program ({_first_line(exc)}); "
                             "re-export it with this torch version") from None
        if device.type != "cpu":
            from torch.export.passes import move_to_device_pass

            program = move_to_device_pass(program, device)
        module = program.module()
        return LoadedModel(module, kind, _parse_meta(extra[METADATA_NAME]), device, module=module)
    extra = {METADATA_NAME: ""}
    try:
        module = torch.jit.load(str(path), map_location=device, _extra_files=extra)
    except Exception as exc:  # noqa: BLE001
        raise UsageError(f"{str(path)!r} is not a loadable TorchScript program ({_first_line(exc)}); "
                         "re-export it") from None
    module.eval()
    return LoadedModel(module, kind, _parse_meta(extra[METADATA_NAME]), device, module=module)


def _read_metadata(path: Path) -> dict:
    """The ``gi_bench.json`` record of a program file, read from the zip without loading the program."""
    try:
        with zipfile.ZipFile(path) as zf:
            for name in zf.namelist():
                if name.endswith(f"extra/{METADATA_NAME}"):
                    return _parse_meta(zf.read(name))
    except (zipfile.BadZipFile, OSError):
        pass
    return {}


def _import_requirements(path: Path) -> None:
    """Import the modules a program's custom operators live in (its record's ``requires``) before loading it:
    torch resolves ``torch.ops.gi_bench.*`` calls while it loads. Only gi_bench modules are imported."""
    for module in _read_metadata(path).get("requires") or ():
        if not isinstance(module, str) or not (module == "gi_bench" or module.startswith("gi_bench.")):
            raise UsageError(f"{str(path)!r} asks to import {module!r} before loading; only gi_bench modules are "
                             "imported, so re-export the model with gi-bench export")
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise UsageError(f"{str(path)!r} calls custom operators of {module!r}, which cannot be imported "
                             f"({_first_line(exc)}); install a gi-bench version that has it, or re-export the "
                             "model with this one") from None


def _parse_meta(text) -> dict:
    if isinstance(text, bytes):
        text = text.decode("utf-8", errors="replace")
    try:
        data = json.loads(text) if text else {}
    except json.JSONDecodeError:
        return {}
    return data if isinstance(data, dict) else {}
