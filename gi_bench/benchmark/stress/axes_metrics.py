"""Stress axis ``metrics``: every query and image metric of `gi_bench.metrics` at the edges of its inputs.

References are seeded uniform irradiance in [0.1, 5] W·m⁻² ([256, 3] queries, 16x16x3 views); "huge" predictions
are float32 1e30 and 3e38 (just below float32's maximum 3.4e38). What each metric must do, and so the pass rule:

- ``all-zero reference`` (a black scene or view): every query metric is finite except ``psnr_log1p``, whose
  documented limits are +inf (exact prediction) and -inf (black reference, non-black prediction);
  `aggregate_queries` must turn those into a finite mean (the ±100 dB cap) and count them in ``n_infinite``.
  Image metrics: ``psnr_tonemapped`` +inf when exact (capped by `aggregate_views`), SSIM and HDR-FLIP finite;
  HDR-FLIP against a black reference and a non-black prediction is a documented refusal (`MetricInputError`:
  FLIP takes its exposure range from the reference), recorded as a pass with that note.
- ``pred 0 / 1e30 / 3e38``: every value finite, also after `aggregate_queries` / `aggregate_views`, and for HDR-FLIP
  also against a dim reference (1e-4 of the usual one), where pred / max luminance leaves float32 range.
- ``1x1 view``: SSIM (11x11 window) must be reported absent with a reason, every other available metric finite.
- ``relmse scale``: pred = 1.1 · gt, both scaled by 10^k for k = -4 .. 6. relMSE = mean(0.01 s²g² / (s²g² + ε)) with
  ε = 0.01 is not scale-invariant: it must be finite, non-decreasing in the scale (tolerance 1e-12 relative for
  rounding) and approach the scale-free value 0.1² = 0.01 for bright scenes (within 1e-6 at 1e6). SMAPE must be
  scale-invariant there (a relative spread of at most 1e-12, float64 rounding).
- ``NaN in reference``: one NaN value in gt must be refused with `MetricInputError` by `score_queries`,
  `score_view`, `noise_floors` and `aggregate_queries`; returning a number or raising anything else fails.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from gi_bench import metrics
from gi_bench.benchmark.stress.checks import Check, StressContext, check

AXIS = "metrics"
HUGE = (1e30, 3e38)
DOCUMENTED_INF = {"psnr_log1p", "psnr_tonemapped"}  # dB metrics: ±inf limits that aggregation caps
SCALE_DECADES = range(-4, 7)
MONOTONE_RTOL = 1e-12
BRIGHT_LIMIT_RTOL = 1e-6


def _refs(ctx: StressContext) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng([ctx.seed, 6])
    return rng.uniform(0.1, 5.0, (256, 3)), rng.uniform(0.1, 5.0, (16, 16, 3))


def _value_checks(case: str, scores: dict, allowed_inf: dict[str, float] | None = None) -> Iterable[Check]:
    """One check per metric: finite, or the documented ±inf given in `allowed_inf`."""
    allowed_inf = allowed_inf or {}
    for name, value in scores.items():
        finite = math.isfinite(value)
        ok = finite or allowed_inf.get(name) == value
        note = "" if finite else ("documented limit, capped by aggregation" if ok else "undocumented non-finite value")
        yield check(AXIS, case, f"metric:{name}", "metric value", value, finite=finite, passed=ok, note=note)


def _aggregate_check(case: str, result: dict) -> Check:
    means = result["mean"]
    bad = [k for k, v in means.items() if not math.isfinite(v)]
    infinite = {k: v for k, v in result.get("n_infinite", {}).items() if v}
    return check(AXIS, case, "metric:aggregate", "number of non-finite means", len(bad), 0, finite=not bad,
                 note=f"non-finite: {bad}; " if bad else f"n_infinite {infinite}" if infinite else "")


def _zero_reference_checks(ctx, gt, view) -> Iterable[Check]:
    zero = np.zeros_like(gt)
    yield from _value_checks("all-zero reference, pred 0", metrics.score_queries(zero, zero), {"psnr_log1p": math.inf})
    yield from _value_checks("all-zero reference, pred > 0", metrics.score_queries(gt, zero), {"psnr_log1p": -math.inf})
    result = metrics.aggregate_queries({"black-exact": (zero, zero, zero), "black-lit": (gt, zero, zero)},
                                       seed=ctx.seed, draws=4)
    yield _aggregate_check("all-zero reference (aggregate_queries)", result)
    zview = np.zeros_like(view)
    values, absent = metrics.score_view(zview, zview)
    yield from _value_checks("all-zero view, pred 0", values, {"psnr_tonemapped": math.inf})
    for name in ("psnr_tonemapped", "ssim_tonemapped", "hdr_flip"):
        try:
            value = metrics.IMAGE_METRICS[name].function(view, zview)
        except metrics.MetricInputError as exc:
            yield check(AXIS, "all-zero view, pred > 0", f"metric:{name}", "metric value or a documented refusal",
                        None, passed=name == "hdr_flip", note=f"MetricInputError: {str(exc)[:160]}")
        else:
            yield from _value_checks("all-zero view, pred > 0", {name: value})


def _huge_checks(ctx, gt, view) -> Iterable[Check]:
    for value in (0.0, *HUGE):
        label = f"pred {value:g}"
        pred = np.full(gt.shape, value, dtype=np.float32)
        yield from _value_checks(label, metrics.score_queries(pred, gt))
        yield _aggregate_check(f"{label} (aggregate_queries)",
                               metrics.aggregate_queries({"s": (pred, gt, 0.01 * gt)}, seed=ctx.seed, draws=4))
        vpred = np.full(view.shape, value, dtype=np.float32)
        values, _ = metrics.score_view(vpred, view)
        yield from _value_checks(f"{label} (view)", values)
        yield _aggregate_check(f"{label} (aggregate_views)", metrics.aggregate_views({"s": {"v": (vpred, view, None)}}))
        if value:
            dim = view * 1e-4
            yield from _value_checks(f"{label} (view, dim reference)",
                                     {"hdr_flip": metrics.IMAGE_METRICS["hdr_flip"].function(vpred, dim)})


def _single_pixel_checks(view) -> Iterable[Check]:
    values, absent = metrics.score_view(view[:1, :1] * 1.5, view[:1, :1])
    reason = absent.get("ssim_tonemapped")
    yield check(AXIS, "1x1 view", "metric:ssim_tonemapped", "reported absent with a reason", None,
                passed=reason is not None and "ssim_tonemapped" not in values, note=reason or "not reported absent")
    yield from _value_checks("1x1 view", values)


def _scale_checks(gt) -> Iterable[Check]:
    scales = [10.0 ** k for k in SCALE_DECADES]
    rel = [metrics.relmse(1.1 * s * gt, s * gt) for s in scales]
    finite = all(math.isfinite(v) for v in rel)
    drops = [max(0.0, a - b) / max(a, 1e-300) for a, b in zip(rel, rel[1:], strict=False)]
    listed = ", ".join(f"1e{k:+d}: {v:.3g}" for k, v in zip(SCALE_DECADES, rel, strict=True))
    yield check(AXIS, "relmse over 10 decades", "metric:relmse", "largest relative decrease as the scale grows",
                max(drops), MONOTONE_RTOL, finite=finite, note=f"pred = 1.1 gt; {listed}")
    limit = (1.1 - 1.0) ** 2
    yield check(AXIS, "relmse over 10 decades", "metric:relmse", "|relmse(1e6) - 0.01| / 0.01 (bright limit)",
                abs(rel[-1] - limit) / limit, BRIGHT_LIMIT_RTOL, finite=finite)
    sm = [metrics.smape(1.1 * s * gt, s * gt) for s in scales]
    spread = (max(sm) - min(sm)) / max(sm)
    yield check(AXIS, "smape over 10 decades", "metric:smape", "relative spread over scales (scale-invariant)",
                spread, MONOTONE_RTOL, finite=all(math.isfinite(v) for v in sm), note=f"smape {sm[0]:.6g}")


def _nan_checks(ctx, gt, view) -> Iterable[Check]:
    bad = gt.copy()
    bad[3, 1] = np.nan
    bad_view = view.copy()
    bad_view[2, 2, 0] = np.nan
    calls = {
        "score_queries": lambda: metrics.score_queries(gt, bad),
        "score_view": lambda: metrics.score_view(view, bad_view),
        "noise_floors": lambda: metrics.noise_floors(bad, 0.01 * gt, rng=np.random.default_rng(ctx.seed)),
        "aggregate_queries": lambda: metrics.aggregate_queries({"s": (gt, bad, 0.01 * gt)}, seed=ctx.seed, draws=4),
    }
    for name, call in calls.items():
        quantity = "refuses with MetricInputError"
        try:
            call()
        except metrics.MetricInputError as exc:
            yield check(AXIS, "one NaN in reference", f"metric:{name}", quantity, None, passed=True,
                        note=f"MetricInputError: {str(exc)[:160]}")
        except Exception as exc:  # noqa: BLE001 - the wrong exception is the finding
            yield check(AXIS, "one NaN in reference", f"metric:{name}", quantity, None, finite=False, passed=False,
                        note=f"raised {type(exc).__name__}: {str(exc)[:160]}")
        else:
            yield check(AXIS, "one NaN in reference", f"metric:{name}", quantity, None, finite=False, passed=False,
                        note="returned a value for a NaN reference")


def metrics_axis(ctx: StressContext) -> Iterable[Check]:
    """Every case of the module docstring."""
    gt, view = _refs(ctx)
    checks: list[Check] = []
    for part in (_zero_reference_checks(ctx, gt, view), _huge_checks(ctx, gt, view), _single_pixel_checks(view),
                 _scale_checks(gt), _nan_checks(ctx, gt, view)):
        checks += part
    return checks


AXES = {AXIS: metrics_axis}
