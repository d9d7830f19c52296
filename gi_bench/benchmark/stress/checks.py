"""What a stress axis produces and receives: a `Check` (one measured quantity of one case against a written
tolerance) and the `StressContext` an axis runs in.

Every stress axis is a function ``axis(context) -> Iterable[Check]`` (an `Axis`) in one of the ``axes_*``
modules of this package. A check records whether every output of its case stayed finite, the measured value
(e.g. the reference's relative error against the analytic value or the rescaled unstressed one, a model's
relative change against its unstressed output) and whether it passed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path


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
