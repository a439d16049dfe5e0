"""Classical baselines as policies over the same env API as the learned models.

Every baseline has ``.contract`` (the :class:`PolicyContract` whose observation, robot and
action table it uses) and ``.act_batch(states (B, state_dim)) -> (B,) int`` actions, so
``tb3nav.training.evaluate.evaluate`` runs it on the same seeded scenarios as a model.

- :class:`DWAPolicy`: dynamic window approach on the 24-beam observation. Each candidate
  command is rolled out as a constant-(v, w) arc over ``horizon_s``; arcs that come closer
  than ``safety_m`` to a beam's obstacle point are inadmissible; the rest are scored by
  heading to the goal at the arc's end, clearance and progress toward the goal.
- :class:`APFPolicy`: artificial potential field on the same observation: a unit attractive
  force toward the goal plus Khatib repulsion ``k_rep (1/rho - 1/rho0) / rho^2`` from every
  beam whose obstacle point is within ``influence_m`` of the robot's surface; the robot
  turns toward the resulting force (``w = k_w * angle``).
- :class:`AStarPolicy`: map-aware upper bound. ``bind(env)`` gives it the simulator (true
  pose in the world = odom frame, and the world); it rasterises the static obstacles
  (:mod:`tb3nav.training.astar`, robot radius + margin inflation), plans A* start -> goal
  per episode and follows the path with pure pursuit. It does not use the lidar.

Commands -> actions: the env executes only the contract's discrete actions (its constant
linear speed and omega table), so DWA's candidate set IS that table (the dynamic window of
a robot without acceleration limits at the contract's speed), and APF / pure pursuit map
their continuous omega to the nearest table entry. All three are vectorised over the batch
with numpy (A* itself runs once per episode, in numba). Units: m, s, rad; robot (base) frame
x forward, y left, angles CCW.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tb3nav.runtime.contract import PolicyContract


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def with_linear_speed(contract: PolicyContract, linear_m_s: float) -> PolicyContract:
    """The contract with another constant linear speed (m/s), checked against the robot limit."""
    vmax = float(contract.robot["max_linear_m_s"])
    if not (0 < linear_m_s <= vmax + 1e-9):
        raise ValueError(f"linear_m_s: must be in (0, {vmax}] for {contract.robot_model}, got {linear_m_s}")
    return dataclasses.replace(contract, actions=dataclasses.replace(contract.actions, linear_m_s=float(linear_m_s)))


def arcs(omegas: np.ndarray, linear: float, horizon_s: float, dt_s: float) -> tuple[np.ndarray, ...]:
    """(x, y, theta) (A, K) of constant-(linear, omega) arcs from the origin, sampled at
    dt_s, 2 dt_s, ..., horizon_s (base frame at the start, m / rad)."""
    k = max(1, int(round(horizon_s / dt_s)))
    t = dt_s * np.arange(1, k + 1)
    w = np.asarray(omegas, dtype=np.float64)[:, None]
    th = w * t[None, :]
    small = np.abs(w) < 1e-9
    ws = np.where(small, 1.0, w)
    x = np.where(small, linear * t[None, :], linear / ws * np.sin(th))
    y = np.where(small, 0.0, linear / ws * (1.0 - np.cos(th)))
    return x, y, th


class _Baseline:
    """Shared geometry: beam directions, robot radius, lidar offset, action table."""

    name = "baseline"

    def __init__(self, contract: PolicyContract | None = None) -> None:
        self.contract = contract or PolicyContract()
        spec = self.contract.state
        self.nb = spec.num_beams
        self.max_range = float(spec.max_range_m)
        self.beam_rad = np.radians(np.asarray(spec.beam_angles_deg, dtype=np.float64))
        robot = self.contract.robot
        self.radius = float(robot["radius_m"])
        self.lidar_x = float(robot["lidar_x_m"])
        self.omegas = np.asarray(self.contract.actions.omegas_rad_s, dtype=np.float64)
        self.linear = float(self.contract.actions.linear_m_s)
        self.w_max = float(np.abs(self.omegas).max())

    def nearest_action(self, w: np.ndarray) -> np.ndarray:
        """Index of the table omega nearest to each continuous omega (rad/s)."""
        return np.abs(np.asarray(w, dtype=np.float64)[:, None] - self.omegas[None, :]).argmin(axis=1)

    def _split(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s = np.asarray(states, dtype=np.float64)
        if s.ndim != 2 or s.shape[1] != self.contract.state.state_dim:
            raise ValueError(f"states: expected shape (B, {self.contract.state.state_dim}), got {s.shape}")
        return s[:, : self.nb], s[:, self.nb], s[:, self.nb + 1]

    def obstacle_points(self, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(px, py, valid) (B, P): each beam's return as a point in the base frame (m).

        A beam at ``max_range_m`` is "no return" (nothing seen); it is marked invalid.
        """
        valid = ranges < self.max_range * 0.999
        px = self.lidar_x + ranges * np.cos(self.beam_rad)[None, :]
        py = ranges * np.sin(self.beam_rad)[None, :]
        return px, py, valid

    def describe(self) -> dict[str, Any]:
        cfg = getattr(self, "config", None)
        return {"policy": self.name, "config": dataclasses.asdict(cfg) if cfg is not None else {},
                "linear_m_s": self.linear}


