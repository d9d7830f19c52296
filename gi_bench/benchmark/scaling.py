"""Peak memory and time of a model against scene size, each point measured in a fresh process.

`measure(spec)` runs one forward pass (``mode="infer"``, under `torch.no_grad`) or one training
step (``mode="train"``: forward, the published loss, backward) of a registered model on a
synthetic scene of ``spec.primitives`` scene points and ``spec.queries`` query points, in a
subprocess of its own, and returns a `ScalingPoint`. `sweep(specs)` measures several and never
stops on a failure: a point that runs out of memory is marked ``status="oom"`` and the sweep goes
on (by default it skips the larger sizes of that curve, which cannot fit either).

What "peak memory" means
------------------------
- CPU: the child's peak resident set size during the measured call minus its resident set size
  just before it, i.e. what the call itself needed beyond the model's weights, the inputs and
  the imported libraries. The kernel's high-water mark (``VmHWM`` in ``/proc/self/status``) is
  reset right before the call (writing ``5`` to ``/proc/self/clear_refs``, Linux ≥ 4.0), so
  earlier peaks (model construction) do not count.
- CUDA: `torch.cuda.max_memory_allocated` during the call minus `torch.cuda.memory_allocated`
  before it (after `reset_peak_memory_stats`): the tensors the call allocated, not the caching
  allocator's reserve.

A memory limit (``limit_bytes``) is enforced from outside: the parent polls the child's RSS every
20 ms and kills it above the limit, reporting ``oom``; an allocation failure inside the child
(`torch.OutOfMemoryError`, or a CPU allocator's ``can't allocate memory``) is reported the same
way. Polling can miss a peak shorter than 20 ms; the child's own measurement cannot.

The synthetic scene: points uniform on the six faces of a 4 × 3 × 2.5 m box (normals inward),
albedo uniform in [0.05, 0.95], emission 0 except for 2 % of the points (a "light" patch under
the ceiling, radiance 10); query points likewise on the faces. Seeded: a point is a pure
function of its spec. The content does not matter for memory; the sizes do.

The study (`gi-bench scaling`, `run_scaling(ScalingConfig(...))`)
-----------------------------------------------------------------
One curve per model and attention kernel (RenderFormer: ``math``, which materialises every
[tokens × tokens] score matrix, and ``efficient``, torch's SDPA; LTE has no switch), every size
of ``primitives`` in ascending order, ``repeats`` fresh processes per size. It writes, each file
atomically (temporary sibling + `os.replace`):

- ``scaling.csv``: one row per repeat: model, kernel, mode, device, primitives, queries, repeat,
  status (ok | oom | error | skipped), peak_bytes, seconds, parameters, message;
- ``scaling_summary.csv``: per point, median, min and max of peak_bytes and seconds over the
  ``ok`` repeats;
- ``scaling.json``: date, machine, torch and gi-bench versions, the config, the limit used;
- ``scaling.png`` / ``scaling.svg``: peak memory and time against primitives, log-log, an "x"
  on the top edge where a curve ran out of memory, grey O(N) and O(N²) slopes.

A rerun into the same folder with the same settings (`RESUME_FIELDS`) measures only what the
folder lacks (``ok``, ``oom`` and time-out rows are kept, other errors measured again); ``overwrite`` starts
afresh. This module's top level imports the standard library only: the CLI imports it at start-up.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

from gi_bench.baselines.registry import MODELS, build_model, did_you_mean, make_config, preset_names
from gi_bench.errors import UsageError
from gi_bench.machine import cpu_name

MODES = ("infer", "train")
POLL_S = 0.02


@dataclass(frozen=True)
class ScalingSpec:
    model: str  # registry name: "lte", "renderformer", "constant"
    primitives: int  # scene points N
    queries: int = 8192
    mode: str = "infer"
    device: str = "cpu"
    preset: str | None = None  # None: the model's default preset
    config_overrides: dict = field(default_factory=dict)  # e.g. {"attention": "math"}
    seed: int = 0
    threads: int | None = None  # torch intra-op threads in the child (None: torch's default)

    def validate(self) -> list[str]:
        problems = []
        if self.mode not in MODES:
            problems.append(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.primitives < 1:
            problems.append(f"primitives must be >= 1, got {self.primitives}")
        if self.queries < 1:
            problems.append(f"queries must be >= 1, got {self.queries}")
        if self.device not in ("cpu", "cuda"):
            problems.append(f"device must be cpu or cuda, got {self.device!r}")
        return problems


@dataclass
class ScalingPoint:
    spec: ScalingSpec
    status: str  # "ok" | "oom" | "error" | "skipped"
    peak_bytes: int | None = None  # what the measured call needed (see module docstring)
    baseline_bytes: int | None = None  # RSS (CPU) or allocated (CUDA) before the call
    seconds: float | None = None  # wall time of the measured call (after a CUDA sync)
    parameters: int | None = None
    message: str = ""
    info: dict = field(default_factory=dict)  # torch version, device name, attention kernel, ...

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["spec"] = dataclasses.asdict(self.spec)
        return d


def synthetic_scene(primitives: int, queries: int, seed: int):
    """(scene_points [N, 12], query_points [M, 9]) float32 tensors on the faces of a box room."""
    import numpy as np
    import torch

    rng = np.random.default_rng(np.random.SeedSequence([seed, primitives, queries]))
    size = np.array([4.0, 3.0, 2.5])

    def on_faces(n: int) -> tuple[np.ndarray, np.ndarray]:
        face = rng.integers(0, 6, n)
        axis, side = face // 2, face % 2
        p = rng.random((n, 3)) * size
        p[np.arange(n), axis] = side * size[axis]
        normal = np.zeros((n, 3))
        normal[np.arange(n), axis] = 1.0 - 2.0 * side  # inward
        return p, normal

    p, n = on_faces(primitives)
    albedo = rng.uniform(0.05, 0.95, (primitives, 3))
    emission = np.zeros((primitives, 3))
    light = rng.random(primitives) < 0.02
    emission[light] = 10.0
    p[light, 2] = size[2]
    n[light] = (0.0, 0.0, -1.0)
    scene = np.concatenate([p, n, albedo, emission], axis=1).astype(np.float32)
    qp, qn = on_faces(queries)
    query = np.concatenate([qp, qn, rng.uniform(0.05, 0.95, (queries, 3))], axis=1).astype(np.float32)
    return torch.from_numpy(scene), torch.from_numpy(query)


# --- child side ---------------------------------------------------------------------------------


def _vm_kib(field_name: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field_name + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"/proc/self/status has no {field_name}")


def _reset_peak_rss() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _is_oom(exc: BaseException) -> bool:
    import torch

    if isinstance(exc, torch.OutOfMemoryError | MemoryError):
        return True
    text = str(exc).lower()
    return "out of memory" in text or "can't allocate memory" in text or "cannot allocate memory" in text


def run_child(spec: ScalingSpec) -> dict:
    """Measure one point in this process (the subprocess side of `measure`)."""
    import torch

    if spec.threads:
        torch.set_num_threads(int(spec.threads))
    device = torch.device(spec.device)
    torch.manual_seed(spec.seed)
    model = build_model(spec.model, config=make_config(spec.model, spec.preset, dict(spec.config_overrides))).to(device)
    scene, query = synthetic_scene(spec.primitives, spec.queries, spec.seed)
    scene, query = scene.to(device), query.to(device)
    info: dict[str, Any] = {"torch": torch.__version__, "threads": torch.get_num_threads()}
    if device.type == "cuda":
        info["device_name"] = torch.cuda.get_device_name(device)
    config = getattr(model, "config", None)
    if config is not None and hasattr(config, "attention"):
        info["attention"] = config.attention
    parameters = sum(p.numel() for p in model.parameters())

    def call():
        if spec.mode == "infer":
            model.eval()
            with torch.no_grad():
                return model(scene, query)
        from gi_bench.baselines.losses import relative_l2_log_loss

        model.train()
        target = torch.rand(len(query), 3, device=device)
        loss = relative_l2_log_loss(model(scene, query), target)
        loss.backward()
        return loss

    if device.type == "cuda":
        torch.cuda.synchronize(device)
        torch.cuda.reset_peak_memory_stats(device)
        baseline = torch.cuda.memory_allocated(device)
    else:
        baseline = _vm_kib("VmRSS") * 1024
        if not _reset_peak_rss():
            info["peak_note"] = "could not reset VmHWM: peak includes model construction"
    t0 = time.perf_counter()
    try:
        call()
        if device.type == "cuda":
            torch.cuda.synchronize(device)
    except Exception as exc:  # noqa: BLE001 - classified and reported, never raised to the sweep
        status = "oom" if _is_oom(exc) else "error"
        return {"status": status, "message": f"{type(exc).__name__}: {str(exc).splitlines()[0][:300]}",
                "parameters": parameters, "info": info}
    seconds = time.perf_counter() - t0
    if device.type == "cuda":
        peak = torch.cuda.max_memory_allocated(device) - baseline
    else:
        peak = _vm_kib("VmHWM") * 1024 - baseline
    return {"status": "ok", "peak_bytes": int(max(peak, 0)), "baseline_bytes": int(baseline), "seconds": seconds,
            "parameters": parameters, "info": info}


# --- parent side --------------------------------------------------------------------------------


def measure(spec: ScalingSpec, limit_bytes: int | None = None, timeout_s: float = 1800.0) -> ScalingPoint:
    """One point in a fresh subprocess; never raises for the model's failures."""
    import psutil

    problems = spec.validate()
    if problems:
        raise ValueError("; ".join(problems))
    payload = json.dumps(dataclasses.asdict(spec))
    env = dict(os.environ)
    if spec.threads:  # the OpenMP/MKL pools too, not only torch's intra-op count: no oversubscription
        for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
            env[var] = str(int(spec.threads))
    cmd = [sys.executable, "-m", "gi_bench.benchmark.scaling", payload]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    child = psutil.Process(proc.pid)
    start, killed = time.monotonic(), None
    while proc.poll() is None:
        try:
            rss = child.memory_info().rss
        except psutil.Error:
            rss = 0
        if limit_bytes is not None and rss > limit_bytes:
            killed = f"killed: RSS {rss / 2**30:.2f} GiB over the {limit_bytes / 2**30:.2f} GiB limit"
        elif time.monotonic() - start > timeout_s:
            killed = f"killed: over the {timeout_s:.0f} s time limit"
        if killed:
            proc.kill()
            break
        time.sleep(POLL_S)
    out, err = proc.communicate()
    if killed:
        return ScalingPoint(spec, "oom" if "RSS" in killed else "error", message=killed)
    line = next((x for x in reversed(out.splitlines()) if x.startswith("SCALING ")), None)
    if line is None:
        tail = (err.strip().splitlines() or ["no output"])[-1]
        status = "oom" if proc.returncode in (-9, 137) else "error"
        return ScalingPoint(spec, status, message=f"child exited with {proc.returncode}: {tail[:300]}")
    r = json.loads(line[len("SCALING "):])
    return ScalingPoint(spec, r["status"], peak_bytes=r.get("peak_bytes"), baseline_bytes=r.get("baseline_bytes"),
                        seconds=r.get("seconds"), parameters=r.get("parameters"), message=r.get("message", ""),
                        info=r.get("info", {}))


