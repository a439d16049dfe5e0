"""``BatchSim``: N TurtleBot3s in one world, batched physics + LDS-01 model (no gymnasium).

Frames: world = odom (m, rad, yaw CCW from +x). Per-env arrays (N,): ``x, y, yaw``, ``goal_x,
goal_y``, ``goal_dist0``, ``goal_index``, ``t`` (the movers' clock, s), ``path_length``, ``collided``.
The LDS-01 model casts ``ScanGeometry.lds01()``'s 360 rays from the lidar mount with Gaussian
noise, 0.0 = no return, like hls_lfcd_lds_driver; the state is built with the core's
``ScanReducer`` and ``build_state``. With ``lidar_rotating`` / ``odom_lag_s`` a motion record
places each ray at its own time and gives lagged odometry (docs/sim.md, "Module notes")."""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.core.scan import ScanGeometry, ScanReducer
from tb3nav.core.state import ScanHistory, build_state, build_state_v2, goal_distance_heading
from tb3nav.sim import kernels
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.freespace import FreeSpaceSampler, WorldArrays
from tb3nav.sim.goals import GoalSampler
from tb3nav.sim.worlds import World

# A noisy return can only become valid if its true range is within this many sigmas of
# range_max; farther primitives are skipped by the raycaster.
_CULL_SIGMAS = 8.0

# The per-env state arrays of a BatchSim that :meth:`BatchSim.get_state` saves (everything a
# step or a reset reads or writes, besides the RNG and the noise-table offsets).
_STATE_ARRAYS = ("x", "y", "yaw", "t", "goal_x", "goal_y", "goal_dist0", "goal_index", "path_length", "collided",
                 "sigma", "_first", "last_goal_distance", "last_goal_heading", "prev_cmd")

# LDS-02 (ld08_driver) scans, REFERENCE.md section 3: ray count per scan, jitter of the end
# angles (rad), the real range limits (m; outside them: NaN) and the reported limits.
LDS02_RAY_COUNT = (378, 392)
LDS02_ANGLE_JITTER_RAD = 0.004
LDS02_RANGE_M = (0.16, 8.0)
LDS02_REPORTED_RANGE_M = (0.0, 100.0)


def _as_indices(mask_or_indices, n: int) -> np.ndarray:
    if mask_or_indices is None:
        return np.arange(n)
    a = np.asarray(mask_or_indices)
    if a.dtype == np.bool_:
        if a.shape != (n,):
            raise ValueError(f"reset mask: expected shape ({n},), got {a.shape}")
        return np.nonzero(a)[0]
    a = a.astype(np.int64).reshape(-1)
    if a.size and (a.min() < 0 or a.max() >= n):
        raise ValueError(f"reset indices: must be in [0, {n - 1}]")
    return a


