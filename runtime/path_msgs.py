"""nav_msgs/Path <-> (K, 2) points, duck-typed for rclpy and rosbags messages (no ROS import).

Reading (:func:`path_from_msg`) takes x, y of each pose (orientations and per-pose headers are
ignored; the path's own header gives frame and stamp). Building (:func:`path_to_msg`) needs the
message classes of the adapter (:class:`PathClasses`); each pose's yaw points along the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from tb3nav.runtime.messages import seconds_to_sec_nanosec, stamp_to_seconds


class PathInput(NamedTuple):
    """A path as the controller reads it: points (K, 2) m, header frame and stamp (s)."""

    points: np.ndarray
    frame_id: str
    stamp: float


def path_from_msg(msg: Any) -> PathInput:
    """nav_msgs/Path -> :class:`PathInput` (values not judged here: see ``check_path``)."""
    poses = list(msg.poses)
    pts = np.empty((len(poses), 2), dtype=np.float64)
    for i, ps in enumerate(poses):
        p = ps.pose.position
        pts[i, 0], pts[i, 1] = float(p.x), float(p.y)
    return PathInput(pts, str(msg.header.frame_id or ""), stamp_to_seconds(msg.header.stamp))


@dataclass(frozen=True)
class PathClasses:
    """Message classes to build a nav_msgs/Path with (rclpy's or a rosbags typestore's)."""

    Path: Any
    PoseStamped: Any
    Pose: Any
    Point: Any
    Quaternion: Any
    Header: Any
    Time: Any

    @classmethod
    def from_typestore(cls, typestore: Any) -> "PathClasses":
        t = typestore.types
        return cls(Path=t["nav_msgs/msg/Path"], PoseStamped=t["geometry_msgs/msg/PoseStamped"],
                   Pose=t["geometry_msgs/msg/Pose"], Point=t["geometry_msgs/msg/Point"],
                   Quaternion=t["geometry_msgs/msg/Quaternion"], Header=t["std_msgs/msg/Header"],
                   Time=t["builtin_interfaces/msg/Time"])

    @classmethod
    def from_rclpy(cls) -> "PathClasses":
        from builtin_interfaces.msg import Time  # noqa: PLC0415 (ROS only on the robot)
        from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion  # noqa: PLC0415
        from nav_msgs.msg import Path  # noqa: PLC0415
        from std_msgs.msg import Header  # noqa: PLC0415

        return cls(Path=Path, PoseStamped=PoseStamped, Pose=Pose, Point=Point, Quaternion=Quaternion,
                   Header=Header, Time=Time)


def path_to_msg(points: np.ndarray, frame_id: str, stamp_s: float, classes: PathClasses) -> Any:
    """A nav_msgs/Path of (K, 2) points (m) in ``frame_id``, stamped ``stamp_s``."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    sec, nanosec = seconds_to_sec_nanosec(stamp_s)
    c = classes

    def header() -> Any:
        return c.Header(stamp=c.Time(sec=sec, nanosec=nanosec), frame_id=str(frame_id))

    d = np.diff(p, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
    yaw = np.concatenate([yaw, yaw[-1:] if len(yaw) else [0.0]])
    poses = [c.PoseStamped(header=header(), pose=c.Pose(
        position=c.Point(x=float(x), y=float(y), z=0.0),
        orientation=c.Quaternion(x=0.0, y=0.0, z=math.sin(a / 2.0), w=math.cos(a / 2.0))))
        for (x, y), a in zip(p, yaw)]
    return c.Path(header=header(), poses=poses)
