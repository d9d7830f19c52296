"""`ConstantIrradiance`: one learnable RGB irradiance for every query of every scene.

It ignores the scene entirely, so it is the floor every real model must beat (a leaderboard
anchor), and, being tiny and deterministic, the model the training, checkpoint and export
machinery is tested with. The irradiance is ``softplus(raw)`` so it stays positive, as the
published models' Softplus heads do. ``trainable=False`` freezes it (a fixed constant: `raw` is
then a parameter without gradient, still saved in checkpoints).

    forward(scene_points [N, 12], query_points [M, 9]) -> [M, 3]   (the model's dtype, float32)
    encode(scene_points) -> [3];  decode(encoded [3], query_points) -> [M, 3]

Inputs are checked like every model's (`gi_bench.baselines.common`: shape, float dtype, finite,
N >= 1), although the values are never used, so a broken data pipeline fails the same way with
this model as with the real ones. The checks are skipped while torch.export / TorchScript trace the
model (they are data-dependent; `gi_bench.baselines.export.load_model_file` runs them instead).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import torch
from torch import nn

from gi_bench.baselines.common import check_query_points, check_scene_points

MODEL_NAME = "constant"


@dataclass
class ConstantConfig:
    """Configuration of `ConstantIrradiance`: the starting irradiance (W·m⁻², every channel) and
    whether training may change it."""

    init_irradiance: float = 1.0
    trainable: bool = True

    PRESETS = ("default",)  # class attribute (not a field): the names `preset` accepts

    @classmethod
    def preset(cls, name: str) -> ConstantConfig:
        if name != "default":
            raise KeyError(f"unknown constant preset {name!r}; choose one of {', '.join(cls.PRESETS)}")
        return cls()

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> ConstantConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"unknown ConstantConfig field(s) {', '.join(unknown)}")
        return cls(**data)

    def __post_init__(self) -> None:
        if not (isinstance(self.init_irradiance, int | float) and math.isfinite(self.init_irradiance)
                and self.init_irradiance > 0):
            raise ValueError(f"init_irradiance must be a finite number > 0, got {self.init_irradiance!r}")
        if not isinstance(self.trainable, bool):
            raise ValueError(f"trainable must be true or false, got {self.trainable!r}")


def _inverse_softplus(y: float) -> float:
    # softplus(x) = log(1 + e^x)  =>  x = log(e^y - 1) = y + log(1 - e^-y) (stable for large y)
    return y + math.log(-math.expm1(-y))


def _checking() -> bool:
    """False while torch.export or TorchScript trace the model: data-dependent checks cannot be traced."""
    return not (torch.jit.is_tracing() or torch.compiler.is_compiling())


class ConstantIrradiance(nn.Module):
    """Predicts softplus(raw) (3 channels) at every query point, whatever the scene."""

    def __init__(self, config: ConstantConfig | None = None) -> None:
        super().__init__()
        self.config = config or ConstantConfig()
        self.raw = nn.Parameter(torch.full((3,), _inverse_softplus(float(self.config.init_irradiance))),
                                requires_grad=self.config.trainable)

    def irradiance(self) -> torch.Tensor:
        """[3] the predicted irradiance."""
        return nn.functional.softplus(self.raw)

    def encode(self, scene_points: torch.Tensor) -> torch.Tensor:
        if _checking():
            check_scene_points(scene_points)
        # Nothing about the scene is kept; the "encoding" is the constant itself.
        return self.irradiance()

    def decode(self, encoded: torch.Tensor, query_points: torch.Tensor) -> torch.Tensor:
        if _checking():
            check_query_points(query_points)
        # [3] -> [M, 3]; `expand` keeps M symbolic under torch.export.
        return encoded.unsqueeze(0).expand(query_points.shape[0], 3)

    def forward(self, scene_points: torch.Tensor, query_points: torch.Tensor) -> torch.Tensor:
        return self.decode(self.encode(scene_points), query_points)
