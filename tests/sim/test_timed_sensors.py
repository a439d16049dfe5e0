"""The rotating lidar and the lagged odometry of the simulator (SimConfig.lidar_rotating,
odom_lag_s): each ray cast from the pose of its own acquisition time (LDS driver convention),
odometry = the true pose of odom_lag_s ago on the 20 Hz grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.worlds import GoalRule, MovingCircle, World

LIDAR_X = float(PolicyContract().robot["lidar_x_m"])
PILLAR = (0.0, -1.0, 0.1)  # (x, y, r): right of a robot at the origin facing +x


def pillar_world(circles=(PILLAR,)):
    return World("pillar", np.zeros((0, 4)), np.zeros(0, bool), np.asarray(circles, dtype=float).reshape(-1, 3), (),
                 (-5, 5, -5, 5), (0.0, 0.0, 0.0), GoalRule("uniform", low=-0.5, high=0.5))


def sim_of(world, n=1, **kw):
    sim = BatchSim(world, n, SimConfig(lidar_noise_sigma_m=0.0, kernel_dispatch="serial", **kw), seed=0)
    sim.x[:], sim.y[:], sim.yaw[:] = 0.0, 0.0, 0.0
    return sim


def arc(x, y, th, v, w, s):
    """The unicycle arc, written out independently of the kernels."""
    if abs(w) < 1e-12:
        return x + v * s * math.cos(th), y + v * s * math.sin(th), th
    return (x + v / w * (math.sin(th + w * s) - math.sin(th)), y - v / w * (math.cos(th + w * s) - math.cos(th)),
            th + w * s)


@pytest.mark.parametrize("v,w", [(0.0, 1.5), (0.15, -1.2)])
def test_each_ray_is_cast_from_the_pose_of_its_own_time(v, w):
    """Ray i of the message = a single-ray cast from the pose at stamp + (n-1-i) * time_increment."""
    sim = sim_of(pillar_world(), lidar_rotating=True)
    sim.step_velocity(v, w, 0.2)  # one revolution: the period's arc from the origin
    scan = sim.scan()[0]
    ref = sim_of(pillar_world())  # instantaneous
    ti, st = sim.scan_timing()
    assert (ti, st) == (pytest.approx(0.2 / 360), 0.2)
    stamp = float(sim.scan_stamp()[0])
    assert stamp == pytest.approx(0.0, abs=1e-12)  # the revolution started at the period's start
    hits = 0
    for i in range(360):
        t_i = stamp + (359 - i) * ti  # acquisition time, s after the period's start
        ref.x[0], ref.y[0], ref.yaw[0] = arc(0.0, 0.0, 0.0, v, w, t_i)
        one = ref.scan(np.array([sim.ray_angles[i]]))[0, 0]
        assert scan[i] == pytest.approx(one, abs=1e-9), i
        hits += one > 0
    assert hits > 5


def test_turning_displaces_a_pillar_as_expected():
    """Turning in place at 1.5 rad/s near a pillar: its returns sit where the robot's yaw at each
    ray's own time puts them, up to 0.3 rad from where an instantaneous lidar sees them."""
    w = 1.5
    rot, inst = sim_of(pillar_world(), lidar_rotating=True), sim_of(pillar_world())
    for s in (rot, inst):
        s.step_velocity(0.0, w, 0.2)
    a_rot, a_inst = rot.scan()[0], inst.scan()[0]
    deg = np.arange(360)

    def centre(r):
        idx = deg[r > 0]
        assert 0 < idx.size < 40
        return float(np.mean(idx))

    c_inst, c_rot = centre(a_inst), centre(a_rot)
    # instantaneous: the pillar's bearing minus the yaw now (w * 0.2)
    bearing = math.degrees(math.atan2(PILLAR[1] - LIDAR_X * math.sin(0.3), PILLAR[0] - LIDAR_X * math.cos(0.3)))
    assert c_inst == pytest.approx((bearing - math.degrees(w * 0.2)) % 360, abs=1.0)
    # rotating: ray k was taken (k + 1) * 0.2 / 360 s ago, when the yaw was w * (0.2 - age) smaller
    k = c_rot
    for _ in range(20):  # k = c_inst + degrees(w * age(k))
        k = c_inst + math.degrees(w * (k + 1) * 0.2 / 360)
    assert c_rot == pytest.approx(k, abs=1.5)
    assert c_rot - c_inst > 8.0  # ~0.2 rad for a pillar seen three quarters into the revolution


def test_movers_are_seen_where_they_were_at_each_rays_time():
    """A mover crossing in front (0.5 m/s): ray i sees it at the world time of its acquisition."""
    mover = MovingCircle(0.15, "loop", waypoints=((1.0, -1.5), (1.0, 1.5)), speed=0.5)
    world = World("mover", np.zeros((0, 4)), np.zeros(0, bool), np.zeros((0, 3)), (mover,), (-5, 5, -5, 5),
                  (0.0, 0.0, 0.0), GoalRule("uniform", low=-0.5, high=0.5))
    sim, ref = sim_of(world, lidar_rotating=True), sim_of(world)
    sim.t[0] = ref.t[0] = 2.8  # the mover near (1, -0.1) at the end of the period
    sim.step_velocity(0.0, 0.0, 0.2)
    scan = sim.scan()[0]
    ages = sim.ray_ages(360)
    hits = 0
    for i in list(range(0, 40)) + list(range(320, 360)):
        ref.t[0] = sim.t[0] - ages[i]
        one = ref.scan(np.array([sim.ray_angles[i]]))[0, 0]
        assert scan[i] == pytest.approx(one, abs=1e-9), i
        hits += one > 0
    assert hits > 5


