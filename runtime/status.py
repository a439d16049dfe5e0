"""What the controller publishes: the command and the status that explains it (pure, no I/O).

``STATES`` are the status states; in ``FAULT_STATES`` the watchdog keeps publishing zeros. The event
names are stable strings of the status JSON (the safety rules' names are in :mod:`tb3nav.runtime.rules`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from tb3nav.runtime.stamps import (  # noqa: F401 - the stamp events are status events too
    BAD_ODOM, BAD_SCAN, ODOM_STAMP_BACKWARDS, ODOM_STAMP_SKEW, SCAN_STAMP_BACKWARDS, SCAN_STAMP_SKEW,
)

STATES = ("idle", "driving", "reached", "stale", "error", "stopped", "lidar_failed", "lidar_unproven",
          "lidar_paused", "odom_frozen", "stuck")
# States in which the watchdog keeps publishing zeros (silence is never safe after a fault).
FAULT_STATES = frozenset({"stale", "error", "lidar_failed", "lidar_unproven", "lidar_paused", "odom_frozen", "stuck"})

# Intervention / event names beyond the safety layer's (stable strings in the status JSON).
GOAL_DISTANCE_CLIPPED = "goal_distance_clipped"
GOAL_REFUSED = "goal_refused"
PATH_REFUSED = "path_refused"
INTERNAL_ERROR = "internal_error"

@dataclass(frozen=True)
class Command:
    """A velocity command in the base frame: linear x (m/s), angular z (rad/s)."""

    linear_m_s: float = 0.0
    angular_rad_s: float = 0.0

    @property
    def is_zero(self) -> bool:
        return self.linear_m_s == 0.0 and self.angular_rad_s == 0.0


ZERO = Command(0.0, 0.0)


def _num(v: float | None) -> float | None:
    """JSON-safe float: None for None/NaN/inf."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass
class Status:
    """What the controller did with the last input (published as JSON).

    Attributes:
        state: one of ``STATES``.
        stamp: adapter time of the decision (s).
        goal: goal (x, y) in the odom frame (m), or None.
        distance_m / heading_rad: to the goal from the last pose (heading + = left).
        action: the policy's action index (None when the policy was not asked).
        command: (linear m/s, angular rad/s) sent with this status.
        interventions: names of the safety/guard events that shaped this command.
        rule: the rule that acted most restrictively (a STOP's, else the first that changed the
            command; "" when none did), as Nav2's collision_monitor names its polygon.
        message: a human-readable reason for non-driving states.
        timings_us: reduce / state / policy / total time of the last scan (microseconds).
        counters: cumulative counts (scans, odoms, commands, rejected inputs, errors, ...).
        robot_model: the robot model whose limits apply.
    """

    state: str = "idle"
    stamp: float | None = None
    goal: tuple[float, float] | None = None
    distance_m: float | None = None
    heading_rad: float | None = None
    action: int | None = None
    command: tuple[float, float] = (0.0, 0.0)
    interventions: list[str] = field(default_factory=list)
    rule: str = ""
    message: str = ""
    timings_us: dict[str, float] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=dict)
    robot_model: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (no NaN/inf; tuples as lists)."""
        return {
            "state": self.state,
            "stamp": _num(self.stamp),
            "goal": None if self.goal is None else [_num(self.goal[0]), _num(self.goal[1])],
            "distance_m": _num(self.distance_m),
            "heading_rad": _num(self.heading_rad),
            "action": self.action,
            "command": [_num(self.command[0]) or 0.0, _num(self.command[1]) or 0.0],
            "interventions": list(self.interventions),
            "rule": self.rule,
            "message": self.message,
            "timings_us": {k: round(float(v), 2) for k, v in self.timings_us.items()},
            "counters": dict(self.counters),
            "robot_model": self.robot_model,
        }


class ControlOutput(NamedTuple):
    """What to publish: the command and the status that explains it."""

    command: Command
    status: Status
