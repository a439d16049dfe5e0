"""A local obstacle memory that a failing sensor cannot erase (pure numpy, no I/O; odom frame, m).

Every valid return is remembered, one point per ``resolution_m`` cell (the newest wins), in a
rolling ``window_m`` window, each ray placed at its own pose (``ray_poses``). A scan is judged as a
whole first (:meth:`ObstacleMemory.update`), then merged: a return at or beyond a point clears it;
on a healthy scan a no-return ray clears it too (REP 117's ``+inf`` at once, the LDS's 0.0/NaN
after ``zero_clear_scans`` healthy scans, ``protect_scans`` within ``protect_range_m``). A failed
or ambiguous scan changes nothing (docs/runtime.md, "Safety layer"). Positions: ``x + i y``."""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np

from tb3nav.core.scan import TWO_PI, ScanReading

ENCODINGS = ("lds", "rep117")
_NO_POS = np.zeros(0, dtype=np.complex128)


class MemoryCheck(NamedTuple):
    """What one scan said about the memory (before it was merged in).

    expected_rays: rays that should show a return the previous scan saw. missing_rays: of those,
    rays that read no return (with both neighbours). failed: the lidar lost what it saw, everywhere
    at once. remembered: points held after the update. ambiguous: not failed, yet nothing valid in
    the scan and something seen has gone (a lidar that died, or the last thing in range left).
    missing_span_deg: the angle the missing rays cover (5 degree bins).
    """

    expected_rays: int
    missing_rays: int
    failed: bool
    remembered: int
    fail_fraction: float = 0.6
    ambiguous: bool = False
    missing_span_deg: float = 0.0

    @property
    def verified(self) -> bool:
        """The scan showed returns where the memory expected them (the lidar is seeing)."""
        return self.expected_rays > 0 and self.missing_rays < self.fail_fraction * self.expected_rays


