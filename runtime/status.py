"""What the controller publishes: the command and the status that explains it (pure, no I/O).

``STATES`` are the status states; in ``FAULT_STATES`` the watchdog keeps publishing zeros. The event
names are stable strings of the status JSON (the safety rules' names are in :mod:`tb3nav.runtime.rules`).
"""

from __future__ import annotations

import math
import time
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

# The controller's cumulative counters (status JSON ``counters``).
COUNTERS = ("scans", "odoms", "goals", "commands", "zero_commands", "rejected_scans", "rejected_odoms",
            "refused_goals", "errors", "stale", "collision_stops", "clamps", "goal_clips", "reached", "decimated",
            "open_space_slow", "frozen", "lidar_failed", "lidar_unproven", "lidar_paused", "odom_frozen", "stuck")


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
    """What the controller did with the last input (published as JSON; docs/runtime.md, "Status JSON")."""

    state: str = "idle"  # one of STATES
    stamp: float | None = None  # adapter time of the decision (s)
    goal: tuple[float, float] | None = None  # (x, y), odom frame (m)
    distance_m: float | None = None  # to the goal from the last pose
    heading_rad: float | None = None  # to the goal, + = left
    action: int | None = None  # the policy's action index (None: the policy was not asked)
    command: tuple[float, float] = (0.0, 0.0)  # (linear m/s, angular rad/s) sent with this status
    interventions: list[str] = field(default_factory=list)  # the safety / controller events that shaped it
    # the rule that acted most restrictively (a STOP's, else the first that changed the command;
    # "" when none did), as Nav2's collision_monitor names its polygon
    rule: str = ""
    message: str = ""  # a human-readable reason for non-driving states
    timings_us: dict[str, float] = field(default_factory=dict)  # reduce / rules / state / policy / total (us)
    counters: dict[str, int] = field(default_factory=dict)  # cumulative counts (COUNTERS)
    robot_model: str = ""  # the robot model whose limits apply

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


class StatusBoard:
    """The controller's counters, the statuses it builds from them, and its log: warnings at most
    once per second per key (a 5 Hz fault does not flood the log)."""

    def __init__(self, log: Any, robot_model: str) -> None:
        self.log, self.robot_model = log, robot_model
        self.counters: dict[str, int] = dict.fromkeys(COUNTERS, 0)
        self._last_log: dict[str, float] = {}

    def status(self, state: str, now: float | None, goal: tuple[float, float] | None, *,
               distance: float | None = None, heading: float | None = None, action: int | None = None,
               command: Command = ZERO, interventions: list[str] | None = None, message: str = "",
               timings: dict[str, float] | None = None, rule: str = "") -> Status:
        """A status with a snapshot of the counters."""
        return Status(state=state, stamp=now, goal=goal, distance_m=distance, heading_rad=heading, action=action,
                      command=(command.linear_m_s, command.angular_rad_s), interventions=interventions or [],
                      rule=rule, message=message, timings_us=timings or {}, counters=dict(self.counters),
                      robot_model=self.robot_model)

    def count_interventions(self, interventions: list[str]) -> None:
        for name in interventions:
            if name == "collision_stop":
                self.counters["collision_stops"] += 1
            elif name.startswith("clamp_"):
                self.counters["clamps"] += 1
            elif name == "open_space_slow":
                self.counters["open_space_slow"] += 1

    def logs(self, lines: list[tuple[str, str, str]]) -> None:
        """The guard's log lines: info, or a (rate-limited) warning."""
        for level, key, text in lines:
            if level == "warning":
                self.warn(text, key=key)
            else:
                self.log.info(text)

    def warn(self, text: str, key: str, error: bool = False) -> None:
        """A warning (an error with ``error``), at most once per second per key."""
        t = time.monotonic()
        if t - self._last_log.get(key, -math.inf) < 1.0:
            return
        self._last_log[key] = t
        (self.log.error if error else self.log.warning)(text)

    # ---- the zero statuses of faults: (state, status fields), counted and logged ---------
    def stopped_by(self, stops: list[Any]) -> tuple[str, dict[str, Any]]:
        """The input rules' STOPs (``Verdict``); the first names the state and the rule."""
        first = stops[0]
        self.counters[first.state if first.state in self.counters else "stale"] += 1
        self.warn(f"tb3nav: {first.message}: zero command", key=first.rule)
        return first.state, {"interventions": [n for v in stops for n in v.rule.split(",")],
                             "message": first.message, "rule": first.rule}

    def rejected(self, kind: str, event: str, reason: str) -> tuple[str, dict[str, Any]]:
        """A ``kind`` ("scan" | "odom") input rejected for ``event``."""
        self.counters["rejected_scans" if kind == "scan" else "rejected_odoms"] += 1
        self.warn(f"tb3nav: {kind} rejected: {reason}: zero command", key=event)
        state = "stale" if event in (SCAN_STAMP_BACKWARDS, ODOM_STAMP_BACKWARDS) else "error"
        return state, {"interventions": [event], "message": f"{kind} rejected: {reason}", "rule": event}

    def fault(self, exc: BaseException) -> tuple[str, dict[str, Any]]:
        """An exception in the scan step (a ValueError: bad input the checks caught)."""
        self.counters["errors"] += 1
        if isinstance(exc, ValueError):
            event, text = BAD_SCAN, f"scan rejected: {exc}"
        else:
            event, text = INTERNAL_ERROR, f"internal error in on_scan: {type(exc).__name__}: {exc}"
        self.warn(f"tb3nav: {text}: zero command", key=event, error=True)
        return "error", {"interventions": [event], "message": text}
