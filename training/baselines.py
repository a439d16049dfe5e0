"""Classical baselines as policies over the same observation and action table as a model.

Each has ``.contract`` (the compared model's observation, robot and action table) and
``.act_batch(states (B, state_dim)) -> (B,)`` actions, so ``rollout.run_set`` runs it on the model's
scenarios (``kind = "baseline"``; ``dwa_continuous`` sends ``commands(states) -> (v, w)``).
:class:`DWAPolicy` (dynamic window on the action table), :class:`DWAContinuousPolicy` (a (v, w)
lattice in the acceleration window), :class:`APFPolicy` (potential field, nearest table action),
:class:`AStarPolicy` (map-aware upper bound: the runtime's planner + pure pursuit, no lidar).
How each scores: docs/training.md, "Module notes". Units: m, s, rad; base frame x forward, y left."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.core.unicycle import arc_from_origin

TUNING_FILE = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "baseline_tuning.json"


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def with_linear_speed(contract: PolicyContract, linear_m_s: float) -> PolicyContract:
    """The contract with another constant linear speed (m/s; v1 tables), checked against the robot limit."""
    vmax = float(contract.robot["max_linear_m_s"])
    if not (0 < linear_m_s <= vmax + 1e-9):
        raise ValueError(f"linear_m_s: must be in (0, {vmax}] for {contract.robot_model}, got {linear_m_s}")
    if contract.actions.linears_m_s:
        raise ValueError("linear_m_s: the contract has per-action linear speeds; give another contract")
    return dataclasses.replace(contract, actions=dataclasses.replace(contract.actions, linear_m_s=float(linear_m_s)))


def arcs(omegas: np.ndarray, linear, horizon_s: float, dt_s: float) -> tuple[np.ndarray, ...]:
    """(x, y, theta) (A, K) of constant-(linear, omega) arcs from the origin, sampled at
    dt_s, 2 dt_s, ..., horizon_s (base frame at the start, m / rad); ``linear`` a scalar or
    one speed per omega."""
    k = max(1, int(round(horizon_s / dt_s)))
    t = dt_s * np.arange(1, k + 1)
    w = np.asarray(omegas, dtype=np.float64)[:, None]
    v = np.broadcast_to(np.asarray(linear, dtype=np.float64), w.shape[:1])[:, None]
    return arc_from_origin(v, w, t[None, :])


def action_set(contract: PolicyContract) -> str:
    """A contract's action table in words, e.g. "8 actions (a stop, turns in place)"."""

    v, w = contract.actions.table()
    extra = []
    if ((np.abs(v) < 1e-9) & (np.abs(w) < 1e-9)).any():
        extra.append("a stop")
    if ((np.abs(v) < 1e-9) & (np.abs(w) >= 1e-9)).any():
        extra.append("turns in place")
    return f"{len(v)} actions" + (f" ({', '.join(extra)})" if extra else f" at {float(v.max()):g} m/s")


