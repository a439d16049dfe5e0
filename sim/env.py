"""Gymnasium envs over :class:`~tb3nav.sim.batch_sim.BatchSim`: the paper's navigation task.

:class:`Tb3NavVectorEnv` (N envs, SAME_STEP autoreset: ``infos["final_obs"]`` holds the terminal
obs of done rows) and :class:`Tb3NavEnv` (one env). A step applies the action's (v, w) for the
contract's control period and returns the state after it. Episodes end on collision
(terminated), on the goal (terminated with ``on_goal="reset"``; ``"new_goal"`` draws another) or
after ``max_steps`` (truncated). The infos: docs/sim.md, "Episodes and infos"."""

from __future__ import annotations

import math
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from tb3nav.core.state import set_goal_part
from tb3nav.sim.actuation import Actuator, CommandFilterFactory
from tb3nav.sim.sim_config import DomainRandomization, SimConfig
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.nav2map import world_from_config
from tb3nav.sim.outcomes import (
    OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_NAMES, OUTCOME_NONE, OUTCOME_TIMEOUT, episode_end,
)
from tb3nav.sim.reward import progress_rewards, reward_scalar, rewards, stage_rewards, yaw_changes
from tb3nav.sim.worlds import World

__all__ = [
    "SimConfig", "DomainRandomization", "Tb3NavVectorEnv", "Tb3NavEnv", "make_config",
    "OUTCOME_NONE", "OUTCOME_GOAL", "OUTCOME_COLLISION", "OUTCOME_TIMEOUT", "OUTCOME_NAMES",
]



def make_config(config: SimConfig | dict | None = None, **overrides: Any) -> SimConfig:
    """A SimConfig from a config / dict plus field overrides (e.g. ``stage=2``)."""
    if config is None:
        cfg = SimConfig()
    elif isinstance(config, SimConfig):
        cfg = config
    elif isinstance(config, dict):
        cfg = SimConfig.from_dict(config)
    else:
        raise ValueError(f"config: expected SimConfig or dict, got {type(config).__name__}")
    if overrides:
        known = set(SimConfig.__dataclass_fields__)
        unknown = sorted(set(overrides) - known)
        if unknown:
            raise ValueError(f"env kwargs: unknown SimConfig field(s) {unknown}")
        cfg = cfg.replace(**overrides)
    return cfg


def observation_space(config: SimConfig) -> spaces.Box:
    spec, actions = config.contract.state, config.contract.actions
    low = np.zeros(spec.state_dim, dtype=np.float32)
    high = np.full(spec.state_dim, spec.max_range_m, dtype=np.float32)
    k = spec.goal_distance_index
    high[k] = spec.goal_distance_clip_m
    low[k + 1] = -math.pi
    high[k + 1] = math.pi
    w_max = max(abs(w) for w in actions.omegas_rad_s)
    for j, name in enumerate(spec.extras):
        if name == "prev_linear":
            low[k + 2 + j], high[k + 2 + j] = min(0.0, min(actions.linears)), max(actions.linears)
        else:
            low[k + 2 + j], high[k + 2 + j] = -w_max, w_max
    return spaces.Box(low=low, high=high, dtype=np.float32)


# The per-env episode arrays of a EpisodeTask (beside its BatchSim's and actuator's state).
_TASK_ARRAYS = ("prev_dist", "steps", "ep_return", "ep_goals", "prev_action")


