"""Frozen input: a message that is not new is not fresh input.

A scan whose stamp is not newer than the last one, or whose ranges are bit-identical to each of
the last ``repeats`` scans (while it shows at least ``min_valid`` returns: a real lidar's noise
never repeats, an empty room's all-no-return scans do), is a driver re-sending old data: it does
not refresh the stale timer, does not reach the memory or the policy, and STOPs at once. An
odometry message whose stamp is not newer likewise refreshes nothing; ``odom_repeats`` of them in
a row STOP (one duplicate of a 20-30 Hz stream is harmless: the stale timer still runs). The
STOP holds until a new message comes.
"""

from __future__ import annotations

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

    def __init__(self, repeats: int = 3, min_valid: int = 10, odom_repeats: int = 2) -> None:
        self.repeats = max(1, int(repeats))
        self.odom_repeats = max(1, int(odom_repeats))
        self._odom_dups = 0
        self.min_valid = int(min_valid)
        self._scans: deque[bytes] = deque(maxlen=self.repeats)
        self._scan_stamp: float | None = None
        self._odom_stamp: float | None = None
        self.scan_frozen: str | None = None  # why the last scan was not new
        self.odom_frozen: str | None = None

    def scan_is_new(self, ranges: np.ndarray, valid_count: int, stamp: float) -> bool:
        """Judge one scan (float32 ranges as received, its stamp in s); False: frozen (latched)."""
        key = ranges.tobytes()
        if self.stamp_repeated(stamp):
            return False
        if (valid_count >= self.min_valid and len(self._scans) == self.repeats
                and all(k == key for k in self._scans)):
            self.scan_frozen = f"scan ranges bit-identical to the last {self.repeats} scans (driver re-sending?)"
            return False
        self._scan_stamp = stamp
        self._scans.append(key)
        self.scan_frozen = None
        return True

    @property
    def last_scan_stamp(self) -> float | None:
        """The stamp of the last new scan (s), or None."""
        return self._scan_stamp

    def stamp_repeated(self, stamp: float) -> bool:
        """True (and latched) when ``stamp`` is not newer than the last new scan's."""
        if self._scan_stamp is not None and stamp <= self._scan_stamp:
            self.scan_frozen = f"scan stamp {stamp:.3f} s is not newer than the last ({self._scan_stamp:.3f} s)"
            return True
        return False

    def odom_is_new(self, stamp: float) -> bool:
        if self._odom_stamp is not None and stamp <= self._odom_stamp:
            self._odom_dups += 1
            if self._odom_dups >= self.odom_repeats:
                self.odom_frozen = (f"{self._odom_dups} odom stamps in a row not newer than {self._odom_stamp:.3f} s "
                                    "(driver re-sending?)")
            return False
        self._odom_stamp = stamp
        self._odom_dups = 0
        self.odom_frozen = None
        return True

    def forget_stamps(self) -> None:
        """A clock reset: the next stamp starts a new sequence."""
        self._scan_stamp = self._odom_stamp = None

    def check(self, ctx: SafetyContext, now: float) -> Verdict | None:
        if self.scan_frozen:
            return Verdict(SCAN_FROZEN, STOP, "stale", f"frozen scan: {self.scan_frozen}")
        if self.odom_frozen:
            return Verdict(ODOM_FROZEN_STAMP, STOP, "stale", f"frozen odometry: {self.odom_frozen}")
        return None
