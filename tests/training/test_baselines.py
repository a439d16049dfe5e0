"""Classical baselines (training/baselines.py, training/astar.py): planner, controllers, eval wiring."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tb3nav.runtime.contract import PolicyContract
from tb3nav.training.astar import astar, rasterise
from tb3nav.training.baselines import (
    APFPolicy,
    AStarPolicy,
    DWAPolicy,
    make_baseline,
    with_linear_speed,
)

C = PolicyContract()
NB = C.state.num_beams
STRAIGHT = C.actions.omegas_rad_s.index(0.0)


def state(ranges=None, dist=2.0, heading=0.0):
    s = np.full((1, C.state.state_dim), C.state.max_range_m, dtype=np.float32)
    if ranges:
        for k, r in ranges.items():
            s[0, k] = r
    s[0, NB] = dist
    s[0, NB + 1] = heading
    return s


def omega_of(action) -> float:
    return C.actions.omegas_rad_s[int(action[0])]


# ------------------------------------------------------------------ A*
def test_astar_finds_the_gap_and_is_optimal():
    g = np.zeros((20, 20), dtype=bool)
    g[10, :] = True
    g[10, 15] = False  # one gap in the wall
    path = astar(g, (2, 2), (18, 2))
    assert path[0].tolist() == [2, 2] and path[-1].tolist() == [18, 2]
    assert not g[path[:, 0], path[:, 1]].any()
    assert [10, 15] in path.tolist()
    steps = np.abs(np.diff(path, axis=0))
    assert steps.max() == 1  # 8-connected moves
    length = np.where(steps.sum(axis=1) == 2, math.sqrt(2), 1.0).sum()
    # optimal without corner cutting: the gap is entered and left straight (rows 9 -> 11),
    # the legs (2,2)->(9,15) and (11,15)->(18,2) are octile (7 diagonals + 6 straights each)
    octile = 2 * (7 * math.sqrt(2) + 6) + 2
    assert length == pytest.approx(octile)


def test_astar_unreachable_blocked_and_bad_cells():
    g = np.zeros((10, 10), dtype=bool)
    g[5, :] = True
    assert astar(g, (1, 1), (8, 8)).shape == (0, 2)
    assert astar(g, (5, 3), (1, 1)).shape == (0, 2)  # start inside an obstacle
    with pytest.raises(ValueError, match="start"):
        astar(g, (11, 0), (1, 1))
    with pytest.raises(ValueError, match="cost"):
        astar(g, (1, 1), (2, 2), cost=-np.ones((10, 10)))


def test_astar_cost_keeps_path_away():
    g = np.zeros((15, 30), dtype=bool)
    cost = np.zeros(g.shape)
    cost[7, :] = 5.0  # an expensive row on the straight line
    straight = astar(g, (7, 1), (7, 28))
    around = astar(g, (7, 1), (7, 28), cost)
    assert (straight[:, 0] == 7).all()
    assert (around[1:-1, 0] != 7).mean() > 0.8


def test_rasterise_stage2_blocks_walls_and_cylinders():
    from tb3nav.sim.worlds import stage_world

    m = rasterise(stage_world(2), 0.05, 0.15)
    r, c = m.cell_of(np.array([0.6, 0.0, 1.84, 0.3]), np.array([0.6, 0.0, 0.0, 0.3]))
    assert m.blocked[r[0], c[0]] and m.blocked[r[2], c[2]]  # cylinder, next to the wall
    assert not m.blocked[r[1], c[1]] and not m.blocked[r[3], c[3]]
    x, y = m.centre_of(r[1], c[1])
    assert abs(x) <= 0.025 + 1e-9 and abs(y) <= 0.025 + 1e-9
    # clearance is the exact distance to the cylinder surface at a cell centre
    cx, cy = m.centre_of(r[3], c[3])
    assert m.clearance_m[r[3], c[3]] == pytest.approx(math.hypot(cx - 0.6, cy - 0.6) - 0.15, abs=1e-9)
    with pytest.raises(ValueError, match="resolution"):
        rasterise(stage_world(1), 0.0)


# ------------------------------------------------------------------ reactive controllers
def test_dwa_turns_away_from_an_obstacle_ahead_and_toward_the_goal():
    dwa = DWAPolicy(C)
    assert omega_of(dwa.act_batch(state())) == 0.0
    blocked = dwa.act_batch(state({0: 0.3, 1: 0.32, 23: 0.32}))
    assert omega_of(blocked) != 0.0
    left = dwa.act_batch(state(heading=1.2))
    assert omega_of(left) > 0
    right = dwa.act_batch(state(heading=-1.2))
    assert omega_of(right) < 0
    # wall on the left: a left turn toward a goal on the left is inadmissible
    wall = {k: 0.16 for k in (2, 3, 4, 5, 6)}
    assert omega_of(dwa.act_batch(state(wall, heading=0.8))) <= 0


def test_apf_repulsion_and_attraction():
    apf = APFPolicy(C)
    assert omega_of(apf.act_batch(state(heading=1.0))) > 0
    assert omega_of(apf.act_batch(state(heading=-1.0))) < 0
    # obstacle ahead-left pushes the robot to the right even with the goal straight ahead
    assert omega_of(apf.act_batch(state({1: 0.25, 2: 0.25}))) < 0
    fx, fy = apf.force(state())
    assert fx[0] == pytest.approx(1.0) and fy[0] == pytest.approx(0.0)


def test_nearest_action_and_shapes():
    apf = APFPolicy(C)
    assert apf.nearest_action(np.array([-9.0, -0.7, 0.1, 0.8, 2.0])).tolist() == [0, 1, 2, 3, 4]
    with pytest.raises(ValueError, match="states"):
        apf.act_batch(np.zeros((2, 5), dtype=np.float32))


def test_batch_equals_rowwise():
    rng = np.random.default_rng(0)
    s = rng.uniform(0.15, 3.5, (64, C.state.state_dim)).astype(np.float32)
    s[:, NB + 1] = rng.uniform(-math.pi, math.pi, 64)
    for pol in (DWAPolicy(C), APFPolicy(C)):
        batch = pol.act_batch(s)
        rows = np.concatenate([pol.act_batch(s[i: i + 1]) for i in range(64)])
        assert (batch == rows).all()


def test_make_baseline_and_speed():
    assert isinstance(make_baseline("astar"), AStarPolicy)
    d = make_baseline("dwa", linear_m_s=0.22, horizon_s=1.0)
    assert d.contract.actions.linear_m_s == 0.22 and d.config.horizon_s == 1.0
    assert d.contract.actions.omegas_rad_s == C.actions.omegas_rad_s
    with pytest.raises(ValueError, match="policy"):
        make_baseline("rrt")
    with pytest.raises(ValueError, match="dwa config"):
        make_baseline("dwa", horizon=3)
    with pytest.raises(ValueError, match="linear_m_s"):
        with_linear_speed(C, 0.3)


# ------------------------------------------------------------------ through evaluate()
def test_astar_needs_bind():
    with pytest.raises(RuntimeError, match="bind"):
        AStarPolicy(C).act_batch(state())


@pytest.mark.parametrize("name", ["dwa", "apf", "astar"])
def test_baselines_reach_goals_in_stage1(name):
    from tb3nav.training.evaluate import evaluate

    pol = make_baseline(name, C)
    res = evaluate(pol, 1, episodes=12, seed=3)
    s = res.summary
    assert s["success_rate"] >= 0.75
    assert s["success_rate"] + s["collision_rate"] + s["timeout_rate"] == pytest.approx(1.0)
    if name == "astar":
        assert pol.plans >= 12  # one A* plan per scenario (plus autoreset episodes)


def test_astar_plan_is_collision_free_on_the_static_map():
    from tb3nav.training.evaluate import evaluate

    pol = make_baseline("astar", C)
    evaluate(pol, 2, episodes=2, seed=0)
    m = pol.map[0]
    p = pol.plan(-1.2, -1.2, 1.2, 1.2)
    assert np.hypot(*(p[-1] - [1.2, 1.2])) < 1e-9
    r, c = m.cell_of(p[1:-1, 0], p[1:-1, 1])
    assert not m.blocked[r, c].any()
    # the diagonal crosses the cylinders at (-0.6, -0.6) and (0.6, 0.6): the path goes around
    assert np.hypot(*np.diff(p, axis=0).T).sum() > 1.05 * math.hypot(2.4, 2.4)
    # y = 0 runs between the cylinders: nearly straight
    q = pol.plan(-1.2, 0.0, 1.2, 0.0)
    assert np.hypot(*np.diff(q, axis=0).T).sum() < 1.05 * 2.4


def test_cli_policy(tmp_path, capsys):
    from tb3nav.cli import main

    out = tmp_path / "apf.json"
    assert main(["eval", "--policy", "apf", "--stage", "1", "--episodes", "4", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["policy"] == "apf" and d["model_format"] == "baseline" and d["episodes"] == 4
    assert d["config"]["k_rep"] > 0
    assert main(["eval", "--stage", "1"]) == 2
    assert "MODEL is required" in capsys.readouterr().err
