"""What every gi-bench model shares: the input contract and its checks.

A model maps one scene to irradiance at its query points:

    scene_points: [N, 12] float32  x y z nx ny nz albedo_rgb emission_rgb  (metres, Z up, linear RGB,
                                   emission in W·sr⁻¹·m⁻²)
    query_points: [M, 9]  float32  x y z nx ny nz albedo_rgb
    returns       [M, 3]  float32  irradiance (W·m⁻², linear RGB, >= 0)

`check_inputs` turns every malformed input into one `ModelInputError` (a `ValueError`) that names
the problem, instead of a crash deep inside a kernel.
"""

from __future__ import annotations

import torch

SCENE_CHANNELS = 12
QUERY_CHANNELS = 9


class ModelInputError(ValueError):
    """Inputs that break the model contract (shape, dtype, non-finite values, empty scene)."""


def _check(name: str, x, channels: int, allow_empty: bool) -> None:
    if not isinstance(x, torch.Tensor):
        raise ModelInputError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim != 2 or x.shape[1] != channels:
        raise ModelInputError(f"{name} must have shape [n, {channels}], got {list(x.shape)}")
    if not x.is_floating_point():
        raise ModelInputError(f"{name} must be a floating-point tensor, got {x.dtype}")
    if x.shape[0] == 0 and not allow_empty:
        raise ModelInputError(f"{name} is empty: a scene needs at least one point")
    if x.numel() and not bool(torch.isfinite(x).all()):
        bad = (~torch.isfinite(x)).any(dim=1).nonzero()[:, 0]
        raise ModelInputError(f"{name} has non-finite values in {bad.numel()} rows (first at row {int(bad[0])})")


def check_scene_points(scene_points) -> None:
    """Raise `ModelInputError` unless scene_points is a finite float [N>=1, 12] tensor (for `encode`)."""
    _check("scene_points", scene_points, SCENE_CHANNELS, allow_empty=False)


def check_query_points(query_points) -> None:
    """Raise `ModelInputError` unless query_points is a finite float [M>=0, 9] tensor (for `decode`)."""
    _check("query_points", query_points, QUERY_CHANNELS, allow_empty=True)


def check_inputs(scene_points, query_points) -> None:
    """Raise `ModelInputError` unless scene_points is [N>=1, 12] and query_points is [M>=0, 9], finite floats,
    on the same device."""
    _check("scene_points", scene_points, SCENE_CHANNELS, allow_empty=False)
    _check("query_points", query_points, QUERY_CHANNELS, allow_empty=True)
    if scene_points.device != query_points.device:
        raise ModelInputError(f"scene_points is on {scene_points.device} but query_points on {query_points.device}; "
                              "move both to one device")
