"""Learning from the privileged teacher: the pieces of DQfD (Hester et al., 2018) around Double DQN.

:func:`large_margin_loss` (``max_a [Q(s, a) + l(a_E, a)] - Q(s, a_E)``, ``l = margin`` off the
teacher's action ``a_E``), :func:`l2_penalty` (the weights' sum of squares, no biases),
:func:`teacher_share_at` (its decaying share of the agent's actions), :func:`collect_demonstrations`
(the teacher drives every env into a demonstration buffer) and :func:`pretrain` (updates on the
demonstrations alone). Q values and the margin are in learning units (reward x ``reward_scale``)."""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np
import torch

from tb3nav.sim.outcomes import OUTCOME_GOAL
from tb3nav.training.replay import ReplayBuffer, TransitionStore, make_transition


def large_margin_loss(q: torch.Tensor, expert_action: torch.Tensor, margin: float) -> torch.Tensor:
    """(B,) DQfD's supervised loss per sample: ``max_a [Q(s, a) + margin [a != a_E]] - Q(s, a_E)``.

    ``q`` (B, A), ``expert_action`` (B,) int64. Never negative; zero when ``Q(s, a_E) >=
    Q(s, a) + margin`` for every other action a.
    """
    l = torch.full_like(q, float(margin))
    l.scatter_(1, expert_action.unsqueeze(1), 0.0)
    q_e = q.gather(1, expert_action.unsqueeze(1)).squeeze(1)
    return (q + l).max(dim=1).values - q_e


def l2_penalty(module: torch.nn.Module) -> torch.Tensor:
    """Sum of squares of every weight matrix of ``module`` (biases are not penalised)."""
    return sum((p * p).sum() for name, p in module.named_parameters() if name.endswith("weight"))


def teacher_share_at(cfg, env_steps: int) -> float:
    """``teacher_explore_start`` decayed linearly to 0 over ``teacher_explore_steps`` env steps."""
    if cfg.teacher.explore_start <= 0:
        return 0.0
    return cfg.teacher.explore_start * max(0.0, 1.0 - env_steps / cfg.teacher.explore_steps)


def teacher_masks(cfg, env_steps: int, k: int, rng: np.random.Generator, teacher: Any
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Which of the ``k`` envs the ``teacher`` acts in this vector step (its share of exploration,
    :func:`teacher_share_at`) and which it is asked about (those plus its labels,
    ``teacher_label_share``, only in worlds without movers with ``teacher_label_worlds=static``):
    ``(acts, asked)``, (num_envs,) bool each. A part that is off draws nothing from ``rng``."""
    share = teacher_share_at(cfg, env_steps)
    acts = rng.random(k) < share if share > 0 else np.zeros(k, dtype=bool)
    if not cfg.teacher.label_share:
        return acts, acts
    label = rng.random(k) < cfg.teacher.label_share
    if cfg.teacher.label_worlds == "static":
        label &= teacher.static_envs()
    return acts, acts | label


def collect_demonstrations(env: Any, teacher: Any, obs: np.ndarray, store: TransitionStore, env_steps: int,
                           reward_scale: float, goal_is_terminal: bool) -> tuple[np.ndarray, dict[str, Any]]:
    """Let ``teacher`` drive every env of ``env`` for at least ``env_steps`` env steps (whole
    vector steps); every transition goes to ``store`` with its action as the teacher's. Returns
    the last obs (the agent continues from there) and counts (steps, episodes ended, goals,
    collisions)."""
    k = int(env.num_envs)
    steps = goals = collisions = ended = 0
    while steps < env_steps:
        actions = teacher.act()
        next_obs, reward, terminated, truncated, info = env.step(actions)
        t = make_transition(obs, actions, reward, next_obs, terminated, truncated, info, reward_scale=reward_scale,
                            goal_is_terminal=goal_is_terminal, goal_outcome=OUTCOME_GOAL)
        store.add(t, actions)  # every action is the teacher's
        outcome = np.asarray(info.get("outcome", np.zeros(k, dtype=np.int64)))
        goals += int((outcome == OUTCOME_GOAL).sum())
        collisions += int(np.asarray(terminated, dtype=bool).sum() - (outcome == OUTCOME_GOAL)[terminated].sum())
        ended += int((np.asarray(terminated) | np.asarray(truncated)).sum())
        obs = next_obs
        steps += k
    return obs, {"env_steps": steps, "episodes_ended": ended, "goals": goals, "collisions": collisions,
                 "transitions": len(store.buffer)}


def pretrain(learner: Any, demo: ReplayBuffer, updates: int, batch_size: int, record_loss=None) -> dict[str, Any]:
    """``updates`` of the learner's own update (TD + margin + L2) on demonstration batches."""
    t0 = time.perf_counter()
    total = 0.0
    for _ in range(int(updates)):
        loss = learner.update(demo.sample(batch_size))
        total += loss
        if record_loss is not None:
            record_loss(loss)
    wall = time.perf_counter() - t0
    print(f"tb3nav train: pre-trained {updates} updates on {len(demo)} demonstrations in {wall:.0f} s "
          f"(mean loss {total / max(updates, 1):.4f})", file=sys.stderr, flush=True)
    return {"updates": int(updates), "wall_s": wall, "mean_loss": total / max(updates, 1)}
