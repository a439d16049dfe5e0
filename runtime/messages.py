"""Duck-typed conversions between ROS 2 messages and the controller's inputs and outputs.

Pure: attribute access only, no ROS import; the same functions read rclpy messages (the node)
and rosbags' classes (the Zenoh bridge). Messages to build (Twist, TwistStamped, String) come
from the adapter's :class:`MessageClasses`. Every ``*_from_*`` raises ``ValueError`` naming the
field of an unusable message, so the caller logs it and publishes a zero command."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from tb3nav.core.scan import ScanGeometry, laserscan_arrays
from tb3nav.core.state import yaw_from_quaternion


class ScanInput(NamedTuple):
    """A LaserScan as the controller reads it: ranges (m, float32), geometry, stamp (s)."""

    ranges: np.ndarray
    geometry: ScanGeometry
    stamp: float
    frame_id: str


class OdomInput(NamedTuple):
    """An Odometry pose in its header frame (odom): x, y (m), yaw (rad), stamp (s)."""

    x: float
    y: float
    yaw: float
    stamp: float
    frame_id: str
    child_frame_id: str


class GoalInput(NamedTuple):
    """A goal position (m) in ``frame_id`` (orientation is ignored), stamp (s)."""

    x: float
    y: float
    frame_id: str
    stamp: float


def stamp_to_seconds(stamp: Any) -> float:
    """builtin_interfaces/Time (``sec``, ``nanosec``) -> seconds (float)."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def seconds_to_sec_nanosec(t: float) -> tuple[int, int]:
    """Seconds -> (sec, nanosec) with 0 <= nanosec < 1e9 (floor, so negatives work)."""
    if not math.isfinite(t):
        raise ValueError(f"stamp: must be finite, got {t}")
    ns = int(round(t * 1e9))
    sec, nanosec = divmod(ns, 1_000_000_000)
    return int(sec), int(nanosec)


def _frame(frame_id: Any) -> str:
    return str(frame_id or "")


def normalize_frame(frame_id: str) -> str:
    """Frame id without a leading '/' (ROS 1 style ids appear in recordings)."""
    return frame_id[1:] if frame_id.startswith("/") else frame_id


def scan_from_laserscan(msg: Any) -> ScanInput:
    """sensor_msgs/LaserScan -> :class:`ScanInput`; ValueError naming the bad field.

    The geometry is checked against ``len(ranges)``; a clockwise scan is reversed (``laserscan_arrays``).
    Range values are not judged here: 0.0/NaN/inf/out-of-limits are "no return" for the
    reducer's cleaning rule.
    """
    ranges = np.asarray(msg.ranges, dtype=np.float32)
    if ranges.ndim != 1:
        raise ValueError(f"scan ranges: expected a 1-D sequence, got shape {ranges.shape}")
    ranges, geometry = laserscan_arrays(
        ranges, msg.angle_min, msg.angle_max, msg.angle_increment, msg.range_min, msg.range_max,
        float(getattr(msg, "time_increment", 0.0) or 0.0), float(getattr(msg, "scan_time", 0.0) or 0.0))
    return ScanInput(ranges, geometry, stamp_to_seconds(msg.header.stamp), _frame(msg.header.frame_id))


def odom_from_odometry(msg: Any) -> OdomInput:
    """nav_msgs/Odometry -> :class:`OdomInput`; ValueError for a NaN position or a bad quaternion.

    A non-unit quaternion is normalised (``yaw_from_quaternion``); a NaN or ~zero one is refused.
    """
    p = msg.pose.pose.position
    q = msg.pose.pose.orientation
    x, y = float(p.x), float(p.y)
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"odom position: must be finite, got ({x}, {y})")
    yaw = yaw_from_quaternion(q.x, q.y, q.z, q.w)
    return OdomInput(x, y, yaw, stamp_to_seconds(msg.header.stamp), _frame(msg.header.frame_id),
                     _frame(msg.child_frame_id))


def goal_from_pose_stamped(msg: Any) -> GoalInput:
    """geometry_msgs/PoseStamped -> :class:`GoalInput`; ValueError for a non-finite position.

    The frame is returned, not judged: the controller accepts only its odom frame.
    """
    p = msg.pose.position
    x, y = float(p.x), float(p.y)
    for name, v in (("x", x), ("y", y)):
        if not math.isfinite(v):
            raise ValueError(f"goal_pose position.{name}: must be finite, got {v}")
    return GoalInput(x, y, _frame(msg.header.frame_id), stamp_to_seconds(msg.header.stamp))


@dataclass(frozen=True)
class MessageClasses:
    """The message classes an adapter builds outgoing messages with.

    Both rclpy and rosbags classes accept keyword construction with all fields, which is the
    only way they are built here.
    """

    Twist: Any
    TwistStamped: Any
    Vector3: Any
    Header: Any
    Time: Any
    String: Any

    @classmethod
    def from_typestore(cls, typestore: Any) -> "MessageClasses":
        """From a rosbags typestore (``get_typestore(Stores.ROS2_JAZZY)``), by type name."""
        t = typestore.types
        return cls(
            Twist=t["geometry_msgs/msg/Twist"],
            TwistStamped=t["geometry_msgs/msg/TwistStamped"],
            Vector3=t["geometry_msgs/msg/Vector3"],
            Header=t["std_msgs/msg/Header"],
            Time=t["builtin_interfaces/msg/Time"],
            String=t["std_msgs/msg/String"],
        )

    @classmethod
    def from_rclpy(cls) -> "MessageClasses":
        """From the ROS 2 Python message packages (needs a sourced ROS 2 install)."""
        from builtin_interfaces.msg import Time  # noqa: PLC0415 (ROS only on the robot)
        from geometry_msgs.msg import Twist, TwistStamped, Vector3  # noqa: PLC0415
        from std_msgs.msg import Header, String  # noqa: PLC0415

        return cls(Twist=Twist, TwistStamped=TwistStamped, Vector3=Vector3, Header=Header, Time=Time,
                   String=String)


def _finite(v: float) -> float:
    v = float(v)
    return v if math.isfinite(v) else 0.0


def command_to_twist(linear_m_s: float, angular_rad_s: float, classes: MessageClasses) -> Any:
    """geometry_msgs/Twist with linear.x and angular.z set (others 0); non-finite -> 0."""
    v = classes.Vector3
    return classes.Twist(
        linear=v(x=_finite(linear_m_s), y=0.0, z=0.0),
        angular=v(x=0.0, y=0.0, z=_finite(angular_rad_s)),
    )


def command_to_twist_stamped(
    linear_m_s: float, angular_rad_s: float, stamp_s: float, frame_id: str, classes: MessageClasses
) -> Any:
    """geometry_msgs/TwistStamped (header stamp ``stamp_s``, ``frame_id``)."""
    sec, nanosec = seconds_to_sec_nanosec(stamp_s)
    header = classes.Header(stamp=classes.Time(sec=sec, nanosec=nanosec), frame_id=str(frame_id))
    return classes.TwistStamped(header=header, twist=command_to_twist(linear_m_s, angular_rad_s, classes))


def status_to_json(status: Any) -> str:
    """A status (anything with ``to_dict()``, or a dict) as compact, strict JSON."""
    d = status.to_dict() if hasattr(status, "to_dict") else status
    return json.dumps(d, separators=(",", ":"), allow_nan=False, sort_keys=True)


def status_to_string(status: Any, classes: MessageClasses) -> Any:
    """std_msgs/String whose ``data`` is the status JSON."""
    return classes.String(data=status_to_json(status))