class BatchSim:
    """Batched TurtleBot3 physics and lidar for ``num_envs`` robots in ``world``."""

    def __init__(self, world: World, num_envs: int, config: SimConfig | None = None,
                 seed: int | None = None, motion_record: int = 32) -> None:
        """``config`` carries the contract (robot, state spec, control period); default SimConfig().
        ``motion_record``: motion segments kept per env (``config.timed`` only; one per
        :meth:`step_velocity` call: enough to cover a revolution plus the odometry lag and window)."""
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs: must be an int >= 1, got {num_envs!r}")
        if config is None:
            config = SimConfig()
        if not isinstance(config, SimConfig):
            raise ValueError(f"config: expected a SimConfig, got {type(config).__name__}")
        self.config = config
        self.contract: PolicyContract = config.contract
        self.world = world
        self.num_envs = n = int(num_envs)
        robot = self.contract.robot
        self.radius_m = config.collision_radius_m
        self.lidar_x_m = float(robot["lidar_x_m"])
        self.arrays = WorldArrays(world, config.grid_rays)
        self.free = FreeSpaceSampler(self.arrays)
        self.goals = GoalSampler(world.goal_rule, self.free)
        self.geometry = ScanGeometry.lds01()
        if config.lidar_rotating:  # the LaserScan's timing fields (time_increment, scan_time)
            st = float(config.lidar_scan_time_s)
            self.geometry = dataclasses.replace(self.geometry, time_increment=st / self.geometry.num_ranges,
                                                scan_time=st)
        self.reducer = ScanReducer(self.contract.state)
        g = self.geometry
        self.ray_angles = g.angle_min + g.angle_increment * np.arange(g.num_ranges, dtype=np.float64)
        self._co = np.cos(self.ray_angles)
        self._so = np.sin(self.ray_angles)
        # state
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.yaw = np.zeros(n)
        self.t = np.zeros(n)
        self.goal_x = np.zeros(n)
        self.goal_y = np.zeros(n)
        self.goal_dist0 = np.ones(n)
        self.goal_index = np.full(n, -1, dtype=np.int64)
        self.path_length = np.zeros(n)
        self.collided = np.zeros(n, dtype=bool)
        self.episodes = np.zeros(n, dtype=np.int64)  # episodes started per env (reset_envs calls)
        self.sigma = np.full(n, float(config.lidar_noise_sigma_m))
        self._first = np.ones(n, dtype=bool)
        self._active = np.ones(n, dtype=bool)
        self._best = np.empty((n, g.num_ranges))
        self._scan = np.empty((n, g.num_ranges), dtype=np.float32)
        self._vbuf = np.zeros(n)
        self._wbuf = np.zeros(n)
        self._dtbuf = np.zeros(n)
        self._obst_speed = float(world.max_obstacle_speed_m_s)
        mode, thr = config.kernel_dispatch, config.parallel_threshold
        self._step_fn = kernels.Dispatch(kernels.step_serial, kernels.step_parallel, thr, mode, probe_n=n)
        self._scan_fn = kernels.Dispatch(kernels.scan_serial, kernels.scan_parallel, thr, mode, probe_n=n)
        self.last_goal_distance = np.zeros(n)
        self.last_goal_heading = np.zeros(n)
        # Contract v2: the scan history and the previous command (linear, angular) per env,
        # built with the runtime's own ScanHistory / build_state_v2.
        self.history = ScanHistory(self.contract.state, n)
        self.prev_cmd = np.zeros((n, 2))
        self.clock = np.zeros(n)
        if not (isinstance(motion_record, (int, np.integer)) and motion_record >= 2):
            raise ValueError(f"motion_record: must be an int >= 2, got {motion_record!r}")
        k = int(motion_record) if config.timed else 1
        self._rec = np.zeros((n, k, kernels.REC_FIELDS))
        self._rec_n = np.zeros(n, dtype=np.int64)
        self._scan_timed_fn = kernels.Dispatch(kernels.scan_timed_serial, kernels.scan_timed_parallel, thr, mode,
                                               probe_n=n)
        self.seed(seed)
        self.reset_envs(None)

    # ---- seeding ------------------------------------------------------------------
    def seed(self, seed: int | None) -> None:
        """Re-seed the batch RNG (noise table, offsets, sampling); next resets use first goals."""
        self.seeded_with = seed
        self.rng = np.random.default_rng(seed)
        self._noise = self.rng.standard_normal(self.config.noise_table_size, dtype=np.float32)
        if self.config.dr.beam_dropout_prob > 0:
            self._unif = self.rng.random(self.config.noise_table_size, dtype=np.float32)
        else:
            self._unif = np.ones(1, dtype=np.float32)
        period = self.world.obstacle_period_s if self.world.moving else 0.0
        self.t[:] = self.rng.uniform(0.0, period, self.num_envs) if period else 0.0
        self._first[:] = True
        self._off_buf = np.zeros(0, dtype=np.int64)
        self._off_pos = 0
        self._update_cull()

    def get_state(self) -> dict:
        """The batch's complete state (copies): the seed of its noise tables, the RNG state,
        the noise-table offsets drawn ahead, the scan history and every per-env array, so that
        :meth:`set_state` continues exactly where this batch is (a resumed training run)."""
        if self.seeded_with is None:
            raise ValueError("sim state: this BatchSim was seeded without a seed (its noise table cannot be rebuilt)")
        d = {name: getattr(self, name).copy() for name in _STATE_ARRAYS}
        d.update(clock=self.clock.copy(), motion=self._rec.copy(), motion_n=self._rec_n.copy())
        d.update(seed=int(self.seeded_with), rng=self.rng.bit_generator.state, off_buf=self._off_buf.copy(),
                 off_pos=int(self._off_pos), history_beams=self.history.beams.copy(),
                 history_fresh=self.history.fresh.copy(), episodes=self.episodes.copy())
        return d

    def set_state(self, state: dict) -> None:
        """Put back a :meth:`get_state` of a batch of the same world, size and config (arrays are
        written in place: views onto them stay valid); ValueError on a shape mismatch."""
        self.seed(int(state["seed"]))  # rebuilds the noise tables
        for name in _STATE_ARRAYS:
            cur, new = getattr(self, name), np.asarray(state[name])
            if new.shape != cur.shape:
                raise ValueError(f"sim state: {name} has shape {new.shape}, this batch {cur.shape}")
            cur[...] = new
        for name, cur in (("clock", self.clock), ("motion", self._rec), ("motion_n", self._rec_n)):
            if name in state:  # (states saved before the motion record have none: nothing moved before)
                new = np.asarray(state[name])
                if new.shape != cur.shape:
                    raise ValueError(f"sim state: {name} has shape {new.shape}, this batch {cur.shape}")
                cur[...] = new
            else:
                cur[...] = 0
        self.history.beams[...] = np.asarray(state["history_beams"])
        self.history.fresh[...] = np.asarray(state["history_fresh"])
        if "episodes" in state:  # absent in states saved before the counter existed
            self.episodes[...] = np.asarray(state["episodes"])
        self.rng.bit_generator.state = state["rng"]
        self._off_buf = np.asarray(state["off_buf"], dtype=np.int64).copy()
        self._off_pos = int(state["off_pos"])
        self._update_cull()

    def _update_cull(self) -> None:
        self._sigma_max = float(self.sigma.max())

    def _offsets(self, n: int) -> np.ndarray:
        """n random offsets into the noise tables, drawn from the batch RNG in blocks."""
        if self._off_pos + n > self._off_buf.size:
            self._off_buf = self.rng.integers(0, self._noise.shape[0], max(8192, 64 * n))
            self._off_pos = 0
        o = self._off_buf[self._off_pos: self._off_pos + n]
        self._off_pos += n
        return o

    @property
    def _parallel(self) -> bool:
        return self.num_envs >= self.config.parallel_threshold

    # ---- resets -------------------------------------------------------------------
    def reset_envs(self, mask_or_indices=None, scenarios: Sequence | None = None) -> np.ndarray:
        """Start new episodes in the given envs (bool mask or indices; None = all).

        Without scenarios: the world's start pose (a random free pose and yaw when
        ``dr.random_start``, for maps, or when a moving obstacle occupies the start), and a goal
        by the world's rule (its first goal for an env's first episode after seeding). The
        obstacle clock keeps running. With ``scenarios`` (one per index, objects with start_x,
        start_y, start_yaw, goal_x, goal_y, obstacle_phase_s): exactly that episode.
        Returns the reset indices.
        """
        idx = _as_indices(mask_or_indices, self.num_envs)
        if idx.size == 0:
            return idx
        cfg = self.config
        self.episodes[idx] += 1
        self.path_length[idx] = 0.0
        self.collided[idx] = False
        self.clock[idx] = 0.0
        self._rec_n[idx] = 0  # the robot stood at its start pose before
        self.history.reset(idx)
        self.prev_cmd[idx] = 0.0
        if cfg.dr.range_noise_sigma_m > 0:
            self.sigma[idx] = cfg.lidar_noise_sigma_m + self.rng.uniform(0, cfg.dr.range_noise_sigma_m, idx.size)
            self._update_cull()
        if scenarios is not None:
            if len(scenarios) != idx.size:
                raise ValueError(f"scenarios: got {len(scenarios)} for {idx.size} envs")
            for j, s in zip(idx, scenarios):
                vals = (s.start_x, s.start_y, s.start_yaw, s.goal_x, s.goal_y, s.obstacle_phase_s)
                if not all(math.isfinite(float(v)) for v in vals):
                    raise ValueError(f"scenario for env {j}: non-finite values {vals}")
                self.x[j], self.y[j], self.yaw[j] = s.start_x, s.start_y, s.start_yaw
                self.goal_x[j], self.goal_y[j] = s.goal_x, s.goal_y
                self.t[j] = s.obstacle_phase_s
                self.goal_index[j] = -1
            self._first[idx] = False
            self._set_goal_dist0(idx)
            return idx
        sx, sy, syaw = self.world.start
        self.x[idx], self.y[idx], self.yaw[idx] = sx, sy, syaw
        rand = np.full(idx.size, cfg.dr.random_start or self.world.grid is not None)
        need = self.radius_m + cfg.start_margin_m
        if not rand.all():
            blocked = self.arrays.clearance(self.x[idx], self.y[idx], self.t[idx], need) < self.radius_m
            rand |= blocked
        if rand.any():
            r = idx[rand]
            p = self.free.sample(self.rng, r.size, need, self.t[r])
            self.x[r], self.y[r] = p[:, 0], p[:, 1]
            self.yaw[r] = self.rng.uniform(-math.pi, math.pi, r.size)
        self._new_goals(idx)
        return idx

    def _new_goals(self, idx: np.ndarray) -> None:
        rule = self.world.goal_rule
        first = idx[self._first[idx]] if rule.first_goal is not None else idx[:0]
        rest = np.setdiff1d(idx, first, assume_unique=True)
        if first.size:
            self.goal_x[first], self.goal_y[first] = rule.first_goal
            self.goal_index[first] = 0 if rule.kind == "robotis_list" else -1
        if rest.size:
            prev = np.stack([self.goal_x[rest], self.goal_y[rest]], axis=1)
            prev[self._first[rest]] = np.nan
            goals, gi = self.goals.draw(
                self.rng, prev, np.where(self._first[rest], -1, self.goal_index[rest]),
                np.stack([self.x[rest], self.y[rest]], axis=1), self.t[rest],
            )
            self.goal_x[rest], self.goal_y[rest] = goals[:, 0], goals[:, 1]
            self.goal_index[rest] = gi
        self._first[idx] = False
        self._set_goal_dist0(idx)

    def new_goals(self, mask_or_indices) -> np.ndarray:
        """Draw new goals (world rule) for envs that keep driving (``on_goal="new_goal"``)."""
        idx = _as_indices(mask_or_indices, self.num_envs)
        if idx.size:
            self._new_goals(idx)
        return idx

    def set_goal(self, mask_or_indices, goal_x, goal_y) -> None:
        """Set goals (world frame, m) directly, e.g. from a goal_pose message."""
        idx = _as_indices(mask_or_indices, self.num_envs)
        gx = np.broadcast_to(np.asarray(goal_x, dtype=np.float64), idx.shape)
        gy = np.broadcast_to(np.asarray(goal_y, dtype=np.float64), idx.shape)
        if not (np.all(np.isfinite(gx)) and np.all(np.isfinite(gy))):
            raise ValueError("goal: x/y must be finite")
        self.goal_x[idx], self.goal_y[idx] = gx, gy
        self.goal_index[idx] = -1
        self._set_goal_dist0(idx)

    def _set_goal_dist0(self, idx: np.ndarray) -> None:
        d = np.hypot(self.goal_x[idx] - self.x[idx], self.goal_y[idx] - self.y[idx])
        # Dg divides the distance rate; a goal set on the robot must not divide by zero.
        self.goal_dist0[idx] = np.maximum(d, 1e-3)

    # ---- physics ------------------------------------------------------------------
    def substeps(self, v: np.ndarray, dt: np.ndarray) -> np.ndarray:
        """Sub-steps per env so that no sub-step moves robot + obstacles more than substep_max_m
        (what the motion kernel uses, capped at kernels.MAX_SUBSTEPS)."""
        rel = (np.abs(v) + self._obst_speed) * dt
        n = np.ceil(rel / self.config.substep_max_m)
        return np.clip(n, 1, kernels.MAX_SUBSTEPS).astype(np.int64)

    def _vec(self, value, buf: np.ndarray, name: str) -> np.ndarray:
        if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == buf.shape \
                and value.flags.c_contiguous:
            return value
        if isinstance(value, (float, int)):
            buf.fill(value)
            return buf
        try:
            buf[:] = np.broadcast_to(np.asarray(value, dtype=np.float64), buf.shape)
        except ValueError:
            raise ValueError(f"step_velocity: {name} must be a scalar or shape ({self.num_envs},)") from None
        return buf

    def step_velocity(self, v, w, dt: float | np.ndarray | None = None, active=None) -> np.ndarray:
        """Drive every env with (v m/s, w rad/s) for dt s (default: the control period).

        Sub-stepped unicycle motion with exact arcs (no sub-step moves the robot plus the
        fastest obstacle more than ``config.substep_max_m``); an env stops at its last
        contact-free sub-step on contact. Returns ``collided`` (N,) bool (a view, overwritten
        next call). ``active`` (N,) bool: envs to move (others keep still and keep their clock).
        """
        v = self._vec(v, self._vbuf, "v")
        w = self._vec(w, self._wbuf, "w")
        dt = self._vec(self.contract.control_period_s if dt is None else dt, self._dtbuf, "dt")
        if not math.isfinite(float(v.sum()) + float(w.sum()) + float(dt.sum())):
            raise ValueError("step_velocity: v, w and dt must be finite")
        if float(dt.min()) < 0.0:
            raise ValueError("step_velocity: dt must be >= 0")
        act = self._active if active is None else np.ascontiguousarray(active, dtype=np.bool_)
        if self.config.timed:
            start = np.stack([self.x, self.y, self.yaw], axis=1)
        self.drive_poses(self.x, self.y, self.yaw, self.t, self.path_length, v, w, dt, act, self.collided)
        if active is None:
            self.clock += dt
        else:
            self.clock[act] += dt[act]
        if self.config.timed:
            self._record_motion(act, start, v, w, dt)
        return self.collided

    def drive_poses(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, t: np.ndarray, path_length: np.ndarray,
                    v: np.ndarray, w: np.ndarray, dt: np.ndarray, active: np.ndarray, collided: np.ndarray,
                    step_fn: kernels.Dispatch | None = None) -> None:
        """The motion kernel of :meth:`step_velocity` on robots whose state arrays (N,) are given
        (odom frame; m, rad, s): this sim's world, obstacles, radius and sub-step bound. Updates
        x, y, yaw, t, path_length and collided in place (``LockstepEnvs``: N runs' robots)."""
        a = self.arrays
        (step_fn or self._step_fn)(x.shape[0], x, y, yaw, t, path_length, v, w, dt,
                                   float(self.config.substep_max_m), self._obst_speed, self.radius_m, a.seg,
                                   a.circ, a.mkind, a.mparam, a.mrad, a.wp, a.wpcum, a.grid, a.gp, active, collided)

    def _record_motion(self, act: np.ndarray, start: np.ndarray, v: np.ndarray, w: np.ndarray,
                       dt: np.ndarray) -> None:
        """Push the segment just driven (active envs) onto the motion record (newest first)."""
        rows = np.nonzero(act)[0]
        if rows.size == 0:
            return
        rec = self._rec
        rec[rows, 1:] = rec[rows, :-1]
        seg = np.empty((rows.size, kernels.REC_FIELDS))
        seg[:, 0:3] = start[rows]
        seg[:, 3], seg[:, 4], seg[:, 5] = v[rows], w[rows], dt[rows]
        seg[:, 6], seg[:, 7], seg[:, 8] = self.x[rows], self.y[rows], self.yaw[rows]
        seg[:, 9] = self.collided[rows]
        rec[rows, 0] = seg
        self._rec_n[rows] = np.minimum(self._rec_n[rows] + 1, rec.shape[1])

    # ---- time: the rotating lidar and the odometry ----------------------------------
    def past_poses(self, ages, rows=None) -> np.ndarray:
        """(M, K, 5) true (x, y, yaw, v, w) of all envs (or ``rows``: M of them) ``ages`` (K,) or
        (M, K) s before now (odom frame; m, rad, m/s, rad/s), from the motion record (without one,
        ``config.timed`` False: the pose now). Ages beyond the record give its oldest pose."""
        idx = np.arange(self.num_envs) if rows is None else _as_indices(rows, self.num_envs)
        a = np.asarray(ages, dtype=np.float64)
        a = np.ascontiguousarray(np.broadcast_to(a, (idx.size, a.shape[-1]) if a.ndim else (idx.size, 1)))
        if not np.all(np.isfinite(a)):
            raise ValueError("past_poses: ages must be finite")
        out = np.empty(a.shape + (5,))
        kernels.poses_ago(self._rec[idx], self._rec_n[idx], self.x[idx], self.y[idx], self.yaw[idx], a, out)
        return out

    def scan_timing(self, num_rays: int | None = None) -> tuple[float, float]:
        """(time_increment, scan_time) (s) of a scan of ``num_rays`` (default LDS-01's 360), as the
        LaserScan states them (and ``sense``'s geometry carries them): (scan_time / n, scan_time)
        with ``lidar_rotating``, else (0, 0)."""
        if not self.config.lidar_rotating:
            return 0.0, 0.0
        n = self.geometry.num_ranges if num_rays is None else int(num_rays)
        st = float(self.config.lidar_scan_time_s)
        return st / n, st

    def ray_ages(self, num_rays: int) -> np.ndarray:
        """(n,) how long before now (s) ray i of a rotating scan's message was acquired: ray i at
        ``stamp + (n - 1 - i) * time_increment`` with stamp = now - scan_time, so ``(i + 1) * time_increment``."""
        ti, _ = self.scan_timing(num_rays)
        return (np.arange(num_rays, dtype=np.float64) + 1.0) * ti

    def scan_stamp(self, rows=None) -> np.ndarray:
        """(M,) the header stamp (s, episode clock) of the scans sensed now: the start of the last
        revolution (now - ``lidar_scan_time_s``) with ``lidar_rotating``, else now."""
        idx = slice(None) if rows is None else _as_indices(rows, self.num_envs)
        return self.clock[idx] - (self.config.lidar_scan_time_s if self.config.lidar_rotating else 0.0)

    def odom_stamp(self, rows=None) -> np.ndarray:
        """(M,) the stamp (s, episode clock) of the newest odometry the robot has received: the last
        ``1 / odom_rate_hz`` grid point at or before now - ``odom_lag_s``; now when there is no lag."""
        idx = slice(None) if rows is None else _as_indices(rows, self.num_envs)
        c = self.clock[idx]
        lag = float(self.config.odom_lag_s)
        if lag <= 0.0:
            return c.copy()
        rate = float(self.config.odom_rate_hz)
        return np.floor((c - lag) * rate + 1e-6) / rate

    def odometry(self, window_s: float = 0.5, rows=None) -> tuple[np.ndarray, np.ndarray]:
        """The odometry messages received by now within the last ``window_s`` s: stamps (M, K)
        ascending (s, episode clock, on the ``odom_rate_hz`` grid, the newest :meth:`odom_stamp`)
        and the true poses (M, K, 3) at those stamps (odom frame; m, rad)."""
        idx = np.arange(self.num_envs) if rows is None else _as_indices(rows, self.num_envs)
        newest = self.odom_stamp(idx)
        k = int(math.floor(float(window_s) * self.config.odom_rate_hz + 1e-9)) + 1
        stamps = newest[:, None] - np.arange(k - 1, -1, -1, dtype=np.float64)[None, :] / self.config.odom_rate_hz
        ages = np.maximum(self.clock[idx][:, None] - stamps, 0.0)
        return stamps, self.past_poses(ages, idx)[..., :3]

    def odom_pose(self, rows=None) -> np.ndarray:
        """(M, 3) the pose of the newest odometry the robot has (:meth:`odom_stamp`; odom frame):
        the true pose now when ``odom_lag_s`` is 0."""
        idx = np.arange(self.num_envs) if rows is None else _as_indices(rows, self.num_envs)
        if self.config.odom_lag_s <= 0.0:
            return np.stack([self.x[idx], self.y[idx], self.yaw[idx]], axis=1)
        ages = np.maximum(self.clock[idx] - self.odom_stamp(idx), 0.0)[:, None]
        return self.past_poses(ages, idx)[:, 0, :3]

    # ---- sensing ------------------------------------------------------------------
    def _raycast(self, co, so, amin, inc, uniform, rmin, rmax, best, out, rows=None) -> np.ndarray:
        if rows is None:
            x, y, yaw, t, sigma = self.x, self.y, self.yaw, self.t, self.sigma
        else:
            x, y, yaw, t, sigma = (a[rows] for a in (self.x, self.y, self.yaw, self.t, self.sigma))
        n = x.shape[0]
        noff = self._offsets(n)
        uoff = self._offsets(n) if self._unif.shape[0] > 1 else noff
        a = self.arrays
        if self.config.lidar_rotating:
            rec, cnt = (self._rec, self._rec_n) if rows is None else (self._rec[rows], self._rec_n[rows])
            self._scan_timed_fn(n, x, y, yaw, t, self.lidar_x_m, a.ray_seg, a.ray_one_sided, a.circ, a.mkind,
                                a.mparam, a.mrad, a.wp, a.wpcum, a.ray_grid, a.gp, co, so,
                                self.ray_ages(co.shape[0]), rec, cnt, float(rmin), float(rmax), self._cull(rmax), sigma,
                                self._noise, noff, float(self.config.dr.beam_dropout_prob), self._unif, uoff,
                                best, out)
            return out
        return self._cast(x, y, yaw, t, co, so, amin, inc, uniform, rmin, rmax, sigma, self._noise, noff, uoff,
                          best, out, self._scan_fn)

    def _cull(self, rmax: float) -> float:
        """The raycaster's cull distance (m): a noisy return beyond it can never become valid."""
        return rmax + _CULL_SIGMAS * self._sigma_max + 1e-6

    def _cast(self, x, y, yaw, t, co, so, amin, inc, uniform, rmin, rmax, sigma, noise, noff, uoff, best, out,
              scan_fn) -> np.ndarray:
        a = self.arrays
        scan_fn(x.shape[0], x, y, yaw, t, self.lidar_x_m, a.ray_seg, a.ray_one_sided, a.circ, a.mkind,
                a.mparam, a.mrad, a.wp, a.wpcum, a.ray_grid, a.gp, co, so, float(amin), float(inc),
                uniform, float(rmin), float(rmax), self._cull(rmax), sigma, noise, noff,
                float(self.config.dr.beam_dropout_prob), self._unif, uoff, best, out)
        return out

    @property
    def noise_table(self) -> np.ndarray:
        """The range-noise table (unit normal draws) the LDS scans index with random offsets."""
        return self._noise

    def next_noise_offset(self) -> int:
        """The next random offset into :attr:`noise_table`, from this sim's RNG (as its own scan draws it)."""
        return int(self._offsets(1)[0])

    def scan_lds_poses(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, t: np.ndarray, sigma: np.ndarray,
                       noise: np.ndarray, noise_offsets: np.ndarray, best: np.ndarray, out: np.ndarray,
                       scan_fn: kernels.Dispatch | None = None) -> np.ndarray:
        """The LDS-01 scan (N, 360) float32 into ``out`` of robots whose state arrays (N,) are given,
        in this sim's world, with their own range-noise ``sigma`` (m) and offsets into ``noise``
        (also the dropout draws' offsets): ``LockstepEnvs``' one raycast for N runs."""
        g = self.geometry
        return self._cast(x, y, yaw, t, self._co, self._so, g.angle_min, g.angle_increment, True, g.range_min,
                          g.range_max, sigma, noise, noise_offsets, noise_offsets, best, out,
                          scan_fn or self._scan_fn)

    def _scan_lds(self, best: np.ndarray | None = None, out: np.ndarray | None = None, rows=None) -> np.ndarray:
        """The LDS-01 scan of all envs (or ``rows``) into ``out`` (default: the internal buffer,
        overwritten by the next call)."""
        g = self.geometry
        return self._raycast(self._co, self._so, g.angle_min, g.angle_increment, True, g.range_min, g.range_max,
                             self._best if best is None else best, self._scan if out is None else out, rows=rows)

    def scan(self, ray_angles_rad: np.ndarray | None = None, range_min: float | None = None,
             range_max: float | None = None) -> np.ndarray:
        """(N, R) float32 ranges in LDS format (0.0 = no return), laser frame angles (rad).

        Default: the 360 LDS-01 rays and limits. Custom ``ray_angles_rad`` (e.g. an LDS-02's
        ~385) use the LDS-01 limits unless ``range_min``/``range_max`` are given.
        """
        g = self.geometry
        if ray_angles_rad is None:
            return self._scan_lds().copy()
        ang = np.asarray(ray_angles_rad, dtype=np.float64).reshape(-1)
        if ang.size < 1 or not np.all(np.isfinite(ang)):
            raise ValueError("ray_angles_rad: need at least one finite angle")
        rmin = g.range_min if range_min is None else float(range_min)
        rmax = g.range_max if range_max is None else float(range_max)
        if not (0 <= rmin < rmax):
            raise ValueError(f"scan range limits: need 0 <= range_min < range_max, got [{rmin}, {rmax}]")
        uniform = False
        inc = 1.0
        if ang.size >= 2:
            d = np.diff(ang)
            inc = float(d.mean())
            uniform = bool(inc > 0 and np.allclose(d, inc, rtol=0, atol=1e-9) and ang.size * inc <= 2 * math.pi * 1.05)
        best = np.empty((self.num_envs, ang.size))
        out = np.empty((self.num_envs, ang.size), dtype=np.float32)
        return self._raycast(np.cos(ang), np.sin(ang), ang[0], inc if uniform else 1.0, uniform,
                             rmin, rmax, best, out)

    def scan_lds02(self, rows=None) -> tuple[np.ndarray, ScanGeometry]:
        """An LDS-02-like scan of all envs (or ``rows``): (M, R) float32 ranges with NaN for
        no return, and its geometry (R, angle_min and angle_increment drawn anew per call,
        the same for the whole batch; range_min/max as ld08_driver reports them)."""
        lo, hi = LDS02_RAY_COUNT
        n = int(self.rng.integers(lo, hi + 1))
        amin = float(self.rng.normal(0.0, LDS02_ANGLE_JITTER_RAD))
        amax = 2.0 * math.pi + float(self.rng.normal(0.0, LDS02_ANGLE_JITTER_RAD))
        inc = (amax - amin) / (n - 1)
        ang = amin + inc * np.arange(n)
        m = self.num_envs if rows is None else len(rows)
        best = np.empty((m, n))
        out = np.empty((m, n), dtype=np.float32)
        self._raycast(np.cos(ang), np.sin(ang), amin, inc, True, LDS02_RANGE_M[0], LDS02_RANGE_M[1],
                      best, out, rows=rows)
        out[out == 0.0] = np.nan
        geometry = ScanGeometry(amin, inc, n, *LDS02_REPORTED_RANGE_M, *self.scan_timing(n))
        return out, geometry

    def sense(self, rows=None) -> tuple[np.ndarray, ScanGeometry]:
        """The scan a state is built from, of all envs (or ``rows``), in ``config.lidar_model``'s
        format, and its geometry: a new (M, R) float32 array (the same draws as :meth:`observe`
        / :meth:`observe_rows` make; pass it to them to build the state from it)."""
        if self.config.lidar_model == "lds02":
            return self.scan_lds02(None if rows is None else _as_indices(rows, self.num_envs))
        if rows is None:
            return self._scan_lds().copy(), self.geometry
        rows = _as_indices(rows, self.num_envs)
        m, r = rows.size, self.geometry.num_ranges
        return self._scan_lds(np.empty((m, r)), np.empty((m, r), dtype=np.float32), rows), self.geometry

    def observe_rows(self, rows, scan: np.ndarray | None = None, geometry: ScanGeometry | None = None) -> np.ndarray:
        """(len(rows), state_dim) states of some envs only (e.g. those just reset); ``scan``
        (len(rows), R) with its ``geometry`` (default LDS-01): those rows' scan from :meth:`sense`."""
        rows = _as_indices(rows, self.num_envs)
        if scan is not None:
            ranges, g = scan, geometry or self.geometry
        elif self.config.lidar_model == "lds02":
            ranges, g = self.scan_lds02(rows)
        else:
            g = self.geometry
            ranges = self._scan_lds(self._best[: rows.size], self._scan[: rows.size], rows)
        beams = self.reducer.reduce(ranges, g)
        if self.config.odom_lag_s > 0:
            p = self.odom_pose(rows)
            d, h = goal_distance_heading(p[:, 0], p[:, 1], p[:, 2], self.goal_x[rows], self.goal_y[rows])
        else:
            d, h = goal_distance_heading(self.x[rows], self.y[rows], self.yaw[rows],
                                         self.goal_x[rows], self.goal_y[rows])
        spec = self.contract.state
        if spec.is_v1:
            return build_state(beams, d, h, spec)
        return build_state_v2(self.history.push(beams, rows), d, h, self.prev_cmd[rows], spec)

    def goal_distance_heading(self) -> tuple[np.ndarray, np.ndarray]:
        """Distance (m) and heading (rad, + = left) from each robot to its goal."""
        return goal_distance_heading(self.x, self.y, self.yaw, self.goal_x, self.goal_y)

    def _state_goal(self, d: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The goal distance / heading a state is built from: (d, h) (the truth), or with
        ``odom_lag_s`` those from the robot's odometry pose (:meth:`odom_pose`)."""
        if self.config.odom_lag_s <= 0:
            return d, h
        p = self.odom_pose()
        return goal_distance_heading(p[:, 0], p[:, 1], p[:, 2], self.goal_x, self.goal_y)

    def observe(self, scan: np.ndarray | None = None, geometry: ScanGeometry | None = None) -> np.ndarray:
        """(N, state_dim) float32 policy states: LDS scan (``config.lidar_model``; or ``scan``
        (N, R) with its ``geometry``, default LDS-01, e.g. from :meth:`sense`) -> runtime
        reduction -> state.

        Also stores the unclipped goal distance / heading in ``last_goal_distance`` /
        ``last_goal_heading`` (N,) (the truth; with ``odom_lag_s`` the state's are the odometry's).
        """
        geometry = self.geometry if geometry is None else geometry
        if scan is not None:
            ranges = scan
        elif self.config.lidar_model == "lds02":
            ranges, geometry = self.scan_lds02()
        else:
            ranges = self._scan_lds()
        spec = self.contract.state
        if not spec.is_v1:
            beams = self.reducer.reduce(ranges, geometry)
            d, h = self.goal_distance_heading()
            self.last_goal_distance[:] = d
            self.last_goal_heading[:] = h
            d, h = self._state_goal(d, h)
            return build_state_v2(self.history.push(beams.reshape(self.num_envs, -1)), d, h, self.prev_cmd, spec)
        if self.num_envs == 1 and self.config.odom_lag_s <= 0:  # the runtime's scalar path: far less numpy overhead
            beams = self.reducer.reduce(ranges[0], geometry)
            d, h = goal_distance_heading(float(self.x[0]), float(self.y[0]), float(self.yaw[0]),
                                         float(self.goal_x[0]), float(self.goal_y[0]))
            self.last_goal_distance[0] = d
            self.last_goal_heading[0] = h
            return build_state(beams, d, h, spec)[None]
        beams = self.reducer.reduce(ranges, geometry)
        d, h = self.goal_distance_heading()
        self.last_goal_distance[:] = d
        self.last_goal_heading[:] = h
        return build_state(beams, *self._state_goal(d, h), spec)

    # ---- obstacles ----------------------------------------------------------------
    def obstacle_positions(self) -> np.ndarray:
        """(N, M, 2) centres of the moving cylinders at each env's clock (world frame, m)."""
        return self.world.moving_positions(self.t)

    @property
    def obstacle_radii(self) -> np.ndarray:
        return self.world.moving_radii

    def clearance(self) -> np.ndarray:
        """(N,) distance (m) from each robot centre to the nearest obstacle surface."""
        return self.arrays.clearance(self.x, self.y, self.t, grid_max_r=5.0)

    def mover_clearance(self) -> np.ndarray:
        """(N,) distance (m) from each robot centre to the nearest moving cylinder's surface (``kernels.INF``: none)."""
        return self.arrays.clearance(self.x, self.y, self.t, movers_only=True)
