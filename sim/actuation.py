"""Commands -> motion: the one place a (v, w) command drives a :class:`~tb3nav.sim.batch_sim.BatchSim`
for a control period, with an optional :class:`CommandFilter` between the proposed command and
the motion (the robot's safety rules) and the actuation shifts of ``SimConfig.dr``. Used by the
training env (a table action's (v, w); with a guard: training as deployed) and the evaluation
engine (``training.rollout``). Units: m/s, rad/s, s. After each drive ``sim.prev_cmd`` holds the
command given, the guard's output (contract v2's previous command, as on the robot)."""

from __future__ import annotations

from typing import Callable, Protocol, Sequence

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.core.scan import ScanGeometry
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.batch_sim import BatchSim


class CommandFilter(Protocol):
    """A filter between policy and sim for the N envs of one BatchSim (e.g. the robot's safety rules).

    ``filter(ranges, pose, t, v, w, geometry, stamp, odom, active) -> (v, w)``: the commands to send
    for the scans the states were built from (sim lidar format, laser frame; their geometry), the
    newest odometry ``pose`` (N, 3; odom frame, m, rad), ``t`` (N,) s since each episode's start, the
    proposed ``v`` / ``w`` (N,), the scans' ``stamp`` (N,) s, the recent ``odom`` with a rotating lidar,
    and the ``active`` (N,) envs. ``reset(idx)``: new episodes; ``new_goal(idx)``: new goals; ``acted``
    (N,) bool: a rule acted on the last command. Each argument in full: docs/sim.md, "Module notes"."""

    acted: np.ndarray

    def filter(self, ranges: np.ndarray | Sequence[np.ndarray], pose: np.ndarray, t: np.ndarray, v: np.ndarray,
               w: np.ndarray, geometry: ScanGeometry | Sequence[ScanGeometry], stamp: np.ndarray | None = None,
               odom: tuple[np.ndarray, np.ndarray] | None = None,
               active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]: ...

    def reset(self, idx: np.ndarray) -> None: ...

    def new_goal(self, idx: np.ndarray) -> None: ...


# guard(contract, num_envs) -> CommandFilter: builds the guard of one BatchSim's envs.
CommandFilterFactory = Callable[[PolicyContract, int], CommandFilter]
# The odometry a guard gets per step with a rotating lidar (s): covers the revolution (0.2 s)
# behind the newest odometry pose, plus the lag.
ODOM_WINDOW_S = 0.5


