"""The safety layer between the policy and the robot (pure numpy, no I/O).

Three guards, each configurable in :class:`SafetyConfig` and each reported by name in the
controller's status when it intervenes:

- **stale input** (``stale_scan`` / ``stale_odom`` / ``no_scan`` / ``no_odom``): no scan or no
  odometry received within ``stale_timeout_s`` (adapter clock, i.e. the ROS node clock, so
  ``use_sim_time`` works) -> zero command. The TurtleBot3 firmware holds the last command
  forever, so the adapter calls the controller's watchdog ``tick(now)`` on a timer and publishes
  the zeros it returns.
- **collision guard** (``collision_stop``): a valid return of the *raw cleaned scan* (full lidar
  resolution, not the 24 reduced beams) inside the stop zone ahead of the robot -> linear
  velocity 0, the policy's rotation continues. The zone is in the base frame (the lidar mount
  offset ``lidar_x_m`` is applied): the corridor ``|y| <= radius + lateral_margin_m`` ahead of
  the robot, from its body (a disc of ``radius_m``) out to ``stop_distance_m`` of clearance. It
  releases once the zone, grown to ``release_distance_m``, is clear (hysteresis).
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
from functools import lru_cache
from typing import Any

import numpy as np

from tb3nav.runtime.scan import ScanGeometry, clean_ranges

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


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety layer (m, s, m/s, rad/s).

    Attributes:
        enabled: stale-input and collision guards on (limits are always on).
        stale_timeout_s: max age of the last scan and the last odometry (adapter clock).
        collision_guard: the front collision guard on.
        stop_distance_m: clearance ahead of the robot's body below which linear velocity is 0.
        release_distance_m: clearance needed to release a collision stop (>= stop distance).
        lateral_margin_m: the stop corridor's half width is the robot radius plus this.
        max_linear_m_s: lower linear limit than the robot model's (None = the model's).
        max_angular_rad_s: lower angular limit than the robot model's (None = the model's).
        clock_reset_s: a stamp going backwards by more than this is taken as a clock reset
            (simulation reset, bag loop) and accepted; smaller steps back are rejected.
        refuse_blind_scans: a scan without a single valid return (all 0/NaN/inf/out of
            limits: lidar blocked, unplugged or failing) gives a zero command instead of
            driving "into free space".
        escape_turn: while a collision stop holds and the policy does not turn, turn in place
            toward the more open side (avoids a stop that never releases).
        escape_angular_rad_s: rate of the escape turn (rad/s); None = the contract's slowest
            non-zero turn.
    """

    enabled: bool = True
    stale_timeout_s: float = 0.5
    collision_guard: bool = True
    stop_distance_m: float = 0.10
    release_distance_m: float = 0.15
    lateral_margin_m: float = 0.02
    max_linear_m_s: float | None = None
    max_angular_rad_s: float | None = None
    clock_reset_s: float = 1.0
    refuse_blind_scans: bool = True
    escape_turn: bool = True
    escape_angular_rad_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("stale_timeout_s", "clock_reset_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"safety {name}: must be finite and > 0, got {v}")
        for name in ("stop_distance_m", "release_distance_m", "lateral_margin_m"):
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


@lru_cache(maxsize=16)
def _ray_directions(angle_min: float, angle_increment: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin (float32) of each ray's direction in the laser frame."""
    a = angle_min + angle_increment * np.arange(n, dtype=np.float64)
    return np.cos(a).astype(np.float32), np.sin(a).astype(np.float32)


class SafetyGuard:
    """Applies :class:`SafetyConfig` to commands; holds the collision guard's hysteresis state.

    Args:
        config: thresholds.
        robot: one entry of ``ROBOT_MODELS`` (radius_m, max_linear_m_s, max_angular_rad_s,
            lidar_x_m).
        max_range_m: the contract's max range (value of "no return" after cleaning).
        escape_rate_rad_s: escape turn rate (rad/s) when ``config.escape_angular_rad_s`` is None.
    """

    def __init__(
        self, config: SafetyConfig, robot: dict[str, float], max_range_m: float,
        escape_rate_rad_s: float = 0.75,
    ) -> None:
        self.config = config
        self.robot = dict(robot)
        self.radius_m = float(robot["radius_m"])
        self.lidar_x_m = float(robot.get("lidar_x_m", 0.0))
        self.half_width_m = self.radius_m + config.lateral_margin_m
        self.max_linear_m_s = _lower(float(robot["max_linear_m_s"]), config.max_linear_m_s)
        self.max_angular_rad_s = _lower(float(robot["max_angular_rad_s"]), config.max_angular_rad_s)
        self.max_range_m = float(max_range_m)
        self.collision_active = False
        self.nearest_front_m: float | None = None  # clearance of the nearest point in the corridor
        rate = config.escape_angular_rad_s if config.escape_angular_rad_s is not None else escape_rate_rad_s
        self.escape_rate_rad_s = float(rate)
        self.escape_sign = 0.0  # +1 left / -1 right while an escape turn holds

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
    def front_clearance(self, ranges: np.ndarray, geometry: ScanGeometry) -> float:
        """Clearance (m) ahead of the robot's body of the nearest valid return in the corridor.

        ``inf`` when the corridor is empty. Points are moved from the laser frame to the base
        frame with ``lidar_x_m``; the body is a disc of ``radius_m``, so the clearance of a
        point (x, y) with |y| <= half width is ``x - sqrt(max(r^2 - y^2, 0))``.
        """
        r = clean_ranges(ranges, geometry.range_min, geometry.range_max, self.max_range_m)
        cos_a, sin_a = _ray_directions(float(geometry.angle_min), float(geometry.angle_increment),
                                       int(geometry.num_ranges))
        x = r * cos_a
        x += np.float32(self.lidar_x_m)
        y = r * sin_a
        np.abs(y, out=y)
        inside = (y <= self.half_width_m) & (x > 0.0) & (r < self.max_range_m)
        if not inside.any():
            return math.inf
        xi = x[inside]
        yi = y[inside]
        body = np.sqrt(np.maximum(self.radius_m * self.radius_m - yi * yi, 0.0))
        return float(np.min(xi - body))

    def zone_hit(self, ranges: np.ndarray, geometry: ScanGeometry, clearance_m: float) -> bool:
        """True if a valid return lies in the corridor within ``clearance_m`` of the body.

        Same answer as ``front_clearance(...) < clearance_m`` (up to float rounding), but per
        scan only two comparisons: the range interval of each ray that falls in the zone is
        computed once per geometry (:func:`_zone_intervals`).
        """
        lo, hi = _zone_intervals(
            float(geometry.angle_min), float(geometry.angle_increment), int(geometry.num_ranges),
            float(geometry.range_min), min(float(geometry.range_max), self.max_range_m),
            self.lidar_x_m, self.radius_m, self.half_width_m, float(clearance_m),
        )
        r = ranges if isinstance(ranges, np.ndarray) else np.asarray(ranges, dtype=np.float32)
        # NaN fails both comparisons; 0.0/negatives are below lo; +inf/out of range above hi.
        return bool(np.logical_and(r >= lo, r <= hi).any())

    def collision_check(self, ranges: np.ndarray, geometry: ScanGeometry) -> bool:
        """Update and return the collision stop state for a new scan (with hysteresis).

        While stopped, ``nearest_front_m`` holds the clearance (m) of the nearest return.
        """
        if not (self.config.enabled and self.config.collision_guard):
            self.collision_active = False
            return False
        limit = self.config.release_distance_m if self.collision_active else self.config.stop_distance_m
        self.collision_active = self.zone_hit(ranges, geometry, limit)
        self.nearest_front_m = self.front_clearance(ranges, geometry) if self.collision_active else None
        return self.collision_active

    def is_blind(self, ranges: np.ndarray, geometry: ScanGeometry) -> bool:
        """True if the scan has no valid return at all (and the guard is on)."""
        if not (self.config.enabled and self.config.refuse_blind_scans):
            return False
        lo = geometry.range_min if geometry.range_min > 0.0 else float(np.finfo(np.float32).tiny)
        return not bool(np.logical_and(ranges >= lo, ranges <= geometry.range_max).any())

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
        self, linear: float, angular: float, ranges: np.ndarray, geometry: ScanGeometry,
        interventions: list[str],
    ) -> tuple[float, float]:
        """Collision guard then limits for a policy command; appends intervention names."""
        if self.collision_check(ranges, geometry):
            interventions.append(COLLISION_STOP)
            linear = min(float(linear), 0.0)  # no forward motion; rotation (and reverse) pass
            if self.config.escape_turn and abs(float(angular)) < 1e-6:
                if self.escape_sign == 0.0:
                    self.escape_sign = self.open_side(ranges, geometry)
                angular = self.escape_sign * self.escape_rate_rad_s
                interventions.append(COLLISION_ESCAPE)
        else:
            self.escape_sign = 0.0
        return self.limit(linear, angular, interventions)

    def open_side(self, ranges: np.ndarray, geometry: ScanGeometry) -> float:
        """+1.0 if the front-left quadrant is more open (mean cleaned range) than the right, else -1.0."""
        r = clean_ranges(ranges, geometry.range_min, geometry.range_max, self.max_range_m)
        cos_a, sin_a = _ray_directions(float(geometry.angle_min), float(geometry.angle_increment),
                                       int(geometry.num_ranges))
        front = cos_a > 0.0
        left, right = r[front & (sin_a > 0.0)], r[front & (sin_a < 0.0)]
        mean_left = float(left.mean()) if left.size else 0.0
        mean_right = float(right.mean()) if right.size else 0.0
        return 1.0 if mean_left >= mean_right else -1.0

    def reset(self) -> None:
        self.collision_active = False
        self.nearest_front_m = None
        self.escape_sign = 0.0


def _lower(model_limit: float, override: float | None) -> float:
    return model_limit if override is None else min(model_limit, float(override))


@lru_cache(maxsize=16)
def _zone_intervals(
    angle_min: float, angle_increment: float, n: int, range_min: float, range_max: float,
    lidar_x: float, radius: float, half_width: float, clearance: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Per ray, the ranges [lo, hi] (float32, m) whose point lies in the stop zone.

    Zone (base frame): ``x > 0``, ``|y| <= half_width``, ``x <= sqrt(max(radius^2 - y^2, 0)) +
    clearance``. Along a ray from the lidar at (lidar_x, 0) with direction (c, s), c > 0, x and
    |y| grow with the range while the body's front edge recedes, so the zone is one interval:
    it is entered where x = 0 and left at the first of |y| = half_width and the front
    boundary. Rays with c <= 0 (pointing sideways/backwards) never stop the robot. Rays outside
    the zone get an empty interval (lo = inf).
    """
    a = angle_min + angle_increment * np.arange(n, dtype=np.float64)
    c, s = np.cos(a), np.abs(np.sin(a))
    fwd = c > 1e-9
    cs = np.where(fwd, c, 1.0)
    lo = np.maximum(np.where(fwd, -lidar_x / cs, np.inf), 0.0)
    lo = np.maximum(lo, max(range_min, float(np.finfo(np.float32).tiny)))
    with np.errstate(divide="ignore"):
        r_side = np.where(s > 0, half_width / np.where(s > 0, s, 1.0), np.inf)
    dx = clearance - lidar_x  # distance from the lidar to the line x = clearance
    r_line = dx / cs  # where the ray crosses x = clearance
    on_line = r_line * s >= radius  # there the body edge is already behind: exit on the line
    disc = np.maximum(radius * radius - (s * dx) ** 2, 0.0)
    r_arc = c * dx + np.sqrt(disc)  # exit through the disc of radius `radius` centred at x = clearance
    r_front = np.where(on_line, r_line, r_arc)
    hi = np.minimum(np.minimum(r_side, r_front), range_max)
    empty = ~fwd | (hi < lo)
    lo = np.where(empty, np.inf, lo)
    # Widen by a float32 ulp-scale margin so the comparison agrees with the exact test.
    return (lo * (1 - 1e-6)).astype(np.float32), (hi * (1 + 1e-6)).astype(np.float32)