def curve_key(spec: ScalingSpec) -> tuple:
    return (spec.model, spec.preset, json.dumps(spec.config_overrides, sort_keys=True), spec.mode, spec.device)


def sweep(specs: list[ScalingSpec], limit_bytes: int | None = None, skip_after_oom: bool = True,
          on_point=None) -> list[ScalingPoint]:
    """Measure every spec (in order); after an ``oom`` on a curve its larger sizes are ``skipped``."""
    points, failed_at = [], {}
    for spec in specs:
        key = curve_key(spec)
        if skip_after_oom and key in failed_at and spec.primitives >= failed_at[key]:
            point = ScalingPoint(spec, "skipped", message=f"a smaller size ({failed_at[key]}) ran out of memory")
        else:
            point = measure(spec, limit_bytes=limit_bytes)
            if point.status == "oom":
                failed_at[key] = min(spec.primitives, failed_at.get(key, spec.primitives))
        points.append(point)
        if on_point is not None:
            on_point(point)
    return points


# --- the study: `gi-bench scaling` --------------------------------------------------------------

DEFAULT_MODELS = ("lte", "renderformer")
DEFAULT_PRIMITIVES = (1000, 4000, 16000, 64000, 256000)  # log-spaced, x4: a decade and a half
DEFAULT_PRESET = "tiny"
KERNELS: dict[str, tuple[str, ...]] = {"renderformer": ("math", "efficient")}
"""Models with an attention-kernel switch (their config field ``attention``) and its values; a curve per value.
Mirrors `gi_bench.baselines.renderformer.config.ATTENTION_KERNELS`, written out so that this module's top level
stays stdlib-only (the CLI imports it at start-up); `ScalingConfig.validate` checks the two agree."""
NO_KERNEL = "-"  # the kernel column of a model without a switch
DEFAULT_LIMIT_FRACTION = 0.75  # of MemAvailable, when no limit is given
STATUSES = ("ok", "oom", "error", "skipped")
REUSED_STATUSES = ("ok", "oom")  # a resumed run keeps these rows and time-outs; other errors are measured again
CSV_NAME, SUMMARY_NAME, JSON_NAME = "scaling.csv", "scaling_summary.csv", "scaling.json"
PNG_NAME, SVG_NAME = "scaling.png", "scaling.svg"
CSV_COLUMNS = ("model", "kernel", "mode", "device", "primitives", "queries", "repeat", "status", "peak_bytes",
               "seconds", "parameters", "message")