class _Baseline:
    """Shared geometry: beam directions, robot radius, lidar offset, action table."""

    name = "baseline"
    kind = "baseline"
    continuous = False

    def __init__(self, contract: PolicyContract | None = None) -> None:

        self.contract = contract or PolicyContract()
        spec = self.contract.state
        self.nb = spec.num_beams
        self.max_range = float(spec.max_range_m)
        self.beam_rad = np.radians(np.asarray(spec.beam_angles_deg, dtype=np.float64))
        robot = self.contract.robot
        self.radius = float(robot["radius_m"])
        self.lidar_x = float(robot["lidar_x_m"])
        self.linears, self.omegas = self.contract.actions.table()
        self.linear = float(self.linears.max())
        self.w_max = float(np.abs(self.omegas).max())
        self.is_stop = (np.abs(self.linears) < 1e-9) & (np.abs(self.omegas) < 1e-9)

    def nearest_action(self, w: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """Index of the table action nearest to each continuous command (w rad/s; v m/s, default
        the top speed), in (v / v_max, w / w_max)."""
        w = np.asarray(w, dtype=np.float64)
        v = np.full(w.shape, self.linear) if v is None else np.asarray(v, dtype=np.float64)
        dv = (v[:, None] - self.linears[None, :]) / max(self.linear, 1e-9)
        dw = (w[:, None] - self.omegas[None, :]) / max(self.w_max, 1e-9)
        return (dv * dv + dw * dw).argmin(axis=1)

    def _split(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.asarray(states, dtype=np.float64)
        if s.ndim != 2 or s.shape[1] != self.contract.state.state_dim:
            raise ValueError(f"states: expected shape (B, {self.contract.state.state_dim}), got {s.shape}")
        i = self.contract.state.goal_distance_index
        return s[:, : self.nb], s[:, i], s[:, i + 1]

    def obstacle_points(self, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(px, py, valid) (B, P): each beam's return as a point in the base frame (m).

        A beam at ``max_range_m`` is "no return" (nothing seen); it is marked invalid.
        """
        valid = ranges < self.max_range * 0.999
        px = self.lidar_x + ranges * np.cos(self.beam_rad)[None, :]
        py = ranges * np.sin(self.beam_rad)[None, :]
        return px, py, valid

    def action_set(self) -> str:
        """The commands this baseline can send, in words (every table row states it)."""
        return "continuous (v, w)" if self.continuous else action_set(self.contract)

    def describe(self) -> dict[str, Any]:
        cfg = getattr(self, "config", None)
        return {"policy": self.name, "config": dataclasses.asdict(cfg) if cfg is not None else {},
                "linear_m_s": self.linear, "action_set": self.action_set()}


# ----------------------------------------------------------------------------- DWA
@dataclass(frozen=True)
class DWAConfig:
    """DWA parameters; the defaults are the recorded tuning winners (``TUNING_FILE``).

    horizon_s: rollout time of each arc (s); dt_s: its sampling step (s); safety_m: the
    smallest admissible gap between robot surface and an obstacle point along the arc (m);
    clearance_cap_m: clearance above this scores as this (m); w_heading / w_clearance /
    w_progress: weights of the three scores (each in about [0, 1]); w_stop: cost of a stop.
    """

    horizon_s: float = 1.5
    dt_s: float = 0.1
    safety_m: float = 0.12
    clearance_cap_m: float = 0.5
    w_heading: float = 1.0
    w_clearance: float = 0.2
    w_progress: float = 1.0
    w_stop: float = 0.5


class DWAPolicy(_Baseline):
    """Dynamic window approach over the contract's (v, w) commands (see the module docstring)."""

    name = "dwa"

    def __init__(self, contract: PolicyContract | None = None, config: DWAConfig | None = None) -> None:
        super().__init__(contract)
        self.config = c = config or DWAConfig()
        if not (c.horizon_s > 0 and c.dt_s > 0):
            raise ValueError("DWAConfig: horizon_s and dt_s must be > 0")
        self.arc_x, self.arc_y, self.arc_th = arcs(self.omegas, self.linears, c.horizon_s, c.dt_s)  # (A, K)
        self.travel = self.linear * c.horizon_s
        self.standing = np.abs(self.linears) < 1e-9

    def candidate_scores(self, states: np.ndarray, ax: np.ndarray, ay: np.ndarray, ath: np.ndarray,
                         stop: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, C) scores (-inf: inadmissible) and (B, C) clearance (m) of candidate arcs (C, K)."""
        c = self.config
        ranges, dist, head = self._split(states)
        px, py, valid = self.obstacle_points(ranges)
        # (B, C, K, P) distance from each arc sample to each obstacle point (a standing arc's
        # samples are the current position: its clearance is the current clearance)
        x, y = ax, ay
        dx = x[None, :, :, None] - px[:, None, None, :]
        dy = y[None, :, :, None] - py[:, None, None, :]
        d = np.sqrt(dx * dx + dy * dy)
        d = np.where(valid[:, None, None, :], d, np.inf)
        clear = d.min(axis=3).min(axis=2) - self.radius        # (B, C)
        gx = dist * np.cos(head)
        gy = dist * np.sin(head)
        ex = gx[:, None, None] - x[None]
        ey = gy[:, None, None] - y[None]
        gd = np.sqrt(ex * ex + ey * ey)                          # (B, C, K)
        ang = np.abs(_wrap(np.arctan2(ey, ex) - ath[None]))      # (B, C, K)
        # a turn in place is judged by the heading it reaches in one control period (it can stop then)
        standing = np.abs(x[:, -1]) + np.abs(y[:, -1]) < 1e-9
        k = min(ang.shape[2], max(1, int(round(self.contract.control_period_s / c.dt_s)))) - 1
        # a moving arc by the heading at its closest approach to the goal (not past it)
        near = np.take_along_axis(ang, gd.argmin(axis=2)[:, :, None], axis=2)[:, :, 0]
        heading = 1.0 - np.where(standing[None, :], ang[:, :, k], near) / math.pi
        clearance = np.clip(clear, 0.0, c.clearance_cap_m) / c.clearance_cap_m
        progress = (dist[:, None] - gd.min(axis=2)) / max(self.travel, 1e-6)
        score = c.w_heading * heading + c.w_clearance * clearance + c.w_progress * progress - c.w_stop * stop[None, :]
        return np.where(clear > c.safety_m, score, -np.inf), clear

    def choose(self, score: np.ndarray, clear: np.ndarray, stop: np.ndarray, standing: np.ndarray) -> np.ndarray:
        """Best admissible moving arc; where none is, the best admissible standing candidate (a turn
        in place or, at the stop cost, a stop); where none is either, the most clearance (a stop last)."""
        moving = np.where(standing[None, :], -np.inf, score)
        best = moving.argmax(axis=1)
        none = ~np.isfinite(moving.max(axis=1))
        if none.any():
            best[none] = score[none].argmax(axis=1)
        stuck = ~np.isfinite(score.max(axis=1))
        if stuck.any():
            best[stuck] = (clear[stuck] - 1e-3 * stop[None, :]).argmax(axis=1)
        return best.astype(np.int64)

    def scores(self, states: np.ndarray) -> np.ndarray:
        """(B, A) scores of the table's actions; -inf for inadmissible ones."""
        return self.candidate_scores(states, self.arc_x, self.arc_y, self.arc_th, self.is_stop)[0]

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        s, clear = self.candidate_scores(states, self.arc_x, self.arc_y, self.arc_th, self.is_stop)
        return self.choose(s, clear, self.is_stop, self.standing)


@dataclass(frozen=True)
class DWAContinuousConfig(DWAConfig):
    """DWAConfig plus the command lattice (nv x nw) and the acceleration limits (m/s^2, rad/s^2;
    Nav2 DWB's burger defaults)."""

    nv: int = 4
    nw: int = 11
    acc_lim_v: float = 2.5
    acc_lim_w: float = 3.2


class DWAContinuousPolicy(DWAPolicy):
    """DWA on continuous (v, w) commands within the dynamic window (see the module docstring)."""

    name = "dwa_continuous"
    continuous = True

    def __init__(self, contract: PolicyContract | None = None, config: DWAContinuousConfig | None = None) -> None:
        config = config or DWAContinuousConfig()
        super().__init__(contract, config)
        c = self.config
        v, w = np.meshgrid(np.linspace(0.0, self.linear, c.nv), np.linspace(-self.w_max, self.w_max, c.nw))
        self.cand_v, self.cand_w = v.ravel(), w.ravel()
        self.cand_x, self.cand_y, self.cand_th = arcs(self.cand_w, self.cand_v, c.horizon_s, c.dt_s)
        self.cand_stop = (self.cand_v < 1e-9) & (np.abs(self.cand_w) < 1e-9)
        self.prev = np.zeros((0, 2))

    def reset(self, n: int) -> None:
        """New episodes in all ``n`` rows: the previous command is a standstill."""
        self.prev = np.zeros((int(n), 2))

    def commands(self, states: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(v, w) per state; ``rows``: each state's episode row (default 0..B-1) for the previous command."""
        c = self.config
        if rows is None:
            if self.prev.shape[0] != len(states):
                self.reset(len(states))
            rows = np.arange(len(states))
        prev = self.prev[rows]
        dt = self.contract.control_period_s
        s, clear = self.candidate_scores(states, self.cand_x, self.cand_y, self.cand_th, self.cand_stop)
        window = ((np.abs(self.cand_v[None, :] - prev[:, :1]) <= c.acc_lim_v * dt + 1e-9)
                  & (np.abs(self.cand_w[None, :] - prev[:, 1:]) <= c.acc_lim_w * dt + 1e-9))
        s = np.where(window, s, -np.inf)
        clear = np.where(window, clear, -np.inf)
        best = self.choose(s, clear, self.cand_stop, self.cand_v < 1e-9)
        v, w = self.cand_v[best], self.cand_w[best]
        self.prev[rows] = np.stack([v, w], axis=1)
        return v, w

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        """The nearest table action to the continuous command (for code that needs an index)."""
        v, w = self.commands(states)
        return self.nearest_action(w, v).astype(np.int64)


# ----------------------------------------------------------------------------- APF
@dataclass(frozen=True)
class APFConfig:
    """APF parameters (defaults: the recorded tuning winners, like DWAConfig): k_att (attractive
    force, unit direction x this), k_rep (repulsion gain, m^2), influence_m (rho0: repulsion acts
    within this distance of the robot surface, m), k_w (rad/s per rad of force angle), min_rho_m
    (distance floor of the repulsion, m)."""

    k_att: float = 1.0
    k_rep: float = 0.05
    influence_m: float = 0.5
    k_w: float = 2.0
    min_rho_m: float = 0.02


class APFPolicy(_Baseline):
    """Artificial potential field on the beams (see the module docstring)."""

    name = "apf"

    def __init__(self, contract: PolicyContract | None = None, config: APFConfig | None = None) -> None:
        super().__init__(contract)
        self.config = config or APFConfig()
        if not self.config.influence_m > 0:
            raise ValueError("APFConfig.influence_m: must be > 0")

    def force(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(fx, fy) (B,) total force in the base frame."""
        c = self.config
        ranges, dist, head = self._split(states)
        px, py, valid = self.obstacle_points(ranges)
        norm = np.maximum(np.hypot(px, py), 1e-6)
        rho = np.maximum(norm - self.radius, c.min_rho_m)
        mag = np.where(valid & (rho < c.influence_m), c.k_rep * (1.0 / rho - 1.0 / c.influence_m) / rho ** 2, 0.0)
        fx = c.k_att * np.cos(head) - (mag * px / norm).sum(axis=1)
        fy = c.k_att * np.sin(head) - (mag * py / norm).sum(axis=1)
        return fx, fy

    def command(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Desired (v m/s, w rad/s) per row: turn toward the force, slow down when it points away."""
        fx, fy = self.force(states)
        ang = np.arctan2(fy, fx)
        w = np.clip(self.config.k_w * ang, -self.w_max, self.w_max)
        return self.linear * np.maximum(np.cos(ang), 0.0), w

    def omega(self, states: np.ndarray) -> np.ndarray:
        return self.command(states)[1]

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        v, w = self.command(states)
        if not self.linears_vary:
            return self.nearest_action(w).astype(np.int64)
        return self.nearest_action(w, v).astype(np.int64)

    @property
    def linears_vary(self) -> bool:
        return bool(np.ptp(self.linears) > 1e-9)


# ----------------------------------------------------------------------------- A*
@dataclass(frozen=True)
class AStarConfig:
    """A* + pure pursuit (defaults: the recorded tuning winners, like DWAConfig): margin_m
    (inflation beyond the robot radius, m), cost_weight / cost_band_m (extra step cost up to
    cost_weight for cells within cost_band_m of the inflation), lookahead_m (pure pursuit, m).
    The follower checks each action's arc over check_horizon_s against the static map
    (clearance > radius + check_margin_m) and takes the safe action nearest to the
    pure-pursuit command (0 = off)."""

    margin_m: float = 0.02
    cost_weight: float = 0.0
    cost_band_m: float = 0.2
    lookahead_m: float = 0.3
    check_horizon_s: float = 1.0
    check_margin_m: float = 0.02


class AStarPolicy(_Baseline):
    """The runtime's GridPlanner on the static map + pure pursuit, from the true pose (needs ``bind``)."""

    name = "astar"

    def __init__(self, contract: PolicyContract | None = None, config: AStarConfig | None = None) -> None:
        super().__init__(contract)
        self.config = config or AStarConfig()
        self.sim = None
        self.plans = 0
        c = self.config
        if c.check_horizon_s > 0:
            self.arc_x, self.arc_y, self.arc_th = arcs(self.omegas, self.linears, c.check_horizon_s, 0.1)

    # -- binding ---------------------------------------------------------------------
    def bind(self, sim) -> None:
        """Use ``sim`` (a :class:`tb3nav.sim.batch_sim.BatchSim`: true pose and world)."""
        from tb3nav.sim.freespace import WorldArrays
        from tb3nav.sim.worlds import static_world
        from tb3nav.training.worldsets import planner_for

        if not hasattr(sim, "world") or not hasattr(sim, "num_envs"):
            raise ValueError("AStarPolicy.bind: needs a tb3nav BatchSim")
        self.sim = sim
        n = sim.num_envs
        self._gx = np.full(n, np.nan)
        self._gy = np.full(n, np.nan)
        self._paths = np.zeros((n, 1, 2))
        self._plen = np.zeros(n, dtype=np.int64)
        self._prog = np.zeros(n, dtype=np.int64)
        c = self.config
        self.map = planner_for(sim.world, self.radius, c.margin_m, c.cost_band_m, c.cost_weight)
        self._static = WorldArrays(static_world(sim.world))

    def plan(self, x: float, y: float, gx: float, gy: float) -> np.ndarray:
        """(K, 2) world waypoints from (x, y) to (gx, gy) (m): the planner's path, or a straight line."""
        from tb3nav.runtime.global_planner import PlanningError

        self.plans += 1
        try:
            return self.map.plan((x, y), (gx, gy))
        except PlanningError:
            return np.array([[x, y], [gx, gy]])

    def _replan(self, rows: np.ndarray) -> None:
        sim = self.sim
        paths = [self.plan(float(sim.x[i]), float(sim.y[i]), float(sim.goal_x[i]), float(sim.goal_y[i]))
                 for i in rows]
        longest = max(len(p) for p in paths)
        if longest > self._paths.shape[1]:
            grown = np.zeros((self._paths.shape[0], longest, 2))
            grown[:, : self._paths.shape[1]] = self._paths
            self._paths = grown
        for i, p in zip(rows, paths):
            self._paths[i, : len(p)] = p
            self._paths[i, len(p):] = p[-1]
            self._plen[i] = len(p)
            self._prog[i] = 0
        self._gx[rows] = sim.goal_x[rows]
        self._gy[rows] = sim.goal_y[rows]

    # -- control ---------------------------------------------------------------------
    def omega(self) -> np.ndarray:
        """Pure-pursuit omega (rad/s) per env from the true pose and the current paths."""
        sim = self.sim
        fresh = (sim.goal_x != self._gx) | (sim.goal_y != self._gy)
        if fresh.any():
            self._replan(np.nonzero(fresh)[0])
        x, y, yaw = sim.x, sim.y, sim.yaw
        p = self._paths
        n, pm = p.shape[0], p.shape[1]
        idx = np.arange(pm)[None, :]
        d = np.hypot(p[:, :, 0] - x[:, None], p[:, :, 1] - y[:, None])       # (N, P)
        window = (idx >= self._prog[:, None]) & (idx < np.minimum(self._prog + 20, self._plen)[:, None])
        self._prog = np.where(window.any(axis=1), np.where(window, d, np.inf).argmin(axis=1), self._prog)
        ahead = (idx >= self._prog[:, None]) & (idx < self._plen[:, None]) & (d >= self.config.lookahead_m)
        last = np.maximum(self._plen - 1, 0)
        tgt = np.where(ahead.any(axis=1), ahead.argmax(axis=1), last)
        rows = np.arange(n)
        tx = p[rows, tgt, 0] - x
        ty = p[rows, tgt, 1] - y
        c, s = np.cos(yaw), np.sin(yaw)
        lx = c * tx + s * ty
        ly = -s * tx + c * ty
        l2 = np.maximum(lx * lx + ly * ly, 1e-9)
        w = self.linear * 2.0 * ly / l2
        behind = lx < 0
        w = np.where(behind, np.sign(ly + 1e-12) * self.w_max, w)
        self._want_v = np.where(behind, 0.0, self.linear)  # target behind: turn (in place where the table can)
        return np.clip(w, -self.w_max, self.w_max)

    def arc_clearance(self) -> np.ndarray:
        """(N, A) smallest static-map clearance (m) along each action's arc from the true pose."""
        sim = self.sim
        c, s = np.cos(sim.yaw)[:, None, None], np.sin(sim.yaw)[:, None, None]
        wx = sim.x[:, None, None] + c * self.arc_x[None] - s * self.arc_y[None]
        wy = sim.y[:, None, None] + s * self.arc_x[None] + c * self.arc_y[None]
        # exact distance to the static obstacles (the world's geometry, not the raster)
        cl = self._static.clearance(wx.ravel(), wy.ravel(), 0.0, grid_max_r=1.0).reshape(wx.shape)
        return cl.min(axis=2)

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        if self.sim is None:
            raise RuntimeError("AStarPolicy: call bind(sim) first (the rollout engine does)")
        if len(states) != self.sim.num_envs:
            raise ValueError(f"states: {len(states)} rows for {self.sim.num_envs} bound envs")
        w = self.omega()
        v = self._want_v if np.ptp(self.linears) > 1e-9 else np.full(len(w), self.linear)
        if self.config.check_horizon_s <= 0:
            return self.nearest_action(w, v).astype(np.int64)
        clear = self.arc_clearance()
        safe = clear > self.radius + self.config.check_margin_m
        pref = (((v[:, None] - self.linears[None, :]) / max(self.linear, 1e-9)) ** 2
                + ((w[:, None] - self.omegas[None, :]) / max(self.w_max, 1e-9)) ** 2)
        best = np.where(safe, pref, np.inf).argmin(axis=1)
        none = ~safe.any(axis=1)
        best[none] = clear[none].argmax(axis=1)
        return best.astype(np.int64)


# ----------------------------------------------------------------------------- registry
CONFIGS: dict[str, tuple[type, type]] = {
    "dwa": (DWAPolicy, DWAConfig), "dwa_continuous": (DWAContinuousPolicy, DWAContinuousConfig),
    "apf": (APFPolicy, APFConfig), "astar": (AStarPolicy, AStarConfig),
}
BASELINES = tuple(CONFIGS)
TUNED_NAMES = ("dwa", "apf", "astar")  # grid-searched (``benchmarks/tune_baselines.py``); dwa_continuous shares dwa's


def defaults(name: str) -> dict[str, Any]:
    """The code defaults of a baseline's config (they must equal the winners in ``TUNING_FILE``)."""
    return dataclasses.asdict(CONFIGS[name][1]())


def recorded_winners(path: Path = TUNING_FILE) -> dict[str, dict[str, Any]]:
    """``{baseline: winning parameters}`` of the recorded grid search."""
    data = json.loads(Path(path).read_text())
    return {name: dict(t["best"]) for name, t in data["baselines"].items()}


def tuned(name: str) -> dict[str, Any]:
    """The recorded winners for baseline ``name`` (``dwa_continuous``: DWA's; {} without the file)."""
    if not TUNING_FILE.exists():
        return {}
    return recorded_winners().get("dwa" if name == "dwa_continuous" else name, {})


def make_baseline(name: str, contract: PolicyContract | None = None, linear_m_s: float | None = None,
                  **config: Any):
    """A baseline policy by name (:data:`BASELINES`) on ``contract``'s observation and action
    table, with the recorded tuning winners (:func:`tuned`; equal to the code defaults, a test
    checks it) unless ``config`` fields are given; ``linear_m_s`` replaces a v1 contract's
    constant linear speed. ``dwa_continuous`` takes ``dwa``'s tuned scores."""
    contract = contract or PolicyContract()
    if linear_m_s is not None:
        contract = with_linear_speed(contract, linear_m_s)
    if name not in CONFIGS:
        raise ValueError(f"policy: {name!r} is not one of {BASELINES}")
    klass, cfg_class = CONFIGS[name]
    try:
        cfg = cfg_class(**{**tuned(name), **config})
    except TypeError as exc:
        raise ValueError(f"{name} config: {exc}") from None
    return klass(contract, cfg)


def cli_policy(args):
    """The policy of ``tb3nav eval``: ``args.policy`` "model" loads ``args.model``; a baseline
    name builds it with the MODEL's contract when one is given (else the default contract)."""
    from tb3nav.training.evaluate import load_policy

    name = getattr(args, "policy", "model") or "model"
    model = getattr(args, "model", None)
    if name == "model":
        if model is None:
            raise ValueError(f"MODEL is required unless --policy {'|'.join(BASELINES)} is given")
        return load_policy(model)
    contract = load_policy(model).contract if model is not None else None
    policy = make_baseline(name, contract)
    policy.stage = None
    policy.train_config = {}
    return policy
