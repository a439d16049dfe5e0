"""The mock robot publishes what a TurtleBot3 Jazzy bringup publishes (checked on the wire)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tb3nav.bridge import builders, codec, wire
from tb3nav.bridge.mock_robot import MockRobot, MockRobotConfig, firmware_command
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.core.contract import ROBOT_MODELS
from tb3nav.runtime.messages import scan_from_laserscan
from tb3nav.core.scan import ScanGeometry


def test_firmware_command() -> None:
    lim = ROBOT_MODELS["burger"]
    mv, mw = lim["max_linear_m_s"], lim["max_angular_rad_s"]
    assert firmware_command(0.157, -0.759, mv, mw) == (0.15, -0.75)   # truncated to 0.01 steps
    assert firmware_command(1.0, -9.0, mv, mw) == (mv, -mw)          # clamped to the model's limits
    assert firmware_command(float("nan"), float("inf"), mv, mw) == (0.0, 0.0)
    assert firmware_command(0.15, 1.5, mv, mw) == (0.15, 1.5)


@pytest.fixture
def robot_and_listener(session_pair, request):
    a, b = session_pair
    cfg = getattr(request, "param", MockRobotConfig())
    rnode = ZenohNode(a, "tb3_mock_robot", "/tb3_0")
    robot = MockRobot(rnode, cfg)
    lnode = ZenohNode(b, "listener", "/tb3_0")
    subs = {name: lnode.create_subscription(name, t, depth=10_000) for name, t in (
        ("scan", codec.LASER_SCAN), ("odom", codec.ODOMETRY), ("mock_robot/status", codec.STRING),
        ("/clock", codec.CLOCK))}
    cmd_type = codec.TWIST_STAMPED if cfg.cmd_vel == "stamped" else codec.TWIST
    cmd_pub = lnode.create_publisher("cmd_vel", cmd_type)
    goal_pub = lnode.create_publisher("goal_pose", codec.POSE_STAMPED)
    import time

    time.sleep(0.3)
    yield robot, lnode, subs, cmd_pub, goal_pub
    rnode.close()
    lnode.close()


def _run(robot: MockRobot, sim_s: float) -> None:
    for _ in range(int(round(sim_s / robot.config.physics_dt_s))):
        robot.step()


def _collect(node: ZenohNode, wait: float = 0.5) -> dict[str, list]:
    import time

    out: dict[str, list] = {}
    end = time.monotonic() + wait
    while time.monotonic() < end:
        for r in node.poll(0.05):
            out.setdefault(r.topic, []).append(r.msg)
    return out


def test_lds01_scan_odom_clock_rates_and_format(robot_and_listener) -> None:
    robot, lnode, subs, _, _ = robot_and_listener
    _run(robot, 2.0)
    got = _collect(lnode)
    scans, odoms, clocks = got["/tb3_0/scan"], got["/tb3_0/odom"], got["/clock"]
    # 5 Hz, 20 Hz, 20 Hz of sim time (the first at the first step)
    assert len(scans) in (10, 11) and len(odoms) in (40, 41) and len(clocks) in (40, 41)
    s = scans[-1]
    lds = ScanGeometry.lds01()
    assert s.header.frame_id == "base_scan" and s.angle_min == 0.0 and len(s.ranges) == 360
    assert math.isclose(s.angle_increment, 2 * math.pi / 360, rel_tol=1e-6)
    assert math.isclose(s.angle_max, 2 * math.pi - 2 * math.pi / 360, rel_tol=1e-6)
    assert (s.range_min, s.range_max) == pytest.approx((lds.range_min, lds.range_max))
    r = np.asarray(s.ranges)
    assert np.all(np.isfinite(r)) and np.all((r == 0.0) | ((r >= 0.12) & (r <= 3.5)))
    assert r[0] > 1.5  # stage 1 from the origin: the +x wall at 1.85 m (lidar 0.032 m behind)
    assert len(s.intensities) == 360 and s.scan_time == 0.0 and s.time_increment == 0.0  # instantaneous
    assert codec.stamp_to_sec(s.header.stamp) == pytest.approx(2.0, abs=0.21)
    o = odoms[-1]
    assert o.header.frame_id == "odom" and o.child_frame_id == "base_footprint"
    assert codec.stamp_to_sec(clocks[-1].clock) == pytest.approx(2.0, abs=0.051)
    scan_from_laserscan(s)  # the runtime's own conversion accepts it


@pytest.mark.parametrize("robot_and_listener", [MockRobotConfig(lidar="lds02", seed=5)], indirect=True)
def test_lds02_scans_vary(robot_and_listener) -> None:
    robot, lnode, *_ = robot_and_listener
    _run(robot, 2.0)
    scans = _collect(lnode)["/tb3_0/scan"]
    counts = {len(s.ranges) for s in scans}
    assert len(counts) > 1 and all(370 <= c <= 400 for c in counts)
    for s in scans:
        assert (s.range_min, s.range_max) == (0.0, 100.0)
        assert abs(s.angle_min) < 0.05 and abs(s.angle_max - 2 * math.pi) < 0.05
        r = np.asarray(s.ranges)
        assert not np.any(r == 0.0) and np.all(np.isnan(r) | (r > 0))
        scan_from_laserscan(s)
    assert len({s.angle_min for s in scans}) > 1


@pytest.mark.parametrize("robot_and_listener", [MockRobotConfig(cmd_vel="twist")], indirect=True)
def test_cmd_vel_held_truncated_and_goal_events(robot_and_listener, wait_until) -> None:
    robot, lnode, subs, cmd_pub, goal_pub = robot_and_listener
    goal_pub.publish(builders.pose_stamped(0.6, 0.0, 0.0, "odom"))
    cmd_pub.publish(builders.twist_msg(0.159, 0.0))
    assert wait_until(lambda: robot.cmd_sub.received == 1 and robot.goal_sub.received == 1)
    _run(robot, 0.02)
    assert (robot.v, robot.w) == (0.15, 0.0)
    _run(robot, 6.0)  # no new command: held (no timeout), the robot drives through the goal
    assert robot.v == 0.15 and robot.goals_reached == 1
    statuses = [json.loads(m.data) for m in _collect(lnode)["/tb3_0/mock_robot/status"]]
    events = [e for st in statuses for e in st["events"]]
    kinds = [e["type"] for e in events]
    assert kinds[:2] == ["goal_set", "reached"]
    reached = events[1]
    assert reached["goal"] == [0.6, 0.0] and 0.6 / 0.15 - 2 < reached["time_s"] < 0.6 / 0.15
    # ... and on into the wall at 1.85 m: one collision event, the robot stops at contact
    _run(robot, 12.0)
    assert robot.collisions == 1 and robot.in_contact
    x, _, _ = robot.pose()
    assert x == pytest.approx(1.85 - robot.sim.radius_m, abs=0.02)
    statuses = [json.loads(m.data) for m in _collect(lnode)["/tb3_0/mock_robot/status"]]
    assert statuses[-1]["collisions"] == 1
    assert any(e["type"] == "collision" for st in statuses for e in st["events"])
    # in contact it can still turn in place (wheels slip), then drive away
    cmd_pub.publish(builders.twist_msg(0.15, 1.5))
    assert wait_until(lambda: robot.cmd_sub.received == 2)
    _, _, yaw0 = robot.pose()
    _run(robot, 2.0)
    x1, _, yaw1 = robot.pose()
    assert abs(yaw1 - yaw0) > 2.5 and x1 <= x + 0.01
    cmd_pub.publish(builders.twist_msg(0.15, 0.0))
    assert wait_until(lambda: robot.cmd_sub.received == 3)
    _run(robot, 1.0)
    assert not robot.in_contact and robot.pose()[0] < x1 - 0.1


def test_config_errors() -> None:
    with pytest.raises(ValueError, match="rate_factor"):
        MockRobotConfig(rate_factor=0)
    with pytest.raises(ValueError, match="lidar"):
        MockRobotConfig(lidar="lds03")
    with pytest.raises(ValueError, match="odom_lag_s"):
        MockRobotConfig(odom_lag_s=-0.05)


def test_timing_flags_of_the_cli() -> None:
    import argparse

    from tb3nav.bridge.cli_mock import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    a = p.parse_args(["--lidar-rotating", "--odom-lag-ms", "50"])
    assert a.lidar_rotating is True and a.odom_lag_ms == 50.0
    a = p.parse_args([])
    assert a.lidar_rotating is False and a.odom_lag_ms == 0.0
    with pytest.raises(ValueError, match="lidar_noise_sigma_m"):
        MockRobotConfig(lidar_noise_sigma_m=-0.01)


def test_wire_qos_of_robot_topics(robot_and_listener) -> None:
    robot, *_ = robot_and_listener
    assert robot.scan_pub.qos == wire.SENSOR_QOS and not robot.scan_pub.qos.reliable
    assert robot.odom_pub.qos.reliable and robot.cmd_sub.qos.reliable
    assert robot.scan_pub.key.startswith("0/tb3_0/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_")
    assert robot.clock_pub.key.startswith("0/clock/rosgraph_msgs::msg::dds_::Clock_/RIHS01_")


def test_nav2_map_world(session_pair) -> None:
    """--world FILE: a Nav2 map (the shipped example) instead of a stage."""
    from pathlib import Path

    import tb3nav.sim

    yaml_path = Path(tb3nav.sim.__file__).resolve().parent / "maps" / "plaza.yaml"
    if not yaml_path.is_file():
        pytest.skip(f"{yaml_path} not present")
    a, _ = session_pair
    node = ZenohNode(a, "map_robot")
    try:
        robot = MockRobot(node, MockRobotConfig(world_yaml=str(yaml_path)))
        assert robot.world.grid is not None
        _run(robot, 0.5)
        scan = robot.make_scan()
        assert len(scan.ranges) == 360 and np.any(np.asarray(scan.ranges) > 0)
        assert robot.scans_published >= 2 and robot.collisions == 0
    finally:
        node.close()


def test_world_file_movers_start_at_their_first_waypoint_and_noise_0_is_bit_identical(session_pair,
                                                                                    tmp_path) -> None:
    """--world FILE with a ``moving:`` list: the person stands 1 m ahead at sim time 0 and has
    walked off sideways 1 s later; with --lidar-noise 0, scans of a still robot in a still world
    are bit-identical (with the default noise they differ)."""
    from tb3nav.bridge.cli_mock import add_arguments
    from tb3nav.sim.nav2map import FREE, OCCUPIED, write_nav2_map
    from tb3nav.sim.worlds import MovingCircle

    import argparse

    p = argparse.ArgumentParser()
    add_arguments(p)
    assert p.parse_args([]).lidar_noise is None and p.parse_args(["--lidar-noise", "0"]).lidar_noise == 0.0
    state = np.full((100, 100), FREE, np.uint8)
    state[0, :] = state[-1, :] = state[:, 0] = state[:, -1] = OCCUPIED
    person = MovingCircle(0.2, "loop", waypoints=((1.0, 0.0), (1.0, 6.0)), speed=1.0)
    yaml_path = write_nav2_map(tmp_path / "hall.yaml", state, 0.05, (-2.5, -2.5, 0.0), moving=(person,))
    a, _ = session_pair
    node = ZenohNode(a, "world_robot")
    try:
        robot = MockRobot(node, MockRobotConfig(world_yaml=str(yaml_path), start=(0.0, 0.0, 0.0),
                                                lidar_noise_sigma_m=0.0, lockstep_s=0.0, seed=5))
        first = np.asarray(robot.make_scan().ranges)
        assert first[0] == pytest.approx(1.0 + 0.032 - 0.2, abs=1e-5)  # the lidar is 0.032 m behind the centre
        assert np.array_equal(first[90:270], np.asarray(robot.make_scan().ranges)[90:270])
        _run(robot, 1.0)
        later = np.asarray(robot.make_scan().ranges)
        assert later[0] == pytest.approx(2.45 + 0.032, abs=1e-5)  # gone: the hall's wall
        assert np.array_equal(first[90:270], later[90:270])  # behind the robot nothing moved: bit-identical
        noisy = MockRobot(node, MockRobotConfig(world_yaml=str(yaml_path), start=(0.0, 0.0, 0.0), lockstep_s=0.0))
        assert not np.array_equal(np.asarray(noisy.make_scan().ranges), np.asarray(noisy.make_scan().ranges))
    finally:
        node.close()


TIMED = MockRobotConfig(lidar_rotating=True, odom_lag_s=0.05, lidar_noise_sigma_m=0.0, lockstep_s=0.0)


@pytest.mark.parametrize("robot_and_listener", [MockRobotConfig(lidar_noise_sigma_m=0.0, lockstep_s=0.0), TIMED],
                         indirect=True)
def test_lidar_and_odometry_timing(robot_and_listener) -> None:
    """Turning in place at 1.5 rad/s: a rotating lidar's LaserScan is stamped at its revolution's
    start with time_increment = scan_time / n, and its ray i is what a single ray cast from the
    pose of stamp + (n - 1 - i) * time_increment returns (the LDS driver's order); lagged
    odometry is stamped at its pose's true time, published odom_lag_s later. Without the options:
    every ray from the pose now, time_increment and scan_time 0, odometry of now."""
    from tb3nav.sim.sim_config import SimConfig
    from tb3nav.sim.batch_sim import BatchSim

    robot, lnode, *_ = robot_and_listener
    cfg = robot.config
    w = 1.5
    robot.v, robot.w = 0.0, w  # from the first physics step on: yaw(t) = 1.5 t at the stage 1 origin
    _run(robot, 1.0)
    got = _collect(lnode)
    scans, odoms = got["/tb3_0/scan"], got["/tb3_0/odom"]
    ref = BatchSim(robot.world, 1, SimConfig(lidar_noise_sigma_m=0.0), seed=0)
    x0, y0, _ = robot.path[0]
    ref.x[0], ref.y[0] = x0, y0
    period = 1.0 / cfg.scan_hz
    for s in scans[2:]:
        stamp, n = codec.stamp_to_sec(s.header.stamp), len(s.ranges)
        if cfg.lidar_rotating:
            assert s.scan_time == pytest.approx(period) and s.time_increment == pytest.approx(period / n, rel=1e-6)
        else:  # all rays at the stamp: no timing claimed
            assert s.scan_time == 0.0 and s.time_increment == 0.0
        published = round(stamp + (period if cfg.lidar_rotating else 0.0), 6)  # a multiple of the period
        assert published == pytest.approx(round(published / period) * period, abs=1e-6)
        r = np.asarray(s.ranges, dtype=np.float64)
        for i in range(0, n, 7):
            ref.yaw[0] = w * (stamp + (n - 1 - i) * s.time_increment)
            one = ref.scan(np.array([s.angle_min + i * s.angle_increment]))[0, 0]
            assert r[i] == pytest.approx(one, abs=2e-5), i
    assert len(odoms) >= 15
    for o in odoms[1:]:
        stamp = codec.stamp_to_sec(o.header.stamp)
        q = o.pose.pose.orientation
        yaw = 2.0 * math.atan2(q.z, q.w)
        assert math.cos(yaw - w * stamp) == pytest.approx(1.0, abs=1e-9)  # the true pose at its stamp
        assert o.twist.twist.angular.z == pytest.approx(w)
    # published odom_lag_s after the stamp: the last one is stamped lag before the last due time
    last = codec.stamp_to_sec(odoms[-1].header.stamp)
    assert last == pytest.approx(1.0 - cfg.odom_lag_s, abs=1e-6)
