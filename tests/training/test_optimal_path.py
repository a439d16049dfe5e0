"""T_opt's path is the shortest: Theta* on the inflated grid (issue 36, item 1).

Unit cases on a hand-made grid (open room: the straight line; a wall: around its end, as long
as the tangent-arc-tangent path of the inflated wall end), and the stored general-table
records: no success drove more than the goal tolerance (plus what passing a corner at the robot
radius instead of radius + margin saves) shorter than the optimal path.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tb3nav.runtime.global_planner import GridPlanner, PlannerConfig, path_length, segment_free
from tb3nav.core.mapfile import FREE, OCCUPIED, MapGrid

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results" / "general"
RES = 0.05
INFL = 0.105 + 0.05  # robot radius + margin (m)


def room(wall: bool) -> MapGrid:
    """A 4 m x 4 m room (5 cm cells, walls on the border); with ``wall`` a wall at x = 2.0-2.05 m
    from the bottom up to y = 3.0 m."""
    state = np.full((80, 80), FREE, dtype=np.int8)
    state[0, :] = state[-1, :] = state[:, 0] = state[:, -1] = OCCUPIED
    if wall:
        state[:60, 40] = OCCUPIED
    return MapGrid(state, RES, (0.0, 0.0, 0.0), "room", {})


def planner(grid: MapGrid) -> GridPlanner:
    return GridPlanner(grid, PlannerConfig(margin_m=0.05, cost_band_m=0.0, cost_weight=0.0, any_angle=True))


def clearance_along(grid: MapGrid, path: np.ndarray) -> float:
    """Smallest distance (m) from points every 1 cm along ``path`` to a blocked cell centre."""
    rows, cols = np.nonzero(grid.blocked())
    bx, by = grid.cell_centre(rows, cols)
    pts = np.concatenate([np.linspace(a, b, max(2, int(np.hypot(*(b - a)) / 0.01)))
                          for a, b in zip(path[:-1], path[1:])])
    d = np.hypot(pts[:, None, 0] - bx[None], pts[:, None, 1] - by[None])
    return float(d.min())


@pytest.mark.parametrize("start,goal", [((0.5, 0.5), (3.3, 2.1)), ((3.6, 0.4), (0.9, 3.5)), ((1.0, 2.0), (3.0, 2.6))])
def test_open_room_gives_the_straight_line(start, goal) -> None:
    p = planner(room(False)).plan(start, goal)
    straight = math.dist(start, goal)
    assert path_length(p) == pytest.approx(straight, abs=1e-6)
    assert len(p) == 2 and tuple(p[0]) == start and tuple(p[-1]) == goal


def test_a_wall_is_gone_around_on_the_tangent_arc_tangent_path() -> None:
    grid = room(True)
    a, b = (1.025, 1.5), (3.025, 1.5)
    p = planner(grid).plan(a, b)
    length = path_length(p)
    c = np.array([2.025, 2.975])  # the top wall cell's centre
    d = math.dist(a, c)
    below = 2 * math.atan2(abs(b[0] - c[0]), c[1] - a[1])  # angle A-C-B through the wall

    def around(radius: float) -> float:
        """Tangent, arc, tangent around a disc of ``radius`` at c (m)."""
        arc = (2 * math.pi - below) - 2 * math.acos(radius / d)
        return 2 * math.sqrt(d * d - radius * radius) + radius * arc

    assert length >= math.dist(a, b)
    assert p[:, 1].max() > 3.0 + 0.1  # over the wall's end
    # the inflated wall end is a disc of radius INFL; path vertices are free cell centres, so up
    # to one cell farther out (the 8-connected A* path: 4.28 m)
    assert around(INFL) - 1e-6 <= length <= around(INFL + RES), (length, around(INFL), around(INFL + RES))
    assert clearance_along(grid, p) >= INFL - RES * math.sqrt(0.5) - 1e-9  # within a free cell


def test_segment_free_needs_every_touched_cell_free() -> None:
    free = np.ones((5, 5), dtype=bool)
    free[2, 2] = False
    assert segment_free(free, (0.5, 0.5), (4.5, 0.5))
    assert not segment_free(free, (0.5, 0.5), (4.5, 4.5))  # the diagonal through (2, 2)
    assert not segment_free(free, (2.5, 0.5), (2.5, 4.5))
    assert segment_free(free, (0.5, 1.5), (4.5, 1.9))  # stays in column 1
    free2 = np.ones((4, 4), dtype=bool)
    free2[1, 2] = False
    # through the corner (2, 2) of cells (1, 1) -> (2, 2): the side cells (1, 2), (2, 1) must be free
    assert not segment_free(free2, (1.5, 1.5), (2.5, 2.5))
    assert segment_free(np.ones((4, 4), dtype=bool), (1.5, 1.5), (2.5, 2.5))
    assert not segment_free(free, (0.5, 0.5), (5.5, 0.5))  # leaves the grid


def test_stage1_optimal_is_the_straight_line() -> None:
    from tb3nav.training.worldsets import stage_set

    ws = stage_set(1, 50, 2027)
    for s, opt in zip(ws.scenarios[0], ws.optimal_m[0]):
        assert opt == pytest.approx(math.hypot(s.goal_x - s.start_x, s.goal_y - s.start_y), abs=1e-6)


def _turning(path: np.ndarray) -> float:
    """Total turning angle (rad) of a polyline."""
    d = np.diff(path, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return float(np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi).sum())


def _stored() -> dict[str, list[tuple[str, dict]]]:
    out: dict[str, list[tuple[str, dict]]] = {}
    for f in sorted(RESULTS.glob("*.json")):
        d = json.loads(f.read_text())
        out.setdefault(d["summary"]["set"], []).append((f.name, d))
    return out


PROCEDURAL_CHECKED = 40  # the first worlds of each procedural set (the set is deterministic)


@functools.lru_cache(maxsize=1)
def _optimal_paths() -> dict[str, list[tuple[tuple[float, float], np.ndarray]]]:
    """{set: [(start xy, optimal path)] in record order}: every stage scenario, the first
    PROCEDURAL_CHECKED procedural worlds; planned here with the current optimal planner."""
    from tb3nav.training.worldsets import named_set, optimal_planner

    out = {}
    for name, files in _stored().items():
        n = files[0][1]["summary"]["episodes"] if name.startswith("stage") else PROCEDURAL_CHECKED
        ws = named_set(name, n, files[0][1]["summary"].get("seed", 2027))
        out[name] = []
        for w, scen in ws.pairs():
            plan = optimal_planner(w, 0.105)
            out[name] += [((s.start_x, s.start_y), plan.plan((s.start_x, s.start_y), (s.goal_x, s.goal_y))) for s in scen]
    return out


def test_no_stored_success_beats_the_optimal_path() -> None:
    """Every stored success (every policy and condition) drove at least the optimal path less the
    goal tolerance and less OPTIMAL_MARGIN_M x the path's turning (passing a corner at the robot
    radius instead of radius + margin); the optimal path is recomputed from the stored scenarios."""
    from tb3nav.core.contract import PolicyContract
    from tb3nav.training.worldsets import OPTIMAL_MARGIN_M

    tol = PolicyContract().goal_tolerance_m
    stored, paths = _stored(), _optimal_paths()
    assert set(stored) >= {"stage1", "stage2", "stage3", "stage4", "procedural_static", "procedural_moving"}
    bad, checked = [], 0
    for name, files in stored.items():
        for k, (start, p) in enumerate(paths[name]):
            opt, slack = path_length(p), tol + OPTIMAL_MARGIN_M * _turning(p) + 1e-3
            for fname, d in files:
                e = d["episodes"][k]
                assert e["start"][:2] == pytest.approx(list(start), abs=1e-5), (fname, k)
                if e["outcome"] == "goal":
                    checked += 1
                    if e["path_length_m"] < opt - slack:
                        bad.append((fname, k, e["path_length_m"], round(opt, 3)))
    assert checked > 3000 and not bad, bad[:10]


def test_stored_optimal_lengths_are_the_planners() -> None:
    """The stored records carry the current T_opt path (records made with an older optimal
    planner are stale: regenerate them with benchmarks/general_table.py --force)."""
    stale = []
    for name, files in _stored().items():
        want = [path_length(p) for _, p in _optimal_paths()[name]]
        for fname, d in files:
            got = [e["optimal_path_m"] for e in d["episodes"][: len(want)]]
            if not np.allclose(got, want, atol=1e-5):
                stale.append(fname)
    assert not stale, f"stale T_opt in {stale}"
