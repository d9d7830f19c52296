"""Running the stress suite: `run_stress(StressConfig)` runs the axes of a profile (``quick``: seconds per
axis, for the tests; ``full``: the documented sizes) and writes the report into the output folder.

The axes are listed explicitly (`AXIS_MODULES`, each module's ``AXES`` dict of name -> function) and imported
lazily. An axis that raises is recorded as a failed check carrying the error, so the suite always finishes
and reports.
"""

from __future__ import annotations

import importlib
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

from gi_bench.benchmark.stress.checks import Axis, Check, StressContext, check
from gi_bench.benchmark.stress.report import REPORT_JSON, StressReport, write_report
from gi_bench.errors import UsageError

PROFILES = ("quick", "full")
AXIS_MODULES = ("axes_render", "axes_geometry", "axes_models", "axes_metrics")


def _axes() -> dict[str, Axis]:
    """The registry (explicit: module -> its AXES dict of name -> function), imported lazily so that
    `gi-bench --help` stays fast."""
    axes: dict[str, Axis] = {}
    for name in AXIS_MODULES:
        axes.update(importlib.import_module(f"gi_bench.benchmark.stress.{name}").AXES)
    return axes


@dataclass
class StressConfig:
    out: str | Path
    models: tuple[str, ...] = ()  # checkpoint paths
    profile: str = "quick"
    axes: tuple[str, ...] | None = None  # None: all
    seed: int = 0
    overwrite: bool = False


def run_stress(config: StressConfig) -> StressReport:
    """Run the axes of the profile and write the report (see the module docstring)."""
    if config.profile not in PROFILES:
        raise UsageError(f"unknown stress profile {config.profile!r}; choose {' or '.join(PROFILES)}")
    registry = _axes()
    names = list(registry) if not config.axes else list(config.axes)
    unknown = [n for n in names if n not in registry]
    if unknown:
        from gi_bench.baselines.registry import did_you_mean

        raise UsageError(f"unknown stress axis {unknown[0]!r}{did_you_mean(unknown[0], registry)}; "
                         f"choose from {', '.join(registry)}")
    for m in config.models:
        if not Path(m).is_file():
            raise UsageError(f"model file {m!r} does not exist; give gi-bench checkpoints (gi-bench train)")
    out = Path(config.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file; choose a folder for the stress report")
    if (out / REPORT_JSON).exists() and not config.overwrite:
        raise UsageError(f"{str(out)!r} already holds a stress report; pass --overwrite to replace it")
    started = time.perf_counter()
    checks: list[Check] = []
    with tempfile.TemporaryDirectory(prefix="gi-bench-stress-") as tmp:
        ctx = StressContext(profile=config.profile, seed=config.seed, scratch=Path(tmp),
                            model_paths=list(config.models))
        for name in names:
            t0 = time.perf_counter()
            try:
                produced = list(registry[name](ctx))
            except Exception as exc:  # noqa: BLE001 - a crashing axis is a finding, reported as a failed check
                last = traceback.format_exception_only(type(exc), exc)[-1].strip()
                produced = [check(name, "(axis crashed)", "suite", "the axis ran to the end", None, finite=False,
                                  passed=False, note=last[:500])]
            dt = time.perf_counter() - t0
            for c in produced:
                c.seconds = c.seconds or dt / max(1, len(produced))
            checks.extend(produced)
    report = StressReport(out=out, checks=checks, seconds=time.perf_counter() - started)
    write_report(report, config)
    return report


def default_models() -> list[str]:
    """The shipped checkpoints (checkpoints/lte-tiny, checkpoints/renderformer-tiny) that exist."""
    root = Path(__file__).resolve().parents[3] / "checkpoints"
    return [str(p) for p in (root / "lte-tiny" / "model.pt", root / "renderformer-tiny" / "model.pt") if p.is_file()]
