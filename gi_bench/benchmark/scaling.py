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
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any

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

    from gi_bench.baselines.registry import build_model, make_config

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


def _main(argv: list[str]) -> int:
    spec = ScalingSpec(**json.loads(argv[0]))
    result = run_child(spec)
    print("SCALING " + json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(_main(sys.argv[1:]))
