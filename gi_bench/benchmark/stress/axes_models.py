"""Stress axis ``model_numerics``: every model given (or the registry's tiny presets) at its numerical edges.

Inputs are the synthetic box room of `gi_bench.benchmark.scaling.synthetic_scene` (scene points [N, 12] on the
faces of a 4 x 3 x 2.5 m box, 2 % of them emitters of radiance 10; queries [M, 9] on the faces). Each case is one
`Check` per model; "the unstressed output" is the model's float32 output on the unchanged scene. Differences are
taken as ``max |log1p(y) - log1p(y_0)|`` over queries and channels (``log1p diff``): log1p is the scale the models
are trained on (``relative_l2_log_loss``), and it is a relative error for bright values and an absolute one near
black, so a few near-black queries cannot dominate it.

Cases and tolerances:

- ``bf16`` / ``fp16``: the float32 model run under ``torch.autocast("cpu", dtype)``. The unit roundoff u is
  2^-8 (bf16, 8 significant bits) and 2^-11 (fp16); each rounded op adds about u of relative error, and the tiny
  models have about 10-20 sequential rounded stages (matmuls, norms, softmax), so the worst query can reach about
  depth · u. Tolerance: ``16 · u`` log1p units (bf16 0.0625, fp16 0.0078); every output must also be finite. A
  format the CPU cannot autocast to is recorded as a skipped (passing) check with the reason.
- ``N = 1``, ``N < patch`` (LTE's ``patch_size``), ``N < k`` (k = the largest of ``decoder_k`` and ``grouping_k``),
  duplicated scene points, all scene points coincident, queries exactly on scene points: the output must have
  shape [M, 3], be finite and >= 0, or the model must refuse with `ModelInputError` / `UsageError` (a documented
  refusal passes). Any other exception (IndexError, RuntimeError, ...) fails: it is a crash, not an answer.
- ``large N``: 1M scene points in the full profile, 64k in the quick one: finite; the note gives the time and the
  process's peak RSS during the case (VmHWM after resetting it, Linux only). A quadratic model (RenderFormer,
  one token per point, global attention) is run at a capped N instead (quick 4,096, full 16,384: its published
  training size and 4x that), because 1M tokens means 10^12 attention scores per head and layer.
- ``light scale 1e-k``: emission times 10^k, k = -4 .. 6: outputs finite. Models are not scale-equivariant (they
  see log emission), so no error is measured; the note gives the output range.
- ``units x1e-3`` / ``x1e3``: positions of scene and queries rescaled. Both models normalise positions by the
  scene's bounding box, and irradiance from a fixed radiance depends on solid angles only, so the output should
  not change: rescaling moves normalised positions by a few float32 ulps (~1e-7 relative), which the continuous
  parts of the models turn into ~1e-6; tolerance 1e-3 log1p units (three decades of headroom, still far below the
  O(1) change of a model that sees absolute units).
- ``offset +1e4 m``: positions + 1e4 m. In float32 that rounds every coordinate to ulp(1e4) = 1e-3 m, so the scene
  itself changes by up to 0.5 mm. Two checks: (1) translation invariance on identical geometry: the offset scene
  against the same rounded scene moved back to the origin (exact in float32), tolerance 1e-3 log1p units as for
  units; (2) the change against the unstressed scene, recorded without a tolerance (it measures the model's
  sensitivity to sub-millimetre jitter, not its handling of the offset).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

from gi_bench.baselines.registry import build_model
from gi_bench.benchmark.scaling import synthetic_scene
from gi_bench.benchmark.stress.checks import Check, StressContext, check
from gi_bench.errors import UsageError

AXIS = "model_numerics"
FORMATS = {"bf16": ("bfloat16", 8), "fp16": ("float16", 11)}  # name -> (torch dtype name, significant bits)
DEPTH_BUDGET = 16  # rounded stages budgeted for the worst query: tolerance = DEPTH_BUDGET * unit roundoff
INVARIANCE_TOL = 1e-3  # log1p units, for units and translation (see the module docstring)
LIGHT_DECADES = range(-4, 7)
OFFSET_M = 1e4
QUADRATIC_MAX_N = {"quick": 4096, "full": 16384}


def stress_models(ctx: StressContext) -> dict:
    """{name: eval-mode model}: the checkpoints of `ctx`, or else the registry's tiny presets (seeded, untrained)."""
    import torch

    models = dict(ctx.models())
    if models:
        return models

    for name in ("lte", "renderformer"):
        torch.manual_seed(ctx.seed)
        models[f"{name}-tiny-untrained"] = build_model(name, preset="tiny").eval()
    return models