class ObstacleMemory:
    """The memory of the module doc. Poses are the base's (x, y, yaw) in the odom frame (m, rad).

    Args: window_m, resolution_m (m); expect_range_m: a point closer than this to the lidar
    should be seen (m); fail_fraction, fail_min_rays, fail_min_span_deg: the failure rule;
    clear_margin_m: a return this much beyond a point clears it (m); lidar_x_m: the mount offset
    (m); encoding: ``lds`` or ``rep117``; zero_clear_scans, protect_range_m, protect_scans: no-return
    clearing;
    max_points: bound on remembered points (the farthest go first).
    """

    def __init__(self, window_m: float = 4.0, resolution_m: float = 0.05, expect_range_m: float = 3.0,
                 fail_fraction: float = 0.6, fail_min_rays: int = 8, clear_margin_m: float = 0.05,
                 lidar_x_m: float = 0.0, encoding: str = "lds", max_points: int = 8192,
                 fail_min_span_deg: float = 30.0, zero_clear_scans: int = 3, protect_range_m: float = 0.5,
                 protect_scans: int = 25) -> None:
        if encoding not in ENCODINGS:
            raise ValueError(f"scan encoding: {encoding!r} is not one of {ENCODINGS}")
        self.window_m = float(window_m)
        self.resolution_m = float(resolution_m)
        self.expect_range_m = float(expect_range_m)
        self.fail_fraction = float(fail_fraction)
        self.fail_min_rays = int(fail_min_rays)
        self.fail_min_span_deg = float(fail_min_span_deg)
        self.clear_margin_m = float(clear_margin_m)
        self.lidar_x_m = float(lidar_x_m)
        self.encoding = encoding
        self.max_points = int(max_points)
        self.zero_clear_scans = max(1, int(zero_clear_scans))
        self.protect_range_m = float(protect_range_m)
        self.protect_scans = max(self.zero_clear_scans, int(protect_scans))
        self.reset()

    def reset(self) -> None:
        """Forget everything (a clock reset: the odom frame itself may have moved)."""
        self._pos = self._unseen = _NO_POS  # remembered returns, odom frame; those not seen again
        self._age = np.zeros(0, np.int32)  # accepted scans since each point was last seen (0: the last)
        self._zeros = np.zeros(0, np.int32)  # healthy scans in a row its ray read no return
        self._typical: deque[int] = deque(maxlen=1)  # valid rays within expect_range_m, the last accepted scan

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

    def update(self, scan: ScanReading, pose: tuple[float, float, float], ray_poses: np.ndarray | None = None,
               trust_empty: bool = False) -> MemoryCheck:
        """Judge one scan against the memory, then merge it in unless it failed (or is ambiguous
        and not ``trust_empty``). ``pose``: the latest base pose (the window's centre);
        ``ray_poses``: (N, 3) the base pose at each ray's time (None: every ray at ``pose``)."""
        base = complex(pose[0], pose[1])
        if ray_poses is None:
            yaw = np.full(1, float(pose[2]))
            bases = np.full(1, base)
        else:
            yaw = np.asarray(ray_poses[:, 2], dtype=np.float64)
            bases = ray_poses[:, 0] + 1j * ray_poses[:, 1]
        rot = np.exp(1j * yaw)
        lidars = bases + rot * self.lidar_x_m
        if self._pos.size:  # odometry carried these out of the window
            inside = np.abs(self._pos - base) <= self.window_m
            if not inside.all():
                self._keep(inside)
        proj = self._project(scan, yaw, lidars)
        near = int(np.count_nonzero(scan.valid & (scan.raw <= self.expect_range_m)))
        failed, ambiguous, check = self._judge(scan, proj, near)
        if failed or (ambiguous and not trust_empty):  # a failing sensor cannot erase (or write) the memory
            self._unseen = self._pos
            return check
        self._typical.append(near)
        if proj is not None:
            idx, r, visible, cleared, no_return, beyond, posinf, full = proj
            zero = no_return & beyond & ~posinf & (r <= scan.geometry.range_max)  # within what the lidar sees
            self._zeros = np.where(zero, self._zeros + 1, 0).astype(np.int32)
            need = np.where(r > self.protect_range_m, self.zero_clear_scans, self.protect_scans)
            drop = cleared | posinf | (zero & (self._zeros >= need))
            self._keep(~drop)
        self._unseen = self._pos
        self._age += 1
        fresh = self._returns(scan)
        if fresh.size:
            ok = np.flatnonzero(scan.valid)
            if rot.size > 1:  # each ray from its own pose (the -inf rays of REP 117 follow the valid ones)
                close = np.flatnonzero(np.isneginf(scan.raw)) if self.encoding == "rep117" else ok[:0]
                idx = np.concatenate((ok, close))
                fresh = fresh * rot[idx] + lidars[idx]
            else:
                fresh = fresh * rot[0] + lidars[0]  # laser frame -> odom frame
            fresh = fresh[np.abs(fresh - base) <= self.window_m]
            self._merge(fresh)
        if self._pos.size > self.max_points:
            self._keep(np.sort(np.argsort(np.abs(self._pos - base), kind="stable")[: self.max_points]))
        return check._replace(remembered=int(self._pos.size))

    # ---- internals ------------------------------------------------------------------
    def _keep(self, sel: np.ndarray) -> None:
        self._pos, self._age, self._zeros = self._pos[sel], self._age[sel], self._zeros[sel]

    def _project(self, scan: ScanReading, yaw: np.ndarray, lidars: np.ndarray):
        """Per remembered point: its ray, range from its lidar (m) and masks (visible, cleared by a
        valid return, no return on its ray, beyond range_min, REP 117 +inf), whether the scan is a
        full turn; None when nothing is remembered."""
        pos = self._pos
        if pos.size == 0:
            return None
        g = scan.geometry
        n = g.num_ranges
        full = n * g.angle_increment >= TWO_PI - 0.5 * g.angle_increment
        mid = n // 2 if yaw.size > 1 else 0
        idx = self._ray_of(pos - lidars[mid], yaw[mid], g, n, full)
        if yaw.size > 1:  # once more from the pose at the ray it fell on
            idx = self._ray_of(pos - lidars[idx], yaw[idx], g, n, full)
            d = pos - lidars[idx]
        else:
            d = pos - lidars[0]
        b = self._bearing(d, yaw[idx] if yaw.size > 1 else yaw[0], g)
        in_view = None if full else b < n * g.angle_increment
        if yaw.size > 1:  # a scan taken while turning leaves a seam no ray swept: nothing is seen there
            off = np.abs(np.remainder(b - idx * g.angle_increment + np.pi, TWO_PI) - np.pi)
            swept = off <= g.angle_increment
            in_view = swept if in_view is None else in_view & swept
        r = np.abs(d)
        raw = scan.raw.take(idx)
        valid = scan.valid.take(idx)
        cleared = valid & (raw >= r - self.clear_margin_m)  # seen again or seen through
        beyond = r > g.range_min + self.clear_margin_m
        no_return = ~valid
        if self.encoding == "rep117":
            no_return &= ~np.isneginf(raw)  # something too close in front of it: occluded, not missing
        visible = beyond & (r <= min(self.expect_range_m, g.range_max))
        posinf = (np.isposinf(raw) & beyond & (r <= g.range_max) if self.encoding == "rep117"
                  else np.zeros(r.shape, dtype=bool))  # REP 117: nothing within range on that ray
        if in_view is not None:
            for m in (cleared, visible, no_return, posinf):
                m &= in_view
        return idx, r, visible, cleared, no_return, beyond, posinf, full

    def _judge(self, scan: ScanReading, proj, near: int) -> tuple[bool, bool, MemoryCheck]:
        """(failed, ambiguous, check): the whole-scan rule of the module doc."""
        if proj is None:
            return False, False, MemoryCheck(0, 0, False, 0, self.fail_fraction)
        idx, r, visible, cleared, no_return, beyond, posinf, full = proj
        n = scan.geometry.num_ranges
        expect = visible & (self._age == 0)  # what the previous accepted scan showed
        rays = np.zeros(n, dtype=bool)
        rays[idx[expect]] = True
        expected = int(np.count_nonzero(rays))
        nr = ~scan.valid
        if self.encoding == "rep117":
            nr &= ~np.isneginf(scan.raw)
        if full:
            nr3 = nr & np.roll(nr, 1) & np.roll(nr, -1)
        else:
            nr3 = nr.copy()
            nr3[1:] &= nr[:-1]
            nr3[:-1] &= nr[1:]
        miss_rays = np.zeros(n, dtype=bool)
        miss_rays[idx[expect & ~cleared]] = True
        miss_rays &= nr3
        missing = int(np.count_nonzero(miss_rays))
        span = 0.0
        if missing:
            deg = np.degrees(scan.geometry.angle_increment) * np.flatnonzero(miss_rays)
            span = 5.0 * np.unique(np.floor(deg / 5.0)).size
        typical = float(self._typical[-1]) if self._typical else math.inf  # the previous accepted scan
        lost = expected > 0 and missing >= max(1.0, self.fail_fraction * expected)
        failed = (lost and span >= self.fail_min_span_deg and missing >= min(self.fail_min_rays, expected)
                  and near <= (1.0 - self.fail_fraction) * typical)
        ambiguous = not failed and missing >= 2 and scan.valid_count == 0  # one missing ray is noise
        return failed, ambiguous, MemoryCheck(expected, missing, failed, int(self._pos.size), self.fail_fraction,
                                              ambiguous, span)

    @staticmethod
    def _bearing(d: np.ndarray, yaw, g) -> np.ndarray:
        b = np.arctan2(d.imag, d.real) - (yaw + g.angle_min)  # from the first ray, CCW
        return b % TWO_PI

    def _ray_of(self, d: np.ndarray, yaw, g, n: int, full: bool) -> np.ndarray:
        idx = np.rint(self._bearing(d, yaw, g) * (1.0 / g.angle_increment)).astype(np.intp)
        if full:
            idx[idx >= n] -= n  # a full turn: the last ray's neighbour is the first
        else:
            np.minimum(idx, n - 1, out=idx)
        return idx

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

    def _merge(self, fresh: np.ndarray) -> None:
        """Old and fresh points, one per cell; a fresh point replaces an old one in its cell."""
        both = np.concatenate((fresh, self._pos))  # fresh first: np.unique keeps the first occurrence
        q = 1.0 / self.resolution_m
        ix = np.floor(both.real * q).astype(np.int64)
        iy = np.floor(both.imag * q).astype(np.int64)
        key = (ix << 32) ^ (iy & 0xFFFFFFFF)
        _, first = np.unique(key, return_index=True)
        zeros = np.zeros(fresh.size, np.int32)
        self._pos = both[first]
        self._age = np.concatenate((zeros, self._age))[first]
        self._zeros = np.concatenate((zeros, self._zeros))[first]