class EpisodeTask:
    """The batched episode logic shared by both envs (no autoreset)."""

    def __init__(self, config: SimConfig, num_envs: int, seed: int | None = None,
                 world: World | None = None, guard: CommandFilterFactory | None = None) -> None:
        self.config = config
        c = config.contract
        self.world = world if world is not None else world_from_config(config.stage, config.variant, config.map_yaml)
        self.sim = BatchSim(self.world, num_envs, config, seed)
        self.n = num_envs
        self.linears, self.omegas = c.actions.table()
        self.dpsi = yaw_changes(self.omegas)
        self.rewards = stage_rewards(self.world.stage)
        self.progress = config.progress if config.reward == "progress" else None
        # with a guard (training as deployed): it filters every command; the scans the current
        # states were built from are kept per env (LDS-02 scans differ in length per call)
        self.actuator = Actuator(config, num_envs, guard(c, num_envs) if guard is not None else None)
        self.scans: list[Any] = [None] * num_envs
        self.geometries: list[Any] = [None] * num_envs
        self.prev_dist = np.zeros(num_envs)
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.ep_return = np.zeros(num_envs)
        self.ep_goals = np.zeros(num_envs, dtype=np.int64)
        self.prev_action = np.full(num_envs, -1, dtype=np.int64)
        self.nb = c.state.num_beams

    def seed(self, seed: int | None) -> None:
        self.sim.seed(seed)

    def get_state(self) -> dict:
        """The episode state of every env (sim, actuator and the per-episode counters; copies)."""
        d = {name: getattr(self, name).copy() for name in _TASK_ARRAYS}
        d.update(sim=self.sim.get_state(), actuator=self.actuator.get_state())
        return d

    def set_state(self, state: dict) -> None:
        """Put back a :meth:`get_state` (arrays in place)."""
        self.sim.set_state(state["sim"])
        self.actuator.set_state(state["actuator"])
        for name in _TASK_ARRAYS:
            getattr(self, name)[...] = np.asarray(state[name])

    def reset(self, idx=None, scenarios=None) -> np.ndarray:
        idx = self.sim.reset_envs(idx, scenarios)
        self.steps[idx] = 0
        self.ep_return[idx] = 0.0
        self.ep_goals[idx] = 0
        self.prev_action[idx] = -1
        self.actuator.reset(idx, self.sim.rng)
        self._set_prev_dist(idx)
        return idx

    def observe(self, rows=None) -> np.ndarray:
        """The states of all envs (or ``rows``); with a guard, their scans are kept for it."""
        sim = self.sim
        if self.actuator.guard is None:
            return sim.observe() if rows is None else sim.observe_rows(rows)
        ranges, geometry = sim.sense(rows)
        obs = sim.observe(ranges, geometry) if rows is None else sim.observe_rows(rows, ranges, geometry)
        for j, i in enumerate(range(self.n) if rows is None else np.asarray(rows).reshape(-1)):
            self.scans[i], self.geometries[i] = ranges[j], geometry
        return obs

    def _set_prev_dist(self, idx) -> None:
        s = self.sim
        self.prev_dist[idx] = np.hypot(s.goal_x[idx] - s.x[idx], s.goal_y[idx] - s.y[idx])

    def _check_actions(self, actions) -> np.ndarray:
        a = actions if isinstance(actions, np.ndarray) else np.asarray(actions)
        if a.shape != (self.n,):
            a = a.reshape(-1)
            if a.shape != (self.n,):
                raise ValueError(f"actions: expected shape ({self.n},), got {np.asarray(actions).shape}")
        return self.config.contract.actions.check_indices(a)

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        a = self._check_actions(actions)
        cfg, sim = self.config, self.sim
        prev = np.where(self.prev_action >= 0, self.prev_action, a)
        self.prev_action[:] = a
        collided = self.actuator.drive(sim, self.linears[a], self.omegas[a], scan=(self.scans, self.geometries),
                                       t=self.steps * cfg.contract.control_period_s)
        obs = self.observe()
        dc, heading = sim.last_goal_distance, sim.last_goal_heading
        tol = cfg.contract.goal_tolerance_m
        self.steps += 1
        if self.progress is not None:
            reached = (dc < tol) & ~collided
            clear = sim.clearance() - sim.radius_m
            movers = sim.mover_clearance() - sim.radius_m if self.progress.mover_penalty else None
            r = progress_rewards(self.prev_dist, dc, clear, collided, reached, self.progress,
                                 self.omegas[prev], self.omegas[a], movers)
            self.prev_dist[:] = dc
        elif self.n == 1:
            c = bool(collided[0])
            got = (not c) and float(dc[0]) < tol
            mr = float(obs[0, : self.nb].min()) if self.rewards.proximity_penalty else 0.0
            r = np.array([reward_scalar(float(heading[0]), float(self.dpsi[a[0]]), float(dc[0]),
                                        float(sim.goal_dist0[0]), mr, c, got, self.rewards)])
            reached = np.array([got])
        else:
            reached = (dc < tol) & ~collided
            min_range = obs[:, : self.nb].min(axis=1) if self.rewards.proximity_penalty else 1e9
            r = rewards(heading, self.dpsi[a], dc, sim.goal_dist0, min_range, collided, reached, self.rewards)
        self.ep_return += r
        if reached.any():
            self.ep_goals += reached
        outcome, terminated, truncated = episode_end(collided, reached, self.steps, cfg.max_steps,
                                                     goal_terminal=cfg.on_goal == "reset")
        if cfg.on_goal != "reset":
            keep = np.nonzero(reached)[0]
            if keep.size:
                sim.new_goals(keep)
                self.actuator.new_goal(keep)
                self._set_prev_dist(keep)
                d2, h2 = goal_distance_heading_rows(sim, keep)
                sub = obs[keep]
                set_goal_part(sub, d2, h2, cfg.contract.state)
                obs[keep] = sub
        return obs, r, terminated, truncated, outcome


