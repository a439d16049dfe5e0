"""A vector env over a mixture of worlds: ROBOTIS stages and procedural worlds, each slot with
its own domain randomisation (the ``general`` training preset).

:class:`MixtureVectorEnv` concatenates slots (a :class:`Tb3NavVectorEnv` of ``envs_per_slot``
robots in one world). Procedural slots get a new world and randomisation every
``regenerate_steps`` vector steps (their unfinished episodes end truncated, nothing bootstraps
across worlds); stage slots redraw their randomisation only. Infos as ``Tb3NavVectorEnv``, plus
``"slot"``; with ``guard`` every slot gets its own (docs/sim.md, "The mixture")."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from tb3nav.sim.actuation import CommandFilterFactory
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.env import OUTCOME_NONE, Tb3NavVectorEnv, observation_space
from tb3nav.sim.procgen import TRAIN_SEED_MIN, procedural_world
from tb3nav.sim.worlds import stage_world


@dataclass(frozen=True)
class MixtureConfig:
    """Which worlds a mixture holds and how each slot is randomised (ranges drawn per slot; m, s)."""

    stages: tuple[int, ...] = (1, 2, 3, 4)  # ROBOTIS stages, one slot each (ros1 worlds)
    procedural_slots: int = 8  # slots of procedural worlds
    envs_per_slot: int = 8  # robots per slot
    regenerate_steps: int = 1500  # vector steps between a slot's new world / randomisation
    lds02_prob: float = 0.3  # a slot sees LDS-02 scans with this probability (else LDS-01)
    dropout_max: float = 0.3  # dropped-return probability drawn from U(0, this)
    noise_max_m: float = 0.03  # extra range noise sigma from U(0, this), per episode
    latency_max_s: float = 0.1  # command latency U(0, this), per episode
    radius_margin_max_m: float = 0.03  # collision-radius margin from U(0, this)
    actuation_sigma: float = 0.05  # multiplicative v / w noise sigma

    def __post_init__(self) -> None:
        object.__setattr__(self, "stages", tuple(int(s) for s in self.stages))
        if any(s not in (1, 2, 3, 4) for s in self.stages):
            raise ValueError(f"MixtureConfig.stages: must be in 1-4, got {self.stages}")
        if len(self.stages) + self.procedural_slots < 1 or self.envs_per_slot < 1:
            raise ValueError("MixtureConfig: needs at least one slot of at least one env")
        if self.regenerate_steps < 1:
            raise ValueError("MixtureConfig.regenerate_steps: must be >= 1")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "MixtureConfig":
        unknown = sorted(set(d) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ValueError(f"mixture: unknown field(s) {unknown}")
        return cls(**d)

    @property
    def num_slots(self) -> int:
        return len(self.stages) + self.procedural_slots

    @property
    def num_envs(self) -> int:
        """Robots in the whole mixture (slots x envs per slot)."""
        return self.num_slots * self.envs_per_slot


class MixtureVectorEnv(gymnasium.vector.VectorEnv):
    """``num_slots * envs_per_slot`` envs over stage and procedural worlds (see module doc)."""

    metadata = {"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, config: SimConfig, mixture: MixtureConfig | None = None,
                 guard: CommandFilterFactory | None = None) -> None:
        self.base = config
        self.mix = mixture or MixtureConfig()
        self.guard = guard
        self.k = self.mix.envs_per_slot
        self.num_envs = self.mix.num_envs
        self.single_observation_space = observation_space(config)
        self.single_action_space = spaces.Discrete(config.contract.actions.num_actions)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.slots: list[Tb3NavVectorEnv] = []
        self.slot_steps = np.zeros(self.mix.num_slots, dtype=np.int64)
        self.world_seeds: list[int] = []
        self.failed_worlds = 0
        self.rng = np.random.default_rng(0)

    # ---- slots -----------------------------------------------------------------------
    def _slot_config(self) -> SimConfig:
        m, rng, base = self.mix, self.rng, self.base
        dr = dataclasses.replace(
            base.dr, random_start=True,
            beam_dropout_prob=float(rng.uniform(0.0, m.dropout_max)),
            range_noise_sigma_m=float(m.noise_max_m),
            latency_max_s=float(m.latency_max_s),
            radius_margin_m=float(rng.uniform(0.0, m.radius_margin_max_m)),
            v_scale_sigma=float(m.actuation_sigma), w_scale_sigma=float(m.actuation_sigma),
        )
        lidar = "lds02" if rng.random() < m.lds02_prob else "lds01"
        return base.replace(dr=dr, lidar_model=lidar, kernel_dispatch="serial")

    def _make_slot(self, j: int) -> Tb3NavVectorEnv:
        cfg = self._slot_config()
        if j < len(self.mix.stages):
            world = stage_world(self.mix.stages[j], "ros1")
            cfg = cfg.replace(stage=self.mix.stages[j])
            env = Tb3NavVectorEnv(self.k, config=cfg, world=world, guard=self.guard)
            env.reset(seed=int(self.rng.integers(0, 2**31 - 1)))
            return env
        for _ in range(20):
            seed = int(self.rng.integers(TRAIN_SEED_MIN, 2**31 - 1))
            try:
                env = Tb3NavVectorEnv(self.k, config=cfg, world=procedural_world(seed), guard=self.guard)
                env.reset(seed=int(self.rng.integers(0, 2**31 - 1)))
            except ValueError:  # no free start/goal for this robot in that world: draw another
                self.failed_worlds += 1
                continue
            self.world_seeds.append(seed)
            return env
        raise ValueError("MixtureVectorEnv: 20 procedural worlds in a row had no free start/goal")

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if options:
            raise ValueError("MixtureVectorEnv.reset: options are not supported (evaluate per world)")
        if isinstance(seed, (list, tuple)):
            seed = seed[0]
        self.rng = np.random.default_rng(seed)
        self.world_seeds = []
        self.slots = [self._make_slot(j) for j in range(self.mix.num_slots)]
        self.slot_steps[:] = 0
        obs = np.concatenate([s.observe_rows(np.arange(self.k)) for s in self.slots])
        return obs, {}

    def step(self, actions):
        a = np.asarray(actions).reshape(self.num_envs)
        k = self.k
        n = self.num_envs
        obs = np.empty((n,) + self.single_observation_space.shape, dtype=np.float32)
        rew = np.empty(n)
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        infos: dict[str, Any] = {"outcome": np.zeros(n, dtype=np.int64), "slot": np.repeat(np.arange(len(self.slots)), k)}
        for j, env in enumerate(self.slots):
            rows = slice(j * k, (j + 1) * k)
            try:
                o, r, te, tr, info = env.step(a[rows])
            except ValueError:
                if j < len(self.mix.stages):
                    raise
                # a procedural world where no new goal/start fits (rare): end its episodes
                # (they bootstrap from their last obs, reward 0) and draw a new world
                self.failed_worlds += 1
                o = env.observe_rows(np.arange(k))
                r, te, tr = np.zeros(k), np.zeros(k, dtype=bool), np.zeros(k, dtype=bool)
                info = {"outcome": np.zeros(k, dtype=np.int64)}
                self.slot_steps[j] = self.mix.regenerate_steps
            self.slot_steps[j] += 1
            if self.slot_steps[j] >= self.mix.regenerate_steps:
                # End the slot's running episodes (truncated, last obs as final obs), new world.
                live = ~(te | tr)
                if live.any():
                    fin = info.get("final_obs")
                    fin = np.zeros_like(o) if fin is None else fin
                    fin[live] = o[live]
                    info["final_obs"] = fin
                    info["_final_obs"] = np.ones(k, dtype=bool)
                    info["outcome"][live] = OUTCOME_NONE
                    tr = tr | live
                env = self.slots[j] = self._make_slot(j)
                self.slot_steps[j] = 0
                o = env.observe_rows(np.arange(k))
            obs[rows], rew[rows], term[rows], trunc[rows] = o, r, te, tr
            for key, val in info.items():
                if key == "slot":
                    continue
                val = np.asarray(val)
                if key not in infos:
                    infos[key] = np.zeros((n,) + val.shape[1:], dtype=val.dtype)
                infos[key][rows] = val
        return obs, rew, term, trunc, infos

    def close(self, **kwargs: Any) -> None:
        return None
