"""TD targets for DQN and Double DQN (pure torch functions, no state).

``dqn`` (ROBOTIS): ``y = r + gamma * max_a Q_target(s', a)``; ``double`` (the paper, van Hasselt
et al.): ``y = r + gamma * Q_target(s', argmax_a Q_online(s', a))``. ``terminated`` transitions do
not bootstrap; a timeout is a truncation and bootstraps from the true final observation.
``gamma`` may be ``gamma ** n`` for n-step returns (``r`` the discounted n-step sum)."""

from __future__ import annotations

import torch

TARGET_RULES = ("double", "dqn")


def dqn_target(
    reward: torch.Tensor, terminated: torch.Tensor, q_next_target: torch.Tensor, gamma: float | torch.Tensor
) -> torch.Tensor:
    """``r + gamma * (1 - terminated) * max_a Q_target(s', a)``; shapes (..., B), (..., B), (..., B, A)
    (a leading axis: the lockstep trainer's runs)."""
    nxt = q_next_target.max(dim=-1).values
    return reward + gamma * (1.0 - terminated.to(reward.dtype)) * nxt


def double_dqn_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    q_next_online: torch.Tensor,
    q_next_target: torch.Tensor,
    gamma: float | torch.Tensor,
) -> torch.Tensor:
    """``r + gamma * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a))``; shapes as :func:`dqn_target`."""
    a_star = q_next_online.argmax(dim=-1, keepdim=True)
    nxt = q_next_target.gather(-1, a_star).squeeze(-1)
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


# ---- the ROBOTIS ROS 1 loop (REFERENCE.md section 7; docs/training.md cites the source lines) ----


def robotis_global_step(env_steps: int, episodes: int) -> int:
    """ROBOTIS's ``global_step`` before the next step, for one env: env steps taken minus one per
    finished episode (its loop ``break``s on a done step before ``global_step += 1``)."""
    return int(env_steps) - int(episodes)


def bootstrap_from_online(global_step: int, online_bootstrap_steps: int) -> bool:
    """ROBOTIS: ``if global_step <= agent.target_update: trainModel()`` (online net's values)
    else ``trainModel(True)`` (target net). ``online_bootstrap_steps`` 0 = always the target."""
    return online_bootstrap_steps > 0 and global_step <= online_bootstrap_steps


def keras_rows(
    obs: torch.Tensor,
    action: torch.Tensor,
    y: torch.Tensor,
    q_pred: torch.Tensor,
    next_obs: torch.Tensor,
    reward: torch.Tensor,
    terminated: torch.Tensor,
    terminal_rows: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    """ROBOTIS's Keras training rows ``(X, Y)`` for a batch.

    Each transition gives the row ``(s, Y)`` with ``Y = q_pred`` (the net's own prediction of
    every output, ``model.predict``) except ``Y[a] = y``, so the MSE over all outputs pulls only
    the taken action toward its TD target (the others toward the dropout-free prediction). With
    ``terminal_rows`` every terminated transition adds ``(s', [r] * A)``. Shapes: obs (B, S),
    action (B,) int64, y (B,), q_pred (B, A), next_obs (B, S), reward (B,), terminated (B,).
    """
    rows = torch.arange(obs.shape[0])
    target = q_pred.detach().clone()
    target[rows, action] = y.to(target.dtype)
    if not terminal_rows:
        return obs, target
    m = terminated.to(torch.bool)
    extra_y = reward[m].to(target.dtype).unsqueeze(1).expand(-1, target.shape[1])
    return torch.cat([obs, next_obs[m]]), torch.cat([target, extra_y])


def keras_fit_batches(n_rows: int, batch_size: int, generator: torch.Generator | None = None) -> list[torch.Tensor]:
    """Row indices of Keras ``fit(X, Y, batch_size, epochs=1)`` (``shuffle=True``): a random
    permutation cut into batches of ``batch_size`` (the last one shorter), one gradient step each."""
    return list(torch.randperm(int(n_rows), generator=generator).split(int(batch_size)))