# ----------------------------------------------------------------------------- DWA
@dataclass(frozen=True)
class DWAConfig:
    """DWA parameters; the defaults are the grid search's choice (``benchmarks/eval_table.py
    --tune-only``, tuning seed 1000; see docs/evaluation.md).

    horizon_s: rollout time of each arc (s); dt_s: its sampling step (s); safety_m: the
    smallest admissible gap between robot surface and an obstacle point along the arc (m);
    clearance_cap_m: clearance above this scores as this (m); w_heading / w_clearance /
    w_progress: weights of the three scores (each in about [0, 1]).
    """

    horizon_s: float = 2.5
    dt_s: float = 0.1
    safety_m: float = 0.12
    clearance_cap_m: float = 0.5
    w_heading: float = 1.0
    w_clearance: float = 0.5
    w_progress: float = 1.0


class DWAPolicy(_Baseline):
    """Dynamic window approach over the contract's (v, w) commands (see the module docstring)."""

    name = "dwa"

    def __init__(self, contract: PolicyContract | None = None, config: DWAConfig | None = None) -> None:
        super().__init__(contract)
        self.config = c = config or DWAConfig()
        if not (c.horizon_s > 0 and c.dt_s > 0):
            raise ValueError("DWAConfig: horizon_s and dt_s must be > 0")
        self.arc_x, self.arc_y, self.arc_th = arcs(self.omegas, self.linear, c.horizon_s, c.dt_s)  # (A, K)
        self.travel = self.linear * c.horizon_s

    def scores(self, states: np.ndarray) -> np.ndarray:
        """(B, A) scores; -inf for inadmissible candidates."""
        c = self.config
        ranges, dist, head = self._split(states)
        px, py, valid = self.obstacle_points(ranges)
        # (B, A, K, P) distance from each arc sample to each obstacle point
        dx = self.arc_x[None, :, :, None] - px[:, None, None, :]
        dy = self.arc_y[None, :, :, None] - py[:, None, None, :]
        d = np.sqrt(dx * dx + dy * dy)
        d = np.where(valid[:, None, None, :], d, np.inf)
        clear = d.min(axis=3).min(axis=2) - self.radius        # (B, A)
        # current clearance too: a candidate is judged by the closest approach along the arc
        gx = dist * np.cos(head)
        gy = dist * np.sin(head)
        ex = gx[:, None, None] - self.arc_x[None]
        ey = gy[:, None, None] - self.arc_y[None]
        gd = np.sqrt(ex * ex + ey * ey)                          # (B, A, K)
        ang = _wrap(np.arctan2(ey[:, :, -1], ex[:, :, -1]) - self.arc_th[None, :, -1])
        heading = 1.0 - np.abs(ang) / math.pi
        clearance = np.clip(clear, 0.0, c.clearance_cap_m) / c.clearance_cap_m
        progress = (dist[:, None] - gd.min(axis=2)) / max(self.travel, 1e-6)
        score = c.w_heading * heading + c.w_clearance * clearance + c.w_progress * progress
        self._last_clear = clear
        return np.where(clear > c.safety_m, score, -np.inf)

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        s = self.scores(states)
        best = s.argmax(axis=1)
        stuck = ~np.isfinite(s.max(axis=1))
        if stuck.any():  # nothing admissible: the arc that keeps the most clearance
            best[stuck] = self._last_clear[stuck].argmax(axis=1)
        return best.astype(np.int64)