def _sizes(ctx: StressContext) -> tuple[int, int]:
    return (1024, 256) if ctx.quick else (20000, 4096)


def _log1p_diff(a, b) -> float:
    import torch

    return float((torch.log1p(a.double()) - torch.log1p(b.double())).abs().max())


def _is_quadratic(model) -> bool:
    return type(model).__name__.startswith("RenderFormer")


def _peak_rss_reset() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # resets VmHWM (the peak RSS) to the current RSS
        return True
    except OSError:
        return False


def _peak_rss_mib() -> float | None:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def _run(model, scene, queries):
    """(output float32 tensor or None, refusal message or None, crash message or None)."""
    import torch

    from gi_bench.baselines.common import ModelInputError

    try:
        with torch.no_grad():
            out = model(scene, queries)
        return out.float(), None, None
    except (ModelInputError, UsageError) as exc:
        return None, f"refused: {type(exc).__name__}: {str(exc)[:200]}", None
    except Exception as exc:  # noqa: BLE001 - any other exception is the finding
        return None, None, f"crashed: {type(exc).__name__}: {str(exc)[:300]}"


def _output_problems(out, m: int) -> list[str]:
    import torch

    problems = []
    if tuple(out.shape) != (m, 3):
        problems.append(f"shape {list(out.shape)} instead of [{m}, 3]")
    finite = torch.isfinite(out)
    if not bool(finite.all()):
        problems.append(f"{int((~finite).sum())} non-finite values")
    elif out.numel() and float(out.min()) < 0:
        problems.append(f"negative values (min {float(out.min()):.3g})")
    return problems


def _range(out) -> str:
    import torch

    good = out[torch.isfinite(out)]
    if good.numel() == 0:
        return "no finite output"
    return f"output range [{float(good.min()):.3g}, {float(good.max()):.3g}] W/m^2"


def _valid_output_check(name: str, case: str, model, scene, queries, note: str = "") -> Check:
    """A finite, right-shaped, >= 0 output, or a documented refusal, passes; a crash or a bad output fails."""
    t0 = time.perf_counter()
    out, refusal, crash = _run(model, scene, queries)
    quantity = "output is [M, 3], finite and >= 0, or a ModelInputError/UsageError refusal"
    if crash:
        c = check(AXIS, case, f"model:{name}", quantity, None, finite=False, passed=False, note=f"{crash}. {note}")
    elif refusal:
        c = check(AXIS, case, f"model:{name}", quantity, None, passed=True, note=f"documented {refusal}. {note}")
    else:
        problems = _output_problems(out, queries.shape[0])
        c = check(AXIS, case, f"model:{name}", quantity, float(out.abs().max()) if out.numel() else 0.0,
                  finite=not any("non-finite" in p for p in problems), passed=not problems,
                  note="; ".join(problems + [_range(out), note]).strip("; "))
    c.seconds = time.perf_counter() - t0
    return c


def _with_positions(points, positions):
    import torch

    return torch.cat([positions.to(points.dtype), points[:, 3:]], dim=1)


