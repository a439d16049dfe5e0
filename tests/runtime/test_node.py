"""The ROS 2 node: parameter table (runtime.params), YAML configs, launch file, and the node live on rclpy."""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tb3nav.runtime import params
from tb3nav.core.contract import ROBOT_MODELS
from tb3nav.runtime.controller import ControllerConfig

RUNTIME = Path(__file__).resolve().parents[2] / "runtime"


def test_default_parameters_give_default_config():
    assert params.config_from_parameters({}) == ControllerConfig()


def test_collision_arc_and_its_old_name_guard_both_switch_it():
    assert params.config_from_parameters({}).safety.collision_arc is True
    for values in ({"collision_arc": False}, {"collision_guard": False}, {"collision_arc": True, "collision_guard": "false"}):
        assert params.config_from_parameters(values).safety.collision_arc is False, values
    assert params.config_from_parameters({"collision_arc": True, "collision_guard": True}).safety.collision_arc is True


def test_parameters_map_and_coerce():
    cfg = params.config_from_parameters({
        "robot_model": "waffle_pi", "stale_timeout_s": 1, "stop_distance_m": "0.2", "release_distance_m": 0.1,
        "max_linear_m_s": 0.1, "safety_enabled": "false", "goal_tolerance_m": 0.3, "odom_frame": "tb3_0/odom",
    })
    assert cfg.robot_model == "waffle_pi" and cfg.odom_frame == "tb3_0/odom" and cfg.goal_tolerance_m == 0.3
    s = cfg.safety
    assert (s.stale_timeout_s, s.stop_distance_m, s.max_linear_m_s, s.enabled) == (1.0, 0.2, 0.1, False)
    assert s.release_distance_m == 0.2  # never below the stop distance
    assert s.max_angular_rad_s is None  # 0 = the robot model's
    with pytest.raises(ValueError, match="unknown parameter"):
        params.config_from_parameters({"stale_timeout": 1.0})
    with pytest.raises(ValueError, match="stale_timeout_s"):
        params.config_from_parameters({"stale_timeout_s": "soon"})
    with pytest.raises(ValueError, match="robot_model"):
        params.config_from_parameters({"robot_model": "kobuki"})


@pytest.mark.parametrize("model", sorted(ROBOT_MODELS))
def test_yaml_config_per_robot_model(model):
    yaml = pytest.importorskip("yaml")
    doc = yaml.safe_load((RUNTIME / "config" / f"{model}.yaml").read_text())
    values = doc["/**/tb3nav"]["ros__parameters"]
    assert set(values) == set(params.PARAMETERS) - set(params.DEPRECATED)
    assert values["robot_model"] == model
    for k, v in values.items():
        if k != "robot_model":
            assert v == params.PARAMETERS[k] and type(v) is type(params.PARAMETERS[k]), k  # noqa: E721
    assert params.config_from_parameters(values).robot_model == model


# The launch files (Node actions, parameters, includes): tests/ros/test_launch.py.


# ---- the live node in this process (real rclpy, tb3nav[ros]; more in tests/ros) ----------
def test_live_node_drives_and_stops(fake_policy, ros_domain):
    import rclpy
    from geometry_msgs.msg import PoseStamped, TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String

    from tb3nav.runtime.rclpy_node import Tb3NavNode

    rclpy.init(args=["test", "--ros-args", "-r", "__ns:=/tb3_test"])
    try:
        tb = Tb3NavNode(fake_policy(), {"stale_timeout_s": 2.0})
        peer = rclpy.create_node("peer", namespace="/tb3_test")
        cmds, statuses = [], []
        peer.create_subscription(TwistStamped, "cmd_vel", cmds.append, 10)
        peer.create_subscription(String, "tb3nav/status", lambda m: statuses.append(json.loads(m.data)), 10)
        scan_pub = peer.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        odom_pub = peer.create_publisher(Odometry, "odom", 10)
        goal_pub = peer.create_publisher(PoseStamped, "goal_pose", 10)
        ex = SingleThreadedExecutor()
        ex.add_node(tb)
        ex.add_node(peer)

        def spin(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.02)

        spin(0.5)  # discovery
        goal = PoseStamped()
        goal.header.frame_id = "odom"
        goal.pose.position.x = 1.0
        goal_pub.publish(goal)
        for _ in range(10):
            now = peer.get_clock().now().to_msg()
            odom = Odometry()
            odom.header.stamp, odom.header.frame_id = now, "odom"
            odom.pose.pose.orientation.w = 1.0
            odom_pub.publish(odom)
            scan = LaserScan()
            scan.header.stamp, scan.header.frame_id = now, "base_scan"
            scan.angle_increment = 2 * math.pi / 360
            scan.angle_max = 2 * math.pi - scan.angle_increment
            scan.range_min, scan.range_max = 0.12, 3.5
            scan.ranges = np.full(360, 2.0, dtype=np.float32).tolist()
            scan_pub.publish(scan)
            spin(0.2)
        assert any(c.twist.linear.x > 0 for c in cmds), "the node drives"
        assert any(s["state"] == "driving" for s in statuses)
        tb.shutdown_zero("test")
        spin(0.5)
        assert cmds[-1].twist.linear.x == 0.0 and cmds[-1].twist.angular.z == 0.0
        ex.shutdown()
        tb.destroy_node()
        peer.destroy_node()
    finally:
        rclpy.shutdown()
