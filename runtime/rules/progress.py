"""Progress, as Nav2's SimpleProgressChecker measures it (``stuck``).

The robot must move ``required_m`` away from a checkpoint pose within ``time_s`` of driving; each
time it does, its pose becomes the new checkpoint. Otherwise it is stuck (a dead end, a goal behind
a wall with no map, a dithering policy): STOP, status ``stuck``, and the goal is dropped. A detour
away from the goal is progress. Time in which the runtime was not driving does not count; time
in which the collision arc held its forward motion (waiting for a mover to pass) counts half, so a
dead end is still given up, after twice the time.
"""

from __future__ import annotations

import math

from tb3nav.runtime.rules.base import STOP, InputRule, SafetyContext, Verdict

STUCK = "stuck"


class ProgressRule(InputRule):
    """Args: required_m (m) in time_s (s) of driving (time_s = 0: off); pause_gap_s: a longer gap
    between driving steps is a pause; held_weight: the share of held time that does not count."""

    name = STUCK

    def __init__(self, required_m: float = 0.5, time_s: float = 20.0, pause_gap_s: float = 1.0,
                 held_weight: float = 0.5) -> None:
        self.required_m = float(required_m)
        self.time_s = float(time_s)
        self.pause_gap_s = float(pause_gap_s)
        self.held_weight = float(held_weight)
        self.reset()

    def reset(self) -> None:
        self._checkpoint: tuple[float, float] | None = None  # (x, y) odom frame (m)
        self._since: float | None = None  # when the checkpoint was set (driving time shifted in)
        self._last: float | None = None  # the last driving step
        self.stuck = False

    def observe_progress(self, ctx: SafetyContext, now: float) -> None:
        if self.time_s <= 0.0 or ctx.pose is None:
            return
        if self._last is not None and self._since is not None:
            gap = now - self._last
            if gap > self.pause_gap_s:
                self._since += gap  # not driving meanwhile: that time does not count
            elif ctx.held:
                self._since += self.held_weight * gap  # held by the arc: it counts (1 - held_weight)
        self._last = now
        x, y = ctx.pose[0], ctx.pose[1]
        cp = self._checkpoint
        if cp is None or math.hypot(x - cp[0], y - cp[1]) >= self.required_m:
            self._checkpoint, self._since = (x, y), now
        elif now - self._since > self.time_s:  # type: ignore[operator]
            self.stuck = True

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        if self.stuck:
            return Verdict(STUCK, STOP, "stuck",
                           f"no progress: the robot moved less than {self.required_m:g} m in {self.time_s:g} s of "
                           "driving; goal dropped (send a new goal, or plan one on a map)", drop_goal=True)
        return None
