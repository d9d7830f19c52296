"""The RenderFormer-style quadratic baseline: `RenderFormerBaseline` and its `RenderFormerConfig`."""

from gi_bench.baselines.renderformer.config import (
    ATTENTION_KERNELS,
    PRESETS,
    RenderFormerConfig,
    RenderFormerConfigError,
    attention_score_bytes,
    token_count,
)
from gi_bench.baselines.renderformer.model import (
    MODEL_NAME,
    TRIANGLE_CHANNELS,
    RenderFormerBaseline,
    RenderFormerEncoding,
    count_parameters,
)

__all__ = [
    "ATTENTION_KERNELS",
    "MODEL_NAME",
    "PRESETS",
    "TRIANGLE_CHANNELS",
    "RenderFormerBaseline",
    "RenderFormerConfig",
    "RenderFormerConfigError",
    "RenderFormerEncoding",
    "attention_score_bytes",
    "count_parameters",
    "token_count",
]
