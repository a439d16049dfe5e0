"""Odometry that does not follow the commands (``odom_frozen``).

Commanded motion (at least ``min_linear_m_s`` forward or ``min_angular_rad_s`` turning) held for
``after_s`` with no change of the odometry pose means the wheel odometry (or its driver) froze:
the robot may be moving on a pose that no longer does. STOP, and stay stopped until the pose
changes again or a new goal is set.
"""

from __future__ import annotations

import math

from tb3nav.runtime.rules.base import STOP, InputRule, SafetyContext, Verdict

ODOM_FROZEN = "odom_frozen"


class OdomFrozenRule(InputRule):
    """Args: after_s (s), min_linear_m_s (m/s), min_angular_rad_s (rad/s): what counts as
    commanded motion; eps_m / eps_rad: a pose change smaller than this is no change."""

    name = ODOM_FROZEN

    def __init__(self, after_s: float = 1.0, min_linear_m_s: float = 0.05, min_angular_rad_s: float = 0.3,
                 eps_m: float = 1e-4, eps_rad: float = 1e-4) -> None:
        self.after_s = float(after_s)
        self.min_linear_m_s = float(min_linear_m_s)
        self.min_angular_rad_s = float(min_angular_rad_s)
        self.eps_m, self.eps_rad = float(eps_m), float(eps_rad)
        self.reset()

    def reset(self) -> None:
        self._pose: tuple[float, float, float] | None = None
        self._moving_since: float | None = None  # when the commands began to ask for motion
        self._changed_at: float | None = None  # when the pose last changed
        self.frozen = False

    def observe_odom(self, ctx: SafetyContext, now: float) -> None:
        pose = ctx.pose
        if pose is None:
            return
        if self._pose is None or self._changed(pose):
            self._changed_at = now
            self.frozen = False
        self._pose = pose

    def _changed(self, pose: tuple[float, float, float]) -> bool:
        x, y, yaw = pose
        px, py, pyaw = self._pose  # type: ignore[misc]
        dyaw = abs(math.remainder(yaw - pyaw, 2 * math.pi))
        return math.hypot(x - px, y - py) > self.eps_m or dyaw > self.eps_rad

    def observe_command(self, ctx: SafetyContext, linear: float, angular: float, now: float) -> None:
        moving = abs(linear) >= self.min_linear_m_s or abs(angular) >= self.min_angular_rad_s
        if not moving:
            self._moving_since = None
        elif self._moving_since is None:
            self._moving_since = now

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        if not self.frozen and self._moving_since is not None and self._changed_at is not None:
            self.frozen = now - max(self._moving_since, self._changed_at) > self.after_s
        if self.frozen:
            return Verdict(ODOM_FROZEN, STOP, "odom_frozen",
                           f"odometry frozen: commanded motion for over {self.after_s:g} s and the odometry pose did "
                           "not change (encoder or driver fault); stopped until it moves or a new goal is set")
        return None
