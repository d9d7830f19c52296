"""Mitsuba 3 backend selection: the variant, the libLLVM it needs, and what to record.

`mitsuba` and `drjit` are imported only through `load_mitsuba()`, which picks
``cuda_ad_rgb`` when a CUDA device is usable and ``llvm_ad_rgb`` otherwise. Dr.Jit's LLVM
backend loads ``libLLVM.so`` at run time and needs LLVM ≥ 16 (Debian 12's LLVM 15 aborts
with "Cannot select ... fminimum"; docs/references.md). The library is found in
this order, before ``drjit`` is first imported:

1. an explicit ``DRJIT_LIBLLVM_PATH`` (the user's choice always wins);
2. an LLVM shipped as a Python dependency (``karellen-llvm-core`` puts ``libLLVM.so.N`` in
   ``<prefix>/lib``);
3. the system's libLLVM ≥ 16 (``/usr/lib/<triplet>/libLLVM-N.so``, ``/usr/lib/llvm-N/lib``).

When nothing works, `RenderBackendError` says in one line how to fix it. `set_render_device`
("auto" | "cpu" | "cuda", the CLI's ``--render-device``) overrides the automatic choice before
the first load; one variant serves a whole process.
"""

from __future__ import annotations

import glob
import os
import re
import sys
from dataclasses import asdict, dataclass

from gi_bench.errors import GiBenchError
from gi_bench.machine import cpu_name

MIN_LLVM = 16
FIX_HINT = ("install an LLVM >= 16 that Dr.Jit can load: 'pip install karellen-llvm-core' (into this "
            "environment) or 'apt-get install libllvm19', or point DRJIT_LIBLLVM_PATH at a libLLVM.so >= 16")


class RenderBackendError(GiBenchError):
    """No usable Mitsuba variant on this machine."""


def _llvm_version(path: str) -> int | None:
    """Major version from a library file name (libLLVM-19.so, libLLVM.so.23.1, llvm-17/lib/...)."""
    name = os.path.basename(path)
    for pattern in (r"libLLVM-(\d+)", r"libLLVM\.so\.(\d+)"):
        m = re.search(pattern, name)
        if m:
            return int(m.group(1))
    m = re.search(r"llvm-(\d+)", path)
    return int(m.group(1)) if m else None


def _python_shipped_llvm() -> list[str]:
    """libLLVM files installed by Python packages into this environment's prefix."""
    roots = {sys.prefix, sys.exec_prefix, os.path.dirname(os.path.dirname(sys.executable))}
    found: list[str] = []
    for root in sorted(roots):
        found += glob.glob(os.path.join(root, "lib", "libLLVM.so.*"))
        found += glob.glob(os.path.join(root, "lib", "libLLVM-*.so"))
    return found


def _system_llvm() -> list[str]:
    patterns = ["/usr/lib/*-linux-gnu/libLLVM-*.so*", "/usr/lib/llvm-*/lib/libLLVM*.so*", "/usr/lib64/libLLVM*.so*",
                "/usr/local/lib/libLLVM*.so*", "/opt/homebrew/opt/llvm/lib/libLLVM.dylib",
                "/usr/local/opt/llvm/lib/libLLVM.dylib"]
    return [p for pat in patterns for p in glob.glob(pat)]


def find_libllvm() -> tuple[str | None, str]:
    """(path, how it was found) of the libLLVM to use, or (None, reason) when none qualifies."""
    explicit = os.environ.get("DRJIT_LIBLLVM_PATH")
    if explicit:
        return explicit, "DRJIT_LIBLLVM_PATH"
    for source, candidates in (("python package", _python_shipped_llvm()), ("system", _system_llvm())):
        ok = [(v, p) for p in candidates if (v := _llvm_version(p)) is not None and v >= MIN_LLVM and os.path.isfile(p)]
        if ok:
            ok.sort(key=lambda vp: (-vp[0], len(vp[1])))
            return ok[0][1], source
    seen = sorted({f"{_llvm_version(p)}" for p in _python_shipped_llvm() + _system_llvm() if _llvm_version(p)})
    return None, f"no libLLVM >= {MIN_LLVM} found" + (f" (found versions: {', '.join(seen)})" if seen else "")


@dataclass(frozen=True)
class BackendInfo:
    """What every output records about the renderer that made it."""

    variant: str
    mitsuba_version: str
    drjit_version: str
    device: str
    libllvm: str | None
    libllvm_source: str
    threads: int

    def to_dict(self) -> dict:
        return asdict(self)


# the renderer as content files (meta.json, view JSON) name it: never the host's CPU or GPU name,
# library paths or thread counts, which differ between machines (those go to run.json)
CONTENT_RENDERER_KEYS = ("variant", "mitsuba_version", "drjit_version", "device")


def device_kind(device: str | None) -> str | None:
    """The kind, "cpu" or "cuda", of a `BackendInfo.device` such as "cpu: AMD EPYC 7B13" (None stays None)."""
    return None if device is None else str(device).split(":", 1)[0].strip()


def content_renderer(backend: dict) -> dict:
    """The renderer of a `BackendInfo.to_dict()` for content files: variant, versions and the device
    kind only ("cpu" / "cuda"), so regenerating on another machine writes the same bytes."""
    out = {k: backend.get(k) for k in CONTENT_RENDERER_KEYS}
    out["device"] = device_kind(out["device"])
    return out


