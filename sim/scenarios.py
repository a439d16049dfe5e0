"""Seeded evaluation scenarios: fixed (start, goal, obstacle phase) episodes.

``make_scenarios(world_or_config, n, seed)`` is deterministic for a seed: a random
free-space start (clearance = robot radius + ``start_margin_m``) with a random yaw, a goal by
the world's rule (ROBOTIS grid / list / uniform / free space; without the last-goal rule) at
least ``min_goal_distance_m`` from the start and clear of static obstacles, and a random
obstacle clock phase. Pass them to ``env.reset(options={"scenarios": [...]})``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.freespace import FreeSpaceSampler, WorldArrays
from tb3nav.sim.goals import GoalSampler
from tb3nav.sim.nav2map import world_from_config
from tb3nav.sim.worlds import World, static_world


@dataclass(frozen=True)
class Scenario:
    """One evaluation episode (world frame, m / rad / s)."""

    start_x: float
    start_y: float
    start_yaw: float
    goal_x: float
    goal_y: float
    obstacle_phase_s: float = 0.0

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Scenario":
        return cls(**{k: float(d[k]) for k in cls.__dataclass_fields__})


def make_scenarios(world_or_config: World | SimConfig, n: int, seed: int,
                   contract: PolicyContract | None = None, min_goal_distance_m: float = 0.5,
                   start_margin_m: float | None = None) -> list[Scenario]:
    """``n`` scenarios, deterministic for ``seed`` (see the module docstring)."""
    if isinstance(world_or_config, SimConfig):
        cfg = world_or_config
        world = world_from_config(cfg.stage, cfg.variant, cfg.map_yaml)
        contract = contract or cfg.contract
        margin = cfg.start_margin_m if start_margin_m is None else start_margin_m
    elif isinstance(world_or_config, World):
        world = world_or_config
        contract = contract or PolicyContract()
        margin = SimConfig().start_margin_m if start_margin_m is None else start_margin_m
    else:
        raise ValueError(f"make_scenarios: expected a World or SimConfig, got {type(world_or_config).__name__}")
    if not (isinstance(n, (int, np.integer)) and n >= 0):
        raise ValueError(f"make_scenarios: n must be an int >= 0, got {n!r}")
    radius = float(contract.robot["radius_m"])
    rng = np.random.default_rng(seed)
    arrays = WorldArrays(world)
    static = WorldArrays(static_world(world))
    free = FreeSpaceSampler(arrays)
    goals = GoalSampler(world.goal_rule, FreeSpaceSampler(static))
    period = world.obstacle_period_s if world.moving else 0.0
    phase = rng.uniform(0.0, period, n) if period else np.zeros(n)
    starts = free.sample(rng, n, radius + margin, phase)
    yaw = rng.uniform(-math.pi, math.pi, n)
    out_goals = np.empty((n, 2))
    todo = np.arange(n)
    for _ in range(200):
        if todo.size == 0:
            break
        g, _ = goals.draw(rng, np.full((todo.size, 2), np.nan), np.full(todo.size, -1), starts[todo],
                          phase[todo], min_distance_m=min_goal_distance_m, use_last_goal_rule=False)
        ok = static.clearance(g[:, 0], g[:, 1], 0.0, grid_max_r=radius + 0.05) >= radius + 0.05
        out_goals[todo[ok]] = g[ok]
        todo = todo[~ok]
    if todo.size:
        raise ValueError(f"make_scenarios: no reachable goal found for {todo.size} scenarios in {world.name}")
    return [Scenario(float(starts[i, 0]), float(starts[i, 1]), float(yaw[i]), float(out_goals[i, 0]),
                     float(out_goals[i, 1]), float(phase[i])) for i in range(n)]
