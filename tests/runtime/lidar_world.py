"""A small 2-D world for the safety tests: discs (posts, people, movers) and an optional square
room, an LDS-01-format lidar (0.0 = no return; optionally rotating: each ray from the pose at
its own time, in the LDS driver's reversed acquisition order) and odometry at 20 Hz (optionally
lagged), driving a real :class:`Controller` with its watchdog. Pure numpy, seeded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from tb3nav.core.contract import ROBOT_MODELS
from tb3nav.runtime.controller import Controller
from tb3nav.core.scan import ScanGeometry

LDS = ScanGeometry.lds01()
PERIOD = 0.2  # one LDS revolution (s)
DT = 0.05  # odometry and watchdog period (s)
RADIUS = ROBOT_MODELS["burger"]["radius_m"]
LIDAR_X = ROBOT_MODELS["burger"]["lidar_x_m"]


@dataclass
class Disc:
    """A disc of radius ``r`` (m) at ``path(t) -> (x, y)`` (odom frame, m)."""

    r: float
    path: Callable[[float], tuple[float, float]]

    def at(self, t: float) -> tuple[float, float]:
        return self.path(t)


def fixed(x: float, y: float) -> Callable[[float], tuple[float, float]]:
    return lambda t: (x, y)


def cast(ox: float | np.ndarray, oy: float | np.ndarray, a: np.ndarray, discs: list[tuple[float, float, float]], room: float | None,
         max_range: float = 3.5) -> np.ndarray:
    """Ranges (m; 0.0 = nothing within ``max_range``) of rays from (ox, oy) at angles ``a``."""
    c, s = np.cos(a), np.sin(a)
    best = np.full(a.shape, np.inf)
    if room is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            tx = np.where(c > 1e-12, (room - ox) / c, np.where(c < -1e-12, (-room - ox) / c, np.inf))
            ty = np.where(s > 1e-12, (room - oy) / s, np.where(s < -1e-12, (-room - oy) / s, np.inf))
        best = np.minimum(best, np.minimum(tx, ty))
    for cx, cy, r in discs:
        dx, dy = cx - ox, cy - oy
        b = dx * c + dy * s
        disc = b * b - (dx * dx + dy * dy - r * r)
        t = b - np.sqrt(np.maximum(disc, 0.0))
        hit = (disc >= 0.0) & (t > 0.0)
        best = np.where(hit & (t < best), t, best)
    best[best > max_range] = 0.0
    return best


@dataclass
class World:
    """The robot (a unicycle driven by the controller's commands) among ``discs`` in an optional
    room of half-width ``room`` (m). ``noise_m``: range noise (0: a noiseless lidar)."""

    controller: Controller
    discs: list[Disc] = field(default_factory=list)
    room: float | None = None
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotating: bool = False
    odom_lag_s: float = 0.0
    noise_m: float = 0.005
    seed: int = 0
    lidar: Callable[[float, np.ndarray], np.ndarray] | None = None  # fault: (t, ranges) -> ranges

    def __post_init__(self) -> None:
        self.t = 0.0
        self.v = self.w = 0.0
        self.rng = np.random.default_rng(self.seed)
        self.trace: list[tuple[float, float, float]] = []  # (t, x, y, yaw) ... of the true pose
        self.cmds: list[tuple[float, float, float, str, str]] = []  # (t, v, w, state, rule)
        self.acted: set[str] = set()  # every intervention named in a status
        self.collided = False
        self._poses: list[tuple[float, float, float, float]] = [(0.0, *self.pose)]

    def true_poses(self, t: np.ndarray) -> np.ndarray:
        """(n, 3) poses at times ``t`` (s) from the recorded 1 ms trace (linear between samples)."""
        tail = self._poses[-160:]  # the last 0.8 s (5 ms samples): every time asked lies within it
        arr = np.asarray(tail if len(tail) > 1 else tail * 2, dtype=np.float64)
        return np.stack([np.interp(t, arr[:, 0], arr[:, k]) for k in (1, 2, 3)], axis=-1)

    def true_pose(self, t: float) -> tuple[float, float, float]:
        x, y, yaw = self.true_poses(np.array([t]))[0]
        return float(x), float(y), float(yaw)

    def scan(self) -> tuple[np.ndarray, float]:
        """(ranges, stamp) of the revolution that ends now; stamp = its first acquired ray's time."""
        n = LDS.num_ranges
        idx = np.arange(n)
        if self.rotating:
            start = self.t - PERIOD
            order = (n - 1) - idx  # message ray i is acquired (n-1-i)-th (LDS driver)
            times = start + order * (PERIOD / n)
        else:
            start = self.t
            times = np.full(n, self.t)
        poses = self.true_poses(times)  # each ray from the pose at its own time
        x, y, yaw = poses[:, 0], poses[:, 1], poses[:, 2]
        ox, oy = x + LIDAR_X * np.cos(yaw), y + LIDAR_X * np.sin(yaw)
        mid = float(times.mean())  # movers at the revolution's middle
        discs = [(*d.at(mid), d.r) for d in self.discs]
        out = cast(ox, oy, yaw + idx * LDS.angle_increment, discs, self.room)
        if self.noise_m:
            hit = out > 0.0
            out[hit] += self.rng.normal(0.0, self.noise_m, int(hit.sum()))
        r = out.astype(np.float32)
        if self.lidar is not None:
            r = self.lidar(self.t, r)
        return r, start

    def publish(self, out) -> None:
        if out is not None:
            self.v, self.w = out.command.linear_m_s, out.command.angular_rad_s
            self.cmds.append((self.t, self.v, self.w, out.status.state, out.status.rule))
            self.acted.update(out.status.interventions)

    def run(self, seconds: float, scan_every: int = 4) -> None:
        """Odometry and the watchdog at 20 Hz, a scan every ``scan_every`` odometry periods."""
        steps = int(round(seconds / DT))
        c = self.controller
        for _ in range(steps):
            k = int(round(self.t / DT))
            stamp = self.t - self.odom_lag_s
            if stamp >= 0.0:
                self.publish(c.on_odom(*self.true_pose(stamp), stamp=stamp, now=self.t))
            if k % scan_every == 0 and self.t >= PERIOD - 1e-9:
                ranges, stamp = self.scan()
                self.publish(c.on_scan(ranges, self.geometry, stamp=stamp, now=self.t))
            self.publish(c.tick(self.t))
            self._move(DT)

    def _move(self, dt: float) -> None:
        """The exact unicycle arc over ``dt``, recorded every 5 ms, checked for contact."""
        x0, y0, yaw0 = self.pose
        t0 = self.t
        for k in range(1, 11):
            h = dt * k / 10
            if abs(self.w) > 1e-9:
                x = x0 + self.v / self.w * (math.sin(yaw0 + self.w * h) - math.sin(yaw0))
                y = y0 - self.v / self.w * (math.cos(yaw0 + self.w * h) - math.cos(yaw0))
            else:
                x, y = x0 + self.v * h * math.cos(yaw0), y0 + self.v * h * math.sin(yaw0)
            yaw = yaw0 + self.w * h
            t = round(t0 + h, 9)
            self._poses.append((t, x, y, yaw))
            for d in self.discs:
                cx, cy = d.at(t)
                if math.hypot(cx - x, cy - y) < d.r + RADIUS:
                    self.collided = True
            if self.room is not None and max(abs(x), abs(y)) > self.room - RADIUS:
                self.collided = True
        self.t = round(t0 + dt, 9)
        self.pose = (x, y, yaw)

    @property
    def geometry(self) -> ScanGeometry:
        """LDS-01's layout; a rotating lidar's scans say their timing (as the mock robot's do)."""
        if not self.rotating:
            return LDS
        return replace(LDS, time_increment=PERIOD / LDS.num_ranges, scan_time=PERIOD)

    # ---- what happened -------------------------------------------------------------------
    def rules(self) -> set[str]:
        """Every rule named in a status (the one that acted and every intervention)."""
        return {c[4] for c in self.cmds if c[4]} | self.acted

    def states(self) -> set[str]:
        return {c[3] for c in self.cmds}

    def longest_stop_s(self, rules: set[str] | None = None) -> float:
        """The longest run of zero commands named by an input rule in ``rules`` (all: None), s."""
        longest, since = 0.0, None
        for t, v, w, state, rule in self.cmds:
            stopped = v == 0.0 and w == 0.0 and rule and (rules is None or rule in rules) and state != "reached"
            if stopped and since is None:
                since = t
            elif not stopped and since is not None:
                longest, since = max(longest, t - since), None
        if since is not None:
            longest = max(longest, self.t - since)
        return longest

    def forward_after(self, t0: float) -> list:
        return [c for c in self.cmds if c[0] > t0 and c[1] > 0.0]