SUMMARY_COLUMNS = ("model", "kernel", "mode", "device", "primitives", "queries", "status", "repeats", "ok",
                   "peak_bytes_median", "peak_bytes_min", "peak_bytes_max", "seconds_median", "seconds_min",
                   "seconds_max", "parameters", "message")
RESUME_FIELDS = ("mode", "device", "queries", "preset", "threads", "seed", "limit_bytes", "timeout_s")
"""Settings every row of one OUT folder shares; a rerun that changes one of them must ``--overwrite``. Models,
kernels, primitives and repeats may change: a rerun measures only the points it does not have yet."""
FORMAT_VERSION = 1


@dataclass(frozen=True)
class ScalingConfig:
    """One `gi-bench scaling` study: every (model, kernel) curve at every size, `repeats` fresh processes each."""

    out: str
    models: tuple[str, ...] = DEFAULT_MODELS
    primitives: tuple[int, ...] = DEFAULT_PRIMITIVES
    queries: int = 8192
    mode: str = "infer"
    device: str = "cpu"
    repeats: int = 3
    limit_bytes: int | None = None  # per point; None: DEFAULT_LIMIT_FRACTION of MemAvailable at the start
    kernels: tuple[str, ...] | None = None  # None: every kernel of each model that has a switch
    threads: int | None = 1  # 1: comparable CPU timings on a shared machine; None: torch's default
    preset: str | None = None  # None: "tiny" where the model has it, else the model's default
    seed: int = 0
    timeout_s: float = 600.0  # per point; a point over it is an error and the curve's larger sizes are skipped
    overwrite: bool = False

    def validate(self) -> list[str]:
        """Every problem of this config, each naming the fix (no imports beyond the light registry)."""
        problems = []
        if not self.models:
            problems.append("no models given; name at least one, e.g. --models lte,renderformer")
        for m in self.models:
            if m not in MODELS:
                problems.append(f"unknown model {m!r}{did_you_mean(m, MODELS)}; choose from {', '.join(MODELS)}")
        if not self.primitives:
            problems.append("no primitives given; give sizes such as --primitives 1e3,4e3,1.6e4")
        for n in self.primitives:
            if not isinstance(n, int) or n < 1:
                problems.append(f"primitives must be whole numbers >= 1, got {n!r}")
        for name, low in (("queries", 1), ("repeats", 1), ("seed", 0)):
            v = getattr(self, name)
            if not isinstance(v, int) or v < low:
                problems.append(f"{name} must be an integer >= {low}, got {v!r}")
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            problems.append(f"threads must be an integer >= 1, got {self.threads!r}")
        if self.mode not in MODES:
            problems.append(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.device not in ("cpu", "cuda"):
            problems.append(f"device must be cpu or cuda, got {self.device!r}")
        if self.limit_bytes is not None and (not isinstance(self.limit_bytes, int) or self.limit_bytes < 1):
            problems.append(f"the memory limit must be > 0 bytes, got {self.limit_bytes!r}")
        if not (isinstance(self.timeout_s, int | float) and self.timeout_s > 0):
            problems.append(f"timeout_s must be > 0 seconds, got {self.timeout_s!r}")
        if self.kernels is not None:
            switchable = [m for m in self.models if m in KERNELS]
            if not switchable:
                problems.append(f"kernels apply only to {', '.join(KERNELS)}, which is not among the models; "
                                "drop --kernels or add the model")
            known = sorted({k for m in switchable for k in KERNELS[m]})
            for k in self.kernels:
                if switchable and k not in known:
                    problems.append(f"unknown attention kernel {k!r}{did_you_mean(k, known)}; "
                                    f"choose from {', '.join(known)}")
        if "renderformer" in self.models:
            from gi_bench.baselines.renderformer.config import ATTENTION_KERNELS

            if tuple(ATTENTION_KERNELS) != KERNELS["renderformer"]:
                problems.append(f"scaling.KERNELS {KERNELS['renderformer']} is out of date with RenderFormer's "
                                f"ATTENTION_KERNELS {ATTENTION_KERNELS} (report this as a bug)")
        return problems

    def check(self) -> None:
        """Raise one `UsageError` listing every problem; also that CUDA exists when asked for."""
        problems = self.validate()
        if problems:
            raise UsageError("; ".join(problems))
        if self.device == "cuda":
            import torch

            if not torch.cuda.is_available():
                raise UsageError("--device cuda was asked for but torch sees no CUDA device here; "
                                 "use --device cpu or run on a machine with a GPU")

    def curves(self) -> list[tuple[str, str]]:
        """(model, kernel) per plotted line, in the order given."""
        out = []
        for m in self.models:
            if m in KERNELS:
                out.extend((m, k) for k in KERNELS[m] if self.kernels is None or k in self.kernels)
            else:
                out.append((m, NO_KERNEL))
        return out

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["models"], d["primitives"] = list(self.models), list(self.primitives)
        d["kernels"] = None if self.kernels is None else list(self.kernels)
        return d


@dataclass
class ScalingReport:
    """What `run_scaling` did: every row (CSV columns), the summary per point, and where the files are."""

    config: ScalingConfig
    rows: list[dict]
    summary: list[dict]
    paths: dict[str, str]
    measured: int  # subprocesses launched by this run
    reused: int  # rows taken from an earlier run in the same folder
    limit_bytes: int

    def table(self) -> str:
        """A compact text table of the summary: one line per (model, kernel, primitives)."""
        head = f"{'model':<14}{'kernel':<11}{'primitives':>11}  {'status':<8}{'peak MiB (min-max)':>24}" \
               f"{'seconds (min-max)':>26}"
        lines = [head, "-" * len(head)]
        for s in self.summary:
            peak = _spread(s["peak_bytes_median"], s["peak_bytes_min"], s["peak_bytes_max"], 2**-20, "{:.0f}")
            secs = _spread(s["seconds_median"], s["seconds_min"], s["seconds_max"], 1.0, "{:.2f}")
            status = s["status"] if s["status"] != "ok" else f"ok {s['ok']}/{s['repeats']}"
            lines.append(f"{s['model']:<14}{s['kernel']:<11}{s['primitives']:>11}  {status:<8}{peak:>24}{secs:>26}")
        return "\n".join(lines)


def _spread(median, low, high, scale: float, fmt: str) -> str:
    if median is None:
        return "-"
    return f"{fmt.format(median * scale)} ({fmt.format(low * scale)}-{fmt.format(high * scale)})"


def parse_primitives(text: str) -> tuple[int, ...]:
    """``"1e3,4096,1.6e4"`` -> (1000, 4096, 16000): whole numbers >= 1, sorted, duplicates dropped."""
    values = []
    for item in (x.strip() for x in str(text).split(",")):
        if not item:
            continue
        try:
            value = int(item)
        except ValueError:
            try:
                f = float(item)
            except ValueError:
                raise UsageError(f"--primitives: {item!r} is not a number; give a comma-separated list of sizes "
                                 "such as 1e3,4096,1.6e4") from None
            if not math.isfinite(f) or f != int(f):
                raise UsageError(f"--primitives: {item!r} is not a whole number of scene points; "
                                 "give sizes such as 1e3,4096,1.6e4") from None
            value = int(f)
        if value < 1:
            raise UsageError(f"--primitives: {item!r} is below 1; every size must be at least 1 scene point")
        values.append(value)
    if not values:
        raise UsageError("--primitives is empty; give a comma-separated list of sizes such as 1e3,4096,1.6e4")
    return tuple(sorted(set(values)))


def parse_names(text: str, what: str) -> tuple[str, ...]:
    """``"lte, renderformer"`` -> ("lte", "renderformer"), order kept, duplicates dropped."""
    names = tuple(dict.fromkeys(x.strip() for x in str(text).split(",") if x.strip()))
    if not names:
        raise UsageError(f"--{what} is empty; give a comma-separated list")
    return names


def default_limit_bytes(fraction: float = DEFAULT_LIMIT_FRACTION) -> int:
    """`fraction` of the memory available now (MemAvailable, Linux), else of the physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(int(line.split()[1]) * 1024 * fraction)
    except OSError:
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") * fraction)


def machine_info() -> dict:
    """What the numbers were measured on: CPU, cores, memory, load, OS, Python."""
    info = {"cpu": cpu_name(), "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(),
            "memory_bytes": os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"),
            "memory_available_bytes": default_limit_bytes(1.0)}
    try:
        info["cores_usable"] = len(os.sched_getaffinity(0))
        info["load_average"] = [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        pass
    return info


def _package_version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def _atomic_write(path: Path, write) -> None:
    """`write(tmp_path)` then one `os.replace` onto `path`: a reader never sees a half-written file."""
    tmp = path.with_name(f".tmp-{path.name}-{os.getpid()}{path.suffix}")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_csv(path: Path, columns, rows: list[dict]) -> None:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(columns), lineterminator="\n")
            w.writeheader()
            for row in rows:
                w.writerow({c: "" if row.get(c) is None else row[c] for c in columns})

    _atomic_write(path, write)


def _write_json(path: Path, data: dict) -> None:
    _atomic_write(path, lambda tmp: tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n"))


def _read_rows(path: Path) -> list[dict]:
    """The rows of an earlier scaling.csv, typed; a file that is not one -> `UsageError`."""
    def num(text: str, cast):
        return None if text in ("", None) else cast(text)

    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != CSV_COLUMNS:
            raise UsageError(f"{path} is not a gi-bench scaling table (columns {reader.fieldnames}); "
                             "rerun with --overwrite or use another --out")
        try:
            rows = [dict(r, primitives=int(r["primitives"]), queries=int(r["queries"]), repeat=int(r["repeat"]),
                         peak_bytes=num(r["peak_bytes"], int), seconds=num(r["seconds"], float),
                         parameters=num(r["parameters"], int)) for r in reader]
        except (TypeError, ValueError) as exc:
            raise UsageError(f"{path} has a damaged row ({exc}); rerun with --overwrite") from None
    return [r for r in rows if r["status"] in STATUSES]


def _prior_rows(out: Path, config: ScalingConfig) -> list[dict]:
    """Rows of an earlier run in `out` that this run may reuse; other settings -> `UsageError`."""
    csv_path, json_path = out / CSV_NAME, out / JSON_NAME
    if not csv_path.exists():
        return []
    try:
        prior = json.loads(json_path.read_text())["config"]
    except (OSError, ValueError, KeyError, TypeError):
        raise UsageError(f"{csv_path} exists but {json_path} is missing or damaged, so its settings are unknown; "
                         "rerun with --overwrite to start afresh, or use another --out") from None
    now = config.to_dict()
    diffs = [f"{k} {prior.get(k)!r} -> {now[k]!r}" for k in RESUME_FIELDS if prior.get(k) != now[k]]
    if diffs:
        raise UsageError(f"{out} holds a sweep measured with other settings ({'; '.join(diffs)}); "
                         "rerun with --overwrite to start afresh, or use another --out")
    return _read_rows(csv_path)


def _is_timeout(row: dict) -> bool:
    return row["status"] == "error" and "time limit" in (row.get("message") or "")


def _row(config: ScalingConfig, model: str, kernel: str, primitives: int, repeat: int, status: str,
         point: ScalingPoint | None = None, message: str = "") -> dict:
    return {"model": model, "kernel": kernel, "mode": config.mode, "device": config.device,
            "primitives": primitives, "queries": config.queries, "repeat": repeat, "status": status,
            "peak_bytes": point.peak_bytes if point else None, "seconds": point.seconds if point else None,
            "parameters": point.parameters if point else None,
            "message": " ".join((point.message if point else message).split())[:500]}


def summarize(rows: list[dict]) -> list[dict]:
    """One row per (model, kernel, mode, device, primitives, queries): median, min and max over the ``ok`` repeats;
    status ``ok`` when every repeat is, else the first failure (``oom`` > ``error`` > ``skipped``)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["model"], r["kernel"], r["mode"], r["device"], r["primitives"], r["queries"]),
                          []).append(r)
    out = []
    for key, members in groups.items():
        ok = [r for r in members if r["status"] == "ok"]
        failed = [r for r in members if r["status"] != "ok"]
        status = "ok" if not failed else next(s for s in ("oom", "error", "skipped")
                                              if any(r["status"] == s for r in failed))
        s = dict(zip(("model", "kernel", "mode", "device", "primitives", "queries"), key, strict=True))
        s.update(status=status, repeats=len(members), ok=len(ok),
                 parameters=next((r["parameters"] for r in members if r["parameters"] is not None), None),
                 message=next((r["message"] for r in failed if r["status"] == status), ""))
        for col in ("peak_bytes", "seconds"):
            values = [r[col] for r in ok if r[col] is not None]
            med = statistics.median(values) if values else None
            s[f"{col}_median"] = (int(med) if col == "peak_bytes" else med) if values else None
            s[f"{col}_min"] = min(values) if values else None
            s[f"{col}_max"] = max(values) if values else None
        out.append(s)
    order = {c: i for i, c in enumerate(dict.fromkeys((r["model"], r["kernel"]) for r in rows))}  # curves as given
    return sorted(out, key=lambda s: (order[s["model"], s["kernel"]], s["mode"], s["device"], s["queries"],
                                      s["primitives"]))


