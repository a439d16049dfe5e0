"""Classical baselines (training/baselines.py): planner, controllers, action tables, tuning, eval wiring."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract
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


# ------------------------------------------------------------------ the planner (the runtime's GridPlanner)
def test_planner_for_a_world_blocks_walls_and_cylinders():
    from tb3nav.runtime.global_planner import PlanningError
    from tb3nav.sim.worlds import stage_world
    from tb3nav.training.worldsets import planner_for

    p = planner_for(stage_world(2), 0.105, 0.05)
    r, c = p.grid.world_to_cell(np.array([0.6, 0.0, 1.84]), np.array([0.6, 0.0, 0.0]))
    rc = [(int(math.floor(a)), int(math.floor(b))) for a, b in zip(r, c)]
    assert not p.free[rc[0]] and not p.free[rc[2]]  # cylinder, next to the wall
    assert p.free[rc[1]]
    with pytest.raises(PlanningError):
        p.plan((-1.2, -1.2), (0.6, 0.6))  # the goal is inside a cylinder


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
    from tb3nav.training.train_config import make_config

    g = APFPolicy(make_config("general").contract)  # (v, w) nearest: a stop, turns in place
    assert g.nearest_action(np.array([0.0, 1.5, 1.5]), np.array([0.0, 0.0, 0.15])).tolist() == [5, 7, 4]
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
    assert make_baseline("apf", k_rep=0.3).config.k_rep == 0.3
    with pytest.raises(ValueError, match="dwa config"):
        make_baseline("dwa", horizon=3)
    with pytest.raises(ValueError, match="linear_m_s"):
        with_linear_speed(C, 0.3)


# ------------------------------------------------------------------ through the engine
def test_astar_needs_bind():
    with pytest.raises(RuntimeError, match="bind"):
        AStarPolicy(C).act_batch(state())


def _stage(stage: int, n: int, seed: int, contract=C):
    from tb3nav.training.worldsets import stage_set

    return stage_set(stage, n, seed, contract)


@pytest.mark.parametrize("name", ["dwa", "dwa_continuous", "apf", "astar"])
def test_baselines_reach_goals_in_stage1(name):
    from tb3nav.training.rollout import run_set

    pol = make_baseline(name, C)
    s = run_set(pol, _stage(1, 12, 3)).summary
    assert s["success_rate"] >= 0.75
    assert s["success_rate"] + s["collision_rate"] + s["timeout_rate"] == pytest.approx(1.0)
    if name == "astar":
        assert pol.plans == 12  # one plan per scenario


@pytest.mark.parametrize("name", ["dwa", "apf", "astar"])
def test_baselines_on_the_general_action_table(name):
    """The 8 actions (a stop, turns in place) of the general model: each baseline still reaches
    goals in stage 1; with the goal behind, APF turns in place and DWA turns (a moving arc is
    admissible in the open, and DWA takes one before standing)."""
    from tb3nav.training.train_config import make_config
    from tb3nav.training.rollout import run_set

    g = make_config("general").contract
    pol = make_baseline(name, g)
    assert pol.action_set() == "8 actions (a stop, turns in place)"
    s = run_set(pol, _stage(1, 12, 3, g)).summary
    assert s["success_rate"] >= 0.75, s
    if name != "astar":
        st = np.full((1, g.state.state_dim), 3.5, dtype=np.float32)
        st[0, g.state.goal_distance_index:] = 0.0
        st[0, g.state.goal_distance_index] = 2.0
        st[0, g.state.goal_distance_index + 1] = 3.0  # goal behind, to the left
        v, w = g.actions.command(int(pol.act_batch(st)[0]))
        assert w > 0 and (name == "dwa" or v == 0.0), (v, w)


def test_dwa_stops_or_turns_in_place_when_no_arc_is_admissible():
    from tb3nav.training.train_config import make_config

    g = make_config("general").contract
    dwa = make_baseline("dwa", g)
    st = np.full((1, g.state.state_dim), 0.3, dtype=np.float32)  # boxed in at 0.3 m
    st[0, g.state.goal_distance_index:] = 0.0
    st[0, g.state.goal_distance_index] = 2.0
    v, w = g.actions.command(int(dwa.act_batch(st)[0]))
    assert v == 0.0 and w != 0.0  # a turn in place before a stop


def test_continuous_dwa_stays_in_the_dynamic_window():
    pol = make_baseline("dwa_continuous", C)
    s = np.repeat(state(heading=2.5), 3, axis=0)
    pol.reset(3)
    v, w = pol.commands(s)
    dt = C.control_period_s
    assert np.all(np.abs(w) <= pol.config.acc_lim_w * dt + 1e-9) and np.all(v <= 0.15 + 1e-9)
    v2, w2 = pol.commands(s)
    assert np.all(np.abs(w2 - w) <= pol.config.acc_lim_w * dt + 1e-9)
    assert pol.continuous and pol.kind == "baseline" and pol.action_set() == "continuous (v, w)"


def test_astar_plan_is_collision_free_on_the_static_map():
    from tb3nav.training.rollout import run_set

    pol = make_baseline("astar", C)
    run_set(pol, _stage(2, 2, 0))
    p = pol.plan(-1.2, -1.2, 1.2, 1.2)
    assert np.hypot(*(p[-1] - [1.2, 1.2])) < 1e-9
    r, c = pol.map.grid.world_to_cell(p[1:-1, 0], p[1:-1, 1])
    assert pol.map.free[np.floor(r).astype(int), np.floor(c).astype(int)].all()
    # the diagonal crosses the cylinders at (-0.6, -0.6) and (0.6, 0.6): the path goes around
    assert np.hypot(*np.diff(p, axis=0).T).sum() > 1.05 * math.hypot(2.4, 2.4)
    # y = 0 runs between the cylinders: nearly straight
    q = pol.plan(-1.2, 0.0, 1.2, 0.0)
    assert np.hypot(*np.diff(q, axis=0).T).sum() < 1.05 * 2.4


def test_code_defaults_are_the_recorded_tuning_winners():
    """benchmarks/results/baseline_tuning.json (benchmarks/tune_baselines.py on the validation
    sets) holds the grid and the winners; the code defaults must not drift from them."""
    from tb3nav.training import baselines as B

    data = json.loads(B.TUNING_FILE.read_text())
    assert set(data["baselines"]) == set(B.TUNED_NAMES)
    for name, winner in B.recorded_winners().items():
        assert winner == B.defaults(name), name
        t = data["baselines"][name]
        assert t["rows"][0]["params"] == winner and len(t["rows"]) == math.prod(len(v) for v in t["grid"].values())
        for k, values in t["grid"].items():
            assert winner[k] in values
    assert B.APFConfig().k_rep == B.recorded_winners()["apf"]["k_rep"]
    d = B.defaults("dwa")
    assert {k: v for k, v in B.defaults("dwa_continuous").items() if k in d} == d


def test_cli_policy(tmp_path, capsys):
    from tb3nav.cli import main

    out = tmp_path / "apf.json"
    assert main(["eval", "--policy", "apf", "--stage", "1", "--episodes", "4", "--json", str(out)]) == 0
    d = json.loads(out.read_text())
    p = d["policies"]["apf"]
    assert p["policy"] == "apf" and p["model_format"] == "baseline" and d["episodes"] == 4
    assert p["config"]["k_rep"] == make_baseline("apf").config.k_rep
    assert len(d["sets"]["stage1"]["apf"]["episodes"]) == 4
    assert main(["eval", "--stage", "1"]) == 2
    assert "MODEL is required" in capsys.readouterr().err
    assert main(["eval", "--policy", "dwa", "--stage", "1", "--worlds", "procedural_static"]) == 2
    assert main(["eval", "--policy", "dwa", "--compare", "dwa,rrt", "--stage", "1"]) == 2
