"""Sparse and empty scans: open space or a blind lidar? (pure numpy, no I/O)

An LDS-01 reports 0.0 both for "nothing within 3.5 m" and for "closer than 0.12 m" (or a
failed reading), so a scan with few or no valid returns is ambiguous on its own. The rule
(``SparseScanRule``, one instance per controller, fed every scan with the odometry pose):

1. **Near-field memory.** Valid returns within ``near_field_m`` of the lidar are remembered
   in the odom frame. A remembered return is forgotten when the current scan explains it:
   its ray has a valid return (seen again, or the ray passes through where it was), or
   odometry has carried it out of the near field, or it is older than ``memory_s``. A return
   that is still near but whose ray now reads "no return" has *vanished*: an obstacle seen
   ahead that disappears while odometry says the robot cannot have passed it is in the
   dead zone (or the lidar failed there). Vanished returns are handed to the collision
   guard as obstacles (base frame), so it stops/steers exactly as if they were seen.
2. **Trust.** The lidar is *trusted* once it has delivered one scan with at least
   ``sparse_valid_fraction`` of its rays valid (it works and sees the world).
3. **Sparse scans** (valid fraction below ``sparse_valid_fraction``, including blind ones):
   - trusted and nothing vanished: genuinely open space (a hall, outdoors, the far side of
     an obstacle field: every near return left the near field by the robot's own motion);
     drive at full speed, blind or not;
   - something vanished, or the lidar was never trusted: ``slow`` — linear speed capped at
     ``sparse_max_linear_m_s``; a blind scan (no valid ray at all) that is not open space
     is refused (zero command, ``blind_scan``).

Limitation (documented in docs/runtime.md): a lidar that fails while the robot is in open
space with nothing near looks like open space; the driver's own diagnostics (and the stale
watchdog when it stops publishing) are the guard there.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tb3nav.runtime.scan import TWO_PI, ScanReading

SPARSE_SCAN_SLOW = "sparse_scan_slow"
VANISHED_RETURNS = "vanished_returns"
_EMPTY = np.zeros(0, dtype=np.float64)
_NO_POS = np.zeros(0, dtype=np.complex128)


class SparseVerdict(NamedTuple):
    """What to do with one scan (a NamedTuple: built on every scan, ~5x cheaper than a dataclass).

    valid_fraction: valid rays / all rays. open_space: sparse but explained by motion.
    slow: cap the linear speed. blind: no valid ray and not open space (refuse).
    vanished_points: vanished near returns in the base frame, complex ``x + i y`` (m), for the guard.
    """

    valid_fraction: float
    open_space: bool
    slow: bool
    blind: bool
    vanished_points: np.ndarray

    @property
    def vanished(self) -> int:
        return int(self.vanished_points.size)


class SparseScanRule:
    """The rule of the module doc. Poses are (x, y, yaw) in the odom frame (m, rad); times s.

    Args:
        near_field_m: remember valid returns closer than this to the lidar (m).
        memory_s: forget a remembered return after this long (s).
        sparse_valid_fraction: below this fraction of valid rays a scan is sparse.
        lidar_x_m: lidar mount offset along the base x axis (m).
        max_points: bound on remembered returns (oldest dropped first).
    """

    def __init__(self, near_field_m: float = 0.5, memory_s: float = 5.0, sparse_valid_fraction: float = 0.1,
                 lidar_x_m: float = 0.0, max_points: int = 4096) -> None:
        self.near_field_m = float(near_field_m)
        self.memory_s = float(memory_s)
        self.sparse_valid_fraction = float(sparse_valid_fraction)
        self.lidar_x_m = float(lidar_x_m)
        self.max_points = int(max_points)
        self.trusted = False
        # remembered returns: odom-frame positions x + i y (m) and when they were seen (s)
        self._pos = _NO_POS
        self._seen_t = _EMPTY

    def reset(self) -> None:
        """Forget everything (a clock reset or a new session); trust is kept."""
        self._pos, self._seen_t = _NO_POS, _EMPTY

    def assess(self, scan: ScanReading, pose: tuple[float, float, float], t: float) -> SparseVerdict:
        """Update the memory with one scan (read by the reducer) at odom pose ``pose`` and time
        ``t``; the verdict.

        Positions are complex (x + i y): rotating by the yaw is one multiplication by ``e^{i yaw}``.
        """
        geometry, r, ok = scan.geometry, scan.raw, scan.valid
        n = r.size
        fraction = scan.valid_fraction
        x, y, yaw = pose
        rot = complex(math.cos(yaw), math.sin(yaw))
        lidar = complex(x, y) + rot * self.lidar_x_m  # lidar position, odom frame
        # 1. remembered returns still near and young whose ray now reads nothing: vanished.
        # The memory holds only returns that were near at the last scan or new in it, so the
        # test runs on all of them (no index gathering).
        kept, kept_t = _NO_POS, _EMPTY
        pos = self._pos
        if pos.size:
            d = pos - lidar
            live = (np.abs(d) <= self.near_field_m) & (self._seen_t >= t - self.memory_s)
            bearing = np.arctan2(d.imag, d.real) - (yaw + geometry.angle_min)  # from the first ray
            idx = np.rint(np.mod(bearing, TWO_PI) / geometry.angle_increment).astype(np.intp)
            # a ray of this scan points there (partial scans: not behind) and has a return
            seen = ok.take(idx, mode="clip") & (idx < n)
            vanished = live & ~seen
            kept, kept_t = pos[vanished], self._seen_t[vanished]
        # 2. remember this scan's near returns
        near = np.flatnonzero(scan.within(self.near_field_m))
        if near.size:
            fresh = scan.points(near) * rot + lidar  # laser frame -> odom frame
            pos = np.concatenate((kept, fresh))
            seen_t = np.concatenate((kept_t, np.full(near.size, float(t))))
        else:
            pos, seen_t = kept, kept_t
        self._pos, self._seen_t = pos[-self.max_points:], seen_t[-self.max_points:]
        # 3. the verdict
        n_vanished = int(kept.size)
        if fraction >= self.sparse_valid_fraction:
            self.trusted = True
        sparse = fraction < self.sparse_valid_fraction
        open_space = sparse and self.trusted and n_vanished == 0
        slow = sparse and not open_space
        blind = slow and fraction == 0.0
        # to the base frame for the collision guard
        vanished_base = (kept - complex(x, y)) * rot.conjugate() if n_vanished else _NO_POS
        return SparseVerdict(fraction, open_space, slow, blind, vanished_base)