# ---------------------------------------------------------------------------------------------- cases
def _precision_checks(name, model, scene, queries, base) -> Iterable[Check]:
    import torch

    for fmt, (dtype_name, bits) in FORMATS.items():
        u = 2.0 ** -bits
        tol = DEPTH_BUDGET * u
        quantity = f"max |log1p(y_{fmt}) - log1p(y_fp32)| under torch.autocast('cpu')"
        t0 = time.perf_counter()
        try:
            with torch.autocast("cpu", dtype=getattr(torch, dtype_name)), torch.no_grad():
                out = model(scene, queries).float()
        except Exception as exc:  # noqa: BLE001 - recorded: an unsupported format, or a crash under autocast
            msg = f"{type(exc).__name__}: {str(exc)[:200]}"
            unsupported = "autocast" in str(exc).lower() or "not supported" in str(exc).lower()
            c = check(AXIS, fmt, f"model:{name}", quantity, None, tol, finite=unsupported, passed=unsupported,
                      note=("skipped, this CPU cannot autocast to " + fmt + f": {msg}") if unsupported
                      else f"crashed under autocast: {msg}")
        else:
            problems = _output_problems(out, queries.shape[0])
            finite = not any("non-finite" in p for p in problems)
            value = _log1p_diff(out, base) if finite else math.inf
            c = check(AXIS, fmt, f"model:{name}", quantity, value, tol, finite=finite,
                      note="; ".join(problems + [f"tolerance {DEPTH_BUDGET} x unit roundoff 2^-{bits}"]))
            c.passed = c.passed and not problems
        c.seconds = time.perf_counter() - t0
        yield c


def _small_n_checks(name, model, scene, queries) -> Iterable[Check]:
    config = getattr(model, "config", None)
    patch = getattr(config, "patch_size", None)
    ks = [getattr(config, "decoder_k", 0) or 0, *(getattr(config, "grouping_k", ()) or ())]
    k = max(ks) if ks else 0
    yield _valid_output_check(name, "N = 1", model, scene[:1], queries)
    if patch and patch > 2:
        n = patch // 2
        yield _valid_output_check(name, f"N = {n} < patch {patch}", model, scene[:n], queries)
    if k > 2:
        n = k // 2
        yield _valid_output_check(name, f"N = {n} < k = {k}", model, scene[:n], queries)
    yield _valid_output_check(name, "duplicated scene points (each twice)", model,
                              scene.repeat(2, 1), queries)
    coincident = scene.clone()
    coincident[:, :3] = scene[0, :3]
    yield _valid_output_check(name, "all scene points coincident", model, coincident, queries,
                              note=f"{scene.shape[0]} points at one position")
    on_points = scene[: queries.shape[0], :9].clone()
    yield _valid_output_check(name, "queries exactly on scene points", model, scene, on_points,
                              note="query xyz, normal, albedo copied from scene points")


def _large_n_check(ctx, name, model) -> Check:
    n = 65536 if ctx.quick else 1_000_000
    capped = ""
    if _is_quadratic(model):
        n, capped = QUADRATIC_MAX_N[ctx.profile], "quadratic global attention: N capped (see module docstring). "
    scene, queries = synthetic_scene(n, 256, ctx.seed)
    reset = _peak_rss_reset()
    t0 = time.perf_counter()
    c = _valid_output_check(name, f"large N = {n:,}", model, scene, queries)
    dt = time.perf_counter() - t0
    rss = _peak_rss_mib()
    rss_note = (f"peak RSS {rss:.0f} MiB" + ("" if reset else " (process peak, could not reset)")) if rss else \
        "peak RSS unavailable"
    c.note = f"{capped}{dt:.1f} s, {rss_note}; {c.note}"
    return c


def _light_checks(name, model, scene, queries) -> Iterable[Check]:
    for k in LIGHT_DECADES:
        scaled = scene.clone()
        scaled[:, 9:12] *= 10.0 ** k
        yield _valid_output_check(name, f"light scale 1e{k:+d}", model, scaled, queries,
                                  note="not expected to be scale-equivariant")


