"""The paper's reward: hand-computed values, equality with the ROBOTIS formula, direction."""

import math

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.sim.reward import (STAGE_REWARDS, distance_rate, rewards, robotis_yaw_reward, step_reward,
                               yaw_changes, yaw_reward)

OMEGAS = PolicyContract().actions.omegas_rad_s
DPSI = yaw_changes(OMEGAS)


def test_yaw_changes_from_contract():
    np.testing.assert_allclose(DPSI, [-math.pi / 4, -math.pi / 8, 0.0, math.pi / 8, math.pi / 4])


def test_hand_computed_values():
    # h = 0, straight action: tr = 1 -> round(5, 2) = 5; Dc = Dg -> rate 2
    assert step_reward(0.0, 0.0, 1.0, 1.0) == pytest.approx(10.0)
    # h = pi/2, action +pi/4: |h - dpsi| = pi/4 -> tr = 0.5 -> 2.5; Dc/Dg = 0.5 -> 2**0.5
    assert step_reward(math.pi / 2, math.pi / 4, 0.5, 1.0) == pytest.approx(2.5 * math.sqrt(2))
    # h = pi, action -pi/8: wrap(pi + pi/8) = -7pi/8 -> tr = 1 - 7/4 = -0.75 -> -3.75; rate 2**2
    assert step_reward(math.pi, -math.pi / 8, 2.0, 1.0) == pytest.approx(-15.0)
    # rounding: h = 0.1 rad, dpsi 0: tr = 1 - 0.2/pi = 0.936338 -> 5*tr = 4.68169 -> 4.68
    assert step_reward(0.1, 0.0, 1.0, 1.0) == pytest.approx(4.68 * 2.0)
    assert distance_rate(3.0, 1.5) == pytest.approx(4.0)


def test_equals_robotis_formula_reversed_order():
    rng = np.random.default_rng(0)
    n_act = len(OMEGAS)
    for h in np.concatenate([rng.uniform(-math.pi, math.pi, 500), [0.0, math.pi, -math.pi + 1e-9, 1.0]]):
        for a in range(n_act):
            ours = float(yaw_reward(h, DPSI[a]))
            theirs = robotis_yaw_reward(float(h), n_act - 1 - a)
            assert ours == pytest.approx(theirs, abs=1e-9)
            # and the rounded step term, with python's round as ROBOTIS
            assert float(step_reward(h, DPSI[a], 1.0, 1.0)) == pytest.approx(round(theirs * 5, 2) * 2.0, abs=1e-9)


@pytest.mark.parametrize("h", [0.3, 0.7, 1.2, 2.5])
def test_best_action_turns_toward_goal(h):
    for sign in (1, -1):
        tr = yaw_reward(sign * h, DPSI)
        best = int(np.argmax(tr))
        if sign > 0:
            assert OMEGAS[best] > 0  # goal on the left -> turn CCW (positive omega)
        else:
            assert OMEGAS[best] < 0
    assert OMEGAS[int(np.argmax(yaw_reward(0.05, DPSI)))] == 0.0  # within pi/16: straight on


def test_terminal_and_stage4_proximity():
    s1, s2, s4 = STAGE_REWARDS[1], STAGE_REWARDS[2], STAGE_REWARDS[4]
    assert (s1.collision, s1.goal, s2.collision, s4.collision, s4.goal) == (-200, 200, -150, -500, 1000)
    h = np.zeros(4)
    d = np.zeros(4)
    coll = np.array([True, False, False, True])
    goal = np.array([False, True, False, True])
    r = rewards(h, d, np.ones(4), np.ones(4), np.full(4, 0.3), coll, goal, s4)
    np.testing.assert_allclose(r, [-500, 1000, 10.0 - 5.0, -500])
    r = rewards(h, d, np.ones(4), np.ones(4), np.full(4, 0.6), coll, goal, s4)
    assert r[2] == pytest.approx(10.0)
    r = rewards(h, d, np.ones(4), np.ones(4), np.full(4, 0.3), coll, goal, s1)
    assert r[2] == pytest.approx(10.0)


def test_env_reward_uses_heading_after_step():
    from tb3nav.sim.env import SimConfig, Tb3NavVectorEnv

    env = Tb3NavVectorEnv(num_envs=1, config=SimConfig(stage=1))
    env.reset(seed=0)
    sim = env.sim
    dg = sim.goal_dist0[0]
    obs, r, *_ = env.step(np.array([3]))
    dc, h = sim.goal_distance_heading()
    assert r[0] == pytest.approx(round(5 * float(yaw_reward(h[0], DPSI[3])), 2) * 2 ** (dc[0] / dg))


