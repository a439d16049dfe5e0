"""N independent single-env tasks stepped together: one motion kernel call and one raycast for all.

:class:`LockstepEnvs` holds N one-env :class:`~tb3nav.sim.env.Tb3NavVectorEnv`, each built as a
run alone builds it, with its per-robot arrays pointing at rows of shared arrays: the numba
kernels run once for all, every random draw stays on the env's own RNG, so env k returns the
same floats as alone (``tests/training/test_lockstep.py``). Supported: what ``paper`` /
``paper_v0`` use; anything else is refused by :func:`check_lockstep_sim` naming the field."""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np

from tb3nav.core.state import build_state, goal_distance_heading
from tb3nav.sim import kernels
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.env import Tb3NavVectorEnv
from tb3nav.sim.outcomes import episode_end
from tb3nav.sim.reward import reward_scalar

# Per-robot arrays of a BatchSim that the kernels read or write (each env's become row views).
_SHARED = ("x", "y", "yaw", "t", "path_length", "collided", "sigma", "goal_x", "goal_y")
# SimConfig fields that may differ between the envs of one batch (the episode logic per env).
PER_ENV_FIELDS = ("max_steps",)


def check_lockstep_sim(config: SimConfig) -> None:
    """ValueError naming the setting if ``config`` is outside what :class:`LockstepEnvs` steps."""
    if not config.contract.state.is_v1:
        raise ValueError("lockstep: needs a contract v1 state (the paper's 26 floats)")
    if config.reward != "paper":
        raise ValueError(f"lockstep: sim.reward {config.reward!r}: only the paper reward is batched")
    if config.on_goal != "reset":
        raise ValueError(f"lockstep: on_goal {config.on_goal!r}: only 'reset' (the paper's episodes)")
    if config.lidar_model != "lds01":
        raise ValueError(f"lockstep: sim.lidar_model {config.lidar_model!r}: only lds01")
    if config.timed:
        raise ValueError("lockstep: sim.lidar_rotating / sim.odom_lag_s need the motion record; leave them off")
    if config.dr.enabled or config.dr.latency_max_s > 0 or config.dr.action_latency_steps \
            or config.dr.range_noise_sigma_m > 0 or config.dr.beam_dropout_prob > 0:
        raise ValueError("lockstep: sim.dr (domain randomisation) is not batched; leave it off")


