"""The one adapter between training/eval and the simulator (``tb3nav.sim``).

Builds a :class:`tb3nav.sim.env.SimConfig` from a stage, a contract and overrides, and the
native gymnasium vector env from it (with ``TrainConfig.guard``: the runtime's safety rules,
``training.deployed.runtime_guard``, between every action and the motion).
"""

from __future__ import annotations

from typing import Any

from tb3nav.core.contract import PolicyContract


def make_sim_config(
    stage: int,
    contract: PolicyContract,
    variant: str = "ros1",
    on_goal: str = "reset",
    max_steps: int | None = None,
    random_start: bool | None = None,
    overrides: dict[str, Any] | None = None,
):
    """A SimConfig; ``overrides`` are SimConfig fields (``dr``/``progress`` may be partial mappings).

    Raises ValueError naming the field for unknown keys or bad values.
    """
    from tb3nav.sim.env import DomainRandomization, SimConfig

    over = dict(overrides or {})
    cfg = SimConfig(stage=stage, variant=variant, contract=contract, on_goal=on_goal)
    if max_steps is not None:
        cfg = cfg.replace(max_steps=int(max_steps))
    if random_start is not None:
        cfg = cfg.replace(dr=DomainRandomization(random_start=bool(random_start)))
    return cfg.with_overrides(over)


def make_vector_env(sim_cfg, num_envs: int, guard=None):
    """The native vector env (SAME_STEP autoreset) for a SimConfig; ``guard``: a
    ``sim.actuation.CommandFilterFactory`` between actions and motion (None: none)."""
    import gymnasium as gym

    import tb3nav.sim  # noqa: F401  (registers the env ids)

    env_id = f"tb3nav/Stage{sim_cfg.stage}-v0"
    extra = {} if guard is None else {"guard": guard}
    return gym.make_vec(env_id, num_envs=int(num_envs), vectorization_mode="vector_entry_point", config=sim_cfg,
                        **extra)


def make_train_env(cfg):
    """The training vector env of a TrainConfig: ``cfg.num_envs`` envs in the stage's world,
    or (``worlds="mixture"``) a :class:`tb3nav.sim.mixture.MixtureVectorEnv` whose size is the
    mixture's (slots x envs per slot); with ``cfg.guard`` each env's commands pass the
    runtime's safety rules (``training.deployed.guard_factory``)."""
    from tb3nav.training.deployed import guard_factory

    guard = guard_factory(cfg.guard)
    if cfg.worlds == "mixture":
        from tb3nav.sim.mixture import MixtureVectorEnv

        return MixtureVectorEnv(cfg.sim, cfg.mixture, guard=guard)
    return make_vector_env(cfg.sim, cfg.num_envs, guard=guard)


def train_env_count(cfg) -> int:
    """How many envs :func:`make_train_env` builds for ``cfg`` (without building them)."""
    if cfg.worlds == "mixture":
        return cfg.mixture.num_envs
    return int(cfg.num_envs)


def make_teacher(cfg, env):
    """The privileged teacher of a training env (``tb3nav.sim.teacher.VectorTeacher``: every
    env of a vector env or of a mixture's slots), with ``cfg.teacher.planner``'s parameters."""
    from tb3nav.sim.teacher import VectorTeacher

    return VectorTeacher(env, cfg.teacher.planner)
