"""Writes ``teacher_reference.npz``: the privileged teacher's actions and costs on seeded states.

Generated once with the teacher before its knowledge settings existed (issue 34), so
``tests/sim/test_teacher.py`` can check that the defaults (true map, true mover future) still
give the same actions and costs bit for bit. The teacher drives 12 seeded scenarios in each of
stage 3 and stage 4 and one scenario in each of the first 12 moving procedural test worlds,
for 40 control periods.
Run: ``python tests/sim/data/teacher_reference.py`` (overwrites the file).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

WORLDS = ("stage3", "stage4", "procedural_moving")
ENVS, STEPS = 12, 40
FILE = Path(__file__).with_name("teacher_reference.npz")


def reference_runs(make_teacher):
    """{world: (actions (T, N) int64, costs (T, N, A) float64)} of ``make_teacher(sim)``."""
    from tb3nav.sim.sim_config import SimConfig
    from tb3nav.sim.batch_sim import BatchSim
    from tb3nav.training.train_config import make_config
    from tb3nav.training.worldsets import named_set

    contract = make_config("general").contract
    lin = np.asarray(contract.actions.linears, dtype=np.float64)
    ang = np.asarray(contract.actions.omegas_rad_s, dtype=np.float64)
    out = {}
    for name in WORLDS:
        acts, costs = [], []
        for world, scen in named_set(name, ENVS, 2027, contract=contract).pairs()[:ENVS]:
            sim = BatchSim(world, len(scen), SimConfig(stage=world.stage or 1, contract=contract), seed=0)
            sim.reset_envs(None, scen)
            teacher = make_teacher(sim)
            a_run, c_run = [], []
            for _ in range(STEPS):
                a = teacher.act().copy()
                a_run.append(a)
                c_run.append(teacher.cost.copy())
                sim.step_velocity(lin[a], ang[a])
            acts.append(np.array(a_run))
            costs.append(np.array(c_run))
        out[name] = (np.concatenate(acts, axis=1), np.concatenate(costs, axis=1))
    return out


if __name__ == "__main__":
    from tb3nav.sim.teacher import Teacher

    runs = reference_runs(Teacher)
    np.savez_compressed(FILE, **{f"{k}_actions": a for k, (a, _) in runs.items()},
                        **{f"{k}_costs": c for k, (_, c) in runs.items()})
    print(f"wrote {FILE}", {k: a.shape for k, (a, _) in runs.items()})
