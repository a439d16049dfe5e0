"""The one evaluation engine: any policy on any :class:`~tb3nav.training.worldsets.WorldSet`.

:func:`run_set` runs every scenario once: one BatchSim per world (the POLICY's contract), all
worlds in lockstep. Per control period and env: ``path`` guidance (the lookahead on the global
path), the state, the policy (an action through ``ActionSpec.command``, or a baseline's
continuous command), ``Actuator.drive`` with an optional guard (``CommandFilter``). An episode
ends at its goal, on a collision, at its step limit, or ``stuck`` (a guard dropped it). Records and
summaries: :func:`episode_record`, :func:`summarise`; the steps in full: docs/training.md,
"Module notes". Units: m, s, rad; world frame = odom frame."""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from tb3nav.core.contract import ActionSpec, PolicyContract
from tb3nav.core.policy_protocol import BatchPolicy
from tb3nav.sim.actuation import CommandFilterFactory
from tb3nav.sim.outcomes import OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_NAMES, OUTCOME_STUCK, episode_end
from tb3nav.training.worldsets import WorldSet, planner_for


@dataclass(frozen=True)
class RolloutConfig:
    """Engine parameters (m, s).

    min_time_s / time_factor: step limit per scenario (see the module docstring);
    lookahead_m, plan_margin_m, plan_cost_band_m, plan_cost_weight: the global path of
    ``path`` guidance (the robot's defaults); control_period_s: replaces the policy's contract
    period (robustness: each action lasts that long); sim: SimConfig overrides (noise, dr,
    lidar_model); seed: BatchSim seed of world j = seed + j; record: trajectories kept (the
    first episodes of the set).
    """

    min_time_s: float = 100.0
    time_factor: float = 10.0
    lookahead_m: float = 0.8
    plan_margin_m: float = 0.05
    plan_cost_band_m: float = 0.3
    plan_cost_weight: float = 3.0
    control_period_s: float | None = None
    sim: dict = field(default_factory=dict)
    seed: int = 0
    record: int = 0


@dataclass
class SetResult:
    """One policy on one set: summary, per-episode records, recorded trajectories."""

    summary: dict[str, Any]
    episodes: list[dict[str, Any]]
    trajectories: list[tuple[Any, np.ndarray, Any]] = field(default_factory=list)  # (world, (T, 2) xy, scenario)
    paths: list[np.ndarray] = field(default_factory=list)  # the followed global paths (path guidance)


# ----------------------------------------------------------------------------- commands
def reference_speed(contract: PolicyContract) -> float:
    """The speed optimal times are measured at: the contract's top linear speed (m/s)."""
    return float(max(contract.actions.linears))


def optimal_time_s(optimal_m: float, contract: PolicyContract) -> float:
    """T_opt (s): the optimal path at the reference speed."""
    return float(optimal_m) / reference_speed(contract)


def step_limit(t_opt_s: float, period_s: float, config: RolloutConfig) -> int:
    """Control steps an episode may take: ``ceil(max(min_time_s, time_factor x T_opt) / period)``."""
    return int(math.ceil(max(config.min_time_s, config.time_factor * t_opt_s) / period_s - 1e-9))


# ----------------------------------------------------------------------------- metrics
def time_efficiency(success: bool, time_s: float, optimal_s: float) -> float:
    """The old score ``success x T_opt / clip(T, 2 T_opt, 8 T_opt)``: saturates at 0.5 for any
    success within twice the optimal time (so it mostly repeats the success rate)."""
    if not success:
        return 0.0
    return optimal_s / min(max(time_s, 2.0 * optimal_s), 8.0 * optimal_s)


