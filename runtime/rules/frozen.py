"""Frozen input: a message that is not new is not fresh input.

A scan stamped as the last new one, or bit-identical to each of the last ``repeats`` scans while
the odometry shows the robot moving (and with ``min_valid`` returns), is a driver re-sending old
data: it refreshes nothing and STOPs until a scan differs or a new goal comes (identical scans of
a standing robot are a noiseless lidar: new). ``odom_repeats`` odometry messages in a row stamped
as the last STOP until a new one comes (one duplicate is harmless: the stale timer still runs)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from tb3nav.runtime.rules.base import STOP, InputRule, SafetyContext, Verdict

SCAN_FROZEN = "scan_frozen"
ODOM_FROZEN_STAMP = "odom_frozen_stamp"


class FrozenInputRule(InputRule):
    """Args: repeats: identical scans in a row that make a scan frozen; min_valid: fewest valid
    rays for the identity test; odom_repeats: odometry messages in a row not newer than the last
    that STOP."""

    name = SCAN_FROZEN

    def __init__(self, repeats: int = 3, min_valid: int = 10, odom_repeats: int = 2,
                 moved_m: float = 0.005, turned_rad: float = 0.005) -> None:
        self.repeats = max(1, int(repeats))
        self.odom_repeats = max(1, int(odom_repeats))
        self._odom_dups = 0
        self.min_valid = int(min_valid)
        self.moved_m, self.turned_rad = float(moved_m), float(turned_rad)
        self._scans: deque[bytes] = deque(maxlen=self.repeats)
        self._poses: deque[tuple[float, float, float] | None] = deque(maxlen=self.repeats)
        self._latched = False  # identical while moving: frozen until a scan differs or a new goal
        self.scan_frozen: str | None = None  # why the last scan was not new
        self.odom_frozen: str | None = None

    def scan_is_new(self, ranges: np.ndarray, valid_count: int,
                    pose: tuple[float, float, float] | None = None) -> bool:
        """Judge one scan by its content (float32 ranges as received, the odometry pose then);
        False: frozen (latched). Its stamp was judged new (:class:`~tb3nav.runtime.stamps.StreamStamps`)."""
        key = ranges.tobytes()
        same = valid_count >= self.min_valid and len(self._scans) == self.repeats and all(k == key for k in self._scans)
        if same and (self._latched or self._moved(self._poses[0], pose)):
            self._latched = True
            self.scan_frozen = (f"scan ranges bit-identical to the last {self.repeats} scans while the robot moves "
                                "(driver re-sending?)")
            return False
        self._latched = False
        self._scans.append(key)
        self._poses.append(pose)
        self.scan_frozen = None
        return True

    def _moved(self, a: tuple[float, float, float] | None, b: tuple[float, float, float] | None) -> bool:
        if a is None or b is None:
            return False
        turn = abs(math.remainder(b[2] - a[2], 2.0 * math.pi))
        return math.hypot(b[0] - a[0], b[1] - a[1]) > self.moved_m or turn > self.turned_rad

    def reset(self) -> None:
        """A new goal: a frozen-scan latch starts again."""
        if self._latched:
            self._latched = False
            self._scans.clear()
            self._poses.clear()
            self.scan_frozen = None

    def scan_stamp_repeated(self, last: float) -> None:
        """A scan stamped as the last new one (``last``, s): frozen."""
        self.scan_frozen = f"scan stamp {last:.3f} s is not newer than the last ({last:.3f} s)"

    def odom_stamp_repeated(self, last: float) -> None:
        """An odometry message stamped as the last new one: ``odom_repeats`` in a row STOP."""
        self._odom_dups += 1
        if self._odom_dups >= self.odom_repeats:
            self.odom_frozen = f"{self._odom_dups} odom stamps in a row not newer than {last:.3f} s (driver re-sending?)"

    def odom_new(self) -> None:
        """A new odometry message: the odometry freeze ends."""
        self._odom_dups = 0
        self.odom_frozen = None

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        if self.scan_frozen:
            return Verdict(SCAN_FROZEN, STOP, "stale", f"frozen scan: {self.scan_frozen}")
        if self.odom_frozen:
            return Verdict(ODOM_FROZEN_STAMP, STOP, "stale", f"frozen odometry: {self.odom_frozen}")
        return None
