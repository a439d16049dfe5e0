"""The two TD target rules on hand-made batches."""

from __future__ import annotations

import pytest
import torch

from tb3nav.training.targets import double_dqn_target, dqn_target, td_target

R = torch.tensor([1.0, 2.0, -3.0])
TERM = torch.tensor([0.0, 1.0, 0.0])  # the third is a timeout: truncated, NOT terminated
Q_ONLINE = torch.tensor([[1.0, 5.0, 2.0], [3.0, 0.0, 4.0], [0.0, 1.0, 9.0]])
Q_TARGET = torch.tensor([[2.0, 1.0, 7.0], [6.0, 8.0, 0.0], [4.0, 3.0, 5.0]])


def test_dqn_target_uses_max_of_target_net():
    y = dqn_target(R, TERM, Q_TARGET, 0.5)
    assert torch.allclose(y, torch.tensor([1.0 + 0.5 * 7.0, 2.0, -3.0 + 0.5 * 5.0]))


def test_double_target_selects_with_online_evaluates_with_target():
    y = double_dqn_target(R, TERM, Q_ONLINE, Q_TARGET, 0.5)
    # argmax online: row0 -> 1 (target 1.0), row2 -> 2 (target 5.0); row1 terminal.
    assert torch.allclose(y, torch.tensor([1.0 + 0.5 * 1.0, 2.0, -3.0 + 0.5 * 5.0]))
    # Double never exceeds the max-based target.
    assert torch.all(y <= dqn_target(R, TERM, Q_TARGET, 0.5))


def test_terminal_does_not_bootstrap_and_truncation_does():
    y = double_dqn_target(R, torch.ones(3), Q_ONLINE, Q_TARGET, 0.99)
    assert torch.equal(y, R)
    y = dqn_target(R, torch.zeros(3), Q_TARGET, 1.0)
    assert torch.allclose(y, R + Q_TARGET.max(1).values)


class _Fixed(torch.nn.Module):
    def __init__(self, q: torch.Tensor) -> None:
        super().__init__()
        self.q = q

    def forward(self, x):
        return self.q[: x.shape[0]]


def test_td_target_dispatch_and_no_grad():
    online, target = _Fixed(Q_ONLINE.clone().requires_grad_()), _Fixed(Q_TARGET.clone().requires_grad_())
    s = torch.zeros(3, 4)
    yd = td_target("dqn", R, TERM, s, online, target, 0.5)
    yy = td_target("double", R, TERM, s, online, target, 0.5)
    assert not yd.requires_grad and not yy.requires_grad
    assert torch.allclose(yd, dqn_target(R, TERM, Q_TARGET, 0.5))
    assert torch.allclose(yy, double_dqn_target(R, TERM, Q_ONLINE, Q_TARGET, 0.5))
    with pytest.raises(ValueError, match="target"):
        td_target("triple", R, TERM, s, online, target, 0.5)