def episode_record(outcome: int, steps: int, period_s: float, path_m: float, optimal_m: float, optimal_s: float,
                   clearance: np.ndarray, max_steps: int, contact_linear_m_s: float | None = None,
                   **extra: Any) -> dict[str, Any]:
    """Per-episode metrics: outcome name, steps and time (s) to the end, path length (m), the
    optimal length (m) and time (s), time ratio T / T_opt (successes; else None), SPL term
    ``success x l / max(p, l)`` (Anderson et al. 2018, l = optimal, p = driven), the old time
    efficiency, min and 5th-percentile clearance (m; robot surface to the nearest obstacle over
    the episode's steps, 0 after a collision), and for a collision the forward speed (m/s) the
    robot was sent in the step of the contact (0: it turned in place or stood, so a mover struck
    it, or with ``dr.latency_max_s`` the previous command was still driving; None otherwise)."""
    success = outcome == OUTCOME_GOAL
    time_s = steps * period_s
    c = np.asarray(clearance, dtype=np.float64)
    rec = {"outcome": OUTCOME_NAMES[int(outcome)], "steps": int(steps), "max_steps": int(max_steps),
           "time_s": round(time_s, 6), "path_length_m": round(float(path_m), 6),
           "optimal_path_m": round(float(optimal_m), 6), "optimal_time_s": round(float(optimal_s), 6),
           "time_ratio": round(time_s / optimal_s, 6) if success and optimal_s > 0 else None,
           "spl": round(float(optimal_m) / max(float(path_m), float(optimal_m)), 6) if success else 0.0,
           "time_efficiency": round(time_efficiency(success, time_s, optimal_s), 6),
           "min_clearance_m": round(float(c.min()), 6) if c.size else None,
           "p5_clearance_m": round(float(np.percentile(c, 5)), 6) if c.size else None,
           "contact_linear_m_s": (round(float(contact_linear_m_s), 6) if outcome == OUTCOME_COLLISION
                                  and contact_linear_m_s is not None else None)}
    rec.update(extra)
    return rec


def _mean(vals: list[float]) -> float:
    return float(np.mean(vals)) if vals else math.nan


def _driving_rate(episodes: Sequence[dict[str, Any]]) -> float:
    hits = [e.get("contact_linear_m_s") for e in episodes if e["outcome"] == "collision"]
    if any(v is None for v in hits):
        return math.nan  # records from before the field (or without it)
    return sum(v > 0.0 for v in hits) / len(episodes)


