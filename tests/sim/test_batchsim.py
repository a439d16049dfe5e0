"""BatchSim API used by the mock robot and the trainer; domain randomisation; kernel dispatch."""

import math

import numpy as np
import pytest

from tb3nav.core.scan import ScanGeometry, ScanReducer
from tb3nav.core.state import build_state, goal_distance_heading
from tb3nav.sim.sim_config import DomainRandomization, SimConfig
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.env import Tb3NavVectorEnv
from tb3nav.sim.reward import STAGE_REWARDS, reward_scalar, rewards
from tb3nav.sim.worlds import stage_world


def test_observe_is_runtime_reduction_of_scan():
    sim = BatchSim(stage_world(2), 3, seed=0)
    scan = sim.scan()
    obs = sim.observe(scan)
    red = ScanReducer(sim.contract.state).reduce(scan, ScanGeometry.lds01())
    d, h = goal_distance_heading(sim.x, sim.y, sim.yaw, sim.goal_x, sim.goal_y)
    np.testing.assert_array_equal(obs, build_state(red, d, h, sim.contract.state))
    one = BatchSim(stage_world(2), 1, seed=0)
    s1 = one.scan()
    o1 = one.observe(s1)
    red1 = ScanReducer(one.contract.state).reduce(s1, ScanGeometry.lds01())
    d1, h1 = goal_distance_heading(one.x, one.y, one.yaw, one.goal_x, one.goal_y)
    np.testing.assert_allclose(o1, build_state(red1, d1, h1, one.contract.state), rtol=0, atol=1e-6)


def test_arbitrary_dt_and_commands_like_the_mock_robot():
    sim = BatchSim(stage_world(1), 2, seed=0)
    sim.x[:], sim.y[:], sim.yaw[:] = 0.0, 0.0, 0.0
    for _ in range(20):  # 1 s at 20 Hz
        sim.step_velocity(np.array([0.2, 0.0]), np.array([0.0, 2.0]), dt=0.05)
    assert sim.x[0] == pytest.approx(0.2) and sim.x[1] == 0.0
    assert sim.yaw[1] == pytest.approx(2.0)
    t0 = sim.t.copy()
    sim.step_velocity(0.0, 0.0, dt=0.0)
    np.testing.assert_array_equal(sim.t, t0)
    with pytest.raises(ValueError, match="finite"):
        sim.step_velocity(np.nan, 0.0)
    with pytest.raises(ValueError, match="dt"):
        sim.step_velocity(0.1, 0.0, dt=-1.0)
    with pytest.raises(ValueError, match="shape"):
        sim.step_velocity(np.zeros(3), 0.0)
    sim.set_goal([0, 1], [1.0, -1.0], [0.5, 0.5])
    d, h = sim.goal_distance_heading()
    assert d[0] == pytest.approx(math.hypot(0.8, 0.5))


def test_lds02_like_scan_custom_angles():
    sim = BatchSim(stage_world(2), 1, config=SimConfig(lidar_noise_sigma_m=0.0), seed=0)
    ang = 0.003 + np.arange(385) * (2 * math.pi / 385)
    s = sim.scan(ang, range_min=0.0, range_max=8.0)
    assert s.shape == (1, 385) and s.dtype == np.float32
    ref = sim.scan()[0]
    # the ray nearest to 90 deg agrees with the LDS-01 ray at 90 deg within the angle offset
    k = int(np.argmin(np.abs(ang - math.pi / 2)))
    assert abs(s[0, k] - ref[90]) < 0.02


def test_serial_and_parallel_kernels_identical():
    res = []
    for mode in ("serial", "parallel"):
        env = Tb3NavVectorEnv(num_envs=64, config=SimConfig(stage=3, kernel_dispatch=mode))
        obs, _ = env.reset(seed=5)
        rng = np.random.default_rng(1)
        out = [obs]
        for _ in range(30):
            o, r, *_ = env.step(rng.integers(0, 5, 64))
            out += [o, r]
        res.append(np.concatenate([a.ravel() for a in out]))
    np.testing.assert_array_equal(res[0], res[1])