def run_scaling(config: ScalingConfig, progress=None) -> ScalingReport:
    """Measure every point of `config` (one fresh subprocess per repeat), resuming from an earlier run in
    ``config.out``, and write scaling.csv, scaling_summary.csv, scaling.json and scaling.png/.svg there.

    Per curve, sizes run in ascending order; after an ``oom`` (or a point over the time limit) the curve's remaining
    repeats and larger sizes are ``skipped``. An error in one point is recorded with its message and the sweep goes
    on. The CSV is rewritten after every point, so an interrupted run resumes where it stopped. `progress` (e.g.
    `print`) receives one line per point.
    """
    config.check()
    say = progress or (lambda _line: None)
    out = Path(config.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} is a file; give a folder")
    out.mkdir(parents=True, exist_ok=True)
    presets = {}
    for m in config.models:
        names = preset_names(m)
        if config.preset is None:
            presets[m] = DEFAULT_PRESET if DEFAULT_PRESET in names else None
        elif config.preset in names:
            presets[m] = config.preset
        else:
            raise UsageError(f"model {m!r} has no preset {config.preset!r}; choose one of {', '.join(names)}")

    prior = [] if config.overwrite else _prior_rows(out, config)
    key_of = lambda r: (r["model"], r["kernel"], r["primitives"], r["repeat"])  # noqa: E731
    prior_by_key = {key_of(r): r for r in prior}
    plan = [(m, k, n, rep) for m, k in config.curves() for n in config.primitives for rep in range(config.repeats)]
    def reusable_row(key) -> bool:  # time-outs too: the time limit is one of RESUME_FIELDS
        row = prior_by_key.get(key)
        return row is not None and (row["status"] in REUSED_STATUSES or _is_timeout(row))

    reusable = sum(1 for p in plan if reusable_row(p))
    if prior:
        say(f"resuming from {out / CSV_NAME}: {reusable} of {len(plan)} points already measured are not re-run "
            "(--overwrite starts afresh)")
    limit = config.limit_bytes or default_limit_bytes()
    paths = {"csv": str(out / CSV_NAME), "summary": str(out / SUMMARY_NAME), "json": str(out / JSON_NAME),
             "png": str(out / PNG_NAME), "svg": str(out / SVG_NAME)}
    meta = {"format_version": FORMAT_VERSION, "gi_bench": _package_version("gi-bench"),
            "torch": _package_version("torch"), "date": datetime.now(UTC).isoformat(timespec="seconds"),
            "machine": machine_info(), "config": config.to_dict(), "presets": presets, "limit_bytes_used": limit,
            "curves": [list(c) for c in config.curves()], "state": "running", "files": paths}
    _write_json(out / JSON_NAME, meta)  # first, so that a run cut off now can be resumed

    done: dict[tuple, dict] = {}
    failed_at: dict[tuple, tuple[int, str]] = {}  # curve -> (smallest size that failed, why)
    measured = reused = 0
    device_names = set()
    for i, (model, kernel, n, rep) in enumerate(plan, 1):
        curve, key = (model, kernel), (model, kernel, n, rep)
        label = f"[{i}/{len(plan)}] {model} {kernel} N={n} repeat {rep + 1}/{config.repeats}"
        if curve in failed_at and n >= failed_at[curve][0]:
            row = _row(config, model, kernel, n, rep, "skipped",
                       message=f"not measured: size {failed_at[curve][0]} {failed_at[curve][1]}")
            say(f"{label}: skipped")
        elif reusable_row(key):
            row = prior_by_key[key]
            reused += 1
            say(f"{label}: {row['status']} (already measured)")
        else:
            spec = ScalingSpec(model=model, primitives=n, queries=config.queries, mode=config.mode,
                               device=config.device, preset=presets[model],
                               config_overrides={} if kernel == NO_KERNEL else {"attention": kernel},
                               seed=config.seed, threads=config.threads)
            try:
                point = measure(spec, limit_bytes=limit, timeout_s=config.timeout_s)
            except Exception as exc:  # noqa: BLE001 - one bad point never ends the sweep
                point = ScalingPoint(spec, "error", message=f"{type(exc).__name__}: {exc}")
            measured += 1
            if point.info.get("device_name"):
                device_names.add(point.info["device_name"])
            row = _row(config, model, kernel, n, rep, point.status, point)
            peak = f"{row['peak_bytes'] / 2**20:.0f} MiB " if row["peak_bytes"] is not None else ""
            secs = f"{row['seconds']:.2f} s " if row["seconds"] is not None else ""
            say(f"{label}: {row['status']} {peak}{secs}{row['message']}".rstrip())
        if curve not in failed_at and (row["status"] == "oom" or _is_timeout(row)):
            failed_at[curve] = (n, "ran out of memory" if row["status"] == "oom" else "ran over the time limit")
        done[key] = row
        # rows of this plan so far, then earlier rows not reached yet (or not in this plan): nothing measured is lost
        _write_csv(out / CSV_NAME, CSV_COLUMNS, [*done.values(), *(r for k, r in prior_by_key.items()
                                                                   if k not in done)])
    rows = [*done.values(), *(r for k, r in prior_by_key.items() if k not in done)]
    summary = summarize(rows)
    _write_csv(out / SUMMARY_NAME, SUMMARY_COLUMNS, summary)
    plot_scaling(summary, out / PNG_NAME, out / SVG_NAME, config)
    counts = {s: sum(1 for r in rows if r["status"] == s) for s in STATUSES}
    meta.update(state="complete", counts=counts, measured=measured, reused=reused,
                device_names=sorted(device_names))
    _write_json(out / JSON_NAME, meta)
    return ScalingReport(config, rows, summary, paths, measured, reused, limit)


