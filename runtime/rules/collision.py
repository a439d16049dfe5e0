"""The collision arc: no forward motion into what the lidar sees or remembers (m, s, base frame).

The commanded ``(v, w)``, held for ``horizon_s``, is swept along its arc; if the body (a disc of
``radius_m``) would come closer than ``stop_distance_m`` to a return AND closer than that point is
now, forward motion stops (``collision_stop``) and the turn goes on; it releases above
``release_distance_m``. Returns: the raw cleaned scan (lidar offset ``lidar_x_m``) plus the
remembered points this scan did not show again; points inside the body are counted, never
masking. ``collision_shield`` drives the nearest clear command of the action table first;
``collision_escape`` turns in place toward the more open front quadrant (docs/runtime.md)."""

from __future__ import annotations

import math

import numpy as np

from tb3nav.runtime.rules.base import CommandRule, SafetyContext
from tb3nav.core.scan import ScanGeometry, ScanReading, read_scan
from tb3nav.core.unicycle import arc_from_origin

COLLISION_STOP = "collision_stop"
COLLISION_SHIELD = "collision_shield"
COLLISION_ESCAPE = "collision_escape"

_NO_POINTS = np.zeros(0, dtype=np.complex128)


class CollisionArcRule(CommandRule):
    """Args: stop_distance_m, release_distance_m (m), horizon_s (s), shield, escape_turn,
    escape_rate_rad_s (rad/s), radius_m, lidar_x_m (m), max_range_m (the contract's "no
    return" after cleaning), turn_rates_rad_s (the contract's, the shield's alternatives)."""

    name = COLLISION_STOP

    def __init__(self, stop_distance_m: float = 0.0, release_distance_m: float = 0.01, horizon_s: float = 0.4,
                 shield: bool = True, escape_turn: bool = True, escape_rate_rad_s: float = 0.75,
                 radius_m: float = 0.105, lidar_x_m: float = 0.0, max_range_m: float = 3.5,
                 turn_rates_rad_s: tuple[float, ...] = ()) -> None:
        self.stop_distance_m = float(stop_distance_m)
        self.release_distance_m = float(release_distance_m)
        self.horizon_s = float(horizon_s)
        self.shield = bool(shield)
        self.escape_turn = bool(escape_turn)
        self.escape_rate_rad_s = float(escape_rate_rad_s)
        self.radius_m = float(radius_m)
        self.lidar_x_m = float(lidar_x_m)
        self.max_range_m = float(max_range_m)
        self.turn_rates_rad_s = tuple(float(w) for w in turn_rates_rad_s)
        self._arcs: dict[tuple[float, float], np.ndarray] = {}  # (k, 1) complex arc per command
        self.inside_points = 0  # points inside the body in the last sweep (ignored, reported)
        # obstacles not in this scan (base frame x + i y; m): the memory's unseen points
        self.extra_points: np.ndarray = _NO_POINTS
        self._placed: np.ndarray | None = None
        self.reset()

    def reset(self) -> None:
        self.extra_points = _NO_POINTS
        self.active = False
        self.clearance_m: float | None = None  # swept clearance (m) of the last stop
        self.escape_sign = 0.0  # +1 left / -1 right while an escape turn holds

    def set_horizon(self, horizon_s: float) -> None:
        """Sweep ``horizon_s`` (s) ahead from now on (the guard covers the worst-case hold)."""
        if float(horizon_s) != self.horizon_s:
            self.horizon_s = float(horizon_s)
            self._arcs.clear()

    # ---- the rule --------------------------------------------------------------------
    def filter(self, ctx: SafetyContext, linear: float, angular: float, names: list[str]) -> tuple[float, float]:
        pose = ctx.pose_now or ctx.pose
        if linear > 0.0 and pose is not None:
            self.extra_points = ctx.memory.unseen_near(pose, self._reach(linear))
        else:
            self.extra_points = _NO_POINTS
        self._placed = ctx.scan_base  # the scan's returns where they were taken (None: as read)
        try:
            return self.apply(linear, angular, ctx.scan, names)
        finally:
            self._placed = None

    def apply(self, linear: float, angular: float, scan: ScanReading | None, names: list[str]) -> tuple[float, float]:
        """The rule on one reading (``extra_points`` as set); appends what it did to ``names``."""
        linear, angular = float(linear), float(angular)
        guarding = linear > 0.0 and scan is not None
        z = self._points(scan, self._reach(linear)) if guarding else _NO_POINTS  # type: ignore[arg-type]
        if not self._collision(z, linear, angular):
            self.escape_sign = 0.0
            return linear, angular
        alternative = self._alternative(z, linear, angular)
        if alternative is not None:
            names.append(COLLISION_SHIELD)
            return linear, alternative
        names.append(COLLISION_STOP)
        linear = 0.0  # no forward motion; rotation passes
        if self.escape_turn and abs(angular) < 1e-6:
            if self.escape_sign == 0.0:
                self.escape_sign = self._open_side(scan)  # type: ignore[arg-type]  (guarding -> a scan)
            angular = self.escape_sign * self.escape_rate_rad_s
            names.append(COLLISION_ESCAPE)
        return linear, angular

    # ---- geometry (public for tests and tools: raw ranges with their geometry, or a reading)
    def _read(self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry) -> ScanReading:
        return ranges if isinstance(ranges, ScanReading) else read_scan(ranges, geometry, self.max_range_m)

    def points(self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry, reach_m: float,
               ) -> tuple[np.ndarray, np.ndarray]:
        """Returns within ``reach_m`` of the base centre (scan and ``extra_points``), base-frame x, y (m)."""
        z = self._points(self._read(ranges, geometry), reach_m)
        return z.real, z.imag

    def swept_clearance(self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry, linear: float,
                        angular: float) -> tuple[float, float]:
        """(clearance now, smallest clearance along the arc) in m; ``inf`` when nothing is near.

        The arc is the unicycle motion ``(linear m/s, angular rad/s)`` held for ``horizon_s``,
        sampled every ~5 mm of travel; clearance = distance from the body disc to a return.
        """
        z = self._points(self._read(ranges, geometry), self._reach(linear))
        if z.size == 0:
            return math.inf, math.inf
        return self._clearances(z, linear, angular)

    def check(self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry, linear: float, angular: float) -> bool:
        """Update and return the stop state for a scan and command (hysteresis; see the module doc)."""
        z = self._points(self._read(ranges, geometry), self._reach(linear)) if linear > 0.0 else _NO_POINTS
        return self._collision(z, linear, angular)

    def clear_alternative(self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry, linear: float,
                          angular: float) -> float | None:
        """The contract turn rate nearest to ``angular`` whose swept arc is clear, or None."""
        return self._alternative(self._points(self._read(ranges, geometry), self._reach(linear)), linear, angular)

    def open_side(self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry) -> float:
        """+1.0 if the front-left quadrant is more open (mean cleaned range) than the right, else -1.0."""
        return self._open_side(self._read(ranges, geometry))

    # ---- internals ------------------------------------------------------------------
    def _points(self, scan: ScanReading, reach_m: float) -> np.ndarray:
        idx = np.flatnonzero(scan.within(reach_m + abs(self.lidar_x_m) + 0.1))
        extra = self.extra_points
        if extra.size:
            extra = extra[np.abs(extra) <= reach_m]
        if idx.size == 0 and extra.size == 0:  # open space, the usual case: nothing to sweep against
            return _NO_POINTS
        if self._placed is not None:  # each return where it was taken, from the base now
            z = self._placed[idx]
        else:
            z = scan.points(idx)
            if self.lidar_x_m:
                z += self.lidar_x_m  # laser -> base frame
        return np.concatenate((z, extra)) if extra.size else z

    def _arc(self, linear: float, angular: float) -> np.ndarray:
        """Centres ``x + i y`` of the body along the commanded arc, every ~5 mm; cached per command."""
        key = (linear, angular)
        arc = self._arcs.get(key)
        if arc is None:
            horizon = self.horizon_s
            k = max(2, int(math.ceil(abs(linear) * horizon / 0.005)))
            t = np.linspace(horizon / k, horizon, k)
            arc = np.empty(k, dtype=np.complex128)
            arc.real, arc.imag, _ = arc_from_origin(linear, angular, t, straight_eps=1e-6)
            arc = arc[:, None]  # (k, 1): broadcasts against the points
            if len(self._arcs) < 64:  # the contract's few commands; bounded for odd callers
                self._arcs[key] = arc
        return arc

    def _reach(self, linear: float) -> float:
        """Distance (m) from the base centre beyond which no return can matter to the sweep."""
        return abs(linear) * self.horizon_s + self.radius_m + self.release_distance_m

    def _per_point(self, z: np.ndarray, linear: float, angular: float) -> tuple[np.ndarray, np.ndarray]:
        """Per point: (clearance now, smallest clearance along the arc) in m."""
        now = np.abs(z) - self.radius_m
        return now, np.abs(z - self._arc(linear, angular)).min(axis=0) - self.radius_m

    def _clearances(self, z: np.ndarray, linear: float, angular: float) -> tuple[float, float]:
        """(clearance now, along the arc) over the points outside the body (inf: none)."""
        now, along = self._per_point(z, linear, angular)
        out = now >= 0.0
        if not out.any():
            return math.inf, math.inf
        return float(now[out].min()), float(along[out].min())

    def _blocking(self, z: np.ndarray, linear: float, angular: float, limit: float) -> float | None:
        """The smallest swept clearance (m) of the points the motion comes within ``limit`` of and
        closer to than they are now, or None; points inside the body are counted, not judged."""
        now, along = self._per_point(z, linear, angular)
        inside = now < 0.0
        self.inside_points = int(np.count_nonzero(inside))
        hit = ~inside & (along < limit) & (along < now - 1e-4)
        return float(along[hit].min()) if hit.any() else None

    def _collision(self, z: np.ndarray, linear: float, angular: float) -> bool:
        if linear <= 0.0:
            self.active = False
            self.clearance_m = None
            return False
        limit = self.release_distance_m if self.active else self.stop_distance_m
        hit = self._blocking(z, linear, angular, limit) if z.size else None
        self.active = hit is not None
        self.clearance_m = hit
        return self.active

    def _alternative(self, z: np.ndarray, linear: float, angular: float) -> float | None:
        if not self.shield:
            return None
        for w in sorted(self.turn_rates_rad_s, key=lambda w: abs(w - angular)):
            if abs(w - angular) < 1e-9:
                continue
            if z.size == 0 or self._blocking(z, linear, w, self.stop_distance_m) is None:
                return w
        return None

    @staticmethod
    def _open_side(scan: ScanReading) -> float:
        cos_a, sin_a = scan.unit.real, scan.unit.imag
        front = cos_a > 0.0
        r = scan.ranges
        left, right = r[front & (sin_a > 0.0)], r[front & (sin_a < 0.0)]
        mean_left = float(left.mean()) if left.size else 0.0
        mean_right = float(right.mean()) if right.size else 0.0
        return 1.0 if mean_left >= mean_right else -1.0
