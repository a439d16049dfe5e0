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
from dataclasses import dataclass

import numpy as np

from tb3nav.runtime.scan import ScanGeometry

SPARSE_SCAN_SLOW = "sparse_scan_slow"
VANISHED_RETURNS = "vanished_returns"
_EMPTY = np.zeros(0, dtype=np.float64)
_NO_POINTS = np.zeros((0, 3), dtype=np.float64)


@dataclass(frozen=True)
class SparseVerdict:
    """What to do with one scan.

    valid_fraction: valid rays / all rays. open_space: sparse but explained by motion.
    slow: cap the linear speed. blind: no valid ray and not open space (refuse).
    vanished_x / vanished_y: vanished near returns in the base frame (m), for the guard.
    """

    valid_fraction: float
    open_space: bool
    slow: bool
    blind: bool
    vanished_x: np.ndarray
    vanished_y: np.ndarray

    @property
    def vanished(self) -> int:
        return int(self.vanished_x.size)


def valid_mask(ranges: np.ndarray, geometry: ScanGeometry) -> np.ndarray:
    """Rays with a valid return (finite, > 0, within [range_min, range_max])."""
    lo = geometry.range_min if geometry.range_min > 0.0 else float(np.finfo(np.float32).tiny)
    return (ranges >= lo) & (ranges <= geometry.range_max)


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
        self._mem = _NO_POINTS  # remembered returns: rows (x m, y m in the odom frame, seen at t s)

    def reset(self) -> None:
        """Forget everything (a clock reset or a new session); trust is kept."""
        self._mem = _NO_POINTS

    def assess(self, ranges: np.ndarray, geometry: ScanGeometry, pose: tuple[float, float, float],
               t: float) -> SparseVerdict:
        """Update the memory with one scan at odom pose ``pose`` and time ``t``; the verdict."""
        r = np.asarray(ranges)
        ok = valid_mask(r, geometry)
        n = r.size
        fraction = float(np.count_nonzero(ok)) / n if n else 0.0
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = x + c * self.lidar_x_m, y + s * self.lidar_x_m  # lidar position, odom frame
        # 1. remembered returns still near and young whose ray now reads nothing: vanished
        kept = _NO_POINTS
        mem = self._mem
        if mem.shape[0]:
            dx, dy = mem[:, 0] - lx, mem[:, 1] - ly
            cand = np.flatnonzero((dx * dx + dy * dy <= self.near_field_m ** 2) & (t - mem[:, 2] <= self.memory_s))
            if cand.size:
                bearing = np.arctan2(dy[cand], dx[cand]) - (yaw + geometry.angle_min)  # from the first ray
                idx = np.rint(np.mod(bearing, 2.0 * math.pi) / geometry.angle_increment).astype(np.int64)
                seen = np.zeros(cand.size, dtype=bool)
                inside = idx < n  # a ray of this scan points there (partial scans: not behind)
                seen[inside] = ok[idx[inside]]
                kept = mem[cand[~seen]]
        # 2. remember this scan's near returns
        near = np.flatnonzero(ok & (r <= self.near_field_m))
        if near.size:
            a = geometry.angle_min + geometry.angle_increment * near + yaw
            rr = r[near].astype(np.float64)
            fresh = np.column_stack([lx + rr * np.cos(a), ly + rr * np.sin(a), np.full(near.size, float(t))])
            mem = np.concatenate([kept, fresh]) if kept.shape[0] else fresh
        else:
            mem = kept
        self._mem = mem[-self.max_points:]
        # 3. the verdict
        n_vanished = int(kept.shape[0])
        if fraction >= self.sparse_valid_fraction:
            self.trusted = True
        sparse = fraction < self.sparse_valid_fraction
        open_space = sparse and self.trusted and n_vanished == 0
        slow = sparse and not open_space
        blind = slow and fraction == 0.0
        if n_vanished:  # to the base frame for the collision guard
            ox, oy = kept[:, 0] - x, kept[:, 1] - y
            bx, by = c * ox + s * oy, -s * ox + c * oy
        else:
            bx = by = _EMPTY
        return SparseVerdict(fraction, open_space, slow, blind, bx, by)
