"""Kinematics, sub-stepping (no tunnelling) and collisions."""

import math

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.worlds import GoalRule, World, stage_world

RULE = GoalRule("uniform", low=-0.5, high=0.5)


def world_with(circles=(), segments=()):
    seg = np.asarray(segments, float).reshape(-1, 4)
    return World("t", seg, np.zeros(len(seg), bool), np.asarray(circles, float).reshape(-1, 3), (),
                 (-10, 10, -10, 10), (0.0, 0.0, 0.0), RULE)


def test_unicycle_straight_and_arc():
    sim = BatchSim(world_with(), 2, seed=0)
    sim.x[:] = 0.0
    sim.y[:] = 0.0
    sim.yaw[:] = 0.0
    sim.step_velocity(np.array([0.15, 0.2]), np.array([0.0, 1.0]), dt=2.0)
    assert sim.x[0] == pytest.approx(0.3) and sim.y[0] == pytest.approx(0.0)
    # arc of radius v/w = 0.2 for 2 rad
    assert sim.x[1] == pytest.approx(0.2 * math.sin(2.0), abs=1e-9)
    assert sim.y[1] == pytest.approx(0.2 * (1 - math.cos(2.0)), abs=1e-9)
    assert sim.yaw[1] == pytest.approx(2.0)
    assert sim.path_length[1] == pytest.approx(0.4, rel=1e-3)
    assert not sim.collided.any()


@pytest.mark.parametrize("speed", [0.15, 0.5, 3.0, 10.0])
def test_no_tunnelling_through_cylinder(speed):
    """A 0.105 m robot driving at a 0.15 m cylinder stops at contact, however fast."""
    c = PolicyContract()
    r = c.robot["radius_m"]
    sim = BatchSim(world_with(circles=[(1.0, 0.0, 0.15)]), 1, seed=0)
    sim.x[:], sim.y[:], sim.yaw[:] = 0.0, 0.0, 0.0
    hit = False
    for _ in range(int(3.0 / (speed * c.control_period_s)) + 2):
        if sim.step_velocity(speed, 0.0)[0]:
            hit = True
            break
    assert hit
    gap = 1.0 - sim.x[0] - (r + 0.15)
    assert 0.0 <= gap <= SimConfig().substep_max_m + 1e-9


def test_fast_single_step_would_tunnel_without_substeps():
    """One control step at 3 m/s moves 0.6 m > 2*(0.105+0.15): sub-steps catch the contact."""
    sim = BatchSim(world_with(circles=[(0.4, 0.0, 0.15)]), 1, seed=0)
    sim.x[:], sim.y[:], sim.yaw[:] = 0.0, 0.0, 0.0
    assert sim.substeps(np.array([3.0]), np.array([0.2]))[0] >= 60
    assert sim.step_velocity(3.0, 0.0)[0]
    assert sim.x[0] < 0.4 - 0.255 + 1e-9


def test_passing_beside_does_not_collide():
    sim = BatchSim(world_with(circles=[(1.0, 0.3, 0.15)]), 1, seed=0)
    sim.x[:], sim.y[:], sim.yaw[:] = 0.0, 0.0, 0.0
    for _ in range(20):
        assert not sim.step_velocity(1.0, 0.0)[0]
    assert sim.x[0] > 3.0


def test_wall_collision_stage1():
    sim = BatchSim(stage_world(1), 1, seed=0)
    sim.x[:], sim.y[:], sim.yaw[:] = 0.0, 0.0, 0.0
    for _ in range(200):
        if sim.step_velocity(0.15, 0.0)[0]:
            break
    assert sim.collided[0]
    assert sim.x[0] == pytest.approx(1.85 - 0.105, abs=0.011)


def test_moving_obstacle_hits_stationary_robot():
    w = stage_world(3)
    sim = BatchSim(w, 1, seed=0)
    # park the robot on the ring the rotating cylinders sweep (radius 0.6*sqrt(2))
    ring = 0.6 * math.sqrt(2)
    sim.x[:], sim.y[:], sim.t[:] = ring * math.cos(math.pi / 4 + 0.3), ring * math.sin(math.pi / 4 + 0.3), 0.0
    hit = False
    for _ in range(10):
        if sim.step_velocity(0.0, 0.0)[0]:
            hit = True
            break
    assert hit


def test_stage3_and_stage4_obstacle_motion():
    w3 = stage_world(3)
    p0 = w3.moving_positions(0.0)
    p1 = w3.moving_positions(1.0)
    np.testing.assert_allclose(np.hypot(*p1.T), np.hypot(*p0.T))
    a0 = np.arctan2(p0[:, 1], p0[:, 0])
    a1 = np.arctan2(p1[:, 1], p1[:, 0])
    np.testing.assert_allclose(np.mod(a1 - a0, 2 * np.pi), 0.5)
    w4 = stage_world(4)
    q = w4.moving_positions(np.array([0.0, 0.01]))
    speed = np.hypot(*(q[1] - q[0]).T) / 0.01
    np.testing.assert_allclose(speed, 0.1, rtol=1e-6)
    np.testing.assert_allclose(q[0], [[2, 2], [-2, -2]])
    # numba kernel agrees with the numpy positions
    from tb3nav.sim import kernels

    k, par, rad, wp, cum = w4.packed_moving()
    for tt in (0.0, 7.3, 55.5, 123.4):
        ref = w4.moving_positions(tt)
        for j in range(2):
            np.testing.assert_allclose(kernels.moving_xy(j, tt, k, par, wp, cum), ref[j], atol=1e-9)


def test_robot_radius_from_contract_model():
    from tb3nav.core.contract import ROBOT_MODELS

    for model in ("burger", "waffle"):
        c = PolicyContract(robot_model=model)
        sim = BatchSim(world_with(circles=[(1.0, 0.0, 0.15)]), 1, SimConfig(contract=c), seed=0)
        sim.x[:], sim.y[:], sim.yaw[:] = 0.0, 0.0, 0.0
        while not sim.step_velocity(0.5, 0.0)[0]:
            pass
        gap = 1.0 - sim.x[0] - (ROBOT_MODELS[model]["radius_m"] + 0.15)
        assert 0.0 <= gap <= 0.011
        assert sim.lidar_x_m == ROBOT_MODELS[model]["lidar_x_m"]