def goal_distance_heading_rows(sim: BatchSim, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from tb3nav.core.state import goal_distance_heading

    return goal_distance_heading(sim.x[rows], sim.y[rows], sim.yaw[rows], sim.goal_x[rows], sim.goal_y[rows])


def _episode_infos(task: EpisodeTask, done: np.ndarray, infos: dict[str, Any]) -> None:
    infos["episode_return"] = np.where(done, task.ep_return, 0.0)
    infos["_episode_return"] = done.copy()
    infos["episode_length"] = np.where(done, task.steps, 0)
    infos["_episode_length"] = done.copy()
    infos["path_length"] = np.where(done, task.sim.path_length, 0.0)
    infos["_path_length"] = done.copy()
    infos["episode_goals"] = np.where(done, task.ep_goals, 0)
    infos["_episode_goals"] = done.copy()


def _scenarios_from_options(options: dict | None):
    if not options:
        return None
    unknown = sorted(set(options) - {"scenarios", "scenario"})
    if unknown:
        raise ValueError(f"reset options: unknown key(s) {unknown} (have 'scenarios')")
    if "scenario" in options:
        return [options["scenario"]]
    return list(options["scenarios"])


class Tb3NavVectorEnv(gymnasium.vector.VectorEnv):
    """N TurtleBot3 navigation envs in one batch (native vector env, SAME_STEP autoreset).

    ``Tb3NavVectorEnv(num_envs, config=SimConfig(...), **field_overrides)``; ``.sim`` is the
    :class:`BatchSim`. ``reset(seed=s, options={"scenarios": [...]})`` puts env i into
    scenario i (at most num_envs; the rest reset normally).
    """

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, config: SimConfig | dict | None = None,
                 render_mode: str | None = None, world: World | None = None, guard: CommandFilterFactory | None = None,
                 **overrides: Any) -> None:
        overrides.pop("max_episode_steps", None)
        self.config = make_config(config, **overrides)
        self.num_envs = int(num_envs)
        self.task = EpisodeTask(self.config, self.num_envs, seed=None, world=world, guard=guard)
        self.sim = self.task.sim
        self.single_observation_space = observation_space(self.config)
        self.single_action_space = spaces.Discrete(self.config.contract.actions.num_actions)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self._seeded = False

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):
            seed = None if seed[0] is None else int(seed[0])
        if seed is not None or not self._seeded:
            if seed is None:
                seed = int(np.random.SeedSequence().generate_state(1)[0])
            self.task.seed(seed)
            self.action_space.seed(seed)
            self._seeded = True
        scen = _scenarios_from_options(options)
        self.task.reset(None)
        if scen:
            if len(scen) > self.num_envs:
                raise ValueError(f"reset options: {len(scen)} scenarios for {self.num_envs} envs")
            self.task.reset(np.arange(len(scen)), scen)
        return self.task.observe(), {}

    def step(self, actions):
        task = self.task
        obs, r, terminated, truncated, outcome = task.step(actions)
        infos: dict[str, Any] = {"outcome": outcome}
        if task.actuator.guard is not None:  # (N,) bool: a safety rule acted on the env's command
            infos["guard_acted"] = np.asarray(task.actuator.guard.acted, dtype=bool).copy()
        done = terminated | truncated
        if done.any():
            idx = np.nonzero(done)[0]
            final = np.zeros_like(obs)
            final[idx] = obs[idx]
            infos["final_obs"] = final
            infos["_final_obs"] = done.copy()
            _episode_infos(task, done, infos)
            task.reset(idx)
            obs[idx] = self.observe_rows(idx)
        return obs, r, terminated, truncated, infos

    def get_state(self) -> dict:
        """Everything the next :meth:`step` depends on (sim, actuator, episode counters; copies),
        so that :meth:`set_state` on an env built from the same config continues exactly (the
        trainer's ``exact_resume``). The obs last returned is the caller's to keep."""
        return {"task": self.task.get_state()}

    def set_state(self, state: dict) -> None:
        """Put back a :meth:`get_state` (an env of the same config and size)."""
        self.task.set_state(state["task"])
        self._seeded = True

    def observe_rows(self, idx: np.ndarray) -> np.ndarray:
        """The states of envs ``idx`` now (e.g. after their reset); a guard keeps their scans."""
        return self.task.observe(idx)

    @property
    def guard(self) -> Any:
        """The :class:`~tb3nav.sim.actuation.CommandFilter` between actions and motion (None: none)."""
        return self.task.actuator.guard

    def close(self, **kwargs: Any) -> None:  # nothing to release
        return None


