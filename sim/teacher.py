"""The teacher: a planner that, by default, sees what the robot cannot (training time only).

The privileged teacher reads the simulator's truth (static map, true pose, the movers' future);
``static_knowledge="seen"`` plans on what the lidar has seen, ``mover_knowledge="constant_velocity"``
on extrapolated movers. Per goal a cost-to-go field (Dijkstra, cheaper in the middle of free
space); per control period a receding-horizon search over the action table's two-action
primitives (``teacher_kernels.score_actions``, exact arcs, static and mover checks). No random
state. :class:`Teacher` (one BatchSim), :class:`TeacherPolicy` (for evaluation),
:class:`VectorTeacher` (every env of a vector env or mixture); docs/teacher.md. Units: m, s, rad."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.core.unicycle import arc_step
from tb3nav.sim import teacher_kernels as tk
from tb3nav.sim.kernels import INF
from tb3nav.sim import kernels
from tb3nav.sim.occupancy import rasterise, unknown_raster

# The goal-field cache of one Teacher holds at most this many fields (oldest dropped first).
MAX_CACHED_FIELDS = 256
# What the teacher knows (TeacherConfig.static_knowledge / mover_knowledge); the first of each is
# the privileged default.
STATIC_KNOWLEDGE = ("map", "seen")
MOVER_KNOWLEDGE = ("future", "constant_velocity")
# A windowed field (a seen teacher's) is rebuilt once the robot is farther than this from its centre (m).
WINDOW_SLACK_M = 0.15
MOVER_MODES = {"future": tk.MOVERS_FUTURE, "constant_velocity": tk.MOVERS_CONSTANT_VELOCITY}


@dataclass(frozen=True)
class TeacherConfig:
    """Teacher parameters (m, s, rad); the defaults are the privileged teacher (docs/teacher.md)."""

    horizon_s: float = 3.2  # rollout length
    switch_steps: tuple[int, ...] = (1, 2, 4, 8)  # control periods after which a primitive switches action
    samples_per_step: int = 2  # collision checks per control period
    resolution_m: float = 0.05  # grid cell
    static_margin_m: float = 0.01  # the smallest disc-to-static gap that counts as collision-free
    mover_margin_m: float = 0.05  # and to a mover
    near_band_m: float = 0.25  # the field's cost multiplier is 1 + near_weight x the depth inside
    near_weight: float = 3.0  # this band of the robot's surface (a fraction of the band)
    mover_band_m: float = 0.3  # a mover nearer than the band costs mover_weight x (band - gap) m
    mover_weight: float = 1.0
    turn_weight: float = 1.0  # the remaining heading error's cost, m per rad at speed / top turn rate
    time_weight: float = 0.5  # time along a rollout, a fraction of the speed (m/s; < 1: waiting does not pay)
    reversal_m: float = 0.1  # extra cost of turning against the previous turn (no left/right dithering)
    goal_tolerance_factor: float = 0.8  # the goal counts within this fraction of the contract's tolerance
    static_knowledge: str = "map"  # map (the true static map) | seen (what the lidar has seen this episode)
    mover_knowledge: str = "future"  # future (true trajectories) | constant_velocity (extrapolated now)

    def __post_init__(self) -> None:
        object.__setattr__(self, "switch_steps", tuple(int(s) for s in self.switch_steps))
        for name in ("horizon_s", "resolution_m"):
            if not (getattr(self, name) > 0 and math.isfinite(getattr(self, name))):
                raise ValueError(f"TeacherConfig.{name}: must be > 0")
        for name in ("static_margin_m", "mover_margin_m", "near_band_m", "near_weight", "mover_band_m",
                     "mover_weight", "turn_weight", "time_weight", "reversal_m"):
            if not (getattr(self, name) >= 0 and math.isfinite(getattr(self, name))):
                raise ValueError(f"TeacherConfig.{name}: must be >= 0")
        if self.samples_per_step < 1:
            raise ValueError("TeacherConfig.samples_per_step: must be >= 1")
        if not all(s >= 1 for s in self.switch_steps):
            raise ValueError("TeacherConfig.switch_steps: must be >= 1")
        if not 0 < self.goal_tolerance_factor <= 1:
            raise ValueError("TeacherConfig.goal_tolerance_factor: must be in (0, 1]")
        if self.static_knowledge not in STATIC_KNOWLEDGE:
            raise ValueError(f"TeacherConfig.static_knowledge: {self.static_knowledge!r} is not one of {STATIC_KNOWLEDGE}")
        if self.mover_knowledge not in MOVER_KNOWLEDGE:
            raise ValueError(f"TeacherConfig.mover_knowledge: {self.mover_knowledge!r} is not one of {MOVER_KNOWLEDGE}")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TeacherConfig":
        unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"teacher: unknown field(s) {unknown}")
        return cls(**d)


def primitives(linears: np.ndarray, omegas: np.ndarray, period_s: float, horizon_steps: int,
               switch_steps: tuple[int, ...], samples_per_step: int) -> tuple[np.ndarray, ...]:
    """The motion primitives: (first action (P,), x, y, theta (P, S)) in the start's robot frame.

    One constant primitive per action, and for each switch step s < horizon and each other
    action b: a for s periods, then b. Poses are exact unicycle arcs at the end of each of
    the S = horizon_steps x samples_per_step sub-periods.
    """
    na = len(omegas)
    seqs: list[tuple[int, list[int]]] = []
    for a in range(na):
        seqs.append((a, [a] * horizon_steps))
        for s in switch_steps:
            if s >= horizon_steps:
                continue
            for b in range(na):
                if b != a:
                    seqs.append((a, [a] * s + [b] * (horizon_steps - s)))
    h = period_s / samples_per_step
    ns = horizon_steps * samples_per_step
    first = np.array([a for a, _ in seqs], dtype=np.int64)
    px = np.zeros((len(seqs), ns))
    py = np.zeros((len(seqs), ns))
    pth = np.zeros((len(seqs), ns))
    for p, (_, seq) in enumerate(seqs):
        x = y = th = 0.0
        for k in range(ns):
            v, w = float(linears[seq[k // samples_per_step]]), float(omegas[seq[k // samples_per_step]])
            x, y, th = arc_step(x, y, th, v, w, h)
            px[p, k], py[p, k], pth[p, k] = x, y, th
    return first, px, py, pth


class Teacher:
    """The teacher of one :class:`~tb3nav.sim.batch_sim.BatchSim` (see the module docstring)."""

    def __init__(self, sim: Any, config: TeacherConfig | None = None) -> None:
        self.sim = sim
        self.config = c = config or TeacherConfig()
        contract: PolicyContract = sim.contract
        period = float(contract.control_period_s)
        self.num_actions = contract.actions.num_actions
        linears, omegas = contract.actions.table()
        steps = max(1, int(round(c.horizon_s / period)))
        self.prim_first, self.px, self.py, self.pth = primitives(
            linears, omegas, period, steps, c.switch_steps, c.samples_per_step)
        self.sample_dt = period / c.samples_per_step
        self.radius = float(sim.radius_m)
        self.goal_tol = float(contract.goal_tolerance_m) * c.goal_tolerance_factor
        self.omegas = omegas
        w_max = float(np.abs(omegas).max()) or 1.0
        v_max = float(np.abs(linears).max())
        self.turn_m_per_rad = c.turn_weight * v_max / w_max
        self.time_m_per_s = c.time_weight * v_max
        self.seen = c.static_knowledge == "seen"
        n = sim.num_envs
        if self.seen:  # nothing seen yet: free up to the cap, beyond which clearance changes nothing
            self.seen_cap_m = self.radius + max(c.near_band_m, c.static_margin_m) + 2.0 * c.resolution_m
            occ = unknown_raster(sim.world, c.resolution_m, self.seen_cap_m, self.radius)
        else:
            occ = rasterise(sim.world, c.resolution_m, self.radius)
        self.occ = occ
        clear = np.ascontiguousarray(occ.clearance_m, dtype=np.float64)
        surface = clear - self.radius
        frac = np.clip((c.near_band_m - surface) / max(c.near_band_m, 1e-9), 0.0, 1.0)
        cell_cost = np.ascontiguousarray(1.0 + c.near_weight * frac)
        passable = np.ascontiguousarray(surface >= 0.0)
        # the static map(s) the teacher plans on: layer clear_of[i] of clears / cell_costs / passables
        # is env i's (one shared true map, or one seen map per env); map_version[i] names its state
        # (0: the true map; a seen map gets a new number whenever its cost or passability changes)
        layers = n if self.seen else 1
        self.clears = np.ascontiguousarray(np.repeat(clear[None], layers, axis=0))
        self.cell_costs = np.ascontiguousarray(np.repeat(cell_cost[None], layers, axis=0))
        self.passables = np.ascontiguousarray(np.repeat(passable[None], layers, axis=0))
        self.clear, self.cell_cost, self.passable = self.clears[0], self.cell_costs[0], self.passables[0]
        self._unknown = (clear, cell_cost, passable)
        self.clear_of = np.arange(n, dtype=np.int64) if self.seen else np.zeros(n, dtype=np.int64)
        self.map_version = np.arange(1, n + 1, dtype=np.int64) if self.seen else np.zeros(n, dtype=np.int64)
        self._next_version = n + 1
        self.map_changes = 0  # seen maps whose cost or passability changed (each forces a new field)
        self.mover_mode = MOVER_MODES[c.mover_knowledge]
        a = sim.arrays
        self._movers = (a.mkind, a.mparam, a.mrad, a.wp, a.wpcum)
        h, w = occ.shape
        if self.seen:
            # cells holding a static hit point: the grid and seen_pad cells beyond each of its edges
            self.seen_pad = int(math.ceil(self.seen_cap_m / c.resolution_m)) + 1
            self.seen_cells = np.zeros((n, h + 2 * self.seen_pad, w + 2 * self.seen_pad), dtype=np.bool_)
            self._episodes = np.asarray(sim.episodes).copy()
            g = sim.geometry
            ang = g.angle_min + g.angle_increment * np.arange(g.num_ranges, dtype=np.float64)
            self._rays = (np.cos(ang), np.sin(ang), float(g.angle_min), float(g.angle_increment),
                          float(g.range_min), float(g.range_max))
            self._best_static = np.empty((n, g.num_ranges))
            self._best_all = np.empty((n, g.num_ranges))
            self._scan_out = np.empty((n, g.num_ranges), dtype=np.float32)
            self._changed = np.zeros(n, dtype=np.bool_)
        self.fields = np.full((n, h, w), INF)
        self.headings = np.full((n, h, w), np.nan)
        self._goal = np.full((n, 2), np.nan)
        self._field_version = np.full(n, -1, dtype=np.int64)  # the map version each env's field was built on
        # A seen map changes often and its fields serve one env: they are computed only around the
        # robot (``window_fields``): exact wherever a rollout from within ``WINDOW_SLACK_M`` of the
        # window's centre can read them, and rebuilt once the robot leaves that slack.
        self.window_fields = self.seen
        self._reach_m = float(np.hypot(self.px, self.py).max()) if self.px.size else 0.0
        self._window = np.full((n, 2), np.nan)  # where each env's windowed field is centred (m)
        # each env's field: its Dijkstra window (r0, r1, c0, c1) and the largest finite cost-to-go there (m)
        self._box = np.zeros((n, 4), dtype=np.int64)
        self._fmax = np.full(n, -1.0)
        self._changed_min_f = np.zeros(n)
        self.fields_kept = 0  # seen-map changes that left an env's field as it was (beyond what it reads)
        self._cache: dict[tuple[int, int, int], tuple[np.ndarray, np.ndarray, Any]] = {}
        self.fields_computed = 0
        self.cost = np.zeros((n, self.num_actions))
        self.actions = np.zeros(n, dtype=np.int64)
        self.prev_omega = np.zeros(n)  # turn rate of each env's last teacher action (0: none yet)

    # ---- cost-to-go fields -------------------------------------------------------------
    def field_for(self, gx: float, gy: float, version: int = 0, layer: int = 0,
                  around: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The cost-to-go field (H, W) of a goal (m) and its descent headings (rad) on static map
        ``layer`` (0: the true map, or env ``layer``'s seen map) in its state ``version``; cached
        per (map version, goal cell), so a field is never reused on another map. ``around`` (x, y)
        (m): only what rollouts from within ``WINDOW_SLACK_M`` of there read is exact (the headings
        elsewhere are NaN); a cached field is reused only where it is exact."""
        f, head, _, _, _ = self._field_entry(gx, gy, version, layer, around)
        return f, head

    def _field_entry(self, gx: float, gy: float, version: int, layer: int,
                     around: tuple[float, float] | None) -> tuple[Any, ...]:
        """(field, headings, window centre or None, Dijkstra window (r0, r1, c0, c1), the largest
        finite cost-to-go in that window) of :meth:`field_for`."""
        occ = self.occ
        (r,), (c,) = occ.cell_of(np.array([gx]), np.array([gy]))
        key = (int(version), int(r), int(c))
        out = self._cache.get(key)
        if out is not None and out[2] is not None and (
                around is None or math.hypot(around[0] - out[2][0], around[1] - out[2][1]) > WINDOW_SLACK_M):
            out = None  # a window elsewhere
        if out is None:
            f = np.empty(occ.shape)
            h, w = occ.shape
            if around is None:
                box = (0, h - 1, 0, w - 1)
                tk.distance_field(self.cell_costs[layer], self.passables[layer], key[1], key[2], occ.resolution, f)
                head = tk.descent_field(f, occ.x0, occ.y0, occ.resolution, np.empty(occ.shape))
            else:
                (wr,), (wc,) = occ.cell_of(np.array([around[0]]), np.array([around[1]]))
                hw = int(math.ceil((self._reach_m + WINDOW_SLACK_M) / occ.resolution)) + 1
                box = (max(0, wr - hw - 3), min(h - 1, wr + hw + 3), max(0, wc - hw - 3), min(w - 1, wc + hw + 3))
                tk.distance_field(self.cell_costs[layer], self.passables[layer], key[1], key[2], occ.resolution, f,
                                  *box)
                head = tk.descent_field(f, occ.x0, occ.y0, occ.resolution, np.empty(occ.shape),
                                        wr - hw, wr + hw, wc - hw, wc + hw)
            inside = f[box[0]:box[1] + 1, box[2]:box[3] + 1]
            finite = inside[inside < INF]
            fmax = float(finite.max()) if finite.size else -1.0
            if len(self._cache) >= MAX_CACHED_FIELDS:
                self._cache.pop(next(iter(self._cache)))
            out = self._cache[key] = (f, head, None if around is None else (float(around[0]), float(around[1])),
                                      box, fmax)
            self.fields_computed += 1
        return out

    def seen_xy(self, i: int) -> np.ndarray:
        """(K, 2) centres (m, world frame) of the cells where env i's scans hit a static obstacle."""
        rows, cols = np.nonzero(self.seen_cells[i])
        x, y = self.occ.centre_of(rows - self.seen_pad, cols - self.seen_pad)
        return np.stack([x, y], axis=1)

    def _new_versions(self, envs: np.ndarray) -> None:
        """New map versions for these envs (their seen map changed); the fields of the old ones go."""
        old = {int(v) for v in self.map_version[envs]}
        for key in [k for k in self._cache if k[0] in old]:
            del self._cache[key]
        self.map_version[envs] = self._next_version + np.arange(len(envs))
        self._next_version += len(envs)

    def observe(self) -> None:
        """A ``seen`` teacher adds every env's current scan to its map (no-op for ``map``).

        The scan is the simulator's 360 LDS-01 rays from the true pose, exact (noise-free) and
        split into static and mover returns by casting them once against the static obstacles and
        once against everything (:func:`tk.stamp_hits`). An env that started a new episode since
        (``sim.episodes``) first forgets its map. Called by :meth:`act`.
        """
        if not self.seen:
            return
        sim, c, occ = self.sim, self.config, self.occ
        new_ep = np.nonzero(sim.episodes != self._episodes)[0]
        if new_ep.size:
            clear, cost, passable = self._unknown
            self.clears[new_ep], self.cell_costs[new_ep], self.passables[new_ep] = clear, cost, passable
            self.seen_cells[new_ep] = False
            self._episodes[new_ep] = sim.episodes[new_ep]
            self._new_versions(new_ep)
        a = sim.arrays
        co, so, amin, inc, rmin, rmax = self._rays
        n = sim.num_envs
        zeros, noff = np.zeros(n), np.zeros(n, dtype=np.int64)
        noise, unif = np.zeros(1, dtype=np.float32), np.ones(1, dtype=np.float32)
        for movers, best in ((a.mkind[:0], self._best_static), (a.mkind, self._best_all)):
            kernels.scan_serial(sim.x, sim.y, sim.yaw, sim.t, sim.lidar_x_m, a.ray_seg, a.ray_one_sided, a.circ,
                                movers, a.mparam, a.mrad, a.wp, a.wpcum, a.ray_grid, a.gp, co, so, amin, inc, True,
                                rmin, rmax, rmax + 1e-6, zeros, noise, noff, 0.0, unif, noff, best, self._scan_out)
        tk.stamp_hits(sim.x, sim.y, sim.yaw, sim.lidar_x_m, co, so, self._best_static, self._best_all, rmin, rmax,
                      occ.x0, occ.y0, occ.resolution, self.seen_cap_m, self.radius, c.near_band_m, c.near_weight,
                      self.clears, self.cell_costs, self.passables, self.seen_cells, self._changed,
                      self.fields, self._box, self._changed_min_f)
        changed = np.nonzero(self._changed)[0]
        if changed.size:
            self.map_changes += int(changed.size)
            # a field stays exact where it is read when every changed cell lies outside its Dijkstra
            # window with a cost-to-go at least the window's largest: costs only grow in a seen map, so
            # no cheapest path from the window runs through a changed cell (tested against full fields)
            keep = changed[(self._field_version[changed] == self.map_version[changed])
                           & (self._changed_min_f[changed] >= self._fmax[changed])]
            self._new_versions(changed)
            self._field_version[keep] = self.map_version[keep]
            self.fields_kept += int(keep.size)

    def _refresh_fields(self, active: np.ndarray) -> None:
        """New fields for the active envs whose goal or map version changed (a new goal also
        forgets the last turn)."""
        sim = self.sim
        goal = np.stack([sim.goal_x, sim.goal_y], axis=1)
        new_goal = ~np.all(goal == self._goal, axis=1)
        stale = new_goal | (self.map_version != self._field_version)
        if self.window_fields:  # NaN (never built) compares False: stale through _field_version
            stale |= np.hypot(sim.x - self._window[:, 0], sim.y - self._window[:, 1]) > WINDOW_SLACK_M
        stale = np.nonzero(stale & active)[0]
        for i in stale:
            around = (float(sim.x[i]), float(sim.y[i])) if self.window_fields else None
            f, head, centre, box, fmax = self._field_entry(float(goal[i, 0]), float(goal[i, 1]),
                                                           int(self.map_version[i]), int(self.clear_of[i]), around)
            self.fields[i], self.headings[i] = f, head
            if self.seen:
                self._box[i], self._fmax[i] = box, fmax
            if centre is not None:
                self._window[i] = centre  # a cached field's own centre (within the slack of the robot)
        self.prev_omega[stale[new_goal[stale]]] = 0.0
        self._goal[stale] = goal[stale]
        self._field_version[stale] = self.map_version[stale]

    # ---- state (a resumed run) --------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """What the next actions depend on beyond the sim's state (copies): each env's last turn
        and goal, and a ``seen`` teacher's maps; fields are rebuilt from them (the same values
        wherever a rollout reads them), so :meth:`set_state` on a fresh Teacher of the same sim
        continues with the same actions."""
        d: dict[str, Any] = {"prev_omega": self.prev_omega.copy(), "goal": self._goal.copy()}
        if self.seen:
            d.update(clears=self.clears.copy(), cell_costs=self.cell_costs.copy(), passables=self.passables.copy(),
                     seen_cells=self.seen_cells.copy(), map_version=self.map_version.copy(),
                     episodes=self._episodes.copy(), next_version=int(self._next_version),
                     map_changes=int(self.map_changes))
        return d

    def set_state(self, state: dict[str, Any]) -> None:
        """Put back a :meth:`get_state` of a Teacher of the same config and sim (ValueError if the
        knowledge setting or a shape differs)."""
        if ("seen_cells" in state) != self.seen:
            raise ValueError("Teacher.set_state: the state is of another static_knowledge setting")
        arrays = ["prev_omega", "goal"] + (["clears", "cell_costs", "passables", "seen_cells", "map_version",
                                            "episodes"] if self.seen else [])
        own = {"goal": self._goal, "episodes": getattr(self, "_episodes", None)}
        for name in arrays:
            dst = own.get(name, getattr(self, name, None))
            src = np.asarray(state[name])
            if src.shape != dst.shape:
                raise ValueError(f"Teacher.set_state: {name} of shape {src.shape}, expected {dst.shape}")
            dst[...] = src
        if self.seen:
            self._next_version = int(state["next_version"])
            self.map_changes = int(state["map_changes"])
        self._cache.clear()
        self._field_version[:] = -1  # every field is rebuilt on the next act
        self._window[:] = np.nan
        self._fmax[:] = -1.0

    # ---- acting ------------------------------------------------------------------------
    def act(self, mask: np.ndarray | None = None) -> np.ndarray:
        """(N,) int64 actions for the sim's current state (a view, overwritten next call);
        ``self.cost`` (N, A) holds each first action's best primitive cost (m). With ``mask``
        (N,) bool only those envs are searched (and their last turn updated); the other rows
        keep their previous values, which a caller must not use. A ``seen`` teacher first adds
        the current scan of every env (masked or not) to its maps (:meth:`observe`)."""
        sim, c, occ = self.sim, self.config, self.occ
        n = sim.num_envs
        active = np.ones(n, dtype=np.bool_) if mask is None else np.ascontiguousarray(mask, dtype=np.bool_)
        if active.shape != (n,):
            raise ValueError(f"Teacher.act: mask of shape {active.shape} for {n} envs")
        self.observe()
        self._refresh_fields(active)
        tk.score_actions(sim.x, sim.y, sim.yaw, sim.t, sim.goal_x, sim.goal_y, self.fields, self.headings,
                         self.clears, self.clear_of, occ.x0, occ.y0, occ.resolution, self.prim_first, self.px, self.py,
                         self.pth, self.sample_dt, c.samples_per_step, *self._movers, self.mover_mode, self.radius,
                         c.static_margin_m, c.mover_margin_m, self.goal_tol, self.turn_m_per_rad, self.time_m_per_s,
                         c.mover_band_m, c.mover_weight, self.omegas, self.prev_omega, c.reversal_m, active, self.cost,
                         self.actions)
        self.prev_omega[active] = self.omegas[self.actions[active]]
        return self.actions


def _sim_of(env: Any) -> Any:
    """The BatchSim of an env (or the BatchSim itself, as the evaluation engine binds it)."""
    if callable(getattr(env, "step_velocity", None)) and hasattr(env, "world"):
        return env
    sim = getattr(env, "sim", None) or getattr(getattr(env, "unwrapped", None), "sim", None)
    if sim is None:
        raise ValueError("teacher: the env has no .sim (a tb3nav simulator env is needed)")
    return sim


class TeacherPolicy:
    """The teacher as a map-aware evaluation policy: ``bind(sim_or_env)`` then ``act_batch(states)``
    (the states are ignored: the teacher reads the simulator)."""

    name = "teacher"

    def __init__(self, contract: PolicyContract | None = None, config: TeacherConfig | None = None) -> None:
        self.contract = contract or PolicyContract()
        self.config = config or TeacherConfig()
        self.teacher: Teacher | None = None

    def bind(self, env: Any) -> None:
        sim = _sim_of(env)
        if sim.contract.actions != self.contract.actions:
            raise ValueError("TeacherPolicy.bind: the env's action table differs from the policy's contract")
        self.teacher = Teacher(sim, self.config)

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        if self.teacher is None:
            raise RuntimeError("TeacherPolicy: call bind(env) first")
        if len(states) != self.teacher.sim.num_envs:
            raise ValueError(f"states: {len(states)} rows for {self.teacher.sim.num_envs} bound envs")
        return self.teacher.act().copy()

    def describe(self) -> dict[str, Any]:
        return {"policy": self.name, "config": dataclasses.asdict(self.config)}


class VectorTeacher:
    """Teacher actions for every env of a ``Tb3NavVectorEnv`` (one BatchSim) or a
    ``MixtureVectorEnv`` (its slots in order; a slot's Teacher is rebuilt with its world)."""

    def __init__(self, env: Any, config: TeacherConfig | None = None) -> None:
        self.env = env
        self.config = config or TeacherConfig()
        self._teachers: dict[int, Teacher] = {}

    def _sims(self) -> list[Any]:
        slots = getattr(self.env, "slots", None)
        if slots is not None:
            return [s.sim for s in slots]
        return [_sim_of(self.env)]

    def static_envs(self) -> np.ndarray:
        """(num_envs,) bool: the envs whose current world has no moving obstacles (there the
        teacher's privileges are the true map and pose only, which the lidar sees nearly as well)."""
        return np.concatenate([np.full(s.num_envs, not s.world.moving, dtype=bool) for s in self._sims()])

    def act(self, mask: np.ndarray | None = None) -> np.ndarray:
        """(num_envs,) int64 teacher actions for the env's current state; with ``mask``
        (num_envs,) bool only those envs are searched (:meth:`Teacher.act`), the other entries
        are meaningless."""
        sims = self._sims()
        live = {id(s) for s in sims}
        for key in [k for k in self._teachers if k not in live]:
            del self._teachers[key]
        if mask is not None:
            mask = np.asarray(mask, dtype=bool)
            total = sum(s.num_envs for s in sims)
            if mask.shape != (total,):
                raise ValueError(f"VectorTeacher.act: mask of shape {mask.shape} for {total} envs")
        out, start = [], 0
        for s in sims:
            part = None if mask is None else mask[start:start + s.num_envs]
            start += s.num_envs
            if part is not None and not part.any():
                out.append(np.zeros(s.num_envs, dtype=np.int64))
                continue  # no env of this slot asked: neither searched nor (re)built
            t = self._teachers.get(id(s))
            if t is None or t.sim is not s:
                t = self._teachers[id(s)] = Teacher(s, self.config)
            out.append(t.act(part))
        return np.concatenate(out).astype(np.int64)

    def costs(self) -> np.ndarray:
        """(num_envs, A) each env's best primitive cost per first action after :meth:`act`
        (every slot's :attr:`Teacher.cost`, in env order)."""
        return np.concatenate([self._teachers[id(s)].cost for s in self._sims()])
