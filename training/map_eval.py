"""Evaluation anywhere: every policy on the same (world, scenarios) sets, with a global path.

The API takes any list of :class:`WorldSet` (a :class:`tb3nav.sim.worlds.World` and its
:class:`tb3nav.sim.scenarios.Scenario` list): a Nav2 map with a scenario file
(:func:`nav2_world_set`), seeded scenarios on a map (:func:`seeded_world_set`), or worlds from
any generator (pass ``WorldSet(name, world, scenarios)``). :func:`evaluate_sets` runs each
policy on each set in one batched :class:`tb3nav.sim.core.BatchSim`:

- *local* policies (the learned model, DWA, APF: anything with ``contract`` and
  ``act_batch``) follow the global path of :mod:`tb3nav.runtime.global_planner` (the same
  planner and the same :class:`tb3nav.runtime.path_follow.PathFollower` as ``tb3nav run
  --map``): each control period the policy's goal is the lookahead point on the path;
- *map-aware* policies (with ``bind(env)``, e.g. A* + pure pursuit) get the final goal and
  the simulator, as in :func:`tb3nav.training.evaluate.evaluate`.

An episode ends at the final goal (the contract's goal tolerance), on a collision, or at the
time limit ``timeout_factor x optimal_time + timeout_extra_s``. Metrics per policy and set:
success / collision / timeout rates, mean time to goal (s) and path length (m) over successes,
the minimum and 5th-percentile clearance (robot surface to the nearest obstacle, m, over every
control step of every episode), and the time-efficiency score: the mean over scenarios of
``success x optimal_time / clip(time, 2 x optimal_time, 8 x optimal_time)``, with
``optimal_time`` = the A* shortest path (inflated by the robot radius, no cost band) / the
policy's linear speed.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from tb3nav.runtime.path_follow import PathFollowConfig, PathFollower
from tb3nav.sim.outcomes import OUTCOME_CODES, OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_NAMES, OUTCOME_TIMEOUT



@dataclass(frozen=True)
class WorldSet:
    """One evaluation set: a world and the scenarios to run in it (world frame, m / rad)."""

    name: str
    world: Any
    scenarios: tuple = ()


@dataclass(frozen=True)
class MapEvalConfig:
    """Evaluation parameters (m, s).

    lookahead_m: path-following lookahead for local policies; plan_margin_m /
    plan_cost_band_m / plan_cost_weight: the global planner's inflation beyond the robot
    radius and soft cost band (as ``tb3nav run --map``); map_resolution_m: raster of worlds
    that have no grid; timeout_factor / timeout_extra_s: the time limit per scenario;
    record: trajectories kept per policy and set (for plots).
    """

    lookahead_m: float = 0.8
    plan_margin_m: float = 0.05
    plan_cost_band_m: float = 0.3
    plan_cost_weight: float = 3.0
    map_resolution_m: float = 0.05
    timeout_factor: float = 8.0
    timeout_extra_s: float = 10.0
    record: int = 50
    seed: int = 0


@dataclass
class PolicyResult:
    """One policy on one set: summary, per-episode rows, recorded trajectories."""

    summary: dict[str, Any]
    per_episode: list[dict[str, Any]]
    trajectories: list[np.ndarray] = field(default_factory=list)
    paths: list[np.ndarray] = field(default_factory=list)


def planners_for(world: Any, radius_m: float, config: MapEvalConfig):
    """(planner for the followed path, planner for the optimal length) on ``world``."""
    from tb3nav.runtime.global_planner import GridPlanner, PlannerConfig
    from tb3nav.sim.nav2map import map_grid_of

    grid = map_grid_of(world, config.map_resolution_m)
    follow = GridPlanner(grid, PlannerConfig(robot_radius_m=radius_m, margin_m=config.plan_margin_m,
                                             cost_band_m=config.plan_cost_band_m,
                                             cost_weight=config.plan_cost_weight))
    shortest = GridPlanner(grid, PlannerConfig(robot_radius_m=radius_m, margin_m=0.0, cost_weight=0.0))
    return follow, shortest


def time_efficiency(success: np.ndarray, time_s: np.ndarray, optimal_s: np.ndarray) -> np.ndarray:
    """Per scenario ``success x optimal / clip(time, 2 optimal, 8 optimal)`` (0 for failures)."""
    t = np.clip(np.nan_to_num(time_s, nan=np.inf), 2.0 * optimal_s, 8.0 * optimal_s)
    return np.where(success, optimal_s / t, 0.0)


def _is_map_aware(policy: Any) -> bool:
    return callable(getattr(policy, "bind", None))


class _SimView:
    """What a map-aware policy's ``bind(env)`` needs: ``env.sim``."""

    def __init__(self, sim: Any) -> None:
        self.sim = sim


