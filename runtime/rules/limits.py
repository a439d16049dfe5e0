"""Speed limits: the robot model's (or lower) linear and angular limits, never NaN/inf.

Always on, whatever else is configured (``clamp_linear``, ``clamp_angular``,
``non_finite_command``). Reverse speeds are clamped to minus the limit.
"""

from __future__ import annotations

import math

from tb3nav.runtime.rules.base import CommandRule, SafetyContext

CLAMP_LINEAR = "clamp_linear"
CLAMP_ANGULAR = "clamp_angular"
NON_FINITE_COMMAND = "non_finite_command"


class SpeedLimitRule(CommandRule):
    """Args: max_linear_m_s (m/s), max_angular_rad_s (rad/s)."""

    name = CLAMP_LINEAR

    def __init__(self, max_linear_m_s: float, max_angular_rad_s: float) -> None:
        self.max_linear_m_s = float(max_linear_m_s)
        self.max_angular_rad_s = float(max_angular_rad_s)

    def filter(self, ctx: SafetyContext, linear: float, angular: float, names: list[str]) -> tuple[float, float]:
        return self.limit(linear, angular, names)

    def limit(self, linear: float, angular: float, names: list[str]) -> tuple[float, float]:
        """Clamp (m/s, rad/s) to the limits; non-finite -> 0. Appends what it did."""
        linear, angular = float(linear), float(angular)
        if not (math.isfinite(linear) and math.isfinite(angular)):
            names.append(NON_FINITE_COMMAND)
            return 0.0, 0.0
        if abs(linear) > self.max_linear_m_s:
            names.append(CLAMP_LINEAR)
            linear = math.copysign(self.max_linear_m_s, linear)
        if abs(angular) > self.max_angular_rad_s:
            names.append(CLAMP_ANGULAR)
            angular = math.copysign(self.max_angular_rad_s, angular)
        return linear, angular