# ----------------------------------------------------------------------------- APF
@dataclass(frozen=True)
class APFConfig:
    """APF parameters (defaults: the grid search's choice, like DWAConfig): k_att (attractive force, unit direction x this), k_rep (repulsion gain,
    m^2), influence_m (rho0: repulsion acts within this distance of the robot surface, m),
    k_w (rad/s per rad of force angle), min_rho_m (distance floor of the repulsion, m)."""

    k_att: float = 1.0
    k_rep: float = 0.2
    influence_m: float = 0.5
    k_w: float = 1.0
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

    def omega(self, states: np.ndarray) -> np.ndarray:
        fx, fy = self.force(states)
        return np.clip(self.config.k_w * np.arctan2(fy, fx), -self.w_max, self.w_max)

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        return self.nearest_action(self.omega(states)).astype(np.int64)


# ----------------------------------------------------------------------------- A*
@dataclass(frozen=True)
class AStarConfig:
    """A* + pure pursuit (defaults: the grid search's choice, like DWAConfig): resolution_m (grid cell, m), margin_m (inflation beyond the robot
    radius, m), cost_weight / cost_band_m (extra step cost up to cost_weight for cells within
    cost_band_m of the inflated obstacles), lookahead_m (pure pursuit, m). The follower checks
    each action's arc over check_horizon_s against the static map (clearance > radius +
    check_margin_m) and takes the safe action nearest to the pure-pursuit omega (0 = off)."""

    resolution_m: float = 0.05
    margin_m: float = 0.05
    cost_weight: float = 0.0
    cost_band_m: float = 0.2
    lookahead_m: float = 0.2
    check_horizon_s: float = 1.0
    check_margin_m: float = 0.02