def run_policy_on_set(policy: Any, wset: WorldSet, config: MapEvalConfig | None = None) -> PolicyResult:
    """Run ``policy`` once on every scenario of ``wset`` (see the module docstring)."""
    from tb3nav.runtime.global_planner import PlanningError, path_length
    from tb3nav.sim.config import SimConfig
    from tb3nav.sim.core import BatchSim

    config = config or MapEvalConfig()
    scenarios = list(wset.scenarios)
    n = len(scenarios)
    if n == 0:
        raise ValueError(f"world set {wset.name}: no scenarios")
    contract = policy.contract
    radius = float(contract.robot["radius_m"])
    speed = float(contract.actions.linear_m_s)
    dt = float(contract.control_period_s)
    tol = float(contract.goal_tolerance_m)
    follow_planner, shortest_planner = planners_for(wset.world, radius, config)
    optimal_m = np.empty(n)
    paths: list[np.ndarray] = []
    for i, s in enumerate(scenarios):
        try:
            optimal_m[i] = path_length(shortest_planner.plan((s.start_x, s.start_y), (s.goal_x, s.goal_y)))
            paths.append(follow_planner.plan((s.start_x, s.start_y), (s.goal_x, s.goal_y)))
        except PlanningError as exc:
            raise ValueError(f"world set {wset.name}, scenario {i}: {exc}") from None
    optimal_s = optimal_m / speed
    limit_s = config.timeout_factor * optimal_s + config.timeout_extra_s
    sim = BatchSim(wset.world, n, SimConfig(contract=contract), seed=config.seed)
    sim.reset_envs(None, scenarios)
    final = np.array([[s.goal_x, s.goal_y] for s in scenarios])
    local = not _is_map_aware(policy)
    followers = [PathFollower(p, PathFollowConfig(lookahead_m=config.lookahead_m)) for p in paths] if local else []
    if not local:
        policy.bind(_SimView(sim))
    omegas = np.asarray(contract.actions.omegas_rad_s, dtype=np.float64)
    active = np.ones(n, dtype=bool)
    outcome = np.zeros(n, dtype=np.int64)
    steps = np.zeros(n, dtype=np.int64)
    min_clear = np.full(n, np.inf)
    clear_log: list[np.ndarray] = []
    rec = min(n, config.record)
    traj: list[list[tuple[float, float]]] = [[(float(sim.x[i]), float(sim.y[i]))] for i in range(rec)]
    while active.any():
        if local:
            for i in np.nonzero(active)[0]:
                sim.goal_x[i], sim.goal_y[i] = followers[i].target(float(sim.x[i]), float(sim.y[i]))
        actions = np.asarray(policy.act_batch(sim.observe()), dtype=np.int64)
        v = np.where(active, speed, 0.0)
        w = np.where(active, omegas[actions], 0.0)
        collided = sim.step_velocity(v, w, dt, active=active).copy()
        steps[active] += 1
        c = sim.clearance() - radius
        clear_log.append(c[active])
        min_clear = np.where(active, np.minimum(min_clear, c), min_clear)
        for i in range(rec):
            if active[i]:
                traj[i].append((float(sim.x[i]), float(sim.y[i])))
        reached = np.hypot(final[:, 0] - sim.x, final[:, 1] - sim.y) <= tol
        t = steps * dt
        end_c = active & collided
        end_g = active & ~collided & reached
        end_t = active & ~end_c & ~end_g & (t >= limit_s)
        outcome[end_c], outcome[end_g], outcome[end_t] = OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_TIMEOUT
        active &= ~(end_c | end_g | end_t)
    time_s = steps * dt
    goal = outcome == OUTCOME_GOAL
    score = time_efficiency(goal, np.where(goal, time_s, np.nan), optimal_s)
    pooled = np.concatenate(clear_log) if clear_log else np.zeros(0)
    per = [{"scenario": i, "outcome": OUTCOME_NAMES[int(outcome[i])], "time_s": round(float(time_s[i]), 3),
            "path_length_m": round(float(sim.path_length[i]), 4), "min_clearance_m": round(float(min_clear[i]), 4),
            "optimal_path_m": round(float(optimal_m[i]), 4), "optimal_time_s": round(float(optimal_s[i]), 3),
            "time_efficiency": round(float(score[i]), 4), "start": [scenarios[i].start_x, scenarios[i].start_y],
            "goal": [scenarios[i].goal_x, scenarios[i].goal_y]} for i in range(n)]
    name = getattr(policy, "name", None) or getattr(policy, "label", None) or "model"
    summary = {
        "set": wset.name, "policy": str(name), "mode": "global path + local policy" if local else "map-aware",
        "episodes": n,
        "success_rate": float(goal.mean()),
        "collision_rate": float((outcome == OUTCOME_COLLISION).mean()),
        "timeout_rate": float((outcome == OUTCOME_TIMEOUT).mean()),
        "mean_time_to_goal_s": float(time_s[goal].mean()) if goal.any() else math.nan,
        "mean_path_length_m": float(sim.path_length[goal].mean()) if goal.any() else math.nan,
        "mean_optimal_path_m": float(optimal_m.mean()),
        "min_clearance_m": float(pooled.min()) if pooled.size else math.nan,
        "p5_clearance_m": float(np.percentile(pooled, 5)) if pooled.size else math.nan,
        "time_efficiency": float(score.mean()),
        "linear_m_s": speed,
    }
    return PolicyResult(summary, per, [np.asarray(tr) for tr in traj], paths[:rec] if local else [])