def _guard_summary(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """What the deployed stack's rules did over a set (records with ``rules``; else {}): steps in
    which each rule acted (``rule_steps``), episodes in which it acted (``rule_episodes``), and the
    collisions that came while an input rule held the robot (``collision_held_rate`` over all
    episodes, ``collision_held_by``: per state), e.g. ``lidar_failed`` standing in a mover's path."""
    if not any("rules" in e for e in episodes):
        return {}
    steps: dict[str, int] = {}
    eps: dict[str, int] = {}
    for e in episodes:
        for name, k in (e.get("rules") or {}).items():
            steps[name] = steps.get(name, 0) + int(k)
            eps[name] = eps.get(name, 0) + 1
    held = [e["held_by"] for e in episodes if e["outcome"] == "collision" and e.get("held_by")]
    by: dict[str, int] = {}
    for h in held:
        by[h] = by.get(h, 0) + 1
    return {"rule_steps": dict(sorted(steps.items())), "rule_episodes": dict(sorted(eps.items())),
            "collision_held_rate": len(held) / len(episodes), "collision_held_by": dict(sorted(by.items()))}


SUCCESS_WITHIN_S = 100.0  # the fixed horizon of ``success_100s_rate`` (s): the step limit's floor


def summarise(episodes: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Set metrics from per-episode records: rates over ALL episodes (success, success within
    :data:`SUCCESS_WITHIN_S` (one horizon; the step limit grows with T_opt), collision, timeout,
    stuck: the goal dropped by a guard's progress checker); time to goal (s), path (m) and time
    ratio T / T_opt over successes; SPL and the old time efficiency over all episodes (failures
    count 0); min clearance = the smallest episode minimum, p5 clearance = the mean of the
    episodes' 5th percentiles (m); the share of episodes that ended driving forward into a
    contact (``collision_driving_rate``; the rest of the collisions happened while the robot
    turned in place or stood; NaN for records that do not say); with a guard's records, what its
    rules did (:func:`_guard_summary`)."""
    n = len(episodes)
    if n == 0:
        raise ValueError("summarise: no episodes")
    ok = [e for e in episodes if e["outcome"] == "goal"]
    mins = [e["min_clearance_m"] for e in episodes if e["min_clearance_m"] is not None]
    p5s = [e["p5_clearance_m"] for e in episodes if e["p5_clearance_m"] is not None]
    return {
        "episodes": n,
        "success_rate": len(ok) / n,
        "success_100s_rate": sum(e["time_s"] <= SUCCESS_WITHIN_S + 1e-9 for e in ok) / n,
        "collision_rate": sum(e["outcome"] == "collision" for e in episodes) / n,
        "collision_driving_rate": _driving_rate(episodes),
        "timeout_rate": sum(e["outcome"] == "timeout" for e in episodes) / n,
        "stuck_rate": sum(e["outcome"] == "stuck" for e in episodes) / n,
        "mean_time_to_goal_s": _mean([e["time_s"] for e in ok]),
        "mean_path_length_m": _mean([e["path_length_m"] for e in ok]),
        "mean_time_ratio": _mean([e["time_ratio"] for e in ok]),
        "spl": _mean([e["spl"] for e in episodes]),
        "time_efficiency": _mean([e["time_efficiency"] for e in episodes]),
        "min_clearance_m": float(min(mins)) if mins else math.nan,
        "p5_clearance_m": _mean(p5s),
        "mean_optimal_path_m": _mean([e["optimal_path_m"] for e in episodes]),
        **_guard_summary(episodes),
    }


# ----------------------------------------------------------------------------- the engine
class _Run:
    """One world of a set: its BatchSim, actuator, policy (copy) and episode bookkeeping."""

    def __init__(self, j: int, world: Any, scen: list, optimal_m: Sequence[float], policy: Any,
                 contract: PolicyContract, config: RolloutConfig, guidance: str, guard: CommandFilterFactory | None) -> None:
        from tb3nav.runtime.path_follow import PathFollowConfig, PathFollower
        from tb3nav.sim.actuation import Actuator
        from tb3nav.sim.batch_sim import BatchSim
        from tb3nav.training.envs import make_sim_config

        n = len(scen)
        self.world, self.scen, self.n = world, scen, n
        cfg = make_sim_config(stage=world.stage or 1, contract=contract, on_goal="reset", random_start=False,
                              overrides=copy.deepcopy(config.sim))
        self.sim = sim = BatchSim(world, n, cfg, seed=config.seed + j)
        sim.reset_envs(None, scen)
        self.actuator = Actuator(cfg, n, guard(contract, n) if guard is not None else None)
        self.actuator.reset(np.arange(n), sim.rng)
        self.policy = policy
        self.map_aware = callable(getattr(policy, "bind", None))
        if self.map_aware:
            policy.bind(sim)
        dt = contract.control_period_s
        self.optimal_m = np.asarray(optimal_m, dtype=np.float64)
        self.optimal_s = np.array([optimal_time_s(m, contract) for m in self.optimal_m])
        self.max_steps = np.array([step_limit(t, dt, config) for t in self.optimal_s], dtype=np.int64)
        self.final = np.array([[s.goal_x, s.goal_y] for s in scen])
        self.followers, self.paths = [], []
        if guidance == "path" and not self.map_aware:
            planner = planner_for(world, float(contract.robot["radius_m"]), config.plan_margin_m,
                                  config.plan_cost_band_m, config.plan_cost_weight)
            for s in scen:
                p = planner.plan((s.start_x, s.start_y), (s.goal_x, s.goal_y))
                self.paths.append(p)
                self.followers.append(PathFollower(p, PathFollowConfig(lookahead_m=config.lookahead_m)))
        self.active = np.ones(n, dtype=bool)
        self.outcome = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)
        self.clear: list[np.ndarray] = []  # (n,) per step, NaN where inactive
        self.obs: np.ndarray | None = None
        self.scan: tuple | None = None  # (ranges, geometry) of the states, for the guard
        self.traj: list[list[tuple[float, float]]] = []

    def sense(self) -> None:
        sim = self.sim
        if self.followers:
            pose = sim.odom_pose()  # where the robot's odometry says it is (the truth without odom_lag_s)
        for i, f in enumerate(self.followers):
            if self.active[i]:
                sim.goal_x[i], sim.goal_y[i] = f.target(float(pose[i, 0]), float(pose[i, 1]))
        if self.actuator.guard is not None:
            self.scan = sim.sense()
            self.obs = sim.observe(*self.scan)
        else:
            self.obs = sim.observe()

    def step(self, v: np.ndarray, w: np.ndarray, dt: float) -> None:
        sim, act = self.sim, self.active
        v = np.where(act, v, 0.0)
        w = np.where(act, w, 0.0)
        collided = self.actuator.drive(sim, v, w, active=act, scan=self.scan, t=self.steps * dt)
        self.steps[act] += 1
        c = sim.clearance() - sim.radius_m
        c = np.where(collided, 0.0, np.maximum(c, 0.0))  # 0 at a contact
        self.clear.append(np.where(act, c, np.nan))
        for i, tr in enumerate(self.traj):
            if act[i]:
                tr.append((float(sim.x[i]), float(sim.y[i])))
        reached = np.hypot(self.final[:, 0] - sim.x, self.final[:, 1] - sim.y) < sim.contract.goal_tolerance_m
        dropped = getattr(self.actuator.guard, "dropped", None)  # the guard gave the goal up (stuck)
        outcome, term, trunc = episode_end(act & collided, act & reached, self.steps, self.max_steps,
                                           stuck=None if dropped is None else act & dropped)
        end = act & (term | trunc)
        self.outcome[end] = outcome[end]
        self.active = act & ~end

    def records(self, dt: float) -> list[dict[str, Any]]:
        clear = np.array(self.clear) if self.clear else np.zeros((0, self.n))
        # the forward command last sent (the guard's, if any): an ended env is never driven again, so
        # for a collision it is the command of the contact step (episode_record keeps it for those only)
        sent = self.actuator.prev[:, 0]
        g = self.actuator.guard
        rule_steps, held = getattr(g, "rule_steps", None), getattr(g, "held", None)
        out = []
        for i, s in enumerate(self.scen):
            c = clear[:, i]
            extra = {}
            if rule_steps is not None:  # what the guard's rules did (the deployed stack)
                extra["rules"] = dict(sorted(rule_steps[i].items()))
                extra["held_by"] = (held[i] or None) if self.outcome[i] in (OUTCOME_COLLISION, OUTCOME_STUCK) else None
            out.append(episode_record(int(self.outcome[i]), int(self.steps[i]), dt, float(self.sim.path_length[i]),
                                      float(self.optimal_m[i]), float(self.optimal_s[i]), c[np.isfinite(c)],
                                      int(self.max_steps[i]), float(sent[i]), world=self.world.name, scenario=i,
                                      start=[round(s.start_x, 6), round(s.start_y, 6), round(s.start_yaw, 6)],
                                      goal=[round(s.goal_x, 6), round(s.goal_y, 6)], **extra))
        return out


def _policy_copy(policy: Any, j: int) -> Any:
    """Map-aware policies hold per-world state: one copy per world (the given object for world 0)."""
    if j == 0 or not callable(getattr(policy, "bind", None)):
        return policy
    return copy.deepcopy(policy)


def run_set(policy: BatchPolicy, world_set: WorldSet, config: RolloutConfig | None = None,
            guard: CommandFilterFactory | None = None, progress: Callable[[int], None] | None = None) -> SetResult:
    """Run every scenario of ``world_set`` once with ``policy`` (see the module docstring).

    Optional on ``policy``: ``bind(sim)`` (map-aware baselines: the true pose and the world; one
    copy per world), ``continuous = True`` with ``commands(states) -> (v, w)`` (baselines only).

    ``guard(contract, n) -> sim.actuation.CommandFilter``: a filter per world between policy and sim.
    ``progress(k)``: called with the number of episodes that just ended.
    """
    config = config or RolloutConfig()
    contract: PolicyContract = policy.contract
    if config.control_period_s is not None:
        contract = dataclasses.replace(contract, control_period_s=float(config.control_period_s))
    continuous = bool(getattr(policy, "continuous", False))
    if continuous and getattr(policy, "kind", None) != "baseline":
        raise ValueError("continuous commands are accepted from baselines only")
    dt = float(contract.control_period_s)
    lin, ang = contract.actions.table()
    runs = [_Run(j, w, s, world_set.optimal_m[j], _policy_copy(policy, j), contract, config,
                 world_set.guidance, guard) for j, (w, s) in enumerate(world_set.pairs())]
    reset = getattr(policy, "reset", None)
    stateful = callable(reset) and not runs[0].map_aware  # e.g. continuous DWA: a row per episode
    if stateful:
        reset(sum(r.n for r in runs))
    k = 0
    for r in runs:
        r.row0 = k
        r.traj = [[(float(r.sim.x[i]), float(r.sim.y[i]))] for i in range(min(r.n, max(0, config.record - k)))]
        k += r.n
    map_aware = runs[0].map_aware
    for r in runs:
        r.sense()
    while True:
        live = [r for r in runs if r.active.any()]
        if not live:
            break
        if map_aware:
            cmds = [_commands(r.policy, r.obs, continuous, lin, ang) for r in live]
        else:  # one batch over the live worlds
            rows = np.concatenate([np.arange(r.row0, r.row0 + r.n) for r in live]) if stateful else None
            v, w = _commands(policy, np.concatenate([r.obs for r in live]), continuous, lin, ang, rows)
            cut = np.cumsum([r.n for r in live])[:-1]
            cmds = list(zip(np.split(v, cut), np.split(w, cut)))
        for r, (v, w) in zip(live, cmds):
            before = int(r.active.sum())
            r.step(v, w, dt)
            if progress is not None and before > int(r.active.sum()):
                progress(before - int(r.active.sum()))
            if r.active.any():
                r.sense()
    episodes = [e for r in runs for e in r.records(dt)]
    summary = dict(summarise(episodes), set=world_set.name, kind=world_set.kind, worlds=len(runs),
                   guidance=world_set.guidance)
    trajs = [(r.world, np.asarray(tr), r.scen[i]) for r in runs for i, tr in enumerate(r.traj)]
    paths = [p for r in runs for p in r.paths][: config.record]
    return SetResult(summary, episodes, trajs, paths)


def _commands(policy: Any, obs: np.ndarray, continuous: bool, lin: np.ndarray, ang: np.ndarray,
              rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    if continuous:
        v, w = policy.commands(obs) if rows is None else policy.commands(obs, rows=rows)
        return np.asarray(v, dtype=np.float64), np.asarray(w, dtype=np.float64)
    a = np.asarray(policy.act_batch(obs), dtype=np.int64)
    return lin[a], ang[a]


def result_json(result: SetResult) -> dict[str, Any]:
    """``{"summary", "episodes"}`` with NaN -> None (JSON-safe)."""
    def clean(v: Any) -> Any:
        return None if isinstance(v, float) and not math.isfinite(v) else v

    return {"summary": {k: clean(v) for k, v in result.summary.items()},
            "episodes": [{k: clean(v) for k, v in e.items()} for e in result.episodes]}


__all__ = ["RolloutConfig", "SetResult", "episode_record",
           "optimal_time_s", "reference_speed", "result_json", "run_set", "step_limit", "summarise",
           "time_efficiency"]