def test_standing_still_matches_the_instantaneous_lidar():
    world = pillar_world([PILLAR, (1.2, 0.4, 0.2), (-0.8, 1.5, 0.3)])
    rot = BatchSim(world, 2, SimConfig(lidar_rotating=True, kernel_dispatch="serial"), seed=3)
    inst = BatchSim(world, 2, SimConfig(kernel_dispatch="serial"), seed=3)
    for s in (rot, inst):
        s.x[:], s.y[:], s.yaw[:] = [0.1, -0.2], [0.0, 0.3], [0.4, -2.0]
    np.testing.assert_allclose(rot.scan(), inst.scan(), atol=1e-6)  # same noise draws too


def test_new_episode_forgets_the_motion():
    sim = sim_of(pillar_world(), lidar_rotating=True)
    sim.step_velocity(0.0, 1.5, 0.2)
    sim.reset_envs([0])
    sim.x[0], sim.y[0], sim.yaw[0] = 0.0, 0.0, 0.0
    assert sim.clock[0] == 0.0
    np.testing.assert_allclose(sim.scan(), sim_of(pillar_world()).scan(), atol=1e-9)


def test_odometry_lags_on_the_20hz_grid():
    """odom_lag_s 0.05: the odometry at t is the true pose of t - 0.05 (stamped so), 20 Hz samples."""
    v, w = 0.15, 0.9
    lag = BatchSim(pillar_world([]), 1, SimConfig(odom_lag_s=0.05, kernel_dispatch="serial"), seed=0)
    lag.x[0] = lag.y[0] = lag.yaw[0] = 0.0
    for _ in range(3):
        lag.step_velocity(v, w, 0.2)
    now = float(lag.clock[0])
    assert now == pytest.approx(0.6)
    assert lag.odom_stamp()[0] == pytest.approx(0.55, abs=1e-9)
    np.testing.assert_allclose(lag.odom_pose()[0], arc(0, 0, 0, v, w, 0.55), atol=1e-9)
    stamps, poses = lag.odometry(window_s=0.3)
    np.testing.assert_allclose(stamps[0], [0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55], atol=1e-9)
    for s, p in zip(stamps[0], poses[0]):
        np.testing.assert_allclose(p, arc(0, 0, 0, v, w, s), atol=1e-9)
    # before the episode the robot stood at its start pose
    stamps, poses = lag.odometry(window_s=1.0)
    assert stamps[0, 0] == pytest.approx(-0.45)
    np.testing.assert_allclose(poses[0, :10], 0.0, atol=1e-12)
    # the true pose is not lagged
    np.testing.assert_allclose([lag.x[0], lag.y[0], lag.yaw[0]], arc(0, 0, 0, v, w, 0.6), atol=1e-9)


def test_the_state_uses_the_odometry_pose_and_rewards_the_truth():
    world = pillar_world([])
    cfg = dict(kernel_dispatch="serial", lidar_noise_sigma_m=0.0)
    lag = BatchSim(world, 2, SimConfig(odom_lag_s=0.05, **cfg), seed=0)
    ref = BatchSim(world, 2, SimConfig(**cfg), seed=0)
    for s in (lag, ref):
        s.x[:], s.y[:], s.yaw[:] = 0.0, 0.0, 0.0
        s.set_goal([0, 1], 2.0, 1.0)
        s.step_velocity(0.15, 1.0, 0.2)
    obs = lag.observe()
    np.testing.assert_allclose(lag.last_goal_distance, ref.goal_distance_heading()[0])  # the truth
    back = BatchSim(world, 2, SimConfig(**cfg), seed=0)  # the pose of 0.05 s ago
    back.x[:], back.y[:], back.yaw[:] = 0.0, 0.0, 0.0
    back.set_goal([0, 1], 2.0, 1.0)
    back.step_velocity(0.15, 1.0, 0.15)
    nb = lag.contract.state.num_beams
    np.testing.assert_allclose(obs[:, nb:], back.observe()[:, nb:], atol=1e-6)
    assert not np.allclose(obs[:, nb:], ref.observe()[:, nb:], atol=1e-4)
    np.testing.assert_allclose(lag.observe_rows([1])[:, nb:], obs[1:, nb:], atol=1e-6)


def test_defaults_keep_no_motion_record_and_the_pose_now():
    sim = BatchSim(pillar_world([]), 2, SimConfig(), seed=0)
    assert not sim.config.timed and sim._rec.shape[1] == 1
    sim.step_velocity(0.1, 0.5, 0.2)
    np.testing.assert_array_equal(sim.odom_pose(), np.stack([sim.x, sim.y, sim.yaw], axis=1))
    np.testing.assert_array_equal(sim.scan_stamp(), sim.clock)
    assert sim.scan_timing() == (0.0, 0.0)


def test_state_round_trip_keeps_the_motion_record():
    sim = sim_of(pillar_world(), lidar_rotating=True, odom_lag_s=0.05)
    sim.step_velocity(0.1, 1.5, 0.2)
    st = sim.get_state()
    a = sim.scan()
    sim.step_velocity(0.1, -1.5, 0.2)
    sim.set_state(st)
    np.testing.assert_array_equal(sim.scan(), a)


def test_bad_timing_options_are_refused():
    for bad in (dict(odom_lag_s=-0.01), dict(lidar_scan_time_s=0.0), dict(odom_rate_hz=0.0),
                dict(lidar_rotating=1)):
        with pytest.raises(ValueError, match="SimConfig"):
            SimConfig(**bad)
