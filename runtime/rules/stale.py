"""Stale input: no new scan or odometry within the timeout -> zero (Nav2's source timeout).

Judged by receive time on the runtime's clock, whatever the stamps say. The scan timeout follows
the lidar's measured period (:class:`PeriodEstimator`): ``max(stale_timeout_s, 1.5 x period)``,
at most ``stale_timeout_max_s``, so a 3 Hz lidar is used as it comes instead of giving a stale
zero between every pair of scans. The watchdog republishes the zero at its rate while stale.
"""

from __future__ import annotations

import statistics
from collections import deque

from tb3nav.runtime.rules.base import STOP, InputRule, SafetyContext, Verdict

NO_SCAN = "no_scan"
STALE_SCAN = "stale_scan"
NO_ODOM = "no_odom"
STALE_ODOM = "stale_odom"


class PeriodEstimator:
    """The median interval (s) of the last ``window`` events; None until two were seen."""

    def __init__(self, window: int = 11) -> None:
        self._t: float | None = None
        self._dt: deque[float] = deque(maxlen=window)
        self.period: float | None = None  # recomputed on each new interval (a few floats: no numpy)

    def observe(self, t: float) -> None:
        if self._t is not None and t > self._t:
            self._dt.append(t - self._t)
            self.period = statistics.median(self._dt)
        self._t = t

    def reset(self) -> None:
        self._t = None
        self._dt.clear()
        self.period = None


class StaleInputRule(InputRule):
    """STOP while the last new scan or odometry is older than its timeout (s).

    Args:
        timeout_s: the smallest timeout (also the odometry's).
        max_timeout_s: the largest the scan timeout may grow to with a slow lidar.
        period_factor: the scan timeout is this many measured scan periods (at least ``timeout_s``).
    """

    name = STALE_SCAN

    def __init__(self, timeout_s: float = 0.3, max_timeout_s: float = 1.0, period_factor: float = 1.5) -> None:
        self.timeout_s = float(timeout_s)
        self.max_timeout_s = max(float(max_timeout_s), self.timeout_s)
        self.period_factor = float(period_factor)
        self.scan_period = PeriodEstimator()

    def scan_timeout(self) -> float:
        """The scan timeout (s) for the measured period."""
        p = self.scan_period.period
        if p is None:
            return self.timeout_s
        return min(self.max_timeout_s, max(self.timeout_s, self.period_factor * p))

    def observe_scan(self, ctx: SafetyContext, now: float) -> None:
        self.scan_period.observe(now)

    def reasons(self, now: float, scan_rx: float | None, odom_rx: float | None) -> list[str]:
        """Names of the stale inputs at ``now``; a receive time in the future by more than the
        timeout (the clock jumped back) counts as stale too."""
        out = []
        if scan_rx is None:
            out.append(NO_SCAN)
        elif abs(now - scan_rx) > self.scan_timeout():
            out.append(STALE_SCAN)
        if odom_rx is None:
            out.append(NO_ODOM)
        elif abs(now - odom_rx) > self.timeout_s:
            out.append(STALE_ODOM)
        return out

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        reasons = self.reasons(now, ctx.scan_rx, ctx.odom_rx)
        if not reasons:
            return None
        age = [f"{k} never received" if rx is None else f"{k} age {now - rx:.3f} s"
               for k, rx in (("scan", ctx.scan_rx), ("odom", ctx.odom_rx))]
        msg = (f"stale input ({', '.join(reasons)}; {', '.join(age)}; timeout scan {self.scan_timeout():.3f} s, "
               f"odom {self.timeout_s:g} s)")
        return Verdict(",".join(reasons), STOP, "stale", msg)
