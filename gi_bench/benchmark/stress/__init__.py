"""`gi-bench stress`: the numerical-stability stress suite (issue 6).

Every stress *axis* (light intensity over 10 decades, a scene far from the origin or in other units,
degenerate geometry, extreme materials and lights, model numerics, metrics at their edges) is a
function ``axis(context) -> Iterable[Check]`` in one of the modules of this package, listed in
`AXES`. A `Check` is one measured quantity of one case against a written tolerance: whether every
output stayed finite, the measured value (e.g. the reference's relative error against the analytic
value or the rescaled unstressed one, a model's relative change against its unstressed output) and
whether it passed. An axis that raises is recorded as a failed check carrying the error, so the
suite always finishes and reports.

`run_stress(StressConfig)` runs the axes of a profile (``quick``: seconds per axis, for the tests;
``full``: the documented sizes) and writes ``stress.json``, ``stress.md`` and ``stress.html`` into
the output folder (atomically), which `gi-bench leaderboard --stress DIR` links in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

PROFILES = ("quick", "full")
REPORT_JSON, REPORT_MD, REPORT_HTML = "stress.json", "stress.md", "stress.html"


@dataclass
class Check:
    """One measured quantity of one stress case, against a written tolerance."""

    axis: str  # e.g. "light_scale"
    case: str  # e.g. "scale 1e-4"
    subject: str  # "reference", "model:lte-tiny", "metric:relmse", "reader", ...
    quantity: str  # what `value` is, in words, e.g. "max |E_s / s - E_1| / E_1 over queries"
    value: float | None  # the measurement (None when it could not be measured)
    tolerance: float | None  # pass when value <= tolerance (None: finiteness/behaviour only)
    finite: bool  # every output of the case was finite
    passed: bool
    note: str = ""
    seconds: float = 0.0
    known: str = ""  # a documented limitation: a failure here is reported as "known" and does not fail the run

    def to_dict(self) -> dict:
        d = asdict(self)
        for k in ("value", "tolerance"):
            if isinstance(d[k], float) and not math.isfinite(d[k]):
                d[k] = str(d[k])
        return d


def check(axis: str, case: str, subject: str, quantity: str, value, tolerance=None, *, finite: bool = True,
          note: str = "", passed: bool | None = None) -> Check:
    """A `Check`; `passed` defaults to: finite, and value <= tolerance when both are given."""
    v = None if value is None else float(value)
    if passed is None:
        passed = bool(finite) and (tolerance is None or (v is not None and math.isfinite(v) and v <= tolerance))
    return Check(axis, case, subject, quantity, v, None if tolerance is None else float(tolerance), bool(finite),
                 bool(passed), note)


@dataclass
class StressContext:
    """What an axis gets: the profile, a seed, a scratch folder, the models to stress (loaded lazily)."""

    profile: str
    seed: int
    scratch: Path
    model_paths: list[str] = field(default_factory=list)
    _models: dict | None = None

    @property
    def quick(self) -> bool:
        return self.profile == "quick"

    def models(self) -> dict:
        """{name: nn.Module with encode/decode, eval mode} of the checkpoints given (empty when none)."""
        if self._models is None:
            from gi_bench.baselines.checkpoint import load_checkpoint

            self._models = {}
            for path in self.model_paths:
                model, info = load_checkpoint(path)
                preset = info.training.get("preset")
                name = f"{info.model_name}-{preset}" if preset else info.model_name
                self._models[name] = model
        return self._models


Axis = Callable[[StressContext], Iterable[Check]]


AXIS_MODULES = ("axes_render", "axes_geometry", "axes_models", "axes_metrics")


def _axes() -> dict[str, Axis]:
    """The registry (explicit: module -> its AXES dict of name -> function), imported lazily so that
    `gi-bench --help` stays fast."""
    import importlib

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


@dataclass
class StressReport:
    out: Path
    checks: list[Check]
    seconds: float

    @property
    def failed(self) -> list[Check]:
        """Failed checks that are not documented limitations (these set the exit code)."""
        return [c for c in self.checks if not c.passed and not c.known]

    @property
    def known(self) -> list[Check]:
        return [c for c in self.checks if not c.passed and c.known]

    def summary_line(self) -> str:
        passed = sum(c.passed for c in self.checks)
        return (f"gi-bench: stress: {len(self.checks)} checks, {passed} passed, {len(self.failed)} failed, "
                f"{len(self.known)} known limitation(s), in {self.seconds:.1f} s; report in "
                f"{str(self.out / REPORT_MD)!r}")


def run_stress(config: StressConfig) -> StressReport:
    """Run the axes of the profile and write the report (see the module docstring)."""
    import tempfile
    import time
    import traceback

    from gi_bench.benchmark.stress.report import write_report
    from gi_bench.errors import UsageError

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


def add_parser(sub) -> None:
    """Add ``gi-bench stress`` to an argparse subparsers object."""
    p = sub.add_parser(
        "stress", help="the numerical-stability stress suite: references, models and metrics at the edges",
        description="Run every stress axis (light intensity over 10 decades, far-away and rescaled scenes, "
                    "degenerate geometry, extreme materials and lights, model numerics, metric edge cases) through "
                    "the references, the given models and the metrics; write stress.json, stress.md and "
                    "stress.html into DIR. Exit 1 when a check fails (documented limitations are reported as known).")
    p.add_argument("--model", dest="models", action="append", default=[], metavar="MODEL",
                   help="a gi-bench checkpoint to stress (repeatable; default: the shipped ones when present)")
    p.add_argument("--out", required=True, metavar="DIR", help="folder for the report")
    p.add_argument("--profile", default="quick", choices=PROFILES, help="quick (minutes) or full (default: quick)")
    p.add_argument("--axis", dest="axes", action="append", default=None, metavar="NAME",
                   help="run only this axis (repeatable)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random draw (default: 0)")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier report in DIR")
    p.set_defaults(func=cmd_stress)


def default_models() -> list[str]:
    root = Path(__file__).resolve().parents[3] / "checkpoints"
    return [str(p) for p in (root / "lte-tiny" / "model.pt", root / "renderformer-tiny" / "model.pt") if p.is_file()]


def cmd_stress(args) -> int:
    config = StressConfig(out=args.out, models=tuple(args.models or default_models()), profile=args.profile,
                          axes=tuple(args.axes) if args.axes else None, seed=args.seed, overwrite=args.overwrite)
    report = run_stress(config)
    from gi_bench.benchmark.stress.report import text_table

    print(text_table(report.checks))
    print(report.summary_line())
    return 1 if report.failed else 0
