"""A short history of odometry poses, to place each lidar ray where it was taken (pure numpy).

Poses are the base's (x, y, yaw) in the odom frame (m, rad), keyed by their header stamps (s).
``poses_at`` interpolates linearly (yaw along the shorter way) and extrapolates at most
``max_extrapolation_s`` beyond the newest pose (at the last two poses' velocity): Nav2's obstacle
layer likewise transforms each observation with the tf at its stamp, never with the latest pose.
"""

from __future__ import annotations

import math

import numpy as np


class OdomHistory:
    """The last ``horizon_s`` of odometry (at most ``capacity`` poses).

    Args:
        horizon_s: poses older than this behind the newest are dropped (s).
        max_extrapolation_s: the furthest a pose is extrapolated beyond the newest (s).
        capacity: the most poses kept (a 20-50 Hz odometry over ``horizon_s`` fits).
    """

    def __init__(self, horizon_s: float = 2.0, max_extrapolation_s: float = 0.1, capacity: int = 128) -> None:
        if not (horizon_s > 0.0 and max_extrapolation_s >= 0.0 and capacity >= 2):
            raise ValueError("odometry history: horizon_s > 0, max_extrapolation_s >= 0 and capacity >= 2")
        self.horizon_s = float(horizon_s)
        self.max_extrapolation_s = float(max_extrapolation_s)
        self._buf = np.zeros((int(capacity), 4))  # stamp, x, y, unwrapped yaw
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def clear(self) -> None:
        """Forget every pose (a clock reset)."""
        self._n = 0

    def add(self, stamp: float, x: float, y: float, yaw: float) -> bool:
        """Append a pose; False (ignored) when ``stamp`` is not newer than the newest."""
        n = self._n
        if n and stamp <= self._buf[n - 1, 0]:
            return False
        if n:  # unwrap: the kept yaw differs from the previous one by less than pi
            yaw = self._buf[n - 1, 3] + math.remainder(yaw - self._buf[n - 1, 3], 2.0 * math.pi)
        keep = self._buf[:n]
        old = np.count_nonzero(keep[:, 0] < stamp - self.horizon_s)
        drop = max(old, n + 1 - len(self._buf))
        if drop:
            self._buf[: n - drop] = keep[drop:].copy()
            n -= drop
        self._buf[n] = (stamp, x, y, yaw)
        self._n = n + 1
        return True

    @property
    def latest(self) -> tuple[float, tuple[float, float, float]] | None:
        """(stamp, (x, y, yaw)) of the newest pose (yaw wrapped to [-pi, pi)), or None."""
        if not self._n:
            return None
        t, x, y, yaw = self._buf[self._n - 1]
        return float(t), (float(x), float(y), math.remainder(float(yaw), 2.0 * math.pi))

    def poses_at(self, times: np.ndarray) -> np.ndarray:
        """(n, 3) poses at ``times`` (s): interpolated inside the history, the oldest before it,
        extrapolated up to ``max_extrapolation_s`` after it (then held). Empty history: ValueError."""
        n = self._n
        if not n:
            raise ValueError("odometry history: no pose yet")
        t = np.asarray(times, dtype=np.float64)
        buf = self._buf[:n]
        out = np.empty(t.shape + (3,))
        if n == 1:
            out[:] = buf[0, 1:]
            return out
        newest = buf[-1, 0]
        tc = np.minimum(t, newest)
        for k in range(3):
            out[..., k] = np.interp(tc, buf[:, 0], buf[:, k + 1])
        ahead = np.clip(t - newest, 0.0, self.max_extrapolation_s)
        if ahead.any():
            dt = buf[-1, 0] - buf[-2, 0]
            vel = (buf[-1, 1:] - buf[-2, 1:]) / dt
            out += ahead[..., None] * vel
        return out
