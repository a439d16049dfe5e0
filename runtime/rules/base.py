"""What every safety rule sees and says (pure, no I/O).

Times are the adapter's clock (s): the receive time of each message on the runtime's clock,
whatever its stamp says. Poses are the base's (x, y, yaw) in the odom frame (m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from tb3nav.runtime.obstacle_memory import MemoryCheck, ObstacleMemory
from tb3nav.core.scan import ScanReading

STOP = "stop"    # zero command (input rules)
LIMIT = "limit"  # forward speed capped (command rules); a cap of 0 keeps rotation


class Verdict(NamedTuple):
    """One rule's decision.

    rule: the status name of what acted (e.g. ``lidar_failed``). action: STOP or LIMIT.
    state: the controller state a STOP puts it in (``stale``, ``lidar_failed``, ``odom_frozen``,
    ``stuck``). message: the reason, for the status and the log. drop_goal: the goal is given up.
    """

    rule: str
    action: str
    state: str = ""
    message: str = ""
    drop_goal: bool = False


@dataclass
class SafetyContext:
    """The inputs as the rules know them, kept by the guard.

    scan: the last new scan (the reducer's reading). scan_rx / odom_rx: receive times of the
    last new scan and odometry (None: never). pose: the last odometry pose. check: what that
    scan said about the obstacle memory. memory: the obstacle memory (odom frame). scan_base /
    pose_now: the scan's returns placed where each was taken, seen from the base now. proven: the
    lidar showed a valid return since start (or the last clock reset). lidar_paused_until: the last
    scan was ambiguous: the pause on it ends then (s; None: no pause).
    """

    memory: ObstacleMemory
    scan: ScanReading | None = None
    scan_rx: float | None = None
    odom_rx: float | None = None
    pose: tuple[float, float, float] | None = None
    check: MemoryCheck | None = None
    proven: bool = False
    lidar_paused_until: float | None = None
    scan_base: np.ndarray | None = None  # each return seen from the base now (complex, m), if placed
    pose_now: tuple[float, float, float] | None = None  # the base pose the scan was placed for
    held: bool = False  # the last command's forward motion was stopped by the collision arc


class InputRule:
    """A rule on the inputs. Subclasses set ``name`` and override what they need."""

    name = ""

    def observe_scan(self, ctx: SafetyContext, now: float) -> None:
        """A new scan was accepted (``ctx.scan``, ``ctx.check`` are set)."""

    def observe_odom(self, ctx: SafetyContext, now: float) -> None:
        """A new odometry message was accepted (``ctx.pose`` is set)."""

    def observe_command(self, ctx: SafetyContext, linear: float, angular: float, now: float) -> None:
        """A command was sent."""

    def observe_progress(self, ctx: SafetyContext, now: float) -> None:
        """A driving step (``ctx.pose`` is the robot's pose)."""

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        """STOP, or None when the inputs pass this rule."""
        return None

    def reset(self) -> None:
        """A new goal."""


class CommandRule:
    """A rule on the policy's command. ``filter`` appends the names of what it did."""

    name = ""

    def filter(self, ctx: SafetyContext, linear: float, angular: float, names: list[str]) -> tuple[float, float]:
        return linear, angular

    def reset(self) -> None:
        """A new goal."""
