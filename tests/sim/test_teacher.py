"""The privileged teacher: cost-to-go field, motion primitives, determinism, no collisions on the
static test worlds it is scored on, and evasion of a mover it can only avoid by prediction."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.sim import teacher_kernels as tk
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.env import OUTCOME_COLLISION, OUTCOME_GOAL, Tb3NavVectorEnv
from tb3nav.sim.kernels import INF
from tb3nav.sim.scenarios import Scenario
from tb3nav.sim.teacher import Teacher, TeacherConfig, TeacherPolicy, VectorTeacher, primitives
from tb3nav.sim.worlds import GoalRule, MovingCircle, World, stage_world

GENERAL = PolicyContract.from_dict({
    **PolicyContract().to_dict(), "version": 2,
    "state": {**PolicyContract().to_dict()["state"], "history_len": 3, "extras": ["prev_linear", "prev_angular"]},
    "actions": {"omegas_rad_s": [-1.5, -0.75, 0.0, 0.75, 1.5, 0.0, -1.5, 1.5],
                "linears_m_s": [0.15, 0.15, 0.15, 0.15, 0.15, 0.0, 0.0, 0.0], "linear_m_s": 0.15},
})


def run_teacher(world: World, scenarios: list, contract: PolicyContract = GENERAL, max_steps: int = 500,
                config: TeacherConfig | None = None):
    """(outcomes (N,), actions (T, N), xy (T, N, 2)) of the teacher on each scenario once."""
    cfg = SimConfig(stage=world.stage or 1, contract=contract, on_goal="reset", max_steps=max_steps)
    env = Tb3NavVectorEnv(len(scenarios), config=cfg, world=world)
    obs, _ = env.reset(seed=3, options={"scenarios": scenarios})
    policy = TeacherPolicy(contract, config)
    policy.bind(env)
    n = len(scenarios)
    done = np.zeros(n, dtype=bool)
    outcome = np.zeros(n, dtype=np.int64)
    acts, xy = [], []
    for _ in range(max_steps):
        a = policy.act_batch(obs)
        acts.append(a.copy())
        xy.append(np.stack([env.sim.x, env.sim.y], axis=1).copy())
        obs, _, term, trunc, info = env.step(a)
        fin = (term | trunc) & ~done
        outcome[fin] = info["outcome"][fin]
        done |= term | trunc
        if done.all():
            break
    return outcome, np.array(acts), np.array(xy)


def test_distance_field_is_the_grid_path_length_around_walls():
    passable = np.ones((5, 7), dtype=bool)
    cost = np.ones((5, 7))
    out = np.empty((5, 7))
    tk.distance_field(cost, passable, 2, 0, 0.1, out)
    assert out[2, 6] == pytest.approx(0.6)               # straight: 6 cells of 0.1 m
    assert out[0, 2] == pytest.approx(0.2 * math.sqrt(2))  # two diagonal steps
    passable[:4, 3] = False                              # a wall with a gap in the bottom row
    tk.distance_field(cost, passable, 0, 0, 0.1, out)
    assert out[0, 4] > 0.6 and np.isfinite(out[0, 4])    # around the wall, not through it
    assert out[0, 3] >= INF                              # inside the wall: unreachable
    cost[:, 5] = 3.0                                     # entering / leaving a costly column
    tk.distance_field(cost, np.ones((5, 7), dtype=bool), 2, 4, 0.1, out)
    assert out[2, 6] == pytest.approx(2 * 0.1 * (1.0 + 3.0) / 2)  # each step: the mean of its two cells


def test_primitives_are_exact_unicycle_arcs():
    first, px, py, pth = primitives(np.array([0.15, 0.0]), np.array([0.0, 1.5]), 0.2, 10, (1, 4), 2)
    assert px.shape == (len(first), 20) and sorted(set(first.tolist())) == [0, 1]
    straight = np.nonzero(first == 0)[0][0]
    assert px[straight, -1] == pytest.approx(0.15 * 2.0) and py[straight, -1] == pytest.approx(0.0)
    spin = np.nonzero(first == 1)[0][0]
    assert np.allclose(px[spin], 0.0) and pth[spin, -1] == pytest.approx(1.5 * 2.0)
    # "spin 4 periods, then straight": ends 1.2 s of straight driving along heading 1.2 rad
    k = [p for p in range(len(first)) if first[p] == 1 and abs(pth[p, -1] - 1.2) < 1e-9][0]
    assert (px[k, -1], py[k, -1]) == pytest.approx((0.18 * math.cos(1.2), 0.18 * math.sin(1.2)))


def test_deterministic_per_seed_and_reaches_every_stage2_goal():
    from tb3nav.sim.scenarios import make_scenarios

    world = stage_world(2)
    scen = make_scenarios(world, 40, seed=11, contract=GENERAL)
    out1, a1, xy1 = run_teacher(world, scen)
    out2, a2, xy2 = run_teacher(world, scen)
    assert np.array_equal(a1, a2) and np.array_equal(xy1, xy2) and np.array_equal(out1, out2)
    assert (out1 == OUTCOME_GOAL).all(), np.bincount(out1)


def test_never_collides_on_the_static_test_worlds_it_is_scored_on():
    from tb3nav.training.worldsets import named_set

    for name, n in (("stage2", 50), ("procedural_static", 12)):
        ws = named_set(name, n, 2027, contract=GENERAL)
        for world, scen in ws.pairs():
            out, _, _ = run_teacher(world, scen, max_steps=1500)
            assert not (out == OUTCOME_COLLISION).any(), f"{name} {world.name}: teacher collided"
            assert (out == OUTCOME_GOAL).all(), f"{name} {world.name}: {np.bincount(out)}"


def _crossing_world() -> World:
    seg = np.array([[-3, -2, 3, -2], [3, -2, 3, 2], [3, 2, -3, 2], [-3, 2, -3, -2]], dtype=float)
    mover = MovingCircle(0.2, "loop", waypoints=((0.8, -1.6), (0.8, 1.6)), speed=0.4)
    return World("crossing", seg, np.zeros(4, dtype=bool), np.zeros((0, 3)), (mover,), (-2.9, 2.9, -1.9, 1.9),
                 (0.0, 0.0, 0.0), GoalRule("free_space"))


def test_predicts_a_crossing_mover_that_a_straight_drive_would_hit():
    world = _crossing_world()
    # the mover reaches the robot's straight line at about the time the robot does
    scen = [Scenario(-0.5, 0.0, 0.0, 2.0, 0.0, obstacle_phase_s=phase) for phase in np.linspace(0.0, 7.5, 16)]
    straight = BatchSim(world, len(scen), SimConfig(contract=GENERAL), seed=0)
    straight.reset_envs(None, scen)
    hit = np.zeros(len(scen), dtype=bool)
    for _ in range(120):
        hit |= straight.step_velocity(np.where(hit, 0.0, 0.15), 0.0).copy()
    assert hit.sum() >= 3  # a blind straight drive collides for several phases
    out, _, _ = run_teacher(world, scen)
    assert (out == OUTCOME_GOAL).all(), np.bincount(out)


def test_teacher_cost_marks_a_certain_collision():
    world = _crossing_world()
    sim = BatchSim(world, 1, SimConfig(contract=GENERAL), seed=0)
    # the mover 0.05 m from the robot's surface, coming at 0.4 m/s from the side
    m_t = 1.6 / 0.4 - (0.105 + 0.2 + 0.05) / 0.4
    sim.reset_envs(None, [Scenario(0.8, 0.0, math.pi / 2, 2.0, 0.0, obstacle_phase_s=m_t)])
    t = Teacher(sim)
    t.act()
    assert (t.cost >= tk.COLLISION_COST).all()


def test_policy_refuses_another_action_table_and_vector_teacher_follows_mixture_slots():
    from tb3nav.sim.mixture import MixtureConfig, MixtureVectorEnv

    env = Tb3NavVectorEnv(2, config=SimConfig(stage=1))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action table"):
        TeacherPolicy(GENERAL).bind(env)
    mix = MixtureVectorEnv(SimConfig(contract=GENERAL, reward="progress"),
                           MixtureConfig(stages=(1,), procedural_slots=1, envs_per_slot=3, regenerate_steps=4))
    mix.reset(seed=5)
    vt = VectorTeacher(mix)
    for _ in range(6):  # past a regeneration of both slots
        a = vt.act()
        assert a.shape == (6,) and a.dtype == np.int64 and ((0 <= a) & (a < 8)).all()
        mix.step(a)
    assert {id(s.sim) for s in mix.slots} == set(vt._teachers)


def test_reaches_goals_on_a_nav2_grid_map():
    from tb3nav.sim.nav2map import EXAMPLE_MAP, load_nav2_map
    from tb3nav.sim.scenarios import make_scenarios

    world = load_nav2_map(str(EXAMPLE_MAP))  # occupancy grid, no segments: clearance from the cells
    scen = make_scenarios(world, 12, seed=5, contract=GENERAL, min_goal_distance_m=1.5)
    out, _, _ = run_teacher(world, scen, max_steps=800)
    assert (out == OUTCOME_GOAL).all(), np.bincount(out)


def test_a_masked_act_searches_only_the_asked_envs_and_skips_slots_nobody_asked():
    from tb3nav.sim.mixture import MixtureConfig, MixtureVectorEnv

    world = stage_world(4)
    scen = [Scenario(-1.6 + 0.4 * i, -1.5, 0.3 * i, 1.5 - 0.3 * i, 1.6, obstacle_phase_s=2.0 * i) for i in range(6)]
    sims = [BatchSim(world, 6, SimConfig(stage=4, contract=GENERAL), seed=0) for _ in range(2)]
    for s in sims:
        s.reset_envs(None, scen)
    full, part = Teacher(sims[0]), Teacher(sims[1])
    want = full.act().copy()
    assert len(set(want.tolist())) > 1  # the scenarios ask for different actions
    mask = np.array([True, False, True, False, False, True])
    part.cost[:] = -7.0
    got = part.act(mask).copy()
    np.testing.assert_array_equal(got[mask], want[mask])
    np.testing.assert_array_equal(part.cost[mask], full.cost[mask])
    assert (part.cost[~mask] == -7.0).all()  # the rows nobody asked for were not searched
    np.testing.assert_array_equal(part.prev_omega[~mask], 0.0)  # nor their last turn changed
    np.testing.assert_array_equal(part.prev_omega[mask], full.omegas[want[mask]])
    with pytest.raises(ValueError, match="mask of shape"):
        part.act(mask[:5])

    mix = MixtureVectorEnv(SimConfig(contract=GENERAL, reward="progress"),
                           MixtureConfig(stages=(1, 2), procedural_slots=0, envs_per_slot=3))
    mix.reset(seed=5)
    vt = VectorTeacher(mix)
    a = vt.act(np.array([False, True, False, False, False, False]))
    assert set(vt._teachers) == {id(mix.slots[0].sim)}  # the second slot's teacher was never built
    assert a[1] == Teacher(mix.slots[0].sim).act()[1]
    with pytest.raises(ValueError, match="mask of shape"):
        vt.act(np.ones(5, dtype=bool))


def test_static_envs_are_those_whose_world_has_no_movers():
    from tb3nav.sim.mixture import MixtureConfig, MixtureVectorEnv

    mix = MixtureVectorEnv(SimConfig(contract=GENERAL, reward="progress"),
                           MixtureConfig(stages=(2, 3, 1, 4), procedural_slots=0, envs_per_slot=2))
    mix.reset(seed=5)
    want = [True, True, False, False, True, True, False, False]  # stages 2, 3, 1, 4: two envs each
    np.testing.assert_array_equal(VectorTeacher(mix).static_envs(), want)
    env = Tb3NavVectorEnv(3, config=SimConfig(stage=3))
    env.reset(seed=0)
    np.testing.assert_array_equal(VectorTeacher(env).static_envs(), [False] * 3)


# ---- knowledge settings (issue 34): what the teacher knows of the static map and the movers ----
def _reference_module():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).with_name("data") / "teacher_reference.py"
    spec = importlib.util.spec_from_file_location("teacher_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_privileged_defaults_reproduce_the_recorded_actions_and_costs_bit_for_bit():
    ref = _reference_module()
    want = np.load(ref.FILE)
    got = ref.reference_runs(lambda sim: Teacher(sim, TeacherConfig(static_knowledge="map", mover_knowledge="future")))
    for name, (actions, costs) in got.items():
        np.testing.assert_array_equal(actions, want[f"{name}_actions"], err_msg=name)
        np.testing.assert_array_equal(costs, want[f"{name}_costs"], err_msg=name)


def test_the_knowledge_settings_are_checked_and_default_to_the_privileged_teacher():
    c = TeacherConfig()
    assert (c.static_knowledge, c.mover_knowledge) == ("map", "future")
    assert TeacherConfig.from_dict({"static_knowledge": "seen", "mover_knowledge": "constant_velocity"}).mover_knowledge \
        == "constant_velocity"
    with pytest.raises(ValueError, match="static_knowledge"):
        TeacherConfig(static_knowledge="lidar")
    with pytest.raises(ValueError, match="mover_knowledge"):
        TeacherConfig(mover_knowledge="tracker")


def test_constant_velocity_extrapolates_position_plus_velocity_times_t():
    world = stage_world(3)  # four discs rotating about the origin
    bouncer = MovingCircle(0.2, "loop", waypoints=((1.0, -1.6), (1.0, -0.55)), speed=0.4)
    world = dataclasses.replace(world, moving=world.moving + (bouncer,))
    mkind, mparam, _, wp, wpcum = (BatchSim(world, 1, SimConfig(contract=GENERAL), seed=0).arrays.__dict__[k]
                                   for k in ("mkind", "mparam", "mrad", "wp", "wpcum"))
    ti, dt, ns = 1.75, 0.1, 32  # the bouncer at (1.0, -0.9) going up; it turns back 0.875 s later
    mx, my = np.empty((ns, len(world.moving))), np.empty((ns, len(world.moving)))
    tau = dt * np.arange(1, ns + 1)
    p0 = world.moving_positions(ti)  # (M, 2)
    # the velocities from the movers' definitions: rotation omega x r, the bouncer 0.4 m/s up
    rot = [m for m in world.moving if m.kind == "rotate"]
    vel = np.array([[-m.omega * p0[k, 1], m.omega * p0[k, 0]] for k, m in enumerate(rot)] + [[0.0, 0.4]])
    tk.predict_movers(ti, dt, tk.MOVERS_CONSTANT_VELOCITY, mkind, mparam, wp, wpcum, mx, my)
    scale = np.abs(vel).max() * tau[-1]
    np.testing.assert_allclose(mx, p0[None, :, 0] + vel[None, :, 0] * tau[:, None], rtol=0, atol=1e-3 * scale)  # a 1 ms tracker
    np.testing.assert_allclose(my, p0[None, :, 1] + vel[None, :, 1] * tau[:, None], rtol=0, atol=1e-3 * scale)  # a 1 ms tracker
    tk.predict_movers(ti, dt, tk.MOVERS_FUTURE, mkind, mparam, wp, wpcum, mx, my)
    true = world.moving_positions(ti + tau)  # (S, M, 2)
    np.testing.assert_allclose(np.stack([mx, my], axis=-1), true, rtol=0, atol=1e-9)
    assert true[-1, -1, 1] < -0.9  # the bouncer really turned back (the extrapolation did not)


def _bounce_world() -> World:
    seg = np.array([[-3, -2, 3, -2], [3, -2, 3, 2], [3, 2, -3, 2], [-3, 2, -3, -2]], dtype=float)
    mover = MovingCircle(0.2, "loop", waypoints=((1.0, -1.6), (1.0, -0.55)), speed=0.4)
    return World("bounce", seg, np.zeros(4, dtype=bool), np.zeros((0, 3)), (mover,), (-2.9, 2.9, -1.9, 1.9),
                 (0.0, 0.0, 0.0), GoalRule("free_space"))


def test_a_constant_velocity_teacher_plans_against_the_extrapolation_not_the_true_future():
    # the mover comes up towards the robot's line and turns back 0.2 m short of it; extrapolated, it crosses
    sim = BatchSim(_bounce_world(), 2, SimConfig(contract=GENERAL), seed=0)
    sim.reset_envs(None, [Scenario(0.6, 0.0, 0.0, 2.5, 0.0, obstacle_phase_s=1.75),    # coming up
                          Scenario(0.6, 0.0, 0.0, 2.5, 0.0, obstacle_phase_s=4.375)])  # going down, far
    straight = 2  # GENERAL's action 2: 0.15 m/s straight ahead
    cost = {}
    for movers in ("future", "constant_velocity"):
        t = Teacher(sim, TeacherConfig(switch_steps=(), mover_knowledge=movers))  # constant primitives only
        t.act()
        cost[movers] = t.cost[:, straight].copy()
    assert cost["future"][0] < tk.COLLISION_COST <= cost["constant_velocity"][0]
    # going away at constant velocity within the horizon: both know the same
    assert cost["future"][1] == pytest.approx(cost["constant_velocity"][1], rel=1e-9)


def _corridor_world(moving: tuple = ()) -> World:
    """A 12 m x 2 m corridor, blocked at x = 3 m but for a 0.4 m gap at its top (y 0.6..1)."""
    seg = np.array([[-6, -1, 6, -1], [6, -1, 6, 1], [6, 1, -6, 1], [-6, 1, -6, -1], [3, -1, 3, 0.6]], dtype=float)
    return World("corridor", seg, np.zeros(5, dtype=bool), np.zeros((0, 3)), moving, (-5.9, 5.9, -0.9, 0.9),
                 (0.0, 0.0, 0.0), GoalRule("free_space"))


SEEN = TeacherConfig(static_knowledge="seen")


def _field_at_robot(t: Teacher, i: int = 0) -> float:
    (r,), (c,) = t.occ.cell_of(t.sim.x[i:i + 1], t.sim.y[i:i + 1])
    return float(t.fields[i, r, c])


@pytest.mark.parametrize("window", [False, True])
def test_a_seen_teacher_plans_through_what_it_has_not_seen_and_around_it_once_seen(window):
    world = _corridor_world()
    sim = BatchSim(world, 1, SimConfig(contract=GENERAL), seed=0)
    sim.reset_envs(None, [Scenario(-2.0, -0.4, 0.0, 4.5, -0.4)])  # the wall 5 m ahead: beyond the lidar's 3.5 m
    seen, true = Teacher(sim, SEEN), Teacher(sim)
    seen.window_fields = window
    seen.act(), true.act()
    wall = seen.occ.cell_of(np.full(5, 3.0), np.linspace(-0.8, 0.4, 5))
    assert seen.passables[0][wall].all() and not true.passable[wall].any()  # unseen: free
    assert _field_at_robot(seen) == pytest.approx(6.5, rel=0.02)  # straight through the wall
    assert _field_at_robot(true) > 6.5 + 1.0  # around it, through the gap
    before = seen.map_version[0]
    sim.x[0] = 1.0  # 2 m from the wall: the scan shows it
    seen.act(), true.act()
    assert seen.map_version[0] != before
    assert not seen.passables[0][wall].any()
    assert _field_at_robot(seen) > 3.5 + 1.0  # now around it
    # its hits lie on the true obstacles, so it never knows more of them: its cost-to-go is never above the truth
    assert _field_at_robot(seen) <= _field_at_robot(true) + 1e-9
    if not window:
        assert (seen.fields[0] <= true.fields[0] + 1e-9).all()
    hits = seen.seen_xy(0)
    from tb3nav.sim.freespace import WorldArrays

    to_wall = WorldArrays(world).clearance(hits[:, 0], hits[:, 1], 0.0)
    assert len(hits) > 50 and (to_wall < seen.occ.resolution).all()  # every hit cell on an obstacle


def test_the_field_cache_is_keyed_by_the_map_version():
    sim = BatchSim(_corridor_world(), 1, SimConfig(contract=GENERAL), seed=0)
    sim.reset_envs(None, [Scenario(-2.0, -0.4, 0.0, 4.5, -0.4)])
    t = Teacher(sim, SEEN)
    (r,), (c,) = t.occ.cell_of(np.array([-2.0]), np.array([-0.4]))
    f_old, _ = t.field_for(4.5, -0.4, version=100, layer=0)
    t.passables[0][t.occ.cell_of(np.full(40, 3.0), np.linspace(-0.9, 0.55, 40))] = False  # the map changed
    f_new, _ = t.field_for(4.5, -0.4, version=101, layer=0)
    assert f_new[r, c] > f_old[r, c] + 0.5  # the same goal cell, a new map: a new field (a detour)
    assert t.field_for(4.5, -0.4, version=100, layer=0)[0] is f_old  # the old version's is still the old one
    assert t.fields_computed == 2


def test_a_seen_map_holds_static_hits_only_and_is_forgotten_at_a_new_episode():
    mover = MovingCircle(0.2, "loop", waypoints=((-1.0, -0.5), (-1.0, 0.5)), speed=0.3)
    world = _corridor_world((mover,))
    post = np.array([[0.0, -0.3, 0.0, 0.3]])  # a short wall 1.6 m ahead, behind the mover's track
    world = dataclasses.replace(world, segments=np.concatenate([world.segments, post]),
                                segment_one_sided=np.zeros(len(world.segments) + 1, dtype=bool))
    sim = BatchSim(world, 1, SimConfig(contract=GENERAL), seed=0)
    sim.reset_envs(None, [Scenario(-1.6, 0.0, 0.0, 4.5, -0.4, obstacle_phase_s=5.0 / 3.0)])  # the mover at (-1, 0)
    t = Teacher(sim, SEEN)
    t.act()
    cx, cy = t.seen_xy(0).T
    on_post = (np.abs(cx) < 0.05) & (np.abs(cy) < 0.35)
    assert len(cx) > 50 and not on_post.any()  # the post hides in the mover's shadow
    for _ in range(10):  # the mover goes up out of the way, turns, and comes back
        sim.step_velocity(0.0, 0.0)
        t.act()
    cx, cy = t.seen_xy(0).T
    assert ((np.abs(cx) < 0.05) & (np.abs(cy) < 0.35)).sum() >= 5  # now the post is seen
    on_wall = ((np.abs(np.abs(cy) - 1.0) < 0.05) | (np.abs(cx - 3.0) < 0.05) | (np.abs(np.abs(cx) - 6.0) < 0.05)
               | ((np.abs(cx) < 0.05) & (np.abs(cy) < 0.35)))
    assert on_wall.all()  # every hit on a wall: none on the mover passing in front
    version = t.map_version[0]
    sim.reset_envs(None, [Scenario(-5.5, 0.0, math.pi, 4.5, -0.4)])  # far from what it saw, facing away
    t.act()
    assert t.map_version[0] != version
    cx = t.seen_xy(0)[:, 0]
    assert len(cx) > 20 and cx.max() < -5.5 + 3.6  # only what the new episode's scan shows


def test_a_seen_teacher_reaches_every_stage2_goal_and_its_windowed_fields_change_no_action():
    from tb3nav.sim.scenarios import make_scenarios
    from tb3nav.training.worldsets import named_set

    world = stage_world(2)
    scen = make_scenarios(world, 30, seed=11, contract=GENERAL)
    out, _, _ = run_teacher(world, scen, config=SEEN)
    assert (out == OUTCOME_GOAL).all(), np.bincount(out)
    ws = named_set("procedural_static", 3, 2027, contract=GENERAL)
    for world, scen in ws.pairs():
        runs = []
        for window in (True, False):
            sim = BatchSim(world, len(scen), SimConfig(contract=GENERAL), seed=0)
            sim.reset_envs(None, scen)
            t = Teacher(sim, SEEN)
            t.window_fields = window
            rec = []
            for _ in range(60):
                a = t.act().copy()
                rec.append((a, t.cost.copy()))
                sim.step_velocity(np.asarray(GENERAL.actions.linears)[a], np.asarray(GENERAL.actions.omegas_rad_s)[a])
            runs.append(rec)
        for (a1, c1), (a2, c2) in zip(*runs):
            np.testing.assert_array_equal(a1, a2)
            np.testing.assert_array_equal(c1, c2)


def test_a_training_config_asks_for_a_teacher_that_knows_what_it_says():
    from tb3nav.training.train_config import ConfigError, make_config
    from tb3nav.training.envs import make_teacher

    cfg = make_config("general", {"teacher": {"static_knowledge": "seen", "mover_knowledge": "constant_velocity"}})
    env = Tb3NavVectorEnv(2, config=SimConfig(stage=4, contract=GENERAL))
    env.reset(seed=0)
    vt = make_teacher(cfg, env)
    vt.act()
    (t,) = vt._teachers.values()
    assert t.seen and t.mover_mode == tk.MOVERS_CONSTANT_VELOCITY and len(t.seen_xy(0)) > 0
    with pytest.raises(ConfigError, match="static_knowledge"):
        make_config("general", {"teacher": {"static_knowledge": "lidar"}})


@pytest.mark.parametrize("static", ["map", "seen"])
def test_a_restored_teacher_continues_with_the_same_actions(static):
    from tb3nav.training.worldsets import named_set

    world, scen = named_set("procedural_moving", 4, 2027, contract=GENERAL).pairs()[1]
    cfg = TeacherConfig(static_knowledge=static, mover_knowledge="constant_velocity")
    lin, ang = np.asarray(GENERAL.actions.linears), np.asarray(GENERAL.actions.omegas_rad_s)

    def drive(sim, t, steps):
        out = []
        for _ in range(steps):
            a = t.act().copy()
            out.append((a, t.cost.copy()))
            sim.step_velocity(lin[a], ang[a])
        return out

    sim = BatchSim(world, len(scen), SimConfig(contract=GENERAL), seed=4)
    sim.reset_envs(None, scen)
    t = Teacher(sim, cfg)
    drive(sim, t, 25)
    sim_state, teacher_state = sim.get_state(), t.get_state()
    want = drive(sim, t, 25)
    sim2 = BatchSim(world, len(scen), SimConfig(contract=GENERAL), seed=99)
    sim2.set_state(sim_state)
    t2 = Teacher(sim2, cfg)
    t2.set_state(teacher_state)
    for (a1, c1), (a2, c2) in zip(want, drive(sim2, t2, 25)):
        np.testing.assert_array_equal(a1, a2)
        np.testing.assert_array_equal(c1, c2)
    with pytest.raises(ValueError, match="static_knowledge"):
        Teacher(sim2, TeacherConfig(static_knowledge="map" if static == "seen" else "seen")).set_state(teacher_state)


def test_stamping_a_hit_lowers_clearance_and_says_whether_the_field_can_stay():
    h, w, res, radius = 20, 30, 0.05, 0.105
    cap = radius + 0.25 + 2 * res
    clears, costs, passables = np.full((1, h, w), cap), np.ones((1, h, w)), np.ones((1, h, w), dtype=bool)
    seen = np.zeros((1, h + 20, w + 20), dtype=bool)
    fields = np.tile(np.arange(w, dtype=float), (1, h, 1))  # cost-to-go = the column index
    changed, min_f = np.zeros(1, dtype=bool), np.zeros(1)
    co, so = np.array([1.0]), np.array([0.0])  # one ray straight ahead

    def stamp(x, box, rng=1.0):
        tk.stamp_hits(np.array([x]), np.array([0.5]), np.array([0.0]), 0.0, co, so, np.array([[rng]]),
                      np.array([[rng]]), 0.1, 3.5, 0.0, 0.0, res, cap, radius, 0.25, 3.0, clears, costs, passables,
                      seen, changed, fields, np.array([box]), min_f)

    stamp(0.0, (0, h - 1, 0, 5))  # a hit at (1.0, 0.5): cell (10, 20), changes within cap of it
    assert changed[0] and clears[0, 10, 20] == pytest.approx(0.025 * math.sqrt(2)) and not passables[0, 10, 20]
    # the field's smallest value among the cells whose cost changed (within radius + band of the hit)
    assert min_f[0] == math.ceil((1.0 - (radius + 0.25)) / res - 0.5)
    assert (clears[0, :, :10] == cap).all()  # nothing far away changed
    stamp(0.0, (0, h - 1, 0, 5))
    assert not changed[0] and min_f[0] >= INF  # the same cell again: nothing new
    stamp(0.5, (0, h - 1, 0, 25), rng=0.8)  # a new hit at (1.3, 0.5), inside the field's window
    assert changed[0] and min_f[0] == -1.0
