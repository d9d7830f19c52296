"""Scene <-> OpenUSD: write our stages, read any UsdGeom/UsdPreviewSurface/UsdLux stage, validate.

`pxr` is imported only inside this package.
"""

from gi_bench.usd.reader import UsdReadWarning, read_usd
from gi_bench.usd.subdivision import DEFAULT_SUBDIVISION_LEVEL, MAX_SUBDIVISION_LEVEL
from gi_bench.usd.validate import ValidationMessage, run_validators, validate_stage
from gi_bench.usd.writer import write_usd

__all__ = [
    "DEFAULT_SUBDIVISION_LEVEL",
    "MAX_SUBDIVISION_LEVEL",
    "UsdReadWarning",
    "ValidationMessage",
    "read_usd",
    "run_validators",
    "validate_stage",
    "write_usd",
]
