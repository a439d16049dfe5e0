"""``tb3nav bench teacher``: the privileged teacher (:mod:`tb3nav.sim.teacher`) on the test sets.

The teacher sees the true map, pose and mover trajectories, so its scores are the ceiling a
student learning from it is measured against. Sets, scenarios and seeds are those of the
general table (``benchmarks/general_table.py``: ``worldsets.named_set(name, episodes, seed
2027)``, held-out procedural worlds), evaluated by the one engine ``rollout.run_set`` with the general
preset's contract (its eight actions). Beside each set: DWA on the same scenarios, read from
``benchmarks/results/general/dwa__<set>__nominal.json`` when that file has as many episodes, and
how many scenarios have no collision-free primitive at their first step (the teacher's own
search finds every rollout colliding: a mover arrives before any escape), and how many goals no
robot at the contract's speed can reach (:mod:`tb3nav.sim.reach`: across stage 3's ring).

Writes ``benchmarks/results/teacher.json``; ``tb3nav bench docs`` renders docs/teacher.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from tb3nav.benchmarks import results as results_io

SETS = ("stage1", "stage2", "stage3", "stage4", "procedural_static", "procedural_moving")
GENERAL_RESULTS = Path(__file__).resolve().parent / "results" / "general"
KEYS = ("success_rate", "collision_rate", "timeout_rate", "mean_time_to_goal_s", "mean_path_length_m",
        "min_clearance_m", "p5_clearance_m", "time_efficiency", "episodes")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sets", default=",".join(SETS), help="comma-separated set names")
    parser.add_argument("--episodes", type=int, default=200, help="scenarios per set")
    parser.add_argument("--seed", type=int, default=2027, help="scenario seed of the stage sets (the general table's)")
    results_io.add_json_argument(parser, "teacher")


def unsafe_at_start(world_set: Any, contract: Any) -> int:
    """Scenarios whose first step has no collision-free primitive (the teacher's own search)."""
    from tb3nav.sim.config import SimConfig
    from tb3nav.sim.core import BatchSim
    from tb3nav.sim.teacher import Teacher
    from tb3nav.sim.teacher_kernels import COLLISION_COST

    count = 0
    for world, scen in world_set.pairs():
        sim = BatchSim(world, len(scen), SimConfig(contract=contract), seed=0)
        sim.reset_envs(None, scen)
        t = Teacher(sim)
        t.act()
        count += int((t.cost.min(axis=1) >= COLLISION_COST).sum())
    return count


def unreachable(world_set: Any, contract: Any) -> tuple[int, list[float] | None]:
    """Scenarios whose goal no robot at the contract's top speed can reach (sim.reach), and the
    ring's reach limits [r_out, r_in] (m from the origin) where the set's worlds have one."""
    from tb3nav.sim.config import SimConfig
    from tb3nav.sim.reach import count_unreachable, find_ring, ring_reach

    speed = contract.actions.linear_m_s  # every action's linear speed is in [0, linear_m_s]
    radius = SimConfig(contract=contract).collision_radius_m  # as the engine's BatchSim has it
    count, limits = 0, None
    for world, scen in world_set.pairs():
        count += count_unreachable(world, scen, speed, radius, contract.goal_tolerance_m)
        ring = find_ring(world, radius)
        if ring is not None:
            limits = [round(v, 4) for v in ring_reach(ring, speed)]
    return count, limits


def dwa_row(name: str, episodes: int) -> dict[str, Any] | None:
    """DWA's summary on the same scenarios (general table results), if measured at that size."""
    path = GENERAL_RESULTS / f"dwa__{name}__nominal.json"
    if not path.is_file():
        return None
    s = json.loads(path.read_text())["summary"]
    return {k: s[k] for k in KEYS if k in s} if s.get("episodes") == episodes else None


def main(args: argparse.Namespace) -> int:
    from tb3nav.sim.teacher import TeacherConfig, TeacherPolicy
    from tb3nav.training.config import make_config
    from tb3nav.training.rollout import RolloutConfig, run_set
    from tb3nav.training.worldsets import named_set

    sets = [s for s in args.sets.split(",") if s]
    unknown = sorted(set(sets) - set(SETS))
    if unknown or args.episodes < 1:
        print(f"tb3nav bench teacher: bad --sets {unknown} or --episodes {args.episodes}")
        return 2
    contract = make_config("general").contract
    config = TeacherConfig()
    out: dict[str, Any] = {"episodes": args.episodes, "seed": args.seed, "contract": contract.to_dict(),
                           "teacher_config": json.loads(json.dumps(config.__dict__, default=list)), "sets": {}}
    for name in sets:
        ws = named_set(name, args.episodes, args.seed, contract=contract)
        t0 = time.perf_counter()
        res = run_set(TeacherPolicy(contract, config), ws, RolloutConfig(seed=args.seed))
        wall = time.perf_counter() - t0
        row = {k: res.summary[k] for k in KEYS}
        n_out, limits = unreachable(ws, contract)
        row.update(wall_s=round(wall, 1), unsafe_at_start=unsafe_at_start(ws, contract), unreachable=n_out,
                   ring_reach_m=limits, dwa=dwa_row(name, args.episodes))
        out["sets"][name] = row
        print(f"teacher {name:18s} success {row['success_rate']:.3f} collision {row['collision_rate']:.3f} timeout "
              f"{row['timeout_rate']:.3f} eff {row['time_efficiency']:.3f} unsafe at start {row['unsafe_at_start']} "
              f"unreachable {row['unreachable']} "
              f"({wall:.0f} s)", flush=True)
    results_io.save("teacher", out, args.json)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
