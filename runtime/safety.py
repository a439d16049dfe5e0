"""The safety layer between the policy and the robot (pure numpy, no I/O).

Three guards, each configurable in :class:`SafetyConfig` and each reported by name in the
controller's status when it intervenes:

- **stale input** (``stale_scan`` / ``stale_odom`` / ``no_scan`` / ``no_odom``): no scan or no
  odometry within ``stale_timeout_s`` (adapter clock, i.e. the ROS node clock, so
  ``use_sim_time`` works; data age from the stamps where the clocks agree, see
  :mod:`tb3nav.runtime.stamps`) -> zero command. The TurtleBot3 firmware holds the last command
  forever, so the adapter calls the controller's watchdog ``tick(now)`` on a timer and publishes
  the zeros it returns. Worst case a command is held ``stale_timeout_s`` + one watchdog period
  after the last input (:func:`worst_case_hold`); the defaults (0.3 s + 1/20 Hz = 0.35 s) stay
  within the collision guard's look-ahead ``horizon_s`` (0.4 s), so the robot never drives
  further on old data than the guard checked (at most 0.35 s x 0.22 m/s = 7.7 cm for a burger).
- **sparse scans** (``sparse_scan_slow``, ``vanished_returns``, ``blind_scan``): the rule of
  :mod:`tb3nav.runtime.scan_memory` (open space vs a blind lidar or a dead-zone obstacle).
- **collision guard** (``collision_stop``): the commanded motion ``(v, w)``, held for
  ``horizon_s``, is swept along its arc; if the robot's body (a disc of ``radius_m``) would come
  closer than ``stop_distance_m`` to a valid return of the *raw cleaned scan* (full lidar
  resolution, not the 24 reduced beams) AND closer than it is now, the linear velocity is set to
  0 and the policy's rotation continues. Returns are moved to the base frame with the lidar
  mount offset ``lidar_x_m``. It releases once the swept clearance exceeds
  ``release_distance_m`` (hysteresis). Sweeping the arc instead of a straight corridor lets the
  policy graze past an obstacle it is turning away from (as it was trained to) and still stops
  it driving into one.
  **Shield** (``collision_shield``): before stopping, the guard tries the other commands of the
  contract's action table (same linear speed, turn rates nearest to the policy's first) and
  drives the first whose swept arc is clear — the smallest change to the policy's choice that
  keeps the robot moving. Only when none is clear does it stop.
  **Escape turn** (``collision_escape``): a policy trained without the guard may keep choosing
  "straight" (omega 0) in front of an obstacle; stopped, its state no longer changes and the
  robot would wait forever. So while stopped with a non-turning command, the guard turns in
  place toward the more open front quadrant at ``escape_angular_rad_s`` (default: the
  contract's slowest non-zero turn), keeping that side until the stop releases.
- **limits** (``clamp_linear`` / ``clamp_angular`` / ``non_finite_command``): the command is
  clamped to the robot model's limits (``ROBOT_MODELS``, or lower overrides) and never NaN/inf.

``SafetyConfig.enabled = False`` turns off the stale and collision guards (for benches and
tests); limits and the finite check always apply.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tb3nav.runtime.scan import ScanGeometry, ScanReading, read_scan

# Intervention names (stable strings: they appear in the status JSON).
STALE_SCAN = "stale_scan"
STALE_ODOM = "stale_odom"
NO_SCAN = "no_scan"
NO_ODOM = "no_odom"
COLLISION_STOP = "collision_stop"
CLAMP_LINEAR = "clamp_linear"
CLAMP_ANGULAR = "clamp_angular"
NON_FINITE_COMMAND = "non_finite_command"
BLIND_SCAN = "blind_scan"
COLLISION_ESCAPE = "collision_escape"
COLLISION_SHIELD = "collision_shield"

_NO_POINTS = np.zeros(0, dtype=np.complex128)


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety layer (m, s, m/s, rad/s).

    Attributes:
        enabled: stale-input and collision guards on (limits are always on).
        stale_timeout_s: max age of the last scan and the last odometry (adapter clock).
        collision_guard: the collision guard on.
        stop_distance_m: clearance (body to nearest return) along the commanded arc below
            which linear velocity is 0.
        release_distance_m: swept clearance needed to release a collision stop (>= stop).
        horizon_s: how long the commanded motion is swept ahead (s); about two control
            periods covers a scan period plus latency.
        max_linear_m_s: lower linear limit than the robot model's (None = the model's).
        max_angular_rad_s: lower angular limit than the robot model's (None = the model's).
        clock_reset_s: a stamp going backwards by more than this is taken as a clock reset
            (simulation reset, bag loop) and accepted; smaller steps back are rejected.
        refuse_blind_scans: the sparse-scan rule on (:mod:`tb3nav.runtime.scan_memory`): a
            scan without a single valid return (lidar blocked, unplugged or failing) that is not
            explained as open space gives a zero command instead of driving "into free space";
            sparse scans that are not open space are slowed.
        escape_turn: while a collision stop holds and the policy does not turn, turn in place
            toward the more open side (avoids a stop that never releases).
        escape_angular_rad_s: rate of the escape turn (rad/s); None = the contract's slowest
            non-zero turn.
        shield: when the policy's command is blocked, drive the nearest clear command of the
            contract's action table instead of stopping.
        sparse_valid_fraction: a scan with fewer valid rays than this fraction is sparse (see
            :mod:`tb3nav.runtime.scan_memory`; 0 = the sparse rule off).
        sparse_max_linear_m_s: linear speed cap on sparse scans that are not open space.
        near_field_m: valid returns this close to the lidar are remembered (dead-zone memory).
        memory_s: a remembered return is forgotten after this long (s).
        max_stamp_skew_s: stamps further than this from the node clock (once the clocks are
            found to agree) are rejected; 0 = stamps never judged (see :mod:`tb3nav.runtime.stamps`).
    """

    enabled: bool = True
    stale_timeout_s: float = 0.3
    collision_guard: bool = True
    stop_distance_m: float = 0.0
    release_distance_m: float = 0.01
    horizon_s: float = 0.4
    max_linear_m_s: float | None = None
    max_angular_rad_s: float | None = None
    clock_reset_s: float = 1.0
    refuse_blind_scans: bool = True
    escape_turn: bool = True
    escape_angular_rad_s: float | None = None
    shield: bool = True
    sparse_valid_fraction: float = 0.1
    sparse_max_linear_m_s: float = 0.05
    near_field_m: float = 0.5
    memory_s: float = 5.0
    max_stamp_skew_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("sparse_valid_fraction", "sparse_max_linear_m_s", "near_field_m", "memory_s",
                     "max_stamp_skew_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"safety {name}: must be finite and >= 0, got {v}")
        if self.sparse_valid_fraction > 1.0:
            raise ValueError(f"safety sparse_valid_fraction: must be <= 1, got {self.sparse_valid_fraction}")
        for name in ("stale_timeout_s", "clock_reset_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"safety {name}: must be finite and > 0, got {v}")
        for name in ("stop_distance_m", "release_distance_m", "horizon_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"safety {name}: must be finite and >= 0, got {v}")
        if self.release_distance_m < self.stop_distance_m:
            raise ValueError(
                f"safety release_distance_m: {self.release_distance_m} is below stop_distance_m "
                f"{self.stop_distance_m}"
            )
        for name in ("max_linear_m_s", "max_angular_rad_s", "escape_angular_rad_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise ValueError(f"safety {name}: must be None or finite and >= 0, got {v}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def worst_case_hold(config: SafetyConfig, watchdog_rate_hz: float, max_linear_m_s: float) -> tuple[float, float]:
    """(s, m): how long a command can be held after the last input before the watchdog's zero
    leaves, and how far the robot travels meanwhile at ``max_linear_m_s``."""
    hold = config.stale_timeout_s + 1.0 / max(float(watchdog_rate_hz), 1e-9)
    return hold, hold * float(max_linear_m_s)


class SafetyGuard:
    """Applies :class:`SafetyConfig` to commands; holds the collision guard's hysteresis state.

    Args:
        config: thresholds.
        robot: one entry of ``ROBOT_MODELS`` (radius_m, max_linear_m_s, max_angular_rad_s,
            lidar_x_m).
        max_range_m: the contract's max range (value of "no return" after cleaning).
        escape_rate_rad_s: escape turn rate (rad/s) when ``config.escape_angular_rad_s`` is None.
        turn_rates_rad_s: the contract's angular velocities, the shield's alternatives.
    """

    def __init__(
        self, config: SafetyConfig, robot: dict[str, float], max_range_m: float,
        escape_rate_rad_s: float = 0.75, turn_rates_rad_s: tuple[float, ...] = (),
    ) -> None:
        self.config = config
        self.robot = dict(robot)
        self.radius_m = float(robot["radius_m"])
        self.lidar_x_m = float(robot.get("lidar_x_m", 0.0))
        self.max_linear_m_s = _lower(float(robot["max_linear_m_s"]), config.max_linear_m_s)
        self.max_angular_rad_s = _lower(float(robot["max_angular_rad_s"]), config.max_angular_rad_s)
        self.max_range_m = float(max_range_m)
        self.collision_active = False
        self.clearance_m: float | None = None  # swept clearance (m) of the last stop
        rate = config.escape_angular_rad_s if config.escape_angular_rad_s is not None else escape_rate_rad_s
        self.escape_rate_rad_s = float(rate)
        self.escape_sign = 0.0  # +1 left / -1 right while an escape turn holds
        self.turn_rates_rad_s = tuple(float(w) for w in turn_rates_rad_s)
        self._arcs: dict[tuple[float, float], np.ndarray] = {}  # (k, 1) complex arc per command
        # obstacles not in this scan (base frame x + i y; m): vanished near returns, see scan_memory
        self.extra_points: np.ndarray = _NO_POINTS

    # ---- stale input ----------------------------------------------------------------
    def stale_reasons(self, now: float, last_scan_rx: float | None, last_odom_rx: float | None) -> list[str]:
        """Names of the stale inputs at ``now`` (s, adapter clock); empty when all fresh.

        A receive time in the future by more than the timeout (the clock jumped back) also
        counts as stale.
        """
        if not self.config.enabled:
            return []
        timeout = self.config.stale_timeout_s
        reasons = []
        if last_scan_rx is None:
            reasons.append(NO_SCAN)
        elif abs(now - last_scan_rx) > timeout:
            reasons.append(STALE_SCAN)
        if last_odom_rx is None:
            reasons.append(NO_ODOM)
        elif abs(now - last_odom_rx) > timeout:
            reasons.append(STALE_ODOM)
        return reasons

    # ---- collision guard ------------------------------------------------------------
    # The public methods take the scan either as the reducer's ScanReading (the controller: the
    # scan is read once) or as raw ranges with their geometry (read here).
    def _read(self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry) -> ScanReading:
        return ranges if isinstance(ranges, ScanReading) else read_scan(ranges, geometry, self.max_range_m)

    def points(
        self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry, reach_m: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Valid returns within ``reach_m`` of the base centre, as base-frame x, y (m)."""
        z = self._points(self._read(ranges, geometry), reach_m)
        return z.real, z.imag

    def _points(self, scan: ScanReading, reach_m: float) -> np.ndarray:
        """:meth:`points` as complex base-frame positions ``x + i y`` (m), vanished returns included."""
        idx = np.flatnonzero(scan.within(reach_m + abs(self.lidar_x_m)))
        extra = self.extra_points
        if extra.size:
            extra = extra[np.abs(extra) <= reach_m]
        if idx.size == 0 and extra.size == 0:  # open space, the usual case: nothing to sweep against
            return _NO_POINTS
        z = scan.points(idx)
        if self.lidar_x_m:
            z += self.lidar_x_m  # laser -> base frame
        return np.concatenate((z, extra)) if extra.size else z

    def _arc(self, linear: float, angular: float) -> np.ndarray:
        """Centres ``x + i y`` of the body along the commanded arc, every ~5 mm; cached per command."""
        key = (linear, angular)
        arc = self._arcs.get(key)
        if arc is None:
            horizon = self.config.horizon_s
            k = max(2, int(math.ceil(abs(linear) * horizon / 0.005)))
            t = np.linspace(horizon / k, horizon, k)
            arc = np.empty(k, dtype=np.complex128)
            if abs(angular) > 1e-6:
                arc.real, arc.imag = linear / angular * np.sin(angular * t), linear / angular * (1.0 - np.cos(angular * t))
            else:
                arc.real, arc.imag = linear * t, 0.0
            arc = arc[:, None]  # (k, 1): broadcasts against the points
            if len(self._arcs) < 64:  # the contract's few commands; bounded for odd callers
                self._arcs[key] = arc
        return arc

    def swept_clearance(
        self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry, linear: float, angular: float,
    ) -> tuple[float, float]:
        """(clearance now, smallest clearance along the arc) in m; ``inf`` when nothing is near.

        The arc is the unicycle motion ``(linear m/s, angular rad/s)`` held for ``horizon_s``,
        sampled every ~5 mm of travel; clearance = distance from the body disc to a return.
        """
        z = self._points(self._read(ranges, geometry), self._reach(linear))
        if z.size == 0:
            return math.inf, math.inf
        return self._clearances(z, linear, angular)

    def _reach(self, linear: float) -> float:
        """Distance (m) from the base centre beyond which no return can matter to the sweep."""
        return abs(linear) * self.config.horizon_s + self.radius_m + self.config.release_distance_m

    @staticmethod
    def _blocks(now: float, along: float, limit: float) -> bool:
        """The swept motion comes within ``limit`` of a return and closer than the body is now."""
        return along < limit and along < now - 1e-4

    def _clearances(self, z: np.ndarray, linear: float, angular: float) -> tuple[float, float]:
        """(now, along the arc) clearances (m) of the base-frame points ``z`` (complex, non-empty)."""
        now = float(np.abs(z).min()) - self.radius_m
        return now, float(np.abs(z - self._arc(linear, angular)).min()) - self.radius_m

    def _guarding(self, linear: float) -> bool:
        return self.config.enabled and self.config.collision_guard and linear > 0.0

    def collision_check(
        self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry, linear: float, angular: float,
    ) -> bool:
        """Update and return the collision stop state for a new scan and command (hysteresis).

        Stops when the swept clearance is below the stop (or, while stopped, the release)
        distance and the motion would bring the body closer than it is now (so moving away
        from something already close is allowed). ``clearance_m`` holds the swept clearance.
        """
        if not self._guarding(linear):
            return self._collision(_NO_POINTS, linear, angular)
        return self._collision(self._points(self._read(ranges, geometry), self._reach(linear)), linear, angular)

    def _collision(self, z: np.ndarray, linear: float, angular: float) -> bool:
        """:meth:`collision_check` on the points within reach of ``linear``."""
        if not self._guarding(linear):
            self.collision_active = False
            self.clearance_m = None
            return False
        limit = self.config.release_distance_m if self.collision_active else self.config.stop_distance_m
        now, along = self._clearances(z, linear, angular) if z.size else (math.inf, math.inf)
        self.collision_active = self._blocks(now, along, limit)
        self.clearance_m = along if self.collision_active else None
        return self.collision_active

    # ---- limits ---------------------------------------------------------------------
    def limit(self, linear: float, angular: float, interventions: list[str]) -> tuple[float, float]:
        """Clamp (m/s, rad/s) to the limits; non-finite -> 0. Appends intervention names."""
        linear = float(linear)
        angular = float(angular)
        if not (math.isfinite(linear) and math.isfinite(angular)):
            interventions.append(NON_FINITE_COMMAND)
            return 0.0, 0.0
        if abs(linear) > self.max_linear_m_s:
            interventions.append(CLAMP_LINEAR)
            linear = math.copysign(self.max_linear_m_s, linear)
        if abs(angular) > self.max_angular_rad_s:
            interventions.append(CLAMP_ANGULAR)
            angular = math.copysign(self.max_angular_rad_s, angular)
        return linear, angular

    def apply(
        self, linear: float, angular: float, ranges: np.ndarray | ScanReading, geometry: ScanGeometry,
        interventions: list[str],
    ) -> tuple[float, float]:
        """Collision guard then limits for a policy command; appends intervention names.

        ``ranges``: the reducer's :class:`ScanReading` of the scan (or raw ranges, read here).
        """
        linear, angular = float(linear), float(angular)
        if self._guarding(linear):
            scan = self._read(ranges, geometry)
            z = self._points(scan, self._reach(linear))  # once: the check and the shield share them
        else:
            scan, z = None, _NO_POINTS
        if self._collision(z, linear, angular):
            alternative = self._alternative(z, linear, angular)
            if alternative is not None:
                interventions.append(COLLISION_SHIELD)
                return self.limit(linear, alternative, interventions)
            interventions.append(COLLISION_STOP)
            linear = min(linear, 0.0)  # no forward motion; rotation (and reverse) pass
            if self.config.escape_turn and abs(angular) < 1e-6:
                if self.escape_sign == 0.0:
                    self.escape_sign = self._open_side(scan)  # type: ignore[arg-type]  (guarding -> read)
                angular = self.escape_sign * self.escape_rate_rad_s
                interventions.append(COLLISION_ESCAPE)
        else:
            self.escape_sign = 0.0
        return self.limit(linear, angular, interventions)

    def clear_alternative(
        self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry, linear: float, angular: float,
    ) -> float | None:
        """The contract turn rate nearest to ``angular`` whose swept arc is clear, or None."""
        if not self.config.shield:
            return None
        return self._alternative(self._points(self._read(ranges, geometry), self._reach(linear)), linear, angular)

    def _alternative(self, z: np.ndarray, linear: float, angular: float) -> float | None:
        """:meth:`clear_alternative` on the points within reach of ``linear``."""
        if not self.config.shield:
            return None
        for w in sorted(self.turn_rates_rad_s, key=lambda w: abs(w - angular)):
            if abs(w - angular) < 1e-9:
                continue
            if z.size == 0:
                return w
            now, along = self._clearances(z, linear, w)
            if not self._blocks(now, along, self.config.stop_distance_m):
                return w
        return None

    def open_side(self, ranges: np.ndarray | ScanReading, geometry: ScanGeometry) -> float:
        """+1.0 if the front-left quadrant is more open (mean cleaned range) than the right, else -1.0."""
        return self._open_side(self._read(ranges, geometry))

    @staticmethod
    def _open_side(scan: ScanReading) -> float:
        cos_a, sin_a = scan.unit.real, scan.unit.imag
        front = cos_a > 0.0
        r = scan.ranges
        left, right = r[front & (sin_a > 0.0)], r[front & (sin_a < 0.0)]
        mean_left = float(left.mean()) if left.size else 0.0
        mean_right = float(right.mean()) if right.size else 0.0
        return 1.0 if mean_left >= mean_right else -1.0

    def reset(self) -> None:
        self.extra_points = _NO_POINTS
        self.collision_active = False
        self.clearance_m = None
        self.escape_sign = 0.0


def _lower(model_limit: float, override: float | None) -> float:
    return model_limit if override is None else min(model_limit, float(override))
