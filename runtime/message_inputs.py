"""The controller's message-level inputs: ROS 2 messages (rclpy or rosbags, duck-typed) to its calls.

An unusable message never raises: a scan or odometry gives a zero command and ``bad_scan`` /
``bad_odom``, a goal or path is refused (zero command, the status says why).
"""

from __future__ import annotations

from typing import Any

from tb3nav.runtime import messages
from tb3nav.runtime.status import BAD_ODOM, BAD_SCAN, PATH_REFUSED, ControlOutput


class MessageInputs:
    """Mixed into :class:`tb3nav.runtime.controller.Controller` (``stopped``, ``counters``,
    ``reject``, ``refuse_goal`` and the typed inputs are its)."""

    stopped: bool
    counters: dict[str, int]

    def handle_laserscan(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """sensor_msgs/LaserScan -> ``on_scan``."""
        if self.stopped:
            return None
        try:
            scan = messages.scan_from_laserscan(msg)
        except Exception as exc:  # noqa: BLE001
            self.counters["scans"] += 1
            return self.reject("scan", BAD_SCAN, str(exc), now)
        return self.on_scan(scan.ranges, scan.geometry, scan.stamp, scan.stamp if now is None else now)

    def handle_odometry(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """nav_msgs/Odometry -> ``on_odom``."""
        if self.stopped:
            return None
        try:
            odom = messages.odom_from_odometry(msg)
        except Exception as exc:  # noqa: BLE001
            self.counters["odoms"] += 1
            return self.reject("odom", BAD_ODOM, str(exc), now)
        return self.on_odom(odom.x, odom.y, odom.yaw, odom.stamp, odom.stamp if now is None else now,
                            frame_id=odom.frame_id)

    def handle_goal_pose(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """geometry_msgs/PoseStamped -> ``set_goal``."""
        if self.stopped:
            return None
        try:
            goal = messages.goal_from_pose_stamped(msg)
        except Exception as exc:  # noqa: BLE001
            return self.refuse_goal(str(exc), now)
        return self.set_goal(goal.x, goal.y, goal.frame_id, now)

    def handle_path(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """nav_msgs/Path -> ``set_path``."""
        if self.stopped:
            return None
        from tb3nav.runtime.path_msgs import path_from_msg

        try:
            path = path_from_msg(msg)
        except Exception as exc:  # noqa: BLE001
            return self.refuse_goal(f"path refused: {exc}", now, PATH_REFUSED)
        return self.set_path(path.points, path.frame_id, path.stamp, now)