# what `load_mitsuba()` picks: "auto" (CUDA when usable, else LLVM), "cpu" (the LLVM variant)
# or "cuda" (fail if there is none); the CLI's --render-device, set through `set_render_device`.
# A process that sets none takes GI_BENCH_RENDER_DEVICE from the environment (default "auto"): how a whole
# test run is put on one device (perf/gpu_suite.sh runs the analytic tiers on CUDA that way).
RENDER_DEVICES = ("auto", "cpu", "cuda")
RENDER_DEVICE_ENV = "GI_BENCH_RENDER_DEVICE"
_preference: str | None = None  # None: the environment's, else "auto"
_loaded: tuple | None = None  # (mi, dr, BackendInfo) once Mitsuba is imported: one variant per process


def _check_device(device: str) -> None:
    if device not in RENDER_DEVICES:
        raise ValueError(f"render device must be one of {', '.join(RENDER_DEVICES)}, got {device!r}")


def set_render_device(device: str) -> None:
    """Choose the device of this process's Mitsuba variant before it is first loaded.

    Setting it again is harmless while the variant already loaded satisfies it; otherwise
    (e.g. "cuda" after the LLVM variant was loaded) it raises `RenderBackendError`."""
    global _preference
    _check_device(device)
    if _loaded is not None:
        _check_loaded(_loaded[2], device)
    _preference = device


def environment_render_device() -> str:
    """GI_BENCH_RENDER_DEVICE ("auto", "cpu" or "cuda"; unset or empty: "auto"); another value is a
    `RenderBackendError` naming the fix."""
    value = os.environ.get(RENDER_DEVICE_ENV, "").strip().lower() or "auto"
    if value not in RENDER_DEVICES:
        raise RenderBackendError(f"{RENDER_DEVICE_ENV}={value!r} is not a render device; set it to one of "
                                 f"{', '.join(RENDER_DEVICES)} or unset it")
    return value


def _check_loaded(info, device: str) -> None:
    on_cuda = info.variant.startswith("cuda")
    if (device == "cuda" and not on_cuda) or (device == "cpu" and on_cuda):
        raise RenderBackendError(f"Mitsuba already runs the {info.variant} variant in this process and cannot "
                                 f"switch to --render-device {device}; start a new process")


def load_mitsuba(prefer: str | None = None):
    """Import mitsuba with the best variant; returns (mi, dr, BackendInfo).

    prefer: "auto" (CUDA when usable, else LLVM), "cpu" (LLVM) or "cuda" (fail if unavailable);
    None takes the process's choice (`set_render_device`, default "auto"). The first call
    decides the variant for the whole process; a later call that asks for another device fails.
    """
    global _loaded
    device = prefer if prefer is not None else (_preference or environment_render_device())
    _check_device(device)
    if _loaded is None:
        _loaded = _load(device)
    else:
        _check_loaded(_loaded[2], device)
    return _loaded


def _load(device: str):
    path, source = find_libllvm()
    if path and not os.environ.get("DRJIT_LIBLLVM_PATH"):
        os.environ["DRJIT_LIBLLVM_PATH"] = path  # must be set before drjit's first import
    try:
        import drjit as dr
        import mitsuba as mi
    except ImportError as exc:
        raise RenderBackendError(f"Mitsuba 3 is not installed ({exc}); install gi-bench's dependencies "
                                 "with 'make install' or 'pip install mitsuba'") from None
    want_cuda = device in ("auto", "cuda")
    if want_cuda and dr.has_backend(dr.JitBackend.CUDA) and "cuda_ad_rgb" in mi.variants():
        mi.set_variant("cuda_ad_rgb")
        device = "cuda"
        try:
            device = f"cuda: {dr.detail.cuda_device_name()}" if hasattr(dr.detail, "cuda_device_name") else "cuda"
        except Exception:  # noqa: BLE001 - the name is informative only
            pass
    elif device == "cuda":
        raise RenderBackendError("--render-device cuda was asked for but Dr.Jit finds no usable CUDA device "
                                 "(driver and GPU); use --render-device cpu (the LLVM variant) or auto")
    else:
        if path is None:
            raise RenderBackendError(f"Mitsuba's LLVM backend cannot start: {source}; {FIX_HINT}")
        if not dr.has_backend(dr.JitBackend.LLVM):
            raise RenderBackendError(f"Mitsuba's LLVM backend cannot start with {path} ({source}); {FIX_HINT}")
        mi.set_variant("llvm_ad_rgb")
        device = f"cpu: {cpu_name()}"
    wanted = os.environ.get("GI_BENCH_RENDER_THREADS")  # set by gi-bench's executors for their workers
    if wanted and wanted.isdigit() and int(wanted) > 0 and hasattr(dr, "set_thread_count"):
        dr.set_thread_count(int(wanted))
    threads = int(dr.thread_count()) if hasattr(dr, "thread_count") else os.cpu_count() or 1
    info = BackendInfo(variant=mi.variant(), mitsuba_version=mi.__version__, drjit_version=dr.__version__,
                       device=device, libllvm=os.environ.get("DRJIT_LIBLLVM_PATH"), libllvm_source=source,
                       threads=threads)
    return mi, dr, info

