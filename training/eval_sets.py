"""Evaluation on world sets: any policy on (World, scenarios) pairs, with navigation metrics.

A world set (:class:`tb3nav.training.worldsets.WorldSet`) holds worlds and fixed scenarios
(ROBOTIS stages with ``make_scenarios``, held-out procedural worlds, Nav2 maps). Each world
runs its scenarios in one vector env built from the POLICY's contract; all worlds step in
lockstep so a model acts on one batch. Episodes end at the goal, a collision or the step limit
(per scenario: ``max(min_steps, time_factor x optimal time)``).

Metrics per set (``SetResult.summary``): success / collision / timeout rates, mean time to goal
(s, successes), mean path length (m, successes), clearance between the robot's disc and the
nearest obstacle (m; moving ones included) over every step of every episode: the minimum and
the 5th percentile, and the mean time-efficiency score
``success x T_opt / clip(T, 2 T_opt, 8 T_opt)`` with ``T_opt = A* length / v_max``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from tb3nav.runtime.contract import PolicyContract
from tb3nav.training.map_eval import time_efficiency
from tb3nav.training.worldsets import WorldSet, path_length

V_MAX_M_S = 0.15  # the design's top speed: optimal times are measured at it


@dataclass
class SetResult:
    summary: dict[str, Any]
    per_episode: list[dict[str, Any]]
    trajectories: list[tuple[Any, np.ndarray, Any]]  # (world, (T, 2) xy, scenario) of recorded episodes


def stage_set(stage: int, episodes: int, seed: int, contract: PolicyContract | None = None) -> WorldSet:
    """A ROBOTIS stage with ``episodes`` seeded scenarios (as ``tb3nav eval``) and A* lengths."""
    from tb3nav.sim.scenarios import make_scenarios
    from tb3nav.sim.worlds import stage_world
    from tb3nav.training.astar import rasterise

    contract = contract or PolicyContract()
    world = stage_world(stage)
    scen = make_scenarios(world, episodes, seed, contract=contract)
    occ = rasterise(world, 0.05, float(contract.robot["radius_m"]) + 0.02)
    lengths = []
    for s in scen:
        length = path_length(occ, s.start_x, s.start_y, s.goal_x, s.goal_y)
        lengths.append(length if math.isfinite(length) else math.hypot(s.goal_x - s.start_x, s.goal_y - s.start_y))
    return WorldSet(f"stage{stage}", (world,), (tuple(scen),), (tuple(lengths),))


def named_set(name: str, episodes: int, seed: int, procedural_offset: int | None = None) -> WorldSet:
    """A set by name: ``stage1``..``stage4`` (scenarios drawn from ``seed``) or
    ``procedural_static`` / ``procedural_moving`` (held-out worlds from ``procedural_offset``,
    default: the test offsets of :mod:`tb3nav.training.worldsets`)."""
    from tb3nav.training.worldsets import procedural_set

    if name.startswith("stage"):
        return stage_set(int(name[5:]), episodes, seed)
    if name not in ("procedural_static", "procedural_moving"):
        raise ValueError(f"set {name!r}: not stage1-4, procedural_static or procedural_moving")
    return procedural_set(episodes, moving=name == "procedural_moving", offset=procedural_offset)


def evaluate_set(make_policy: Callable[[], Any], world_set: WorldSet, *, sim_overrides: dict | None = None,
                 min_steps: int = 500, time_factor: float = 10.0, seed: int = 0, record: int = 0) -> SetResult:
    """Run every scenario of ``world_set`` once with the greedy policy (see the module doc).

    ``record``: keep the xy trajectory of the first episode of the first ``record`` worlds.
    """
    from tb3nav.sim.env import OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_TIMEOUT, Tb3NavVectorEnv
    from tb3nav.training.envs import make_sim_config

    first = make_policy()
    contract: PolicyContract = first.contract
    dt = contract.control_period_s
    bindable = hasattr(first, "bind")
    runs = []
    for j, (world, scen) in enumerate(world_set.pairs()):
        t_opt = np.asarray(world_set.astar_length_m[j]) / V_MAX_M_S
        limit = int(max(min_steps, math.ceil(time_factor * float(t_opt.max()) / dt)))
        cfg = make_sim_config(stage=world.stage or 1, contract=contract, on_goal="reset", max_steps=limit,
                              random_start=False, overrides=sim_overrides or {})
        env = Tb3NavVectorEnv(len(scen), config=cfg, world=world)
        obs, _ = env.reset(seed=seed + j, options={"scenarios": scen})
        policy = (first if j == 0 else make_policy()) if bindable else first
        if bindable:
            policy.bind(env)
        n = len(scen)
        runs.append({"env": env, "obs": obs, "policy": policy, "t_opt": t_opt, "done": np.zeros(n, bool),
                     "outcome": np.zeros(n, np.int64), "steps": np.zeros(n, np.int64), "path": np.zeros(n),
                     "min_clear": np.full(n, np.inf), "clear": [], "traj": [] if j < record else None,
                     "scen": scen[0]})
    while not all(r["done"].all() for r in runs):
        live = [r for r in runs if not r["done"].all()]
        if bindable:
            acts = [np.asarray(r["policy"].act_batch(r["obs"]), dtype=np.int64) for r in live]
        else:
            a = np.asarray(first.act_batch(np.concatenate([r["obs"] for r in live])), dtype=np.int64)
            acts = np.split(a, np.cumsum([len(r["obs"]) for r in live])[:-1])
        for r, act in zip(live, acts):
            env = r["env"]
            if r["traj"] is not None and not r["done"][0]:
                r["traj"].append((float(env.sim.x[0]), float(env.sim.y[0])))
            obs, _, term, trunc, info = env.step(act)
            active = ~r["done"]
            sim = env.sim
            # clearance after the step (before autoreset moved finished rows): use final states
            clear = sim.clearance() - sim.radius_m
            fin = (np.asarray(term) | np.asarray(trunc)) & active
            if fin.any():
                # rows that finished were reset: their last clearance is the collision / goal pose,
                # approximated by 0 for collisions and skipped otherwise
                oc = np.asarray(info["outcome"])
                r["outcome"][fin] = oc[fin]
                r["steps"][fin] = np.asarray(info["episode_length"])[fin]
                r["path"][fin] = np.asarray(info["path_length"])[fin]
                coll = fin & (oc == OUTCOME_COLLISION)
                r["min_clear"][coll] = 0.0
                r["clear"].append(np.zeros(int(coll.sum())))
            ok = active & ~fin
            r["clear"].append(clear[ok])
            r["min_clear"][ok] = np.minimum(r["min_clear"][ok], clear[ok])
            r["steps"][ok] += 1
            r["done"] |= fin
            r["obs"] = obs
    per: list[dict[str, Any]] = []
    all_clear = []
    for j, r in enumerate(runs):
        all_clear += r["clear"]
        times = r["steps"] * dt
        scores = time_efficiency(r["outcome"] == OUTCOME_GOAL, times, np.asarray(r["t_opt"], dtype=float))
        for i in range(len(r["outcome"])):
            per.append({"world": r["env"].sim.world.name, "scenario": i, "outcome": int(r["outcome"][i]),
                        "time_s": float(times[i]), "path_length_m": float(r["path"][i]),
                        "optimal_time_s": float(r["t_opt"][i]), "min_clearance_m": float(r["min_clear"][i]),
                        "time_efficiency": float(scores[i])})
        r["env"].close()
    oc = np.array([p["outcome"] for p in per])
    goal = oc == OUTCOME_GOAL
    clear = np.concatenate(all_clear) if all_clear else np.zeros(0)
    summary = {
        "set": world_set.name, "episodes": len(per), "worlds": len(runs),
        "success_rate": float(goal.mean()),
        "collision_rate": float((oc == OUTCOME_COLLISION).mean()),
        "timeout_rate": float((oc == OUTCOME_TIMEOUT).mean()),
        "mean_time_to_goal_s": float(np.mean([p["time_s"] for p, g in zip(per, goal) if g])) if goal.any() else math.nan,
        "mean_path_length_m": float(np.mean([p["path_length_m"] for p, g in zip(per, goal) if g])) if goal.any() else math.nan,
        "min_clearance_m": float(clear.min()) if clear.size else math.nan,
        "p5_clearance_m": float(np.percentile(clear, 5)) if clear.size else math.nan,
        "time_efficiency": float(np.mean([p["time_efficiency"] for p in per])),
    }
    trajs = [(r["env"].sim.world, np.asarray(r["traj"]), r["scen"]) for r in runs if r["traj"]]
    return SetResult(summary, per, trajs)


__all__ = ["SetResult", "V_MAX_M_S", "evaluate_set", "stage_set"]