class AStarPolicy(_Baseline):
    """A* on the rasterised static map + pure pursuit, from the true pose (needs ``bind``)."""

    name = "astar"

    def __init__(self, contract: PolicyContract | None = None, config: AStarConfig | None = None) -> None:
        super().__init__(contract)
        self.config = config or AStarConfig()
        self.sim = None
        self._maps: dict[Any, Any] = {}
        self._cache: dict[Any, np.ndarray] = {}
        self.plans = 0
        c = self.config
        if c.check_horizon_s > 0:
            self.arc_x, self.arc_y, self.arc_th = arcs(self.omegas, self.linear, c.check_horizon_s, 0.1)

    # -- binding ---------------------------------------------------------------------
    def bind(self, env) -> None:
        """Use ``env``'s simulator (``env.sim`` or ``env.unwrapped.sim``: pose and world)."""
        sim = getattr(env, "sim", None) or getattr(getattr(env, "unwrapped", None), "sim", None)
        if sim is None:
            raise ValueError("AStarPolicy.bind: the env has no .sim (a tb3nav simulator env is needed)")
        self.sim = sim
        n = sim.num_envs
        self._gx = np.full(n, np.nan)
        self._gy = np.full(n, np.nan)
        self._paths = np.zeros((n, 1, 2))
        self._plen = np.zeros(n, dtype=np.int64)
        self._prog = np.zeros(n, dtype=np.int64)
        self.map = self._map_for(sim.world)
        from tb3nav.sim.freespace import WorldArrays
        from tb3nav.training.astar import static_world

        self._static = WorldArrays(static_world(sim.world))

    def _map_for(self, world):
        from tb3nav.training.astar import rasterise

        c = self.config
        key = (world.name, c.resolution_m, c.margin_m, self.radius)
        if key not in self._maps:
            m = rasterise(world, c.resolution_m, self.radius + c.margin_m)
            band = np.clip(1.0 - (m.clearance_m - (self.radius + c.margin_m)) / max(c.cost_band_m, 1e-6), 0.0, 1.0)
            free = np.argwhere(~m.blocked)
            self._maps[key] = (m, c.cost_weight * band, free)
        return self._maps[key]

    def _free_cell(self, rc: tuple[int, int]) -> tuple[int, int]:
        m, _, free = self.map
        if not m.blocked[rc]:
            return rc
        k = int(((free - np.asarray(rc)) ** 2).sum(axis=1).argmin())
        return int(free[k, 0]), int(free[k, 1])

    def plan(self, x: float, y: float, gx: float, gy: float) -> np.ndarray:
        """(K, 2) world waypoints from (x, y) to (gx, gy) (m): A* cells, or a straight line."""
        from tb3nav.training.astar import astar

        m, cost, _ = self.map
        sr, sc = m.cell_of(x, y)
        gr, gc = m.cell_of(gx, gy)
        s = self._free_cell((int(sr), int(sc)))
        g = self._free_cell((int(gr), int(gc)))
        key = (id(m), s, g)
        cells = self._cache.get(key)
        if cells is None:
            cells = astar(m.blocked, s, g, cost)
            self._cache[key] = cells
            self.plans += 1
        if len(cells) == 0:
            return np.array([[x, y], [gx, gy]])
        px, py = m.centre_of(cells[:, 0], cells[:, 1])
        return np.concatenate([[[x, y]], np.stack([px, py], axis=1)[1:-1], [[gx, gy]]])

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
        fresh = (sim.path_length == 0.0) | (sim.goal_x != self._gx) | (sim.goal_y != self._gy)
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
            raise RuntimeError("AStarPolicy: call bind(env) first (tb3nav eval does)")
        if len(states) != self.sim.num_envs:
            raise ValueError(f"states: {len(states)} rows for {self.sim.num_envs} bound envs")
        w = self.omega()
        if self.config.check_horizon_s <= 0:
            return self.nearest_action(w).astype(np.int64)
        clear = self.arc_clearance()
        safe = clear > self.radius + self.config.check_margin_m
        pref = np.abs(w[:, None] - self.omegas[None, :])
        best = np.where(safe, pref, np.inf).argmin(axis=1)
        none = ~safe.any(axis=1)
        best[none] = clear[none].argmax(axis=1)
        return best.astype(np.int64)


# ----------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class TunedParams:
    """The parameters chosen by the grid search (``benchmarks/eval_table.py --tune``)."""

    dwa: DWAConfig = field(default_factory=DWAConfig)
    apf: APFConfig = field(default_factory=APFConfig)
    astar: AStarConfig = field(default_factory=AStarConfig)


TUNED = TunedParams()

BASELINES = ("dwa", "apf", "astar")


def make_baseline(name: str, contract: PolicyContract | None = None, linear_m_s: float | None = None,
                  **config: Any):
    """A baseline policy by name (``dwa`` | ``apf`` | ``astar``), with TUNED parameters unless
    ``config`` fields are given; ``linear_m_s`` replaces the contract's linear speed."""
    contract = contract or PolicyContract()
    if linear_m_s is not None:
        contract = with_linear_speed(contract, linear_m_s)
    kinds = {"dwa": (DWAPolicy, TUNED.dwa), "apf": (APFPolicy, TUNED.apf), "astar": (AStarPolicy, TUNED.astar)}
    if name not in kinds:
        raise ValueError(f"policy: {name!r} is not one of {BASELINES}")
    klass, base = kinds[name]
    try:
        cfg = dataclasses.replace(base, **config)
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
            raise ValueError("MODEL is required unless --policy dwa|apf|astar is given")
        return load_policy(model)
    contract = load_policy(model).contract if model is not None else None
    policy = make_baseline(name, contract)
    policy.stage = None
    policy.train_config = {}
    return policy