# --- the figure ---------------------------------------------------------------------------------

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b")
_STYLES = {"math": "-", "efficient": "--", NO_KERNEL: "-"}
_MARKERS = {"math": "o", "efficient": "s", NO_KERNEL: "D"}
_NAMES = {"lte": "LTE", "renderformer": "RenderFormer", "constant": "constant"}


def _curve_label(model: str, kernel: str) -> str:
    name = _NAMES.get(model, model)
    return name if kernel == NO_KERNEL else f"{name} ({kernel} attention)"


def plot_scaling(summary: list[dict], png: Path, svg: Path, config: ScalingConfig) -> None:
    """Two log-log panels, peak memory and time against primitives, one line per (model, kernel): the median
    with min-max bars; a point that ran out of memory is an "x" on the top edge of both panels, labelled "OOM" (one
    over the time limit: on the time panel only, labelled "time limit");
    O(N) and O(N^2) reference slopes in light grey. Written with matplotlib's Agg canvas (no display, no pyplot)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    style = {"font.size": 8, "axes.titlesize": 8, "axes.labelsize": 8, "legend.fontsize": 7,
             "xtick.labelsize": 7, "ytick.labelsize": 7, "axes.spines.top": False, "axes.spines.right": False,
             "font.family": "DejaVu Sans", "svg.fonttype": "none", "lines.linewidth": 1.2}
    import matplotlib

    with matplotlib.rc_context(style):
        fig = Figure(figsize=(7.0, 2.9), constrained_layout=True)
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, 2)
        curves = list(dict.fromkeys((s["model"], s["kernel"]) for s in summary))
        panels = (("peak_bytes", 2**-20, "peak memory (MiB)", "(a) peak memory"),
                  ("seconds", 1.0, "time per call (s)", "(b) run time"))
        for ax, (col, scale, ylabel, title) in zip(axes, panels, strict=True):
            _plot_panel(ax, summary, curves, col, scale)
            ax.set_xlabel("primitives N (scene points)")
            ax.set_ylabel(ylabel)
            ax.set_title(title, loc="left")
        handles, labels = axes[0].get_legend_handles_labels()
        if handles:
            fig.legend(handles, labels, frameon=False, loc="outside lower center", ncol=min(len(handles), 4))
        threads = ("torch default threads" if config.threads is None
                   else f"{config.threads} thread{'s' * (config.threads > 1)}")
        fig.suptitle(f"{config.mode}, {config.device}, {config.queries} queries, {threads}; "
                     f"median of {config.repeats} fresh processes, bars min-max", fontsize=7)
        _atomic_write(png, lambda tmp: fig.savefig(tmp, format="png", dpi=200))
        _atomic_write(svg, lambda tmp: fig.savefig(tmp, format="svg"))


def _compact(value: float) -> str:
    """Tick text without exponents: 0.05, 3, 250, 4k, 16k, 2.5M."""
    for div, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(value) >= div:
            return f"{value / div:.3g}{suffix}"
    return f"{value:.3g}"


def _log_axis_ticks(axis, ticks=None) -> None:
    """Plain tick labels on a log axis: `ticks` when given (the measured sizes), else the decades, plus labelled
    minor ticks while the view spans less than about a decade and a half (else a decade-free axis has no text)."""
    from matplotlib import ticker

    class Minor(ticker.Formatter):
        def __call__(self, x, pos=None):
            lo, hi = sorted(self.axis.get_view_interval())
            return _compact(x) if lo > 0 and hi / lo < 30 and str(round(x / 10 ** math.floor(math.log10(x)), 6))[
                0] in "25" else ""

    if ticks is not None:
        axis.set_major_locator(ticker.FixedLocator(sorted(ticks)))
        axis.set_minor_locator(ticker.NullLocator())
    else:
        axis.set_minor_formatter(Minor())
    axis.set_major_formatter(ticker.FuncFormatter(lambda x, _pos: _compact(x)))


def _plot_panel(ax, summary: list[dict], curves: list[tuple], col: str, scale: float) -> None:
    ax.set_xscale("log")
    ax.set_yscale("log")
    _log_axis_ticks(ax.xaxis, {s["primitives"] for s in summary})
    _log_axis_ticks(ax.yaxis)
    ax.grid(True, which="major", color="0.9", linewidth=0.6)
    xs_all, ys_all, medians, failures = [], [], [], []
    for i, (model, kernel) in enumerate(curves):
        rows = sorted((s for s in summary if (s["model"], s["kernel"]) == (model, kernel)),
                      key=lambda s: s["primitives"])
        colour = _COLOURS[i % len(_COLOURS)]
        pts = [(s["primitives"], s[f"{col}_median"] * scale, s[f"{col}_min"] * scale, s[f"{col}_max"] * scale)
               for s in rows if s[f"{col}_median"] is not None and s[f"{col}_min"] * scale > 0]
        if pts:
            x, y, lo, hi = (list(v) for v in zip(*pts, strict=True))
            ax.errorbar(x, y, yerr=[[a - b for a, b in zip(y, lo, strict=True)],
                                    [b - a for a, b in zip(y, hi, strict=True)]],
                        color=colour, linestyle=_STYLES.get(kernel, "-"), marker=_MARKERS.get(kernel, "o"),
                        markersize=3.5, capsize=2, elinewidth=0.8, label=_curve_label(model, kernel))
            xs_all += x
            ys_all += lo + hi
            medians += list(zip(x, y, strict=True))
        fail = next((s for s in rows if s["status"] in ("oom", "error") and s["ok"] == 0), None)
        if fail is not None:
            what = "OOM" if fail["status"] == "oom" else ("time limit" if "time limit" in fail["message"]
                                                          else "error")
            if not (what == "time limit" and col == "peak_bytes"):  # a time-out says nothing about memory
                failures.append((fail["primitives"], what, colour, pts[-1][:2] if pts else None))
                xs_all.append(fail["primitives"])
    if not xs_all:
        ax.text(0.5, 0.5, "no points", transform=ax.transAxes, ha="center", va="center", color="0.4")
        return
    x_lo, x_hi = min(xs_all) / 1.4, max(xs_all) * 1.4
    if ys_all:
        y_lo, y_hi = min(ys_all) / 2.0, max(ys_all) * (6.0 if failures else 2.5)
    else:
        ax.text(0.5, 0.5, "no successful points", transform=ax.transAxes, ha="center", va="center", color="0.4")
        y_lo, y_hi = 0.1, 10.0
    ax.set_autoscale_on(False)  # the limits are ours (autoscaling equal values on a log axis only warns)
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)
    # reference slopes through the smallest point, clipped to the axes
    x0 = min((x for x, _ in medians), default=None)
    for power, text in ((1, "O(N)"), (2, "O(N²)")) if x0 is not None else ():
        y0 = min(y for x, y in medians if x == x0)
        x_end = min(x_hi, x0 * (y_hi / y0) ** (1 / power))
        ax.plot([x0, x_end], [y0, y0 * (x_end / x0) ** power], color="0.78", linewidth=0.8, linestyle=":",
                zorder=0)
        ax.annotate(text, (x_end, y0 * (x_end / x0) ** power), xytext=(-2, -2), textcoords="offset points",
                    ha="right", va="top", color="0.6", fontsize=6)
    same_x: dict[int, int] = {}
    for x0_fail, what, colour, last in failures:
        j = same_x[x0_fail] = same_x.get(x0_fail, -1) + 1  # failures at one size: side by side, labels stacked
        n_here = sum(1 for f in failures if f[0] == x0_fail)
        x = x0_fail * 1.07 ** (j - (n_here - 1) / 2)
        top = y_hi / 1.25
        if last is not None:
            ax.plot([last[0], x], [last[1], top], color=colour, linestyle=":", linewidth=0.8)
        ax.plot([x], [top], marker="x", color=colour, markersize=6, markeredgewidth=1.5, linestyle="none",
                clip_on=False)
        ax.annotate(what, (x, top), xytext=(0, 4 + 8 * j), textcoords="offset points", ha="center", va="bottom",
                    color=colour, fontsize=6, annotation_clip=False)
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)


# --- the child process of one point (python -m gi_bench.benchmark.scaling SPEC) -----------------


def _main(argv: list[str]) -> int:
    spec = ScalingSpec(**json.loads(argv[0]))
    result = run_child(spec)
    print("SCALING " + json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