def evaluate_sets(policies: Mapping[str, Any], sets: Sequence[WorldSet | tuple],
                  config: MapEvalConfig | None = None) -> dict[str, dict[str, PolicyResult]]:
    """``{set name: {policy name: PolicyResult}}`` for every policy on every set.

    ``sets``: :class:`WorldSet` objects or ``(world, scenarios)`` / ``(name, world, scenarios)``
    tuples, so any world generator plugs in without touching this module.
    """
    out: dict[str, dict[str, PolicyResult]] = {}
    for k, item in enumerate(sets):
        if not isinstance(item, WorldSet):
            item = WorldSet(*item) if len(item) == 3 else WorldSet(getattr(item[0], "name", f"set{k}"), *item)
        res = {}
        for pname, policy in policies.items():
            r = run_policy_on_set(policy, item, config)
            r.summary["policy"] = pname
            res[pname] = r
        out[item.name] = res
    return out


# ----------------------------------------------------------------------------- world sets
def nav2_world_set(map_yaml: str | os.PathLike, scenario_file: str | os.PathLike, robot_radius_m: float = 0.105,
                   name: str | None = None) -> WorldSet:
    """A Nav2 map and a scenario file (YAML or CSV; errors name the line)."""
    from tb3nav.sim.nav2map import load_nav2_map
    from tb3nav.sim.scenario_file import read_scenario_file

    world = load_nav2_map(map_yaml)
    scen = read_scenario_file(scenario_file, world, robot_radius_m)
    return WorldSet(name or f"{world.name}:{Path(scenario_file).name}", world, tuple(scen))


