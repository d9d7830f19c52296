"""Run every registered OpenUSD validator (pxr.UsdValidation) on a stage.

`validate_stage` returns the ERROR-severity messages (what must be empty for every stage
`write_usd` produces); `run_validators` returns all messages with their severity.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from gi_bench.usd.reader import open_stage

try:
    from pxr import UsdValidation
except ImportError as exc:  # pragma: no cover - exercised only without usd-core
    raise ImportError("gi_bench.usd needs OpenUSD's Python bindings (usd-core >= 24.11 for "
                      "UsdValidation): pip install -U usd-core") from exc

_SEVERITY = {
    UsdValidation.ValidationErrorType.Error: "error",
    UsdValidation.ValidationErrorType.Warn: "warning",
    UsdValidation.ValidationErrorType.Info: "info",
}


@dataclass(frozen=True)
class ValidationMessage:
    """One validator finding: severity ("error", "warning", "info"), validator, name, text, sites."""

    severity: str
    validator: str
    name: str
    message: str
    sites: tuple[str, ...] = ()

    def __str__(self) -> str:
        return f"[{self.validator}] {self.name}: {self.message}"


def run_validators(path: str | Path) -> list[ValidationMessage]:
    """Every finding of every registered validator on the composed stage at ``path``."""
    stage = open_stage(path)
    registry = UsdValidation.ValidationRegistry()
    context = UsdValidation.ValidationContext(registry.GetOrLoadAllValidators())
    out = []
    for error in context.Validate(stage):
        if error.HasNoError():
            continue
        validator = error.GetValidator()
        vname = validator.GetMetadata().name if validator else "unknown"
        sites = []
        for site in error.GetSites():
            if site.IsPrim() or site.IsProperty():
                sites.append(str(site.GetPrim().GetPath() if site.IsPrim() else site.GetProperty().GetPath()))
        out.append(ValidationMessage(
            severity=_SEVERITY.get(error.GetType(), "info"),
            validator=str(vname),
            name=str(error.GetName()),
            message=" ".join(str(error.GetMessage()).split()),
            sites=tuple(sites),
        ))
    return sorted(out, key=lambda m: (m.severity, m.validator, m.name, m.message))


def validate_stage(path: str | Path) -> list[str]:
    """Messages of ERROR severity from every registered validator (empty when valid)."""
    return [str(m) for m in run_validators(path) if m.severity == "error"]
