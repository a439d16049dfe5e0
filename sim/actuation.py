"""Commands -> motion: the one place a (v, w) command drives a :class:`~tb3nav.sim.core.BatchSim`
for a control period, with the actuation shifts of ``SimConfig.dr`` (one-step action latency,
command latency, v / w noise, control-period jitter).

Used by the training env (``sim.env``: a discrete action's (v, w) from the contract's table)
and by the evaluation engine (``training.rollout``: the table's command, a guard's output, or
a baseline's continuous command). Units: m/s, rad/s, s. After each drive ``sim.prev_cmd`` holds
the command given (what contract v2 states call the previous command).
"""

from __future__ import annotations

import numpy as np

from tb3nav.sim.config import SimConfig
from tb3nav.sim.core import BatchSim


class Actuator:
    """Per-env actuation state (previous command, drawn latency) of one BatchSim."""

    def __init__(self, config: SimConfig, num_envs: int) -> None:
        self.config = config
        self.n = int(num_envs)
        self.prev = np.zeros((self.n, 2))
        self.has_prev = np.zeros(self.n, dtype=bool)
        self.latency = np.zeros(self.n)

    def reset(self, idx: np.ndarray, rng: np.random.Generator) -> None:
        """New episodes in envs ``idx``: no previous command; a new latency draw when enabled."""
        self.has_prev[idx] = False
        if self.config.dr.latency_max_s > 0:
            self.latency[idx] = rng.uniform(0.0, self.config.dr.latency_max_s, np.size(idx))

    def drive(self, sim: BatchSim, v: np.ndarray, w: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        """Drive every (``active``) env with the commands (v, w) (N,) for one control period;
        returns ``collided`` (N,) bool (a copy)."""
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
        act = np.ones(self.n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if dr.latency_max_s > 0:
            # the previous command drives for the first `latency` s of the step
            lat = np.minimum(self.latency, dt)
            early = sim.step_velocity(pv, pw, lat, active=act).copy()
            collided = sim.step_velocity(v, w, dt - lat, active=act & ~early).copy() | early
        else:
            collided = sim.step_velocity(v, w, dt, active=None if active is None else act).copy()
        collided &= act
        self.prev[act, 0] = v_cmd[act] if v_cmd.ndim else v_cmd
        self.prev[act, 1] = w_cmd[act] if w_cmd.ndim else w_cmd
        self.has_prev |= act
        sim.prev_cmd[act] = self.prev[act]
        return collided
