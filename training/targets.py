"""TD targets for DQN and Double DQN (pure torch functions, no state).

Both rules share everything except how the next-state value is chosen:

- ``dqn`` (ROBOTIS reference): ``y = r + gamma * max_a Q_target(s', a)``
- ``double`` (the paper, van Hasselt et al.): ``a* = argmax_a Q_online(s', a)``,
  ``y = r + gamma * Q_target(s', a*)``

``terminated`` transitions (collision, goal) do not bootstrap. A timeout is a truncation,
not a termination: its transition is stored with ``terminated=False`` and bootstraps from the
true final observation. ``gamma`` may be ``gamma ** n`` for n-step returns (``r`` is then the
discounted n-step reward sum).
"""

from __future__ import annotations

import torch

TARGET_RULES = ("double", "dqn")


def dqn_target(
    reward: torch.Tensor, terminated: torch.Tensor, q_next_target: torch.Tensor, gamma: float | torch.Tensor
) -> torch.Tensor:
    """``r + gamma * (1 - terminated) * max_a Q_target(s', a)``; shapes (B,), (B,), (B, A)."""
    nxt = q_next_target.max(dim=1).values
    return reward + gamma * (1.0 - terminated.to(reward.dtype)) * nxt


def double_dqn_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    q_next_online: torch.Tensor,
    q_next_target: torch.Tensor,
    gamma: float | torch.Tensor,
) -> torch.Tensor:
    """``r + gamma * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a))``."""
    a_star = q_next_online.argmax(dim=1, keepdim=True)
    nxt = q_next_target.gather(1, a_star).squeeze(1)
    return reward + gamma * (1.0 - terminated.to(reward.dtype)) * nxt


def td_target(
    rule: str,
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_obs: torch.Tensor,
    online: torch.nn.Module,
    target: torch.nn.Module,
    gamma: float | torch.Tensor,
) -> torch.Tensor:
    """The TD target of ``rule`` ("double" | "dqn") for a batch, without gradients."""
    if rule not in TARGET_RULES:
        raise ValueError(f"target: {rule!r} is not one of {TARGET_RULES}")
    with torch.no_grad():
        q_t = target(next_obs)
        if rule == "dqn":
            return dqn_target(reward, terminated, q_t, gamma)
        return double_dqn_target(reward, terminated, online(next_obs), q_t, gamma)
