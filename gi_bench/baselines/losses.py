"""Training losses shared by gi-bench models.

`relative_l2_log_loss` is the published light transport embedding's loss: prediction and target are
tone-mapped by log(1 + x), and the L2 norm of their difference over the whole batch is divided by
the (gradient-free) norm of the tone-mapped prediction plus 0.01:

    loss = ‖log1p(pred) − log1p(target)‖₂ / (‖stopgrad(log1p(pred))‖₂ + 0.01)

Shapes: pred and target [..., 3] (any equal shapes; the norm runs over all elements). Range
[0, inf), lower is better. Irradiance is >= 0; values below 0 are clamped to 0 before log1p (the
Softplus heads never produce them; a target with negative noise would otherwise give NaN).
"""

from __future__ import annotations

import torch


def relative_l2_log_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """[...] prediction, [...] target (same shape, W·m⁻²) -> [] relative L2 loss of log1p values."""
    if pred.shape != target.shape:
        raise ValueError(f"pred and target must have the same shape, got {list(pred.shape)} and "
                         f"{list(target.shape)}")
    out = torch.log1p(pred.clamp(min=0))
    tgt = torch.log1p(target.to(out.dtype).clamp(min=0))
    return torch.linalg.vector_norm(out - tgt) / (torch.linalg.vector_norm(out.detach()) + 0.01)
