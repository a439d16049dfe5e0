"""Held-out evaluation sets of procedural worlds: (World, scenarios) pairs, reachable by A*.

``procedural_set(n, moving=...)`` builds n worlds from held-out seeds (below
``procgen.TRAIN_SEED_MIN``, never drawn in training) and one scenario per world: a free start
with a random yaw and a free goal at least ``min_goal_distance_m`` away whose A* path (on the
static obstacles inflated by the robot radius + 5 cm) exists. Seeds whose world has no such
pair are skipped (counted in ``skipped``), so the set is deterministic for (n, moving, offset).
Frames: world = odom frame (m, rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tb3nav.runtime.contract import PolicyContract
from tb3nav.sim.procgen import TRAIN_SEED_MIN, procedural_world
from tb3nav.sim.scenarios import Scenario, make_scenarios
from tb3nav.sim.worlds import World
from tb3nav.training.astar import astar, rasterise

# Disjoint held-out seed blocks (all < TRAIN_SEED_MIN): static and moving sets never share worlds.
STATIC_OFFSET = 0
MOVING_OFFSET = 500_000


@dataclass(frozen=True)
class WorldSet:
    """Evaluation worlds with their scenarios (one list per world) and A* path lengths (m)."""

    name: str
    worlds: tuple[World, ...]
    scenarios: tuple[tuple[Scenario, ...], ...]
    astar_length_m: tuple[tuple[float, ...], ...]
    skipped: int = 0

    def pairs(self) -> list[tuple[World, list[Scenario]]]:
        return [(w, list(s)) for w, s in zip(self.worlds, self.scenarios)]


def path_length(occ, sx: float, sy: float, gx: float, gy: float) -> float:
    """Length (m) of the A* path start -> goal on a rasterised map ``occ`` (inf if none)."""
    (r0,), (c0,) = occ.cell_of(np.array([sx]), np.array([sy]))
    (r1,), (c1,) = occ.cell_of(np.array([gx]), np.array([gy]))
    cells = astar(occ.blocked, (int(r0), int(c0)), (int(r1), int(c1)))
    if cells.shape[0] == 0:
        return math.inf
    steps = np.hypot(*np.diff(cells, axis=0).T).sum() * occ.resolution
    # from the exact start to the first cell centre and from the last centre to the goal
    x0, y0 = occ.centre_of(cells[0, 0], cells[0, 1])
    x1, y1 = occ.centre_of(cells[-1, 0], cells[-1, 1])
    return float(steps + math.hypot(float(x0) - sx, float(y0) - sy) + math.hypot(float(x1) - gx, float(y1) - gy))


def procedural_set(n: int, moving: bool, offset: int | None = None, min_goal_distance_m: float = 2.0,
                   contract: PolicyContract | None = None, max_seeds: int | None = None) -> WorldSet:
    """n held-out procedural worlds (static or with moving obstacles), one scenario each."""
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
        occ = rasterise(w, resolution=0.05, inflation_m=radius + 0.05)
        found = None
        for k in range(10):
            try:
                (s,) = make_scenarios(w, 1, seed=seed * 31 + k, contract=contract,
                                      min_goal_distance_m=min_goal_distance_m)
            except ValueError:
                continue
            length = path_length(occ, s.start_x, s.start_y, s.goal_x, s.goal_y)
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
    return WorldSet(name, tuple(worlds), tuple(scen), tuple(lengths), skipped)
