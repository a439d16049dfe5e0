"""Duck-typed message conversions, checked with rosbags' ROS 2 Jazzy message classes."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tb3nav.runtime import messages
from tb3nav.runtime.controller import Controller, Status
from tb3nav.core.scan import ScanGeometry


def test_laserscan_lds01(ros_msgs):
    ranges = np.linspace(0.2, 3.0, 360, dtype=np.float32)
    scan = messages.scan_from_laserscan(ros_msgs.laserscan(ranges, t=12.25, angle_max=2 * math.pi - 2 * math.pi / 360))
    assert scan.ranges.dtype == np.float32 and scan.ranges.shape == (360,)
    np.testing.assert_array_equal(scan.ranges, ranges)
    g = scan.geometry
    assert isinstance(g, ScanGeometry) and g.num_ranges == 360 and g.angle_min == 0.0
    assert g.angle_increment == pytest.approx(2 * math.pi / 360) and (g.range_min, g.range_max) == (0.12, 3.5)
    assert scan.stamp == pytest.approx(12.25) and scan.frame_id == "base_scan"


def test_laserscan_from_python_lists_like_rclpy_arrays(ros_msgs):
    import array

    msg = ros_msgs.laserscan(np.ones(360))
    msg.ranges = array.array("f", [1.0] * 360)  # rclpy gives array.array('f')
    assert messages.scan_from_laserscan(msg).ranges.shape == (360,)


def test_odometry_yaw_and_frames(ros_msgs):
    o = messages.odom_from_odometry(ros_msgs.odometry(1.0, -2.0, 0.7, t=3.5))
    assert (o.x, o.y) == (1.0, -2.0) and o.yaw == pytest.approx(0.7)
    assert o.stamp == pytest.approx(3.5) and o.frame_id == "odom" and o.child_frame_id == "base_footprint"
    # non-unit quaternion: normalised
    o = messages.odom_from_odometry(ros_msgs.odometry(0, 0, 0, quat=(0.0, 0.0, 2 * math.sin(0.3), 2 * math.cos(0.3))))
    assert o.yaw == pytest.approx(0.6)


def test_pose_stamped_goal(ros_msgs):
    g = messages.goal_from_pose_stamped(ros_msgs.pose_stamped(1.5, 0.5, frame="map", t=1.0))
    assert g == (1.5, 0.5, "map", 1.0)


def test_twist_and_twist_stamped_serialise(ros_msgs):
    classes = messages.MessageClasses.from_typestore(ros_msgs.ts)
    tw = messages.command_to_twist(0.15, -0.75, classes)
    assert (tw.linear.x, tw.angular.z, tw.linear.y, tw.angular.x) == (0.15, -0.75, 0.0, 0.0)
    raw = ros_msgs.ts.serialize_cdr(tw, "geometry_msgs/msg/Twist")
    assert ros_msgs.ts.deserialize_cdr(raw, "geometry_msgs/msg/Twist").angular.z == -0.75
    ts = messages.command_to_twist_stamped(0.1, 0.2, 1234.5678, "base_footprint", classes)
    back = ros_msgs.ts.deserialize_cdr(ros_msgs.ts.serialize_cdr(ts, "geometry_msgs/msg/TwistStamped"),
                                       "geometry_msgs/msg/TwistStamped")
    assert back.header.stamp.sec == 1234 and back.header.stamp.nanosec == 567800000
    assert back.header.frame_id == "base_footprint" and back.twist.linear.x == 0.1
    nan = messages.command_to_twist(float("nan"), float("inf"), classes)
    assert (nan.linear.x, nan.angular.z) == (0.0, 0.0)  # never NaN on the wire


def test_status_string(ros_msgs, fake_policy):
    classes = messages.MessageClasses.from_typestore(ros_msgs.ts)
    status = Controller(fake_policy()).status
    s = messages.status_to_string(status, classes)
    assert json.loads(s.data)["state"] == "idle"
    ros_msgs.ts.serialize_cdr(s, "std_msgs/msg/String")
    st = Status(state="driving", distance_m=float("nan"))
    assert json.loads(messages.status_to_json(st))["distance_m"] is None


def test_stamp_helpers():
    assert messages.seconds_to_sec_nanosec(1.5) == (1, 500_000_000)
    assert messages.seconds_to_sec_nanosec(-0.25) == (-1, 750_000_000)
    with pytest.raises(ValueError, match="stamp"):
        messages.seconds_to_sec_nanosec(float("nan"))
    assert messages.normalize_frame("/odom") == "odom"


def test_controller_handles_rosbags_messages_end_to_end(ros_msgs, fake_policy):
    c = Controller(fake_policy())
    assert c.handle_goal_pose(ros_msgs.pose_stamped(1.0, 1.0, frame="odom")) is None
    assert c.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=1.0)) is None
    out = c.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.0), t=1.1))
    assert out.status.state == "driving" and out.command.angular_rad_s > 0
