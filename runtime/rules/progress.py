"""Progress toward the goal, in Nav2's progress-checker sense (``stuck``).

The distance still to go (to the goal, or along the followed path) must shrink by
``required_m`` within ``time_s`` of driving; otherwise the robot is stuck (a goal behind a wall
with no map, a dead end, a dithering policy): STOP, status ``stuck``, and the goal is dropped
instead of wandering. Time in which the runtime was not driving (stale input, a stop by another
rule) does not count.
"""

from __future__ import annotations

import math

from tb3nav.runtime.rules.base import STOP, InputRule, SafetyContext, Verdict

STUCK = "stuck"


class ProgressRule(InputRule):
    """Args: required_m (m) in time_s (s); time_s = 0 turns the rule off."""

    name = STUCK

    def __init__(self, required_m: float = 0.5, time_s: float = 20.0, pause_gap_s: float = 1.0) -> None:
        self.required_m = float(required_m)
        self.time_s = float(time_s)
        self.pause_gap_s = float(pause_gap_s)
        self.reset()

    def reset(self) -> None:
        self._best = math.inf  # the distance at the last checkpoint (m)
        self._since: float | None = None  # when the best distance last improved by required_m
        self._last: float | None = None  # the last driving step
        self.stuck = False

    def observe_progress(self, distance_m: float, now: float) -> None:
        if self.time_s <= 0.0:
            return
        if self._last is not None and now - self._last > self.pause_gap_s and self._since is not None:
            self._since += now - self._last  # not driving meanwhile: that time does not count
        self._last = now
        if self._since is None or distance_m <= self._best - self.required_m:
            self._best, self._since = distance_m, now
        if now - self._since > self.time_s:
            self.stuck = True

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        if self.stuck:
            return Verdict(STUCK, STOP, "stuck",
                           f"no progress: the goal came no {self.required_m:g} m closer in {self.time_s:g} s of "
                           "driving; goal dropped (send a new goal, or plan one on a map)", drop_goal=True)
        return None
