"""The one adapter between training/eval and the simulator (``tb3nav.sim``).

Builds a :class:`tb3nav.sim.env.SimConfig` from a stage, a contract and overrides, and the
native gymnasium vector env from it.
"""

from __future__ import annotations

from typing import Any

from tb3nav.runtime.contract import PolicyContract
from tb3nav.training.config import deep_merge


def make_sim_config(
    stage: int,
    contract: PolicyContract,
    variant: str = "ros1",
    on_goal: str = "reset",
    max_steps: int | None = None,
    random_start: bool | None = None,
    overrides: dict[str, Any] | None = None,
):
    """A SimConfig; ``overrides`` are SimConfig fields (``dr`` may be a partial mapping).

    Raises ValueError naming the field for unknown keys or bad values.
    """
    from tb3nav.sim.env import SimConfig

    d = SimConfig(stage=stage, variant=variant, contract=contract, on_goal=on_goal).to_dict()
    if max_steps is not None:
        d["max_steps"] = int(max_steps)
    if random_start is not None:
        d["dr"]["random_start"] = bool(random_start)
    over = dict(overrides or {})
    for key in ("contract", "stage"):
        if key in over:
            raise ValueError(f"sim.{key}: set it with the training config's {key} field, not sim.{key}")
    d = deep_merge(d, over)
    try:
        return SimConfig.from_dict(d)
    except TypeError as exc:
        raise ValueError(f"sim config: {exc}") from None


def sim_config_for(cfg) -> Any:
    """The SimConfig of a TrainConfig."""
    return make_sim_config(
        stage=cfg.stage, contract=cfg.policy_contract(), variant=cfg.variant, on_goal=cfg.on_goal,
        max_steps=cfg.max_steps, random_start=cfg.random_start, overrides=cfg.sim,
    )


def make_vector_env(sim_cfg, num_envs: int):
    """The native vector env (SAME_STEP autoreset) for a SimConfig."""
    import gymnasium as gym

    import tb3nav.sim  # noqa: F401  (registers the env ids)

    env_id = f"tb3nav/Stage{sim_cfg.stage}-v0"
    return gym.make_vec(env_id, num_envs=int(num_envs), vectorization_mode="vector_entry_point", config=sim_cfg)


def make_train_env(cfg):
    """The training vector env of a TrainConfig: ``cfg.num_envs`` envs in the stage's world,
    or (``worlds="mixture"``) a :class:`tb3nav.sim.mixture.MixtureVectorEnv` whose size is the
    mixture's (slots x envs per slot)."""
    if cfg.worlds == "mixture":
        from tb3nav.sim.mixture import MixtureConfig, MixtureVectorEnv

        return MixtureVectorEnv(sim_config_for(cfg), MixtureConfig.from_dict(cfg.mixture))
    return make_vector_env(sim_config_for(cfg), cfg.num_envs)
