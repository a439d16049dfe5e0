"""The lidar against the obstacle memory: an unproven or failed lidar STOPs; open space is capped.

``lidar_unproven``: no valid return since start or a clock reset (STOP until one). ``lidar_failed``:
the scan lost, everywhere at once, what the previous one showed (STOP until a scan agrees;
REP 117 all-NaN: ``blind_scan``). ``lidar_paused``: an empty scan after the only thing in range
went (STOP at most ``ambiguous_pause_s``). ``open_space_slow``: a sparse scan the memory cannot
verify, capped at ``max_linear_m_s`` (docs/runtime.md, "Safety layer")."""

from __future__ import annotations

import numpy as np

from tb3nav.runtime.rules.base import STOP, CommandRule, InputRule, SafetyContext, Verdict

LIDAR_FAILED = "lidar_failed"
LIDAR_UNPROVEN = "lidar_unproven"
LIDAR_PAUSED = "lidar_paused"
BLIND_SCAN = "blind_scan"


class LidarUnprovenRule(InputRule):
    """STOP until the lidar has shown one valid return (since start or a clock reset)."""

    name = LIDAR_UNPROVEN

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        if ctx.scan is None or ctx.proven:
            return None
        return Verdict(LIDAR_UNPROVEN, STOP, "lidar_unproven",
                       "lidar unproven: no valid return since start (dead from boot, or nothing in range); "
                       "stopped until a return is seen (allow_unproven drives open space at the cap)")
OPEN_SPACE_SLOW = "open_space_slow"


class LidarFailedRule(InputRule):
    """STOP while the last scan contradicts the memory (or, REP 117, has no usable ray)."""

    name = LIDAR_FAILED

    def __init__(self, encoding: str = "lds") -> None:
        self.encoding = encoding

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        c = ctx.check
        if c is not None and c.failed:
            return Verdict(LIDAR_FAILED, STOP, "lidar_failed",
                           f"lidar failed: {c.missing_rays} of {c.expected_rays} rays that showed a return read none "
                           f"over {c.missing_span_deg:g} deg (stalled, unplugged or failing lidar); stopped until scans "
                           "agree with the memory again")
        if ctx.lidar_paused_until is not None and now < ctx.lidar_paused_until and c is not None:
            return Verdict(LIDAR_PAUSED, STOP, "lidar_paused",
                           f"lidar paused: nothing in range and the {c.missing_rays} rays seen last have gone "
                           "(someone walked away, or the lidar died); at most ambiguous_pause_s, then open space")
        scan = ctx.scan
        if (self.encoding == "rep117" and scan is not None and scan.valid_count == 0
                and not np.isinf(scan.raw).any()):
            return Verdict(BLIND_SCAN, STOP, "lidar_failed",
                           "no usable ray in the scan (every range NaN: invalid under REP 117): lidar failing?")
        return None


class OpenSpaceRule(CommandRule):
    """LIMIT the forward speed (m/s) on sparse scans the memory cannot verify.

    Args:
        sparse_valid_fraction: below this share of valid rays a scan is sparse (0 = rule off).
        max_linear_m_s: the cap.
    """

    name = OPEN_SPACE_SLOW

    def __init__(self, sparse_valid_fraction: float = 0.1, max_linear_m_s: float = 0.1) -> None:
        self.sparse_valid_fraction = float(sparse_valid_fraction)
        self.max_linear_m_s = float(max_linear_m_s)

    def unverified(self, ctx: SafetyContext) -> bool:
        """The last scan is sparse and the memory could not confirm the lidar sees."""
        scan = ctx.scan
        if scan is None or scan.valid_fraction >= self.sparse_valid_fraction:
            return False
        return ctx.check is None or not ctx.check.verified

    def filter(self, ctx: SafetyContext, linear: float, angular: float, names: list[str]) -> tuple[float, float]:
        if linear > self.max_linear_m_s and self.unverified(ctx):
            names.append(OPEN_SPACE_SLOW)
            return self.max_linear_m_s, angular
        return linear, angular


__all__ = ["BLIND_SCAN", "LIDAR_FAILED", "LIDAR_PAUSED", "LIDAR_UNPROVEN", "OPEN_SPACE_SLOW", "LidarFailedRule",
           "LidarUnprovenRule", "OpenSpaceRule"]
