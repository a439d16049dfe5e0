"""A local obstacle memory that a failing sensor cannot erase (pure numpy, no I/O).

Every valid lidar return is remembered in the odom frame (m), one point per cell of
``resolution_m`` (the newest return wins), inside a rolling window of ``window_m`` around the
robot. A remembered point is forgotten only on evidence, as a costmap obstacle layer clears by
raytracing:

- a later **valid** return on the same ray lies at or beyond it (the ray passed through where
  it was: seen through, or seen again and replaced by the new return); under the REP 117
  encoding a ``+inf`` ("nothing within range") clears it as well;
- odometry carries it out of the window.

It is never forgotten by age. A ray that reads "no return" (the LDS-01/02 drivers' 0.0, or
NaN) says nothing: the return is kept, and if it lies where the lidar should see it (within
``expect_range_m``, in the field of view, beyond ``range_min``) the ray counts as *missing*.

**Consistency.** If at least ``fail_min_rays`` rays that should show a remembered return read
"no return", and they are at least ``fail_fraction`` of the rays that should show one, the scan
contradicts what the lidar saw a moment ago: the lidar has failed (motor stall, loose cable);
a scan with no valid return at all fails on fewer rays.
A failed scan changes nothing in the memory. A scan with nothing remembered within reach is
*unverified* (open space, or a lidar that died there): the open-space rule caps the speed.

Encodings (``encoding``): ``lds`` (hls_lfcd_lds_driver, ld08_driver: 0.0 / NaN / inf = no
return, ambiguous: beyond range, too close or failed) or ``rep117`` (REP 117: ``+inf`` = nothing
within range, ``-inf`` = too close, remembered at ``range_min`` on its ray; NaN = invalid).

Positions are complex numbers ``x + i y`` (m); rotating by a yaw is one multiplication.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from tb3nav.runtime.scan import TWO_PI, ScanReading

ENCODINGS = ("lds", "rep117")
_NO_POS = np.zeros(0, dtype=np.complex128)


class MemoryCheck(NamedTuple):
    """What one scan said about the memory (before it was merged in).

    expected_rays: rays that should show a remembered return. missing_rays: of those, rays that
    read "no return". failed: the scan contradicts the memory (lidar failed). remembered: points
    held after the update.
    """

    expected_rays: int
    missing_rays: int
    failed: bool
    remembered: int

    fail_fraction: float = 0.6

    @property
    def verified(self) -> bool:
        """The scan showed returns where the memory expected them (the lidar is seeing)."""
        return self.expected_rays > 0 and self.missing_rays < self.fail_fraction * self.expected_rays


class ObstacleMemory:
    """The memory of the module doc. Poses are the base's (x, y, yaw) in the odom frame (m, rad).

    Args:
        window_m: points farther than this from the base are dropped (m).
        resolution_m: cell size; one remembered point per cell (m).
        expect_range_m: a remembered point closer than this to the lidar should be seen (m).
        fail_fraction: share of the expected rays that must read "no return" for a failure.
        fail_min_rays: fewest missing rays that count as a failure (a few dropouts are noise).
        clear_margin_m: a return this much beyond a point clears it; within it, it is seen again (m).
        lidar_x_m: lidar mount offset along the base x axis (m).
        encoding: ``lds`` or ``rep117`` (module doc).
        max_points: bound on remembered points (the farthest are dropped first).
    """

    def __init__(self, window_m: float = 4.0, resolution_m: float = 0.05, expect_range_m: float = 3.0,
                 fail_fraction: float = 0.6, fail_min_rays: int = 8, clear_margin_m: float = 0.05,
                 lidar_x_m: float = 0.0, encoding: str = "lds", max_points: int = 8192) -> None:
        if encoding not in ENCODINGS:
            raise ValueError(f"scan encoding: {encoding!r} is not one of {ENCODINGS}")
        self.window_m = float(window_m)
        self.resolution_m = float(resolution_m)
        self.expect_range_m = float(expect_range_m)
        self.fail_fraction = float(fail_fraction)
        self.fail_min_rays = int(fail_min_rays)
        self.clear_margin_m = float(clear_margin_m)
        self.lidar_x_m = float(lidar_x_m)
        self.encoding = encoding
        self.max_points = int(max_points)
        self._pos = _NO_POS  # remembered returns, odom frame, x + i y (m)
        self._unseen = _NO_POS  # of those, the ones the last scan did not show again

    def reset(self) -> None:
        """Forget everything (a clock reset: the odom frame itself may have moved)."""
        self._pos = self._unseen = _NO_POS

    def __len__(self) -> int:
        return int(self._pos.size)

    @property
    def points_odom(self) -> np.ndarray:
        """The remembered returns, odom frame, complex ``x + i y`` (m; read-only view)."""
        view = self._pos.view()
        view.flags.writeable = False
        return view

    def unseen_near(self, pose: tuple[float, float, float], reach_m: float) -> np.ndarray:
        """Remembered points the last scan did not show again (vanished into the dead zone, or
        missing from a failing lidar) within ``reach_m`` of the base, in the base frame (complex,
        m): the collision rule checks them beside the scan's own returns."""
        if self._unseen.size == 0:
            return _NO_POS
        x, y, yaw = pose
        d = self._unseen - complex(x, y)
        d = d[np.abs(d) <= reach_m]
        return d * complex(math.cos(yaw), -math.sin(yaw)) if d.size else _NO_POS

    def update(self, scan: ScanReading, pose: tuple[float, float, float]) -> MemoryCheck:
        """Check one scan taken at ``pose`` against the memory, then merge it in (unless failed)."""
        x, y, yaw = pose
        rot = complex(math.cos(yaw), math.sin(yaw))
        base = complex(x, y)
        lidar = base + rot * self.lidar_x_m
        if self._pos.size:  # odometry carried these out of the window
            inside = np.abs(self._pos - base) <= self.window_m
            if not inside.all():
                self._pos = self._pos[inside]
        expected, missing, keep = self._project(scan, yaw, lidar)
        lost = expected > 0 and missing >= self.fail_fraction * expected
        failed = lost and (missing >= self.fail_min_rays or scan.valid_count == 0)
        if failed:  # a failing sensor cannot erase (or write) the memory
            self._unseen = self._pos
            return MemoryCheck(expected, missing, True, int(self._pos.size), self.fail_fraction)
        pos = self._pos[keep] if keep is not None else self._pos
        self._unseen = pos
        fresh = self._returns(scan)
        if fresh.size:
            reach = float(np.abs(fresh).max()) + abs(self.lidar_x_m)
            fresh = fresh * rot + lidar  # laser frame -> odom frame
            if reach > self.window_m:  # a long-range lidar: only what lies in the window
                fresh = fresh[np.abs(fresh - base) <= self.window_m]
            pos = self._merge(pos, fresh)
        if pos.size > self.max_points:
            pos = pos[np.argsort(np.abs(pos - base), kind="stable")[: self.max_points]]
        self._pos = pos
        return MemoryCheck(expected, missing, False, int(pos.size), self.fail_fraction)

    # ---- internals ------------------------------------------------------------------
    def _project(self, scan: ScanReading, yaw: float, lidar: complex) -> tuple[int, int, np.ndarray | None]:
        """(expected rays, missing rays, mask of points to keep) for the remembered points."""
        pos = self._pos
        if pos.size == 0:
            return 0, 0, None
        g = scan.geometry
        n = g.num_ranges
        d = pos - lidar
        r = np.abs(d)
        bearing = np.arctan2(d.imag, d.real)
        bearing -= yaw + g.angle_min  # from the first ray, CCW
        bearing %= TWO_PI
        idx = np.rint(bearing * (1.0 / g.angle_increment)).astype(np.intp)
        full = n * g.angle_increment >= TWO_PI - 0.5 * g.angle_increment
        if full:
            idx[idx >= n] -= n  # a full turn: the last ray's neighbour is the first
            in_view = None
        else:
            in_view = idx < n  # partial scans: nothing is seen behind
            np.minimum(idx, n - 1, out=idx)
        raw = scan.raw.take(idx)
        valid = scan.valid.take(idx)
        cleared = valid & (raw >= r - self.clear_margin_m)  # seen again or seen through
        if self.encoding == "rep117":
            cleared |= np.isposinf(raw) & (r <= g.range_max)  # nothing within range
        visible = (r > g.range_min + self.clear_margin_m) & (r <= min(self.expect_range_m, g.range_max))
        if in_view is not None:
            cleared &= in_view
            visible &= in_view
        miss = visible & ~valid & ~cleared
        if self.encoding == "rep117":
            miss &= ~np.isneginf(raw)  # something too close in front of it: occluded, not missing
        rays = np.zeros(n + 1, dtype=np.int8)  # distinct rays: a point per ray would be counted once
        rays[idx[visible]] = 1
        expected = int(np.count_nonzero(rays))
        missing = 0
        if miss.any():
            rays[:] = 0
            rays[idx[miss]] = 1
            missing = int(np.count_nonzero(rays))
        return expected, missing, ~cleared

    def _returns(self, scan: ScanReading) -> np.ndarray:
        """This scan's returns in the laser frame (complex, m): valid ones, and under REP 117 a
        ``-inf`` (too close) at ``range_min`` on its ray."""
        ok = np.flatnonzero(scan.valid)
        pts = scan.points(ok) if ok.size else _NO_POS
        if self.encoding == "rep117":
            close = np.flatnonzero(np.isneginf(scan.raw))
            if close.size:
                rmin = max(float(scan.geometry.range_min), 0.01)
                pts = np.concatenate((pts, rmin * scan.unit[close]))
        return pts

    def _merge(self, old: np.ndarray, fresh: np.ndarray) -> np.ndarray:
        """Old and fresh points, one per cell; a fresh point replaces an old one in its cell."""
        both = np.concatenate((fresh, old))  # fresh first: np.unique keeps the first occurrence
        q = 1.0 / self.resolution_m
        ix = np.floor(both.real * q).astype(np.int64)
        iy = np.floor(both.imag * q).astype(np.int64)
        key = (ix << 32) ^ (iy & 0xFFFFFFFF)
        _, first = np.unique(key, return_index=True)
        return both[first]
