"""World sets: the worlds and fixed scenarios every evaluation runs on (one class for all kinds).

A :class:`WorldSet` holds worlds, one scenario list per world and each scenario's optimal path
length. Kinds: ``stage`` (:func:`stage_set`), ``procedural`` (held-out worlds, :func:`procedural_set`),
``map`` (a Nav2 map, :func:`map_set`), ``worlds`` (world files, :func:`worlds_set`). ``guidance``:
``direct`` or ``path`` (follow the global planner's path, as ``tb3nav run --map``). The optimal
length is :func:`optimal_planner`'s any-angle path on the 5 cm grid inflated by the robot radius
+ :data:`OPTIMAL_MARGIN_M` (docs/training.md, "Module notes"). Frames: world = odom (m, rad)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.runtime.global_planner import GridPlanner, PlannerConfig, PlanningError, path_length
from tb3nav.sim.scenarios import Scenario, make_scenarios
from tb3nav.sim.worlds import World, static_world

OPTIMAL_MARGIN_M = 0.05  # inflation beyond the robot radius of the optimal-path planner, every kind
GRID_RESOLUTION_M = 0.05
# Disjoint held-out seed blocks (all < TRAIN_SEED_MIN): static and moving sets never share worlds.
STATIC_OFFSET = 0
MOVING_OFFSET = 500_000
KINDS = ("stage", "procedural", "map", "worlds")


@dataclass(frozen=True)
class WorldSet:
    """Evaluation worlds with their scenarios (one tuple per world) and optimal lengths (m)."""

    name: str
    kind: str
    worlds: tuple[World, ...]
    scenarios: tuple[tuple[Scenario, ...], ...]
    optimal_m: tuple[tuple[float, ...], ...]
    guidance: str = "direct"
    skipped: int = 0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"WorldSet.kind: {self.kind!r} is not one of {KINDS}")
        if self.guidance not in ("direct", "path"):
            raise ValueError(f"WorldSet.guidance: {self.guidance!r} is not 'direct' or 'path'")
        if not (len(self.worlds) == len(self.scenarios) == len(self.optimal_m)):
            raise ValueError("WorldSet: worlds, scenarios and optimal_m need one entry per world")
        if any(len(s) != len(o) or not s for s, o in zip(self.scenarios, self.optimal_m)):
            raise ValueError(f"WorldSet {self.name}: every world needs scenarios, one optimal length each")

    def pairs(self) -> list[tuple[World, list[Scenario]]]:
        return [(w, list(s)) for w, s in zip(self.worlds, self.scenarios)]

    @property
    def episodes(self) -> int:
        return sum(len(s) for s in self.scenarios)


def planner_for(world: World, radius_m: float, margin_m: float, cost_band_m: float = 0.0,
                cost_weight: float = 0.0, any_angle: bool = False) -> GridPlanner:
    """The runtime's :class:`GridPlanner` on the static part of ``world`` (its grid, or its
    geometry rasterised at :data:`GRID_RESOLUTION_M`)."""
    from tb3nav.sim.nav2map import map_grid_of

    return GridPlanner(map_grid_of(static_world(world), GRID_RESOLUTION_M),
                       PlannerConfig(robot_radius_m=radius_m, margin_m=margin_m, cost_band_m=cost_band_m,
                                     cost_weight=cost_weight, any_angle=any_angle))


def optimal_planner(world: World, radius_m: float) -> GridPlanner:
    """The planner of the optimal path length (see the module docstring)."""
    return planner_for(world, radius_m, OPTIMAL_MARGIN_M, any_angle=True)


def optimal_length(planner: GridPlanner, s: Scenario) -> float:
    """Length (m) of the optimal path of scenario ``s`` (inf when the planner finds none)."""
    try:
        return path_length(planner.plan((s.start_x, s.start_y), (s.goal_x, s.goal_y)))
    except PlanningError:
        return math.inf


def _lengths(world: World, scenarios: Sequence[Scenario], radius_m: float, name: str,
             fallback: bool) -> tuple[float, ...]:
    planner = optimal_planner(world, radius_m)
    out = []
    for i, s in enumerate(scenarios):
        length = optimal_length(planner, s)
        if not math.isfinite(length):
            if not fallback:
                raise ValueError(f"world set {name}, scenario {i}: no path from ({s.start_x:.2f}, {s.start_y:.2f}) "
                                 f"to ({s.goal_x:.2f}, {s.goal_y:.2f})")
            # a goal the grid cannot resolve (e.g. at exactly the clearance limit): the straight line
            length = math.hypot(s.goal_x - s.start_x, s.goal_y - s.start_y)
        out.append(length)
    return tuple(out)


def stage_set(stage: int, episodes: int, seed: int, contract: PolicyContract | None = None,
              variant: str = "ros1") -> WorldSet:
    """A ROBOTIS stage with ``episodes`` seeded scenarios (``tb3nav eval``'s for that seed)."""
    from tb3nav.sim.worlds import stage_world

    contract = contract or PolicyContract()
    world = stage_world(stage, variant)
    scen = tuple(make_scenarios(world, episodes, seed, contract=contract))
    lengths = _lengths(world, scen, float(contract.robot["radius_m"]), world.name, fallback=True)
    return WorldSet(world.name, "stage", (world,), (scen,), (lengths,))


def procedural_set(n: int, moving: bool, offset: int | None = None, min_goal_distance_m: float = 2.0,
                   contract: PolicyContract | None = None, max_seeds: int | None = None) -> WorldSet:
    """n held-out procedural worlds (static or with moving obstacles), one scenario each: a free
    start and a goal at least ``min_goal_distance_m`` away that the optimal planner reaches
    (seeds without one are skipped and counted, so the set is deterministic)."""
    from tb3nav.sim.procgen import TRAIN_SEED_MIN, procedural_world

    contract = contract or PolicyContract()
    radius = float(contract.robot["radius_m"])
    base = (MOVING_OFFSET if moving else STATIC_OFFSET) if offset is None else offset
    worlds, scen, lengths = [], [], []
    seed, skipped = base, 0
    limit = max_seeds if max_seeds is not None else 4 * n + 20
    while len(worlds) < n and seed - base < limit:
        if seed >= TRAIN_SEED_MIN:
            raise ValueError("procedural_set: ran out of held-out seeds")
        w = procedural_world(seed, moving=moving)
        seed += 1
        if moving and not w.moving:
            skipped += 1
            continue
        planner = optimal_planner(w, radius)
        found = None
        for k in range(10):
            try:
                (s,) = make_scenarios(w, 1, seed=seed * 31 + k, contract=contract,
                                      min_goal_distance_m=min_goal_distance_m)
            except ValueError:
                continue
            length = optimal_length(planner, s)
            if math.isfinite(length):
                found = (s, length)
                break
        if found is None:
            skipped += 1
            continue
        worlds.append(w)
        scen.append((found[0],))
        lengths.append((found[1],))
    if len(worlds) < n:
        raise ValueError(f"procedural_set: only {len(worlds)} of {n} worlds had a reachable scenario")
    name = f"procedural_{'moving' if moving else 'static'}"
    return WorldSet(name, "procedural", tuple(worlds), tuple(scen), tuple(lengths), skipped=skipped)


def seeded_scenarios(world: World, n: int, seed: int, min_distance_m: float = 5.0, robot_radius_m: float = 0.105,
                     clearance_m: float = 0.3) -> tuple[Scenario, ...]:
    """``n`` seeded scenarios on ``world``: free start (clearance ``clearance_m``) and yaw, and a
    free goal at least ``min_distance_m`` away in a straight line that the optimal planner reaches."""
    from tb3nav.sim.freespace import FreeSpaceSampler, WorldArrays

    rng = np.random.default_rng(seed)
    free = FreeSpaceSampler(WorldArrays(world))
    planner = optimal_planner(world, robot_radius_m)
    out: list[Scenario] = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > 200 * max(n, 1):
            raise ValueError(f"seeded scenarios: found only {len(out)} of {n} in {world.name}")
        s, g = free.sample(rng, 2, clearance_m, np.zeros(2))
        if math.hypot(*(g - s)) < min_distance_m:
            continue
        sc = Scenario(float(s[0]), float(s[1]), float(rng.uniform(-math.pi, math.pi)), float(g[0]), float(g[1]))
        if math.isfinite(optimal_length(planner, sc)):
            out.append(sc)
    return tuple(out)


def map_set(map_yaml: str | Path, scenarios: str | Path | int, seed: int = 0, min_distance_m: float = 5.0,
            robot_radius_m: float = 0.105, name: str | None = None) -> WorldSet:
    """A Nav2 map with a scenario file (YAML or CSV; errors name the line) or ``scenarios``
    seeded ones (:func:`seeded_scenarios`); local policies follow the global path."""
    from tb3nav.sim.nav2map import load_nav2_map
    from tb3nav.sim.scenario_file import read_scenario_file

    world = load_nav2_map(map_yaml)
    if isinstance(scenarios, int):
        scen = seeded_scenarios(world, scenarios, seed, min_distance_m, robot_radius_m)
        label = name or f"{world.name}:seed{seed}"
    else:
        scen = tuple(read_scenario_file(scenarios, world, robot_radius_m))
        label = name or f"{world.name}:{Path(scenarios).name}"
    lengths = _lengths(world, scen, robot_radius_m, label, fallback=False)
    return WorldSet(label, "map", (world,), (scen,), (lengths,), guidance="path")


def worlds_set(files: Sequence[str | Path], episodes: int, seed: int = 0, min_distance_m: float = 5.0,
               robot_radius_m: float = 0.105, name: str = "worlds") -> WorldSet:
    """World files (Nav2 map YAMLs), ``episodes`` seeded scenarios in each (seed + file index)."""
    from tb3nav.sim.nav2map import load_nav2_map

    if not files:
        raise ValueError("worlds_set: no world files")
    worlds, scen, lengths = [], [], []
    for k, f in enumerate(files):
        w = load_nav2_map(f)
        s = seeded_scenarios(w, episodes, seed + k, min_distance_m, robot_radius_m)
        worlds.append(w)
        scen.append(s)
        lengths.append(_lengths(w, s, robot_radius_m, f"{name}/{w.name}", fallback=False))
    return WorldSet(name, "worlds", tuple(worlds), tuple(scen), tuple(lengths), guidance="path")


def named_set(name: str, episodes: int, seed: int, procedural_offset: int | None = None,
              contract: PolicyContract | None = None) -> WorldSet:
    """A set by name: ``stage1``..``stage4`` (scenarios drawn from ``seed``) or
    ``procedural_static`` / ``procedural_moving`` (held-out worlds from ``procedural_offset``,
    default: the test offsets :data:`STATIC_OFFSET` / :data:`MOVING_OFFSET`)."""
    if name in ("stage1", "stage2", "stage3", "stage4"):
        return stage_set(int(name[5:]), episodes, seed, contract)
    if name not in ("procedural_static", "procedural_moving"):
        raise ValueError(f"set {name!r}: not stage1-4, procedural_static or procedural_moving")
    return procedural_set(episodes, moving=name == "procedural_moving", offset=procedural_offset, contract=contract)


def write_scenario_file(path: str | Path, scenarios: Sequence[Scenario]) -> Path:
    """Write scenarios as a YAML scenario file (one flow mapping per line)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    lines = ["scenarios:"] + [f"  - {{start: [{s.start_x:.3f}, {s.start_y:.3f}, {s.start_yaw:.3f}], "
                              f"goal: [{s.goal_x:.3f}, {s.goal_y:.3f}]}}" for s in scenarios]
    p.write_text("\n".join(lines) + "\n")
    return p