class LockstepEnvs:
    """N one-env :class:`Tb3NavVectorEnv` stepped with one kernel call each for motion and lidar.

    ``reset(seeds)`` seeds and resets every env (as ``env.reset(seed=s)``); ``step(actions)``
    returns ``(obs (N, D) float32, reward (N,) float64, terminated, truncated, outcome (N,) int64,
    final_obs (N, D), path_length (N,))`` where ``final_obs``/``path_length`` rows are valid for
    the envs that are done (their returned obs row is already the next episode's first).
    ``keep(indices)`` drops the other envs (runs that finished).
    """

    def __init__(self, configs: Sequence[SimConfig]) -> None:
        if not configs:
            raise ValueError("lockstep: no envs")
        base = replace(configs[0], max_steps=1)
        for c in configs:
            check_lockstep_sim(c)
            if replace(c, max_steps=1) != base:
                raise ValueError("lockstep: the envs of one batch must share their SimConfig (stage, contract, "
                                 f"sim overrides); only {list(PER_ENV_FIELDS)} may differ")
        self.envs = [Tb3NavVectorEnv(1, config=c) for c in configs]
        self._stack()

    @property
    def num_envs(self) -> int:
        return len(self.envs)

    # ---- the shared arrays ----------------------------------------------------------------
    def _stack(self) -> None:
        """Shared arrays from the envs' current values; each env's arrays become row views."""
        sims = [e.sim for e in self.envs]
        n = len(sims)
        for name in _SHARED:
            big = np.ascontiguousarray(np.concatenate([getattr(s, name) for s in sims]))
            for k, s in enumerate(sims):
                setattr(s, name, big[k:k + 1])
            setattr(self, name, big)
        s0 = sims[0]
        # each env's noise table followed by its first R values: a window starting near the end
        # reads what the env's own wrap-around (index & (size - 1)) reads
        r = s0.geometry.num_ranges
        self._table = s0.noise_table.shape[0] + r
        self._noise = np.concatenate([np.concatenate([s.noise_table, s.noise_table[:r]]) for s in sims])
        self._best = np.empty((n, s0.geometry.num_ranges))
        self._scan = np.empty((n, s0.geometry.num_ranges), dtype=np.float32)
        self._v, self._w, self._dt = np.zeros(n), np.zeros(n), np.zeros(n)
        self._active = np.ones(n, dtype=bool)
        # the serial kernels, as every env alone runs them (the batch is a few dozen robots)
        self._step_fn = kernels.Dispatch(kernels.step_serial, kernels.step_parallel, n + 1, "serial")
        self._scan_fn = kernels.Dispatch(kernels.scan_serial, kernels.scan_parallel, n + 1, "serial")
        t0 = self.envs[0].task
        self._linears, self._omegas, self._dpsi = t0.linears, t0.omegas, t0.dpsi
        self._rewards, self._nb = t0.rewards, t0.nb
        self._max_steps = np.array([e.config.max_steps for e in self.envs])

    def keep(self, indices: Sequence[int]) -> None:
        """Keep only the envs at ``indices`` (in that order)."""
        self.envs = [self.envs[i] for i in indices]
        if self.envs:
            self._stack()

    def reset(self, seeds: Sequence[int]) -> np.ndarray:
        """Seed and reset env k with ``seeds[k]`` (its own ``reset(seed=...)``); (N, D) obs."""
        obs = np.concatenate([e.reset(seed=int(s))[0] for e, s in zip(self.envs, seeds)])
        self._stack()  # seeding made new noise tables
        return obs

    def set_state(self, k: int, state: dict) -> None:
        """Put back env k's ``get_state()`` (a resumed run; the shared arrays are rebuilt)."""
        self.envs[k].set_state(state)
        self._stack()  # its noise table was rebuilt

    # ---- one step of every env --------------------------------------------------------------
    def step(self, actions: np.ndarray):
        """One control period of every env (see the class docstring)."""
        envs, n = self.envs, len(self.envs)
        s0 = envs[0].sim
        a = s0.config.contract.actions.check_indices(np.asarray(actions).reshape(n))
        cfg = s0.config
        self._v[:] = self._linears[a]
        self._w[:] = self._omegas[a]
        self._dt.fill(cfg.contract.control_period_s)
        s0.drive_poses(self.x, self.y, self.yaw, self.t, self.path_length, self._v, self._w, self._dt, self._active,
                       self.collided, self._step_fn)
        collided = self.collided.copy()
        # the LDS-01 scan of every env, each with its own noise table and offsets
        noff = np.fromiter((e.sim.next_noise_offset() for e in envs), dtype=np.int64, count=n)
        noff += np.arange(n, dtype=np.int64) * self._table
        s0.scan_lds_poses(self.x, self.y, self.yaw, self.t, self.sigma, self._noise, noff, self._best, self._scan,
                          self._scan_fn)
        g = s0.geometry
        beams = s0.reducer.reduce(self._scan, g)
        xs, ys, yaws, gxs, gys = (v.tolist() for v in (self.x, self.y, self.yaw, self.goal_x, self.goal_y))
        dc, head = np.empty(n), np.empty(n)
        for k in range(n):  # the env's own scalar formula (as with one env)
            dc[k], head[k] = goal_distance_heading(xs[k], ys[k], yaws[k], gxs[k], gys[k])
        obs = build_state(beams, dc, head, cfg.contract.state)
        tol = cfg.contract.goal_tolerance_m
        rew = np.empty(n)
        reached = np.zeros(n, dtype=bool)
        prox = self._rewards.proximity_penalty
        for k, e in enumerate(envs):
            task = e.task
            task.prev_action[0] = a[k]
            s = task.sim
            task.actuator.record(s, self._v[k], self._w[k])  # as Actuator.drive does for the env alone
            s.last_goal_distance[0], s.last_goal_heading[0] = dc[k], head[k]
            c = bool(collided[k])
            got = (not c) and float(dc[k]) < tol
            mr = float(obs[k, : self._nb].min()) if prox else 0.0
            rew[k] = reward_scalar(float(head[k]), float(self._dpsi[a[k]]), float(dc[k]), float(s.goal_dist0[0]),
                                   mr, c, got, self._rewards)
            reached[k] = got
            task.steps[0] += 1
            task.ep_return[0] += rew[k]
            if got:
                task.ep_goals[0] += 1
        steps = np.fromiter((e.task.steps[0] for e in envs), dtype=np.int64, count=n)
        outcome, terminated, truncated = episode_end(collided, reached, steps, self._max_steps)
        done = terminated | truncated
        final = obs.copy()
        path = self.path_length.copy()
        for k in np.nonzero(done)[0]:  # SAME_STEP autoreset, as Tb3NavVectorEnv.step
            e = envs[k]
            idx = np.zeros(1, dtype=np.int64)
            e.task.reset(idx)
            obs[k] = e.observe_rows(idx)[0]
        return obs, rew, terminated, truncated, outcome, final, path
