"""tb3nav.sim: vectorized TurtleBot3 simulator (numba) and its gymnasium envs.

Importing this package registers ``tb3nav/Stage1-v0`` .. ``tb3nav/Stage4-v0`` and
``tb3nav/Map-v0`` (kwarg ``map_yaml=``): ``gymnasium.make(id)`` gives a
:class:`~tb3nav.sim.env.Tb3NavEnv`, ``gymnasium.make_vec(id, num_envs=N)`` the native
:class:`~tb3nav.sim.env.Tb3NavVectorEnv`. Any :class:`~tb3nav.sim.sim_config.SimConfig` field can
be passed as a kwarg (or ``config=SimConfig(...)``).
"""

from __future__ import annotations


def _register() -> None:
    import gymnasium

    for stage in (1, 2, 3, 4):
        env_id = f"tb3nav/Stage{stage}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="tb3nav.sim.env:Tb3NavEnv",
                vector_entry_point="tb3nav.sim.env:Tb3NavVectorEnv",
                kwargs={"stage": stage},
            )
    if "tb3nav/Map-v0" not in gymnasium.registry:
        gymnasium.register(
            id="tb3nav/Map-v0",
            entry_point="tb3nav.sim.env:Tb3NavEnv",
            vector_entry_point="tb3nav.sim.env:Tb3NavVectorEnv",
        )


_register()
