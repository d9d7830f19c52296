"""`RenderFormerConfig`: every size and switch of the RenderFormer-style quadratic baseline, its named presets,
and the analytic size of the attention score matrices it materialises.

The defaults are the published RenderFormer widths and depths (Zeng et al., SIGGRAPH 2025; public code
`microsoft/renderformer`): 12 self-attention layers of width 768 with 6 heads, SwiGLU feed-forward of width 3072,
pre-RMSNorm, QK-norm, 16 register tokens, and 6 cross-attention decoder layers. Architecture choices that are not
switches (SwiGLU, pre-RMSNorm, no biases in attention) are fixed in `model.py`.

Presets (an explicit dict, `PRESETS`):

- ``paper`` (= ``default``): the published sizes of the quadratic baseline (RenderFormer, above): encoder 12
  layers, width 768, 6 heads, 16 registers, QK-norm; decoder 6 layers (RenderFormer's view-dependent stage depth).
  Those sizes do not include the SwiGLU hidden width; 3072 = 4 × 768 is our choice. It has 170.1M parameters
  against RenderFormer-base's published 205M: our decoder layers are cross-attention only (queries are independent
  points, not 8×8-pixel ray bundles that also attend to each other) and there is no ray-bundle / image head.
- ``tiny``: width 64, 3 + 2 layers, 2 heads, 4 registers: 0.34M parameters, trains on a 2-core CPU.

The attention kernel (`attention`, `ATTENTION_KERNELS`) is a config field, so it is stored in every checkpoint's
`model_config` and can be reported with every result; it never changes predictions beyond float tolerance.

A config is frozen, so the shared `PRESETS` entries cannot be altered by accident; derive a variant with
`dataclasses.replace(RenderFormerConfig.preset("tiny"), attention="math")`.
"""

from __future__ import annotations

import dataclasses
import difflib
from dataclasses import dataclass
from typing import Any, ClassVar

from gi_bench.errors import UsageError

ATTENTION_KERNELS = ("math", "efficient")
"""`math`: explicit softmax(q·kᵀ/√d)·v, which materialises every [queries × keys] score matrix (memory quadratic in
tokens). `efficient`: `torch.nn.functional.scaled_dot_product_attention` with torch free to pick a flash or
memory-efficient kernel (memory linear in tokens; compute stays quadratic)."""


class RenderFormerConfigError(UsageError, ValueError):
    """A preset name or config dict that does not describe a usable RenderFormer (a `UsageError`, so the CLI prints
    it as one line, and a `ValueError`, as the model registry expects of config classes)."""


