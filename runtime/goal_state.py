"""The controller's goal: a point, or the lookahead on a path, in the odom frame (m; pure, no I/O)."""

from __future__ import annotations

from typing import Any

from tb3nav.core.state import check_goal
from tb3nav.runtime import messages
from tb3nav.runtime.path_follow import PathFollowConfig, PathFollower, check_path


class GoalState:
    """The goal (odom frame, m), the path it may end, whether it was reached, and the frame names
    taken as the odom frame (``odom_frame`` and those odometry arrived in; tb3nav does no tf)."""

    def __init__(self, odom_frame: str, path_config: PathFollowConfig) -> None:
        self.odom_frame, self.path_config = odom_frame, path_config
        self.point: tuple[float, float] | None = None
        self.path: PathFollower | None = None
        self.reached = False
        self.idle_sent = False  # the zero of "no goal" was sent once
        self.odom_frames: set[str] = set()

    @property
    def active(self) -> bool:
        """A goal not yet reached: the robot should be driving."""
        return self.point is not None and not self.reached

    def check(self, x: float, y: float, frame_id: str) -> tuple[float, float]:
        """(x, y) as floats; ValueError when not finite or not in the odom frame."""
        frame = messages.normalize_frame(str(frame_id or ""))
        check_goal(float(x), float(y))
        if frame and frame != self.odom_frame and frame not in self.odom_frames:
            known = sorted({self.odom_frame} | self.odom_frames)
            raise ValueError(f"goal frame {frame_id!r} is not the odom frame {known} (tb3nav does no tf: "
                             f"send goals in the odom frame)")
        return float(x), float(y)

    def follower(self, points: Any, frame_id: str, stamp: float | None, odom_stamp: float | None) -> PathFollower:
        """The follower of a usable path (stamp judged against the last odometry stamp, s);
        ValueError naming why the path is not usable."""
        frames = {self.odom_frame} | self.odom_frames
        return PathFollower(check_path(points, str(frame_id or ""), stamp, odom_stamp, frames, self.path_config),
                            self.path_config)

    def accept(self, point: tuple[float, float]) -> bool:
        """Make ``point`` the goal (no path); False when it already is (a re-sent goal)."""
        if self.point == point:
            return False
        self.point, self.path, self.reached, self.idle_sent = point, None, False, False
        return True

    def drop(self) -> None:
        """No goal (cancelled, refused, or dropped by a rule); "no goal" is not announced again."""
        self.point, self.path, self.reached, self.idle_sent = None, None, False, True

    def add_odom_frame(self, frame_id: str) -> None:
        if frame_id:
            self.odom_frames.add(messages.normalize_frame(frame_id))