class Tb3NavEnv(gymnasium.Env):
    """One TurtleBot3 navigation env (no autoreset); see the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, config: SimConfig | dict | None = None, render_mode: str | None = None,
                 **overrides: Any) -> None:
        self.config = make_config(config, **overrides)
        self.task = EpisodeTask(self.config, 1, seed=None)
        self.sim = self.task.sim
        self.observation_space = observation_space(self.config)
        self.action_space = spaces.Discrete(self.config.contract.actions.num_actions)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r} is not None or 'rgb_array'")
        self.render_mode = render_mode
        self._trajectory: list[tuple[float, float]] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or not hasattr(self, "_seeded"):
            self.task.seed(int(self.np_random.integers(0, 2**63 - 1)))
            self._seeded = True
        scen = _scenarios_from_options(options)
        if scen is not None and len(scen) != 1:
            raise ValueError(f"reset options: a single env takes 1 scenario, got {len(scen)}")
        self.task.reset(None, scen)
        self._trajectory = [(float(self.sim.x[0]), float(self.sim.y[0]))]
        return self.task.observe()[0], {}

    def step(self, action):
        obs, r, terminated, truncated, outcome = self.task.step(np.asarray([action]).reshape(1))
        self._trajectory.append((float(self.sim.x[0]), float(self.sim.y[0])))
        info: dict[str, Any] = {"outcome": int(outcome[0])}
        if terminated[0] or truncated[0]:
            info["episode_return"] = float(self.task.ep_return[0])
            info["episode_length"] = int(self.task.steps[0])
            info["path_length"] = float(self.sim.path_length[0])
            info["episode_goals"] = int(self.task.ep_goals[0])
        return obs[0], float(r[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from tb3nav.sim.render import render_rgb

        return render_rgb(self.sim, env_index=0, trajectory=np.asarray(self._trajectory))