def seeded_world_set(world: Any, n: int, seed: int, min_distance_m: float = 5.0, robot_radius_m: float = 0.105,
                     clearance_m: float = 0.3, name: str | None = None) -> WorldSet:
    """``n`` seeded scenarios on ``world``: free start (clearance ``clearance_m``) and yaw, and a
    free goal at least ``min_distance_m`` away in a straight line that the global planner reaches."""
    from tb3nav.runtime.global_planner import PlanningError
    from tb3nav.sim.freespace import FreeSpaceSampler, WorldArrays
    from tb3nav.sim.scenarios import Scenario

    rng = np.random.default_rng(seed)
    free = FreeSpaceSampler(WorldArrays(world))
    planner, _ = planners_for(world, robot_radius_m, MapEvalConfig())
    out: list[Scenario] = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > 200 * max(n, 1):
            raise ValueError(f"seeded_world_set: found only {len(out)} of {n} scenarios in {world.name}")
        s, g = free.sample(rng, 2, clearance_m, np.zeros(2))
        if math.hypot(*(g - s)) < min_distance_m:
            continue
        try:
            planner.plan(tuple(s), tuple(g))
        except PlanningError:
            continue
        out.append(Scenario(float(s[0]), float(s[1]), float(rng.uniform(-math.pi, math.pi)), float(g[0]), float(g[1])))
    return WorldSet(name or f"{world.name}:seed{seed}", world, tuple(out))


def write_scenario_file(path: str | os.PathLike, scenarios: Sequence[Any]) -> Path:
    """Write scenarios as a YAML scenario file (one flow mapping per line)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    lines = ["scenarios:"] + [f"  - {{start: [{s.start_x:.3f}, {s.start_y:.3f}, {s.start_yaw:.3f}], "
                              f"goal: [{s.goal_x:.3f}, {s.goal_y:.3f}]}}" for s in scenarios]
    p.write_text("\n".join(lines) + "\n")
    return p


# ----------------------------------------------------------------------------- output
def results_to_json(results: dict[str, dict[str, PolicyResult]], config: MapEvalConfig) -> dict[str, Any]:
    def clean(d: dict) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}

    return {"config": asdict(config),
            "sets": {s: {p: {"summary": clean(r.summary), "episodes": r.per_episode} for p, r in res.items()}
                     for s, res in results.items()}}


def format_table(results: dict[str, dict[str, PolicyResult]]) -> str:
    """A markdown table: one row per (set, policy)."""
    head = ("| set | policy | success | collision | timeout | time to goal (s) | path (m) | optimal (m) | "
            "min clear (m) | p5 clear (m) | time eff. |")
    rows = [head, "|" + "---|" * 11]
    for sname, res in results.items():
        for pname, r in res.items():
            s = r.summary
            f = lambda v, d=2: "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{d}f}"  # noqa: E731
            rows.append(f"| {sname} | {pname} | {f(s['success_rate'], 3)} | {f(s['collision_rate'], 3)} | "
                        f"{f(s['timeout_rate'], 3)} | {f(s['mean_time_to_goal_s'], 1)} | {f(s['mean_path_length_m'])} | "
                        f"{f(s['mean_optimal_path_m'])} | {f(s['min_clearance_m'], 3)} | {f(s['p5_clearance_m'], 3)} | "
                        f"{f(s['time_efficiency'], 3)} |")
    return "\n".join(rows)


def plot_set(wset_world: Any, results: dict[str, PolicyResult], out: str | os.PathLike, title: str = "") -> Path:
    """One panel per policy: trajectories over the map coloured by outcome, planned paths dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tb3nav.sim.render import draw_trajectories

    k = len(results)
    cols = min(k, 2)
    rows = (k + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(7.0 * cols, 4.8 * rows), dpi=110, squeeze=False)
    for ax in axes.ravel()[k:]:
        ax.axis("off")
    for ax, (pname, r) in zip(axes.ravel(), results.items()):
        n = len(r.trajectories)
        s = r.summary
        draw_trajectories(ax, wset_world, r.trajectories, [OUTCOME_CODES[e["outcome"]] for e in r.per_episode[:n]],
                          goals=[e["goal"] for e in r.per_episode[:n]], paths=r.paths,
                          title=f"{pname}: success {s['success_rate']:.2f}, collision {s['collision_rate']:.2f}, "
                                f"timeout {s['timeout_rate']:.2f}")
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    from tb3nav.training.plots import save_figure

    return save_figure(fig, out)