def _units_checks(name, model, scene, queries, base) -> Iterable[Check]:
    import torch

    quantity = "max |log1p(y) - log1p(y_unstressed)|"
    for label, factor in (("units x1e-3", 1e-3), ("units x1e3", 1e3)):
        t0 = time.perf_counter()
        out, refusal, crash = _run(model, _with_positions(scene, scene[:, :3] * factor),
                                   _with_positions(queries, queries[:, :3] * factor))
        if out is None:
            c = check(AXIS, label, f"model:{name}", quantity, None, INVARIANCE_TOL, finite=False, passed=False,
                      note=crash or refusal)
        else:
            finite = bool(torch.isfinite(out).all())
            c = check(AXIS, label, f"model:{name}", quantity, _log1p_diff(out, base) if finite else math.inf,
                      INVARIANCE_TOL, finite=finite, note="positions normalised by the scene box: no change expected")
        c.seconds = time.perf_counter() - t0
        yield c
    # Offset: float32 rounds the moved coordinates; compare against the same rounded geometry back at the origin.
    t0 = time.perf_counter()
    moved_scene = scene[:, :3] + OFFSET_M
    moved_queries = queries[:, :3] + OFFSET_M
    out, refusal, crash = _run(model, _with_positions(scene, moved_scene), _with_positions(queries, moved_queries))
    back, _, back_crash = _run(model, _with_positions(scene, moved_scene - OFFSET_M),
                               _with_positions(queries, moved_queries - OFFSET_M))
    case = f"offset +{OFFSET_M:g} m"
    if out is None or back is None:
        yield check(AXIS, case, f"model:{name}", "translation invariance on identical float32 geometry", None,
                    INVARIANCE_TOL, finite=False, passed=False, note=crash or refusal or back_crash or "")
        return
    finite = bool(torch.isfinite(out).all())
    c = check(AXIS, case, f"model:{name}", "max |log1p(y_offset) - log1p(y_same_geometry_at_origin)|",
              _log1p_diff(out, back) if finite else math.inf, INVARIANCE_TOL, finite=finite,
              note="both scenes hold the same float32-rounded positions (ulp(1e4) = 1e-3 m)")
    c.seconds = time.perf_counter() - t0
    yield c
    shift = float((moved_scene - OFFSET_M - scene[:, :3]).abs().max())
    yield check(AXIS, case, f"model:{name}", "max |log1p(y_offset) - log1p(y_unstressed)|",
                _log1p_diff(out, base) if finite else math.inf, None, finite=finite,
                note=f"no tolerance: float32 rounding moved the scene by up to {shift * 1e3:.2g} mm, so this is the "
                     "model's sensitivity to sub-mm jitter")


# ---------------------------------------------------------------------------------------------- axis
def model_numerics(ctx: StressContext) -> Iterable[Check]:
    """Every case of the module docstring, for every model of `stress_models(ctx)`."""
    import torch

    n, m = _sizes(ctx)
    scene, queries = synthetic_scene(n, m, ctx.seed)
    checks: list[Check] = []
    for name, model in stress_models(ctx).items():
        model.eval()
        torch.manual_seed(ctx.seed)
        base, refusal, crash = _run(model, scene, queries)
        problems = [] if base is None else _output_problems(base, m)
        checks.append(check(AXIS, f"unstressed N = {n}", f"model:{name}", "output is [M, 3], finite and >= 0",
                            None if base is None else float(base.abs().max()), finite=base is not None and not any(
                                "non-finite" in p for p in problems), passed=base is not None and not problems,
                            note="; ".join([*(problems or []), crash or refusal or _range(base)])))
        if base is None or problems:
            continue  # nothing to compare against: the unstressed failure is the finding
        checks += _precision_checks(name, model, scene, queries, base)
        checks += _small_n_checks(name, model, scene, queries)
        checks += _light_checks(name, model, scene, queries)
        checks += _units_checks(name, model, scene, queries, base)
        checks.append(_large_n_check(ctx, name, model))
    return checks


AXES = {AXIS: model_numerics}
