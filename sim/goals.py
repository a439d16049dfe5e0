"""Goal sampling by a world's :class:`~tb3nav.sim.worlds.GoalRule` (vectorised over envs).

ROBOTIS rules (ROS 1 respawnGoal.py): stages 1-3 draw x, y from the 0.1 m grid and reject
goals near the cylinders' or the origin's position and goals within a 1 m box of the last
goal (rejection sampling = uniform over the accepted set, which is what is drawn here);
stage 4 draws from its 13-goal list, never the previous index. Jazzy: uniform, no checks.
"""

from __future__ import annotations

import numpy as np

from tb3nav.sim.freespace import FreeSpaceSampler
from tb3nav.sim.worlds import GoalRule


def robotis_grid_candidates(rule: GoalRule) -> np.ndarray:
    """(K, 2) grid points that pass the static checks (not near a cylinder or the origin)."""
    g = np.asarray(rule.grid_values, dtype=np.float64)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    gx, gy = gx.ravel(), gy.ravel()
    ok = np.ones(gx.shape, dtype=bool)
    for cx, cy in rule.reject_centres:
        ok &= ~((np.abs(gx - cx) <= rule.reject_half_m) & (np.abs(gy - cy) <= rule.reject_half_m))
    return np.stack([gx[ok], gy[ok]], axis=1)


class GoalSampler:
    """Draws goals for a batch of envs; holds no per-env state (the caller passes it)."""

    def __init__(self, rule: GoalRule, free: FreeSpaceSampler) -> None:
        self.rule = rule
        self.free = free
        self._grid = robotis_grid_candidates(rule) if rule.kind == "robotis_grid" else None
        self._list = np.asarray(rule.goals, dtype=np.float64).reshape(-1, 2)
        if rule.kind == "robotis_list" and len(self._list) < 2:
            raise ValueError("GoalRule.goals: a list rule needs at least 2 goals")

    def draw(self, rng: np.random.Generator, prev_goal: np.ndarray, prev_index: np.ndarray,
             robot_xy: np.ndarray, t: np.ndarray, min_distance_m: float = 0.0,
             use_last_goal_rule: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """New goals (n, 2) and list indices (n,) (-1 if not a list rule).

        ``prev_goal`` (n, 2) / ``prev_index`` (n,) are each env's last goal (NaN / -1: none);
        ``min_distance_m`` (>0 only for evaluation scenarios) rejects goals that close to
        ``robot_xy``.
        """
        n = len(prev_index)
        rule = self.rule
        goals = np.empty((n, 2), dtype=np.float64)
        index = np.full(n, -1, dtype=np.int64)
        todo = np.arange(n)
        for _ in range(1000):
            if todo.size == 0:
                break
            m = todo.size
            if rule.kind == "robotis_grid":
                cand = self._grid[rng.integers(0, len(self._grid), m)]
                ok = np.ones(m, dtype=bool)
                if use_last_goal_rule:
                    pg = prev_goal[todo]
                    near = (np.abs(cand[:, 0] - pg[:, 0]) < rule.last_goal_half_m) & (
                        np.abs(cand[:, 1] - pg[:, 1]) < rule.last_goal_half_m)
                    ok &= ~(near & np.isfinite(pg[:, 0]))
                idx = np.full(m, -1, dtype=np.int64)
            elif rule.kind == "robotis_list":
                pi = prev_index[todo]
                idx = rng.integers(0, len(self._list) - 1, m)
                idx = np.where((pi >= 0) & (idx >= pi), idx + 1, idx)
                cand = self._list[idx]
                ok = np.ones(m, dtype=bool)
            elif rule.kind == "uniform":
                cand = rng.uniform(rule.low, rule.high, (m, 2))
                ok = np.ones(m, dtype=bool)
                idx = np.full(m, -1, dtype=np.int64)
            else:  # free_space
                cand = self.free.sample(rng, m, rule.clearance_m, t[todo])
                ok = np.ones(m, dtype=bool)
                idx = np.full(m, -1, dtype=np.int64)
                min_distance_m = max(min_distance_m, rule.min_distance_m)
            if min_distance_m > 0.0:
                r = robot_xy[todo]
                ok &= np.hypot(cand[:, 0] - r[:, 0], cand[:, 1] - r[:, 1]) >= min_distance_m
            goals[todo[ok]] = cand[ok]
            index[todo[ok]] = idx[ok]
            todo = todo[~ok]
        if todo.size:
            raise ValueError(f"goal rule {rule.kind}: no goal found that satisfies the checks")
        return goals, index
