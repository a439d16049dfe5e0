"""Episode outcome codes (the ``info["outcome"]`` of the envs): defined here, once.

``OUTCOME_NONE`` while an episode runs; at its end goal, collision or timeout, or ``stuck``
when the deployed stack's progress checker dropped the goal (a failure, evaluation only).
:func:`episode_end` is the one rule that ends an episode (the env, the lockstep envs and the
evaluation engine all call it). No numba: evaluation and plotting code import this cheaply.
"""

from __future__ import annotations

import numpy as np

OUTCOME_NONE = 0
OUTCOME_GOAL = 1
OUTCOME_COLLISION = 2
OUTCOME_TIMEOUT = 3
OUTCOME_STUCK = 4
OUTCOME_NAMES = {OUTCOME_NONE: "none", OUTCOME_GOAL: "goal", OUTCOME_COLLISION: "collision",
                 OUTCOME_TIMEOUT: "timeout", OUTCOME_STUCK: "stuck"}
OUTCOME_CODES = {name: code for code, name in OUTCOME_NAMES.items()}


def episode_end(collided: np.ndarray, reached: np.ndarray, steps: np.ndarray, max_steps: np.ndarray | int,
                goal_terminal: bool = True, stuck: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """This step's end per env: (outcome (N,) int64, terminated, truncated) from a collision, the goal
    reached (within tolerance), a goal dropped as ``stuck`` and the step count against its limit; a
    collision wins over the goal, both over stuck, all over the timeout. ``goal_terminal`` False (a
    new goal follows): reaching it names the outcome but ends nothing."""
    collided = np.asarray(collided, dtype=bool)
    reached = np.asarray(reached, dtype=bool)
    outcome = np.zeros(collided.shape, dtype=np.int64)
    outcome[reached] = OUTCOME_GOAL
    outcome[collided] = OUTCOME_COLLISION  # after the goal: a collision wins
    terminated = (collided | reached) if goal_terminal else collided.copy()
    if stuck is not None:
        st = np.asarray(stuck, dtype=bool) & (outcome == OUTCOME_NONE)
        outcome[st] = OUTCOME_STUCK
        terminated |= st
    truncated = (np.asarray(steps) >= max_steps) & ~terminated
    outcome[truncated & (outcome == OUTCOME_NONE)] = OUTCOME_TIMEOUT
    return outcome, terminated, truncated