class Actuator:
    """Per-env actuation state (previous command, drawn latency) of one BatchSim, and its
    optional ``guard`` (a :class:`CommandFilter` over the same envs)."""

    def __init__(self, config: SimConfig, num_envs: int, guard: CommandFilter | None = None) -> None:
        self.config = config
        self.n = int(num_envs)
        self.prev = np.zeros((self.n, 2))
        self.has_prev = np.zeros(self.n, dtype=bool)
        self.latency = np.zeros(self.n)
        self.guard = guard

    def reset(self, idx: np.ndarray, rng: np.random.Generator) -> None:
        """New episodes in envs ``idx``: no previous command; a new latency draw when enabled; the
        guard's episodes start again."""
        self.has_prev[idx] = False
        if self.config.dr.latency_max_s > 0:
            self.latency[idx] = rng.uniform(0.0, self.config.dr.latency_max_s, np.size(idx))
        if self.guard is not None:
            self.guard.reset(np.atleast_1d(np.asarray(idx, dtype=np.int64)))

    def get_state(self) -> dict:
        """Previous commands and latencies (copies); a guard's state is not saved (ValueError)."""
        if self.guard is not None:
            raise ValueError("actuator state: a guard's state cannot be saved (training with guard=true)")
        return {"prev": self.prev.copy(), "has_prev": self.has_prev.copy(), "latency": self.latency.copy()}

    def set_state(self, state: dict) -> None:
        """Put back a :meth:`get_state` (in place)."""
        for name in ("prev", "has_prev", "latency"):
            getattr(self, name)[...] = np.asarray(state[name])

    def new_goal(self, idx: np.ndarray) -> None:
        """New goals in envs ``idx``, their episodes going on (the guard's per-goal state restarts)."""
        if self.guard is not None:
            self.guard.new_goal(np.atleast_1d(np.asarray(idx, dtype=np.int64)))

    def drive(self, sim: BatchSim, v: np.ndarray, w: np.ndarray, active: np.ndarray | None = None,
              scan: tuple | None = None, t: np.ndarray | None = None) -> np.ndarray:
        """Drive every (``active``) env with the commands (v, w) (N,) for one control period;
        returns ``collided`` (N,) bool (a copy). With a guard, ``scan`` (ranges, geometry: the
        scans the states were built from) and ``t`` (N,) s since each episode's start are
        required, and the guard's commands for (v, w) drive instead: it sees the robot's odometry
        pose (``BatchSim.odom_pose``: lagged with ``odom_lag_s``), the scans' stamps and, with a
        rotating lidar, the odometry received (``BatchSim.odometry``) to place each ray by; stamps
        are moved onto ``t``'s clock. (An instantaneous lidar gets no odometry history: every ray
        is at the pose.)"""
        act = np.ones(self.n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if self.guard is not None:
            if scan is None or t is None:
                raise ValueError("Actuator.drive: a guard needs the envs' scans and episode times")
            t = np.asarray(t, dtype=np.float64)
            shift = t - sim.clock  # the caller's episode clock vs the sim's
            odom = None
            if sim.config.lidar_rotating:
                stamps, poses = sim.odometry(ODOM_WINDOW_S)
                odom = (stamps + shift[:, None], poses)
            v, w = self.guard.filter(scan[0], sim.odom_pose(), t, v, w, geometry=scan[1],
                                     stamp=sim.scan_stamp() + shift, odom=odom, active=act)
        cfg, dr = self.config, self.config.dr
        v_cmd = np.asarray(v, dtype=np.float64)
        w_cmd = np.asarray(w, dtype=np.float64)
        pv = np.where(self.has_prev, self.prev[:, 0], v_cmd)
        pw = np.where(self.has_prev, self.prev[:, 1], w_cmd)
        v, w = (pv, pw) if dr.action_latency_steps else (v_cmd, w_cmd)
        dt = cfg.contract.control_period_s
        if dr.enabled:
            rng = sim.rng
            if dr.v_scale_sigma:
                v = v * (1.0 + rng.normal(0.0, dr.v_scale_sigma, self.n))
            if dr.w_scale_sigma:
                w = w * (1.0 + rng.normal(0.0, dr.w_scale_sigma, self.n))
            if dr.v_add_sigma_m_s:
                v = v + rng.normal(0.0, dr.v_add_sigma_m_s, self.n)
            if dr.w_add_sigma_rad_s:
                w = w + rng.normal(0.0, dr.w_add_sigma_rad_s, self.n)
            if dr.control_period_jitter_s:
                j = dr.control_period_jitter_s
                dt = np.maximum(dt + rng.uniform(-j, j, self.n), 1e-3)
        if dr.latency_max_s > 0:
            # the previous command drives for the first `latency` s of the step
            lat = np.minimum(self.latency, dt)
            early = sim.step_velocity(pv, pw, lat, active=act).copy()
            collided = sim.step_velocity(v, w, dt - lat, active=act & ~early).copy() | early
        else:
            collided = sim.step_velocity(v, w, dt, active=None if active is None else act).copy()
        collided &= act
        self.record(sim, v_cmd, w_cmd, act)
        return collided

    def record(self, sim: BatchSim, v, w, active: np.ndarray | None = None) -> None:
        """(v, w) (m/s, rad/s; arrays or scalars) as the envs' last sent command: the next step's
        latency source and the v2 state's previous command (``sim.prev_cmd``)."""
        act = np.ones(self.n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        v_cmd, w_cmd = np.asarray(v, dtype=np.float64), np.asarray(w, dtype=np.float64)
        self.prev[act, 0] = v_cmd[act] if v_cmd.ndim else v_cmd
        self.prev[act, 1] = w_cmd[act] if w_cmd.ndim else w_cmd
        self.has_prev |= act
        sim.prev_cmd[act] = self.prev[act]