def test_progress_reversal_penalty_only_on_a_left_right_flip():
    from tb3nav.sim.reward import ProgressRewards, progress_rewards

    cfg = ProgressRewards(reversal_penalty=0.5, clearance_penalty=0.0)
    z = np.zeros(4)
    prev_w = np.array([1.5, 1.5, 0.0, -0.75])
    w = np.array([-1.5, 0.75, -1.5, 1.5])
    r = progress_rewards(z, z, z + 1.0, z.astype(bool), z.astype(bool), cfg, prev_w, w)
    assert np.allclose(r, cfg.step - np.array([0.5, 0.0, 0.0, 0.5]))
    with pytest.raises(ValueError, match="prev_omega"):
        progress_rewards(z, z, z, z.astype(bool), z.astype(bool), cfg)
    with pytest.raises(ValueError, match="reversal_penalty"):
        ProgressRewards(reversal_penalty=-1.0)


def test_progress_weights_come_from_the_sim_config():
    from tb3nav.sim.sim_config import SimConfig

    c = SimConfig.from_dict({"reward": "progress", "progress": {"reversal_penalty": 0.25}})
    assert c.progress.reversal_penalty == 0.25 and SimConfig.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match="unknown field"):
        SimConfig.from_dict({"progress": {"reversl_penalty": 1.0}})


def test_progress_mover_penalty_grows_linearly_inside_its_band_and_is_off_by_default():
    from tb3nav.sim.reward import ProgressRewards, progress_rewards

    cfg = ProgressRewards(clearance_penalty=0.0, mover_penalty=2.0, mover_margin_m=0.4)
    z = np.zeros(4)
    movers = np.array([np.inf, 0.4, 0.1, 0.0])  # none, at the band's edge, 3/4 inside, touching
    r = progress_rewards(z, z, z + 1.0, z.astype(bool), z.astype(bool), cfg, mover_clearance_m=movers)
    np.testing.assert_allclose(r, cfg.step - 2.0 * np.array([0.0, 0.0, 0.75, 1.0]))
    with pytest.raises(ValueError, match="mover_clearance_m"):
        progress_rewards(z, z, z + 1.0, z.astype(bool), z.astype(bool), cfg)
    off = ProgressRewards(clearance_penalty=0.0)
    assert off.mover_penalty == 0.0
    np.testing.assert_allclose(progress_rewards(z, z, z + 1.0, z.astype(bool), z.astype(bool), off), off.step)
    for bad in ({"mover_penalty": -1.0}, {"mover_margin_m": 0.0}):
        with pytest.raises(ValueError, match="mover"):
            ProgressRewards(**bad)


def test_mover_clearance_sees_only_the_movers_and_the_env_charges_it():
    from tb3nav.sim.sim_config import SimConfig
    from tb3nav.sim.batch_sim import BatchSim
    from tb3nav.sim.env import Tb3NavVectorEnv
    from tb3nav.sim.scenarios import Scenario
    from tb3nav.sim.worlds import GoalRule, MovingCircle, World

    seg = np.array([[-3, -2, 3, -2], [3, -2, 3, 2], [3, 2, -3, 2], [-3, 2, -3, -2]], dtype=float)
    post = np.array([[0.0, 1.0, 0.2]])  # a static cylinder
    mover = MovingCircle(0.2, "loop", waypoints=((1.0, -1.0), (1.0, 1.0)), speed=0.5)
    world = World("mover", seg, np.zeros(4, dtype=bool), post, (mover,), (-2.9, 2.9, -1.9, 1.9), (0.0, 0.0, 0.0),
                  GoalRule("free_space"))
    sim = BatchSim(world, 2, SimConfig(), seed=0)
    sim.reset_envs(None, [Scenario(0.0, 0.5, 0.0, -2.0, 0.0), Scenario(-2.0, 0.0, 0.0, -2.0, 1.0)])
    # at t = 0 the mover is at its first waypoint (1, -1): the static post is nearer to robot 0
    np.testing.assert_allclose(sim.mover_clearance(), np.hypot([1.0, 3.0], [-1.5, -1.0]) - 0.2, rtol=1e-9)
    assert sim.clearance()[0] == pytest.approx(0.3)
    still = BatchSim(World("still", seg, np.zeros(4, dtype=bool), post, (), (-2.9, 2.9, -1.9, 1.9), (0.0, 0.0, 0.0),
                           GoalRule("free_space")), 1, SimConfig(), seed=0)
    assert (still.mover_clearance() >= 1e29).all()  # kernels.INF: no mover

    def first_reward(penalty: float, x: float) -> float:
        cfg = SimConfig(reward="progress", progress={"clearance_penalty": 0.0, "mover_penalty": penalty,
                                                     "mover_margin_m": 0.4})
        env = Tb3NavVectorEnv(1, config=cfg, world=world)
        env.reset(seed=0, options={"scenarios": [Scenario(x, -1.0, math.pi / 2, x, 1.5)]})
        return float(env.step(np.array([2]))[1][0])  # straight ahead, beside the mover

    near, far = 1.0 - 0.2 - 0.105 - 0.2, -2.0  # 0.2 m from the mover's surface, or far from it
    assert first_reward(2.0, far) == pytest.approx(first_reward(0.0, far))
    assert first_reward(2.0, near) < first_reward(0.0, near) - 0.5
