"""``tb3nav bench teacher``: the privileged teacher (:mod:`tb3nav.sim.teacher`) on the test sets.

Its scores are the ceiling a student learning from it is measured against: the general table's
sets and scenarios through ``rollout.run_set``, beside DWA's, with the scenarios no primitive
survives and the goals no robot can reach (:mod:`tb3nav.sim.reach`), and the labelling speed
(labels per wall / CPU second). ``--static-knowledge`` / ``--mover-knowledge`` choose what it knows.
Writes ``benchmarks/results/teacher.json`` (``teacher/<static>__<movers>.json`` for the others);
``tb3nav bench docs`` renders docs/teacher.md (details: docs/results.md, "Module notes")."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from tb3nav.benchmarks import results as results_io

KNOWLEDGE_DIR = Path(__file__).resolve().parent / "results" / "teacher"
SETS = ("stage1", "stage2", "stage3", "stage4", "procedural_static", "procedural_moving")
GENERAL_RESULTS = Path(__file__).resolve().parent / "results" / "general"
KEYS = ("success_rate", "collision_rate", "timeout_rate", "mean_time_to_goal_s", "mean_path_length_m",
        "min_clearance_m", "p5_clearance_m", "time_efficiency", "episodes")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sets", default=",".join(SETS), help="comma-separated set names")
    parser.add_argument("--episodes", type=int, default=200, help="scenarios per set")
    parser.add_argument("--seed", type=int, default=2027, help="scenario seed of the stage sets (the general table's)")
    parser.add_argument("--static-knowledge", default="map", choices=("map", "seen"),
                        help="what the teacher knows of the static map (TeacherConfig.static_knowledge)")
    parser.add_argument("--mover-knowledge", default="future", choices=("future", "constant_velocity"),
                        help="what the teacher knows of the movers (TeacherConfig.mover_knowledge)")
    results_io.add_json_argument(parser, "teacher")


def knowledge_path(static: str, movers: str) -> Path:
    """Where ``--update-results`` writes a setting's scores (teacher.json: the privileged one)."""
    if (static, movers) == ("map", "future"):
        return results_io.default_path("teacher")
    return KNOWLEDGE_DIR / f"{static}__{movers}.json"


class _Clock:
    """Time and states spent in the teacher's act calls, shared by the engine's per-world copies."""

    def __init__(self) -> None:
        self.seconds, self.cpu_seconds, self.labels, self.teachers = 0.0, 0.0, 0, []

    def __deepcopy__(self, memo: dict) -> "_Clock":
        return self


def timed_policy(contract: Any, config: Any, clock: _Clock) -> Any:
    """A TeacherPolicy whose act_batch calls are timed into ``clock``."""
    from tb3nav.sim.teacher import TeacherPolicy

    class Timed(TeacherPolicy):
        def __init__(self) -> None:
            super().__init__(contract, config)
            self.clock = clock

        def bind(self, env: Any) -> None:
            super().bind(env)
            self.clock.teachers.append(self.teacher)

        def act_batch(self, states: Any) -> Any:
            t0, c0 = time.perf_counter(), time.process_time()
            out = super().act_batch(states)
            self.clock.seconds += time.perf_counter() - t0
            self.clock.cpu_seconds += time.process_time() - c0
            self.clock.labels += len(states)
            return out

    return Timed()


def unsafe_at_start(world_set: Any, contract: Any, config: Any = None) -> int:
    """Scenarios whose first step has no collision-free primitive (the teacher's own search)."""
    from tb3nav.sim.sim_config import SimConfig
    from tb3nav.sim.batch_sim import BatchSim
    from tb3nav.sim.teacher import Teacher
    from tb3nav.sim.teacher_kernels import COLLISION_COST

    count = 0
    for world, scen in world_set.pairs():
        sim = BatchSim(world, len(scen), SimConfig(contract=contract), seed=0)
        sim.reset_envs(None, scen)
        t = Teacher(sim, config)
        t.act()
        count += int((t.cost.min(axis=1) >= COLLISION_COST).sum())
    return count


def unreachable(world_set: Any, contract: Any) -> tuple[int, list[float] | None]:
    """Scenarios whose goal no robot at the contract's top speed can reach (sim.reach), and the
    ring's reach limits [r_out, r_in] (m from the origin) where the set's worlds have one."""
    from tb3nav.sim.sim_config import SimConfig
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
    from tb3nav.sim.teacher import TeacherConfig
    from tb3nav.training.train_config import make_config
    from tb3nav.training.rollout import RolloutConfig, run_set
    from tb3nav.training.worldsets import named_set

    sets = [s for s in args.sets.split(",") if s]
    unknown = sorted(set(sets) - set(SETS))
    if unknown or args.episodes < 1:
        print(f"tb3nav bench teacher: bad --sets {unknown} or --episodes {args.episodes}")
        return 2
    contract = make_config("general").contract
    config = TeacherConfig(static_knowledge=args.static_knowledge, mover_knowledge=args.mover_knowledge)
    if args.json == str(results_io.default_path("teacher")):  # --update-results: the setting's own file
        args.json = str(knowledge_path(args.static_knowledge, args.mover_knowledge))
    out: dict[str, Any] = {"episodes": args.episodes, "seed": args.seed, "contract": contract.to_dict(),
                           "teacher_config": json.loads(json.dumps(config.__dict__, default=list)), "sets": {}}
    for name in sets:
        ws = named_set(name, args.episodes, args.seed, contract=contract)
        clock = _Clock()
        t0 = time.perf_counter()
        res = run_set(timed_policy(contract, config, clock), ws, RolloutConfig(seed=args.seed))
        wall = time.perf_counter() - t0
        row = {k: res.summary[k] for k in KEYS}
        n_out, limits = unreachable(ws, contract)
        row.update(wall_s=round(wall, 1), labels=clock.labels, labels_per_s=round(clock.labels / clock.seconds, 1),
                   labels_per_cpu_s=round(clock.labels / max(clock.cpu_seconds, 1e-9), 1),
                   fields_computed=sum(t.fields_computed for t in clock.teachers),
                   fields_kept=sum(getattr(t, "fields_kept", 0) for t in clock.teachers),
                   map_changes=sum(t.map_changes for t in clock.teachers),
                   unsafe_at_start=unsafe_at_start(ws, contract, config), unreachable=n_out,
                   ring_reach_m=limits, dwa=dwa_row(name, args.episodes))
        out["sets"][name] = row
        print(f"teacher {args.static_knowledge}/{args.mover_knowledge} {name:18s} success {row['success_rate']:.3f} collision {row['collision_rate']:.3f} timeout "
              f"{row['timeout_rate']:.3f} eff {row['time_efficiency']:.3f} unsafe at start {row['unsafe_at_start']} "
              f"unreachable {row['unreachable']} labels/s {row['labels_per_s']:.0f} (per CPU s "
              f"{row['labels_per_cpu_s']:.0f}) "
              f"({wall:.0f} s)", flush=True)
        results_io.save("teacher", out, args.json)  # after every set: a cut-short run keeps what it measured
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