@dataclass(frozen=True)
class RenderFormerConfig:
    width: int = 768
    """Token width of encoder and decoder."""
    encoder_layers: int = 12
    """Global self-attention layers over all scene tokens (the view-independent stage)."""
    decoder_layers: int = 6
    """Cross-attention layers from query tokens to all scene tokens (queries never attend to one another)."""
    heads: int = 6
    """Attention heads; head width = width / heads, and it must leave room for a 3D rotary encoding."""
    ffn_hidden: int = 3072
    """Hidden width of each SwiGLU feed-forward block."""
    registers: int = 16
    """Learned register tokens appended to the scene tokens (they carry no position)."""
    qk_norm: bool = True
    """RMS-normalise queries and keys per head before the rotary encoding (stabilises attention logits)."""
    normal_freqs: int = 6
    """Octaves of the NeRF frequency encoding of normals (RenderFormer: 6)."""
    rope_min_freq: float = 1.0
    """Lowest rotary angular frequency, radians per unit of the per-scene normalised position (scene in [-1, 1])."""
    rope_max_freq: float = 64.0
    """Highest rotary angular frequency (same unit); frequencies are log-spaced between the two."""
    attention: str = "efficient"
    """Attention kernel, one of `ATTENTION_KERNELS`."""
    query_chunk: int = 8192
    """Queries decoded at once; bounds decoder memory, never changes results (queries are independent)."""

    PRESETS: ClassVar[dict[str, RenderFormerConfig]]  # set below the class: name -> config

    # -- construction -------------------------------------------------------------------------------------------

    @classmethod
    def preset(cls, name: str) -> RenderFormerConfig:
        """The named preset; an unknown name raises `RenderFormerConfigError` with the closest name."""
        if not isinstance(name, str) or name not in PRESETS:
            hint = difflib.get_close_matches(str(name), list(PRESETS), n=1)
            did_you_mean = f"did you mean {hint[0]!r}? " if hint else ""
            raise RenderFormerConfigError(f"unknown RenderFormer preset {name!r}; {did_you_mean}"
                                          f"choose one of: {', '.join(PRESETS)}")
        return PRESETS[name]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict of every field (what a checkpoint stores as `model_config`)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RenderFormerConfig:
        """Inverse of `to_dict`. Missing keys take the defaults (the published sizes); unknown keys and invalid
        values raise `RenderFormerConfigError` naming every problem."""
        if not isinstance(d, dict):
            raise RenderFormerConfigError(f"a RenderFormer config must be a dict, got {type(d).__name__}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = [k for k in d if k not in names]
        if unknown:
            parts = []
            for k in unknown:
                hint = difflib.get_close_matches(str(k), names, n=1)
                parts.append(f"{k!r}" + (f" (did you mean {hint[0]!r}?)" if hint else ""))
            raise RenderFormerConfigError(f"unknown RenderFormer config keys: {', '.join(parts)}; "
                                          f"valid keys: {', '.join(names)}")
        config = cls(**d)
        config.raise_if_invalid()
        return config

    # -- checks -------------------------------------------------------------------------------------------------

    def validate(self) -> list[str]:
        """Every problem with this config (empty when it is usable)."""
        problems: list[str] = []

        def is_int(v) -> bool:
            return isinstance(v, int) and not isinstance(v, bool)

        def is_real(v) -> bool:
            return (isinstance(v, int | float)) and not isinstance(v, bool) and v == v and abs(v) != float("inf")

        for name, low in (("width", 1), ("encoder_layers", 1), ("decoder_layers", 1), ("heads", 1),
                          ("ffn_hidden", 1), ("registers", 0), ("normal_freqs", 0), ("query_chunk", 1)):
            v = getattr(self, name)
            if not is_int(v):
                problems.append(f"{name} must be an integer, got {v!r}")
            elif v < low:
                problems.append(f"{name} must be >= {low}, got {v}")
        if not isinstance(self.qk_norm, bool):
            problems.append(f"qk_norm must be true or false, got {self.qk_norm!r}")
        for name in ("rope_min_freq", "rope_max_freq"):
            v = getattr(self, name)
            if not is_real(v) or v <= 0:
                problems.append(f"{name} must be a finite number > 0, got {v!r}")
        if is_real(self.rope_min_freq) and is_real(self.rope_max_freq) and self.rope_min_freq > self.rope_max_freq:
            problems.append(f"rope_min_freq ({self.rope_min_freq}) must not exceed "
                            f"rope_max_freq ({self.rope_max_freq})")
        if self.attention not in ATTENTION_KERNELS:
            problems.append(f"attention must be one of {', '.join(ATTENTION_KERNELS)}, got {self.attention!r}")
        if is_int(self.width) and is_int(self.heads) and self.width >= 1 and self.heads >= 1:
            if self.width % self.heads:
                problems.append(f"width ({self.width}) must be divisible by heads ({self.heads})")
            elif self.width // self.heads < 6:
                # The rotary encoding rotates pairs of channels, at least one pair per axis: 6 channels per head.
                problems.append(f"head width width/heads = {self.width // self.heads} must be >= 6 "
                                "(one rotary channel pair per axis x, y, z); use fewer heads or a wider model")
            elif (self.width // self.heads) % 2:
                problems.append(f"head width width/heads = {self.width // self.heads} must be even "
                                "(rotary channels come in pairs)")
        return problems

    def raise_if_invalid(self) -> None:
        """Raise one `RenderFormerConfigError` listing every problem `validate` finds."""
        problems = self.validate()
        if problems:
            raise RenderFormerConfigError("invalid RenderFormer config: " + "; ".join(problems))

    # -- derived sizes ------------------------------------------------------------------------------------------

    @property
    def head_dim(self) -> int:
        return self.width // self.heads

    @property
    def rope_pairs_per_axis(self) -> int:
        """Channel pairs per head rotated by each of x, y, z; any remaining channels pass unrotated."""
        return self.head_dim // 6


PRESETS: dict[str, RenderFormerConfig] = {
    # The published RenderFormer sizes (module docstring, ``paper``).
    "paper": RenderFormerConfig(),
    # What the model registry builds when no preset is named: the published sizes, as for the other baselines.
    "default": RenderFormerConfig(),
    # Small enough to train on a 2-core CPU in tests and demos (~0.34M parameters). Two heads of width 32 give 5
    # rotary frequencies per axis (4 heads of 16 would give only 2, and a model that then took ~2x longer to learn
    # position and failed to overfit one scene for some seeds); top frequency 16 rad per normalised unit resolves
    # ~1/16 of the scene without aliasing the lowest-resolution scenes the tests use.
    "tiny": RenderFormerConfig(width=64, encoder_layers=3, decoder_layers=2, heads=2, ffn_hidden=256, registers=4,
                               normal_freqs=4, rope_max_freq=16.0, query_chunk=4096),
}
RenderFormerConfig.PRESETS = PRESETS


def token_count(config: RenderFormerConfig, n_points: int, n_triangles: int = 0) -> int:
    """Tokens the encoder attends over: one per scene point, one per triangle, plus the register tokens."""
    return n_points + n_triangles + config.registers


def attention_score_bytes(config: RenderFormerConfig, n_tokens: int, bytes_per_element: int = 4) -> int:
    """Bytes of one self-attention layer's score matrix for one scene: heads × n_tokens² × bytes_per_element.

    This is what the `math` kernel materialises (softmax needs it whole; autograd keeps the softmax output of every
    layer for backward, so training holds `encoder_layers` of them). Pass `token_count(...)` as n_tokens to include
    the register tokens, and 2 for bf16/fp16 or 4 for float32. With the paper preset and bf16, 4,096 primitives
    (+16 registers) give ≈ 194 MiB per layer, 8,192 give ≈ 771 MiB. The `efficient` kernel never holds this matrix
    (its memory is linear in n_tokens), but its compute is still quadratic.
    """
    if n_tokens < 0 or bytes_per_element <= 0:
        raise ValueError(f"n_tokens must be >= 0 and bytes_per_element > 0, got {n_tokens}, {bytes_per_element}")
    return config.heads * n_tokens * n_tokens * bytes_per_element
