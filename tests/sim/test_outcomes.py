"""sim.outcomes.episode_end: the one rule that ends an episode (env, lockstep envs, evaluation engine)."""

from __future__ import annotations

import numpy as np

from tb3nav.sim.outcomes import (
    OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_NONE, OUTCOME_STUCK, OUTCOME_TIMEOUT, episode_end,
)


def test_a_collision_wins_over_the_goal_over_stuck_over_the_timeout():
    #            collision+goal, goal at the limit, stuck+goal, stuck at the limit, limit, running
    collided = np.array([1, 0, 0, 0, 0, 0], dtype=bool)
    reached = np.array([1, 1, 1, 0, 0, 0], dtype=bool)
    stuck = np.array([1, 0, 1, 1, 0, 0], dtype=bool)
    steps = np.array([3, 10, 3, 10, 10, 3])
    out, term, trunc = episode_end(collided, reached, steps, 10, stuck=stuck)
    assert out.tolist() == [OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_GOAL, OUTCOME_STUCK, OUTCOME_TIMEOUT, OUTCOME_NONE]
    assert term.tolist() == [True, True, True, True, False, False]
    assert trunc.tolist() == [False, False, False, False, True, False]


def test_a_goal_followed_by_a_new_one_names_the_outcome_but_ends_nothing():
    out, term, trunc = episode_end(np.array([0, 0], bool), np.array([1, 1], bool), np.array([4, 9]), np.array([9, 9]),
                                   goal_terminal=False)
    assert out.tolist() == [OUTCOME_GOAL, OUTCOME_GOAL]
    assert term.tolist() == [False, False] and trunc.tolist() == [False, True]  # the limit still truncates
