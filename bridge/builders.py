"""Build rosbags ROS 2 messages from plain values (the mock robot's and the demo's side).

Frames and units as in ROS: LaserScan in ``base_scan`` (rad, m), Odometry pose in ``odom``
with twist in ``base_footprint`` (m, rad, m/s, rad/s), stamps in seconds.
The robot side's conversions (LaserScan -> ranges + geometry, ...) live in
:mod:`tb3nav.runtime.messages` and are not repeated here.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tb3nav.bridge import codec
from tb3nav.bridge.codec import msg_class, sec_to_stamp


def header(stamp_s: float, frame_id: str) -> Any:
    return msg_class("std_msgs/msg/Header")(stamp=sec_to_stamp(stamp_s), frame_id=frame_id)


def laserscan(ranges: np.ndarray, angle_min: float, angle_increment: float, range_min: float,
              range_max: float, stamp_s: float, frame_id: str = "base_scan", scan_time: float = 0.0,
              intensities: np.ndarray | None = None, time_increment: float | None = None) -> Any:
    """sensor_msgs/LaserScan; ``angle_max = angle_min + (N - 1) * angle_increment``;
    ``time_increment`` (s between rays) None: ``scan_time / N``."""
    r = np.ascontiguousarray(ranges, dtype=np.float32)
    n = r.shape[0]
    inten = (np.zeros(n, np.float32) if intensities is None
             else np.ascontiguousarray(intensities, dtype=np.float32))
    return msg_class(codec.LASER_SCAN)(
        header=header(stamp_s, frame_id), angle_min=float(angle_min),
        angle_max=float(angle_min + (n - 1) * angle_increment), angle_increment=float(angle_increment),
        time_increment=(float(scan_time / n) if n else 0.0) if time_increment is None else float(time_increment),
        scan_time=float(scan_time),
        range_min=float(range_min), range_max=float(range_max), ranges=r, intensities=inten)


def quaternion_from_yaw(yaw: float) -> Any:
    return msg_class("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _vec3(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    return msg_class("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def odometry(x: float, y: float, yaw: float, v: float, w: float, stamp_s: float,
             frame_id: str = "odom", child_frame_id: str = "base_footprint") -> Any:
    """nav_msgs/Odometry: pose (odom frame), twist (child frame), zero covariances."""
    Pose = msg_class("geometry_msgs/msg/Pose")
    Point = msg_class("geometry_msgs/msg/Point")
    pose = msg_class("geometry_msgs/msg/PoseWithCovariance")(
        pose=Pose(position=Point(x=float(x), y=float(y), z=0.0), orientation=quaternion_from_yaw(yaw)),
        covariance=np.zeros(36, np.float64))
    twist = msg_class("geometry_msgs/msg/TwistWithCovariance")(
        twist=twist_msg(v, w), covariance=np.zeros(36, np.float64))
    return msg_class(codec.ODOMETRY)(header=header(stamp_s, frame_id), child_frame_id=child_frame_id,
                                     pose=pose, twist=twist)


def transform_stamped(parent: str, child: str, x: float, y: float, z: float, yaw: float, stamp_s: float) -> Any:
    """geometry_msgs/TransformStamped: ``child``'s pose in ``parent`` (m; rotation about z, rad)."""
    Transform = msg_class("geometry_msgs/msg/Transform")
    return msg_class("geometry_msgs/msg/TransformStamped")(
        header=header(stamp_s, parent), child_frame_id=child,
        transform=Transform(translation=_vec3(x, y, z), rotation=quaternion_from_yaw(yaw)))


def tf_message(transforms: list[Any]) -> Any:
    """tf2_msgs/TFMessage of TransformStamped messages (what /tf and /tf_static carry)."""
    return msg_class(codec.TF_MESSAGE)(transforms=list(transforms))


def twist_msg(v: float, w: float) -> Any:
    return msg_class(codec.TWIST)(linear=_vec3(v), angular=_vec3(0.0, 0.0, w))


def twist_stamped(v: float, w: float, stamp_s: float, frame_id: str = "") -> Any:
    return msg_class(codec.TWIST_STAMPED)(header=header(stamp_s, frame_id), twist=twist_msg(v, w))


def pose_stamped(x: float, y: float, stamp_s: float, frame_id: str = "odom", yaw: float = 0.0) -> Any:
    Pose = msg_class("geometry_msgs/msg/Pose")
    Point = msg_class("geometry_msgs/msg/Point")
    return msg_class(codec.POSE_STAMPED)(
        header=header(stamp_s, frame_id),
        pose=Pose(position=Point(x=float(x), y=float(y), z=0.0), orientation=quaternion_from_yaw(yaw)))


def string(data: str) -> Any:
    return msg_class(codec.STRING)(data=data)


def clock(t_s: float) -> Any:
    return msg_class(codec.CLOCK)(clock=sec_to_stamp(t_s))


def twist_of(msg: Any) -> tuple[float, float]:
    """(linear.x, angular.z) of a Twist or TwistStamped."""
    t = msg.twist if hasattr(msg, "twist") else msg
    return float(t.linear.x), float(t.angular.z)