def test_reward_scalar_equals_vector():
    rng = np.random.default_rng(0)
    for stage in (1, 4):
        st = STAGE_REWARDS[stage]
        for _ in range(300):
            h, dp = rng.uniform(-math.pi, math.pi), rng.choice([-0.785, 0.0, 0.39])
            dc, dg, mr = rng.uniform(0.1, 3), rng.uniform(0.3, 3), rng.uniform(0.1, 1)
            c, g = bool(rng.random() < 0.1), bool(rng.random() < 0.1)
            v = rewards(np.array([h]), np.array([dp]), np.array([dc]), np.array([dg]), np.array([mr]),
                        np.array([c]), np.array([g]), st)[0]
            assert reward_scalar(h, dp, dc, dg, mr, c, g, st) == pytest.approx(v, abs=1e-12)


def run_env(dr: DomainRandomization, n=32, steps=10, seed=0, stage=2):
    env = Tb3NavVectorEnv(num_envs=n, config=SimConfig(stage=stage, dr=dr))
    obs, _ = env.reset(seed=seed)
    return env, obs


def test_dr_beam_dropout_and_range_noise():
    sim = BatchSim(stage_world(1), 64, config=SimConfig(dr=DomainRandomization(beam_dropout_prob=0.3)), seed=0)
    frac = (sim.scan() == 0.0).mean()
    assert 0.25 < frac < 0.35
    cfg = SimConfig(lidar_noise_sigma_m=0.0, dr=DomainRandomization(range_noise_sigma_m=0.05))
    sim = BatchSim(stage_world(1), 64, config=cfg, seed=0)
    assert sim.sigma.min() >= 0.0 and sim.sigma.max() <= 0.05 and sim.sigma.std() > 0.005
    assert SimConfig().dr.enabled is False


def test_dr_actuation_noise_latency_jitter_random_start():
    base, _ = run_env(DomainRandomization())
    noisy, _ = run_env(DomainRandomization(v_scale_sigma=0.2, w_add_sigma_rad_s=0.3, control_period_jitter_s=0.05))
    a = np.full(32, 2)
    for env in (base, noisy):
        env.sim.x[:], env.sim.y[:], env.sim.yaw[:] = 0.0, 0.0, 0.0
        env.sim.goal_x[:], env.sim.goal_y[:] = -1.5, -1.5
        env.step(a)
    assert np.allclose(base.sim.x, base.sim.x[0]) and base.sim.x[0] == pytest.approx(0.03)
    assert noisy.sim.x.std() > 1e-3 and np.abs(noisy.sim.yaw).max() > 1e-3
    lat, _ = run_env(DomainRandomization(action_latency_steps=1), n=1)
    lat.sim.x[:], lat.sim.y[:], lat.sim.yaw[:] = 0.0, 0.0, 0.0
    lat.sim.goal_x[:], lat.sim.goal_y[:] = -1.5, 1.5
    lat.step(np.array([4]))  # first step: its own action (no earlier one)
    y1 = lat.sim.yaw[0]
    lat.step(np.array([2]))  # applies the previous action (turn) again
    assert lat.sim.yaw[0] == pytest.approx(2 * y1)
    lat.step(np.array([2]))  # now the straight action
    assert lat.sim.yaw[0] == pytest.approx(2 * y1)
    rs, _ = run_env(DomainRandomization(random_start=True), n=64)
    assert rs.sim.x.std() > 0.3 and rs.sim.clearance().min() > rs.sim.radius_m


def test_the_collision_radius_is_the_robots_plus_the_dr_margin():
    base = SimConfig()
    wide = SimConfig(dr=DomainRandomization(radius_margin_m=0.03))
    assert base.collision_radius_m == pytest.approx(base.contract.robot["radius_m"])
    assert wide.collision_radius_m == pytest.approx(base.contract.robot["radius_m"] + 0.03)
    assert BatchSim(stage_world(1), 1, wide, seed=0).radius_m == wide.collision_radius_m
