"""relative_l2_log_loss: the published formula, its stop-gradient denominator, shape checks."""

import pytest
import torch

from gi_bench.baselines.losses import relative_l2_log_loss


def test_matches_the_formula_written_out():
    g = torch.Generator().manual_seed(0)
    pred, target = torch.rand(50, 3, generator=g) * 10, torch.rand(50, 3, generator=g) * 10
    a, b = torch.log1p(pred), torch.log1p(target)
    want = ((a - b) ** 2).sum().sqrt() / ((a ** 2).sum().sqrt() + 0.01)
    torch.testing.assert_close(relative_l2_log_loss(pred, target), want)
    assert float(relative_l2_log_loss(target, target)) == 0.0


def test_denominator_carries_no_gradient():
    g = torch.Generator().manual_seed(1)
    pred = (torch.rand(20, 3, generator=g) * 5).requires_grad_()
    target = torch.rand(20, 3, generator=g) * 5
    relative_l2_log_loss(pred, target).backward()
    a, b = torch.log1p(pred.detach()), torch.log1p(target)
    diff = a - b
    want = diff / diff.norm() / (a.norm() + 0.01) / (1 + pred.detach())
    torch.testing.assert_close(pred.grad, want)


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="same shape"):
        relative_l2_log_loss(torch.zeros(4, 3), torch.zeros(4, 1))
