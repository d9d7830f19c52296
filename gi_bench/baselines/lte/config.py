"""`LTEConfig`: every size of the light transport 3D embedding model, with named presets.

The presets are an explicit dict, `PRESETS` (name -> field overrides on the dataclass defaults):

- ``paper``: the published configuration of the light transport embedding: two grouping stages (sample N/2, k=32,
  widths 64 then 128: 20k scene points -> 10k -> 5k anchors), a PTv3 U-Net on the anchors
  (grid 0.01, enc_depths (2,2,2,6,2), enc_channels (128,128,128,256,256), heads (4,4,4,8,8),
  patch 1024, strides (2,2,2,2), dec_depths (2,2,2,2), dec_channels (128,128,256,256), orders
  z / z-trans / hilbert / hilbert-trans shuffled, drop_path 0.3, MLP ratio 4) and a local query
  decoder (k=32, 6 blocks, width 128, FFN 4x, dropout 0.1). The publication does not give the
  decoder-side head counts of the PTv3 U-Net; ``dec_heads`` (4,4,8,8) is our choice (channels/32), and
  neither the hidden widths of the decoder's position and weight MLPs (``decoder_pos_hidden``,
  ``decoder_weight_hidden``: 128, our choice). Whether the published grid size 0.01 is in metres or in
  normalized units is not stated; here it is normalized (see below). ~40 M parameters (published: ~42 M).
- ``default``: the same as ``paper`` (the registry's default preset for ``lte``).
- ``tiny``: trains on a 2-core CPU (~0.5 M parameters): voxel-grid sampling instead of exact FPS, grouping
  widths 32, 64 with k 16, a 3-stage U-Net (widths 32-48, one block per stage, patch 64, grid 0.02), and a
  decoder of 2 blocks, width 64, k 16, position / weight MLP hidden widths 16 / 32.

Lengths are in *normalized* scene units: the model centres each scene on its bounding-box centre
and divides by half its longest side, so `grid_size` 0.01 is 1/200 of the scene's longest side.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass
from typing import Any, ClassVar

ORDERS = ("z", "z-trans", "hilbert", "hilbert-trans")
SAMPLERS = ("auto", "fps", "voxel")
# Serialization packs each grid axis into 16 bits (codes of 48 bits plus the cloud index above them).
MAX_GRID_CELLS = 1 << 16
# Normalized scenes span [-1, 1] along their longest axis.
NORMALIZED_EXTENT = 2.0


@dataclass
class LTEConfig:
    """Sizes of `LightTransportEmbedding`. Defaults are the published (``paper``) configuration."""

    # Grouping stages (scene points -> anchors): sample ratio, neighbours and MLP width per stage.
    grouping_ratios: tuple[float, ...] = (0.5, 0.5)
    grouping_k: tuple[int, ...] = (32, 32)
    grouping_channels: tuple[int, ...] = (64, 128)
    # Which sampler picks each stage's centres: exact farthest point sampling ("fps", quadratic in the
    # points), voxel-grid sampling ("voxel", O(N log N)), or "auto" = fps up to `fps_max_points` points.
    sampler: str = "auto"
    fps_max_points: int = 32768
    # PTv3 U-Net on the anchors.
    grid_size: float = 0.01
    orders: tuple[str, ...] = ORDERS
    shuffle_orders: bool = True
    enc_depths: tuple[int, ...] = (2, 2, 2, 6, 2)
    enc_channels: tuple[int, ...] = (128, 128, 128, 256, 256)
    enc_heads: tuple[int, ...] = (4, 4, 4, 8, 8)
    strides: tuple[int, ...] = (2, 2, 2, 2)
    dec_depths: tuple[int, ...] = (2, 2, 2, 2)
    dec_channels: tuple[int, ...] = (128, 128, 256, 256)
    dec_heads: tuple[int, ...] = (4, 4, 8, 8)
    patch_size: int = 1024
    mlp_ratio: float = 4.0
    drop_path: float = 0.3
    # Local query decoder.
    decoder_k: int = 32
    decoder_blocks: int = 6
    decoder_channels: int = 128
    # Hidden widths of the relative-position MLP and of the attention-weight MLP (not published; ours).
    decoder_pos_hidden: int = 128
    decoder_weight_hidden: int = 128
    decoder_ffn_ratio: float = 4.0
    decoder_dropout: float = 0.1
    # Memory bounds: queries decoded per chunk, and rows per chunk of every brute-force kNN.
    query_chunk: int = 8192
    knn_chunk: int = 4096

    PRESETS: ClassVar[dict[str, dict[str, Any]]]

    # ------------------------------------------------------------------ construction
    @classmethod
    def preset(cls, name: str) -> LTEConfig:
        """The named preset (see `PRESETS`); an unknown name raises `ValueError` with a suggestion."""
        if name not in PRESETS:
            close = difflib.get_close_matches(str(name), list(PRESETS), n=1, cutoff=0.5)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown LTE preset {name!r}{hint}; choose one of {', '.join(PRESETS)}")
        config = cls(**PRESETS[name])
        config.check()
        return config

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (tuples become lists); `from_dict` inverts it."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> LTEConfig:
        """Rebuild a config from `to_dict()` output; unknown keys or an invalid config raise `ValueError`."""
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            close = difflib.get_close_matches(unknown[0], list(fields), n=1, cutoff=0.6)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown LTEConfig field(s) {', '.join(unknown)}{hint}; "
                             f"fields are {', '.join(fields)}")
        values = {}
        for name, value in data.items():
            if isinstance(fields[name].default, tuple) and isinstance(value, list | tuple):
                value = tuple(value)
            values[name] = value
        config = cls(**values)
        config.check()
        return config

    def replace(self, **changes: Any) -> LTEConfig:
        """A validated copy with `changes` applied."""
        return LTEConfig.from_dict({**self.to_dict(), **changes})

    # ------------------------------------------------------------------ validation
    def validate(self) -> list[str]:
        """Every problem with this config (empty when it is usable)."""
        problems: list[str] = []

        def ints(name: str, minimum: int) -> None:
            values = getattr(self, name)
            if not isinstance(values, tuple) or not all(isinstance(v, int) and not isinstance(v, bool)
                                                        for v in values):
                problems.append(f"{name} must be a tuple of ints, got {values!r}")
            elif any(v < minimum for v in values):
                problems.append(f"{name} must all be >= {minimum}, got {values!r}")

        def positive_int(name: str) -> None:
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                problems.append(f"{name} must be an int >= 1, got {v!r}")

        def number(name: str, low: float, high: float, high_open: bool = True, low_open: bool = False) -> None:
            v = getattr(self, name)
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                problems.append(f"{name} must be a finite number, got {v!r}")
                return
            if (v <= low if low_open else v < low) or (v >= high if high_open else v > high):
                lo, hi = ("(" if low_open else "["), (")" if high_open else "]")
                problems.append(f"{name} must be in {lo}{low}, {high}{hi}, got {v!r}")

        # grouping
        if not isinstance(self.grouping_ratios, tuple) or not all(
                isinstance(r, int | float) and not isinstance(r, bool) and 0 < r <= 1 for r in self.grouping_ratios):
            problems.append(f"grouping_ratios must be a tuple of numbers in (0, 1], got {self.grouping_ratios!r}")
        ints("grouping_k", 1)
        ints("grouping_channels", 1)
        lengths = {n: len(getattr(self, n)) for n in ("grouping_ratios", "grouping_k", "grouping_channels")
                   if isinstance(getattr(self, n), tuple)}
        if len(set(lengths.values())) > 1:
            problems.append(f"grouping_ratios, grouping_k and grouping_channels must have one entry per grouping "
                            f"stage, got lengths {lengths}")
        if self.sampler not in SAMPLERS:
            problems.append(f"sampler must be one of {', '.join(SAMPLERS)}, got {self.sampler!r}")
        positive_int("fps_max_points")
        # encoder
        number("grid_size", NORMALIZED_EXTENT / (MAX_GRID_CELLS - 1), NORMALIZED_EXTENT, high_open=False)
        if not isinstance(self.orders, tuple) or not self.orders or any(o not in ORDERS for o in self.orders):
            problems.append(f"orders must be a non-empty tuple of {', '.join(ORDERS)}, got {self.orders!r}")
        elif len(set(self.orders)) != len(self.orders):
            problems.append(f"orders must not repeat, got {self.orders!r}")
        if not isinstance(self.shuffle_orders, bool):
            problems.append(f"shuffle_orders must be a bool, got {self.shuffle_orders!r}")
        for name in ("enc_depths", "dec_depths"):
            ints(name, 0)
        for name in ("enc_channels", "enc_heads", "dec_channels", "dec_heads", "strides"):
            ints(name, 1)
        enc = {n: len(getattr(self, n)) for n in ("enc_depths", "enc_channels", "enc_heads")}
        dec = {n: len(getattr(self, n)) for n in ("dec_depths", "dec_channels", "dec_heads", "strides")}
        if len(set(enc.values())) > 1:
            problems.append(f"enc_depths, enc_channels and enc_heads must have one entry per stage, got {enc}")
        if len(set(dec.values())) > 1:
            problems.append(f"dec_depths, dec_channels, dec_heads and strides must have one entry per stage "
                            f"transition, got {dec}")
        if enc and dec and max(enc.values()) != max(dec.values()) + 1:
            problems.append(f"the U-Net needs len(enc_depths) == len(strides) + 1, got {len(self.enc_depths)} "
                            f"encoder stages and {len(self.strides)} strides")
        if isinstance(self.strides, tuple) and any(isinstance(s, int) and (s < 2 or s & (s - 1))
                                                   for s in self.strides):
            problems.append(f"strides must be powers of two >= 2 (pooling drops code bits), got {self.strides!r}")
        for chans, heads in (("enc_channels", "enc_heads"), ("dec_channels", "dec_heads")):
            pairs = zip(getattr(self, chans), getattr(self, heads), strict=False)
            bad = [(c, h) for c, h in pairs if isinstance(c, int) and isinstance(h, int) and h > 0 and c % h]
            if bad:
                problems.append(f"{chans} must be divisible by {heads}, got (channels, heads) {bad}")
        positive_int("patch_size")
        number("mlp_ratio", 0, math.inf, low_open=True)
        number("drop_path", 0, 1)
        # decoder
        positive_int("decoder_k")
        positive_int("decoder_blocks")
        positive_int("decoder_channels")
        positive_int("decoder_pos_hidden")
        positive_int("decoder_weight_hidden")
        number("decoder_ffn_ratio", 0, math.inf, low_open=True)
        number("decoder_dropout", 0, 1)
        positive_int("query_chunk")
        positive_int("knn_chunk")
        return problems

    def check(self) -> None:
        """Raise `ValueError` listing every problem `validate` finds."""
        problems = self.validate()
        if problems:
            raise ValueError("invalid LTEConfig: " + "; ".join(problems))


_PAPER: dict[str, Any] = {}  # the dataclass defaults are the published configuration

_TINY: dict[str, Any] = dict(
    grouping_ratios=(0.5, 0.5),
    grouping_k=(16, 16),
    grouping_channels=(32, 64),
    sampler="voxel",  # exact FPS is a sequential loop of N/2 steps: seconds per scene on a CPU
    grid_size=0.02,
    enc_depths=(1, 1, 1),
    enc_channels=(32, 48, 48),
    enc_heads=(2, 3, 3),
    strides=(2, 2),
    dec_depths=(1, 1),
    dec_channels=(32, 48),
    dec_heads=(2, 3),
    patch_size=64,
    drop_path=0.0,
    decoder_k=16,
    decoder_blocks=2,
    decoder_channels=64,
    decoder_pos_hidden=16,
    decoder_weight_hidden=32,
    decoder_dropout=0.0,
    query_chunk=4096,
)

PRESETS: dict[str, dict[str, Any]] = {
    "paper": _PAPER,
    "default": _PAPER,
    "tiny": _TINY,
}
LTEConfig.PRESETS = PRESETS
