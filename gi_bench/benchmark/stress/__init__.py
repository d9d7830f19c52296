"""`gi-bench stress`: the numerical-stability stress suite.

Every stress *axis* (light intensity over 10 decades, a scene far from the origin or in other units,
degenerate geometry, extreme materials and lights, model numerics, metrics at their edges) is a
function ``axis(context) -> Iterable[Check]`` in one of the ``axes_*`` modules of this package. The
modules: `checks` (`Check`, `check`, `StressContext`: what the axes and the report share), `suite`
(`run_stress(StressConfig)`: run the axes of a profile, write the report) and `report` (stress.json,
stress.md and stress.html, which `gi-bench leaderboard --stress DIR` links in); the command line is
`gi_bench.cli.stress`. This file only re-exports their public names; no module of the package imports
from it.
"""

from __future__ import annotations

from gi_bench.benchmark.stress.checks import Axis, Check, StressContext, check
from gi_bench.benchmark.stress.report import REPORT_HTML, REPORT_JSON, REPORT_MD, StressReport
from gi_bench.benchmark.stress.suite import PROFILES, StressConfig, default_models, run_stress

__all__ = ["PROFILES", "REPORT_HTML", "REPORT_JSON", "REPORT_MD", "Axis", "Check", "StressConfig", "StressContext",
           "StressReport", "check", "default_models", "run_stress"]
