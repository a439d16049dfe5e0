"""Safety layer: stale input, collision arc (geometry, lidar offset, hysteresis), limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb3nav.core.contract import ROBOT_MODELS
from tb3nav.runtime.safety import (
    CLAMP_ANGULAR, CLAMP_LINEAR, COLLISION_ESCAPE, COLLISION_SHIELD, COLLISION_STOP, NO_ODOM, NO_SCAN, NON_FINITE_COMMAND, STALE_ODOM, STALE_SCAN,
    SafetyConfig, SafetyGuard,
)
from tb3nav.core.scan import ScanGeometry, read_scan

MAX_RANGE = 3.5
LDS = ScanGeometry.lds01()


def guard(model: str = "burger", **kw) -> SafetyGuard:
    return SafetyGuard(SafetyConfig(**kw), ROBOT_MODELS[model], MAX_RANGE)


def scan_with_point(x_base: float, y_base: float, model: str = "burger") -> np.ndarray:
    """An LDS-01 scan (all no-return) with one return at the base-frame point (x, y)."""
    lx = ROBOT_MODELS[model]["lidar_x_m"]
    ranges = np.zeros(360, dtype=np.float32)
    ang = math.atan2(y_base, x_base - lx)
    i = int(round(ang / LDS.angle_increment)) % 360
    # the range along ray i that lands on the point's x (for small angular errors)
    ranges[i] = math.hypot(x_base - lx, y_base)
    return ranges


def test_config_validation_names_field():
    with pytest.raises(ValueError, match="stale_timeout_s"):
        SafetyConfig(stale_timeout_s=0.0)
    with pytest.raises(ValueError, match="release_distance_m"):
        SafetyConfig(stop_distance_m=0.2, release_distance_m=0.1)
    with pytest.raises(ValueError, match="max_linear_m_s"):
        SafetyConfig(max_linear_m_s=float("nan"))
    assert SafetyConfig().to_dict()["stale_timeout_s"] == 0.3


def test_stale_reasons():
    g = guard()
    assert g.stale.reasons(1.0, None, None) == [NO_SCAN, NO_ODOM]
    assert g.stale.reasons(1.0, 0.9, 0.8) == []
    assert g.stale.reasons(1.0, 0.4, 0.8) == [STALE_SCAN]
    assert g.stale.reasons(1.0, 0.9, 0.3) == [STALE_ODOM]
    assert g.stale.reasons(1.0, 2.0, 0.9) == [STALE_SCAN]  # clock went back
    assert guard(enabled=False).check(9.0) == []


V = 0.15  # the contract's linear speed (m/s)


@pytest.mark.parametrize("model", sorted(ROBOT_MODELS))
def test_swept_clearance_uses_lidar_offset_radius_and_arc(model):
    g = guard(model)
    r = ROBOT_MODELS[model]["radius_m"]
    ranges = scan_with_point(r + 0.05, 0.0, model)  # 5 cm ahead of the body's front
    now, along = g.collision.swept_clearance(ranges, LDS, V, 0.0)
    assert now == pytest.approx(0.05, abs=1e-3)
    assert along == pytest.approx(0.05 - V * g.config.horizon_s, abs=2e-3)  # 6 cm of travel
    # returns out of reach of the swept body are not looked at
    assert g.collision.swept_clearance(scan_with_point(r + 0.3, 0.0, model), LDS, V, 0.0) == (math.inf, math.inf)
    # turning hard away from a point ahead-left keeps the clearance; turning into it loses it
    side = scan_with_point(r + 0.02, 0.1, model)
    _, away = g.collision.swept_clearance(side, LDS, V, -1.5)
    _, into = g.collision.swept_clearance(side, LDS, V, 1.5)
    assert away > into


def test_stop_only_when_the_commanded_motion_would_touch():
    g = guard()
    r = ROBOT_MODELS["burger"]["radius_m"]
    assert g.collision.check(scan_with_point(r + 0.05, 0.0), LDS, V, 0.0)  # 5 cm ahead, 6 cm travel
    g.reset()
    assert not g.collision.check(scan_with_point(r + 0.08, 0.0), LDS, V, 0.0)  # 8 cm: not yet
    assert not g.collision.check(scan_with_point(0.05, r + 0.08), LDS, V, 0.0)  # beside the path
    assert not g.collision.check(scan_with_point(-0.2, 0.0), LDS, V, 0.0)  # behind
    assert not g.collision.check(scan_with_point(r + 0.3, 0.0), LDS, V, 0.0)  # far ahead
    assert not g.collision.check(scan_with_point(r + 0.05, 0.0), LDS, 0.0, 1.5)  # turning in place
    assert g.collision.swept_clearance(np.zeros(360, np.float32), LDS, V, 0.0) == (math.inf, math.inf)
    # already close but driving away from it is allowed
    assert not g.collision.check(scan_with_point(-0.02, r + 0.005), LDS, V, -1.5)


def test_invalid_values_never_trigger():
    g = guard()
    for bad in (0.0, -0.05, float("nan"), float("inf"), 0.01):  # 0.01 < range_min 0.12
        ranges = np.full(360, bad, dtype=np.float32)
        assert not g.collision.check(ranges, LDS, V, 0.0), bad


def test_hysteresis_release_distance():
    g = guard(stop_distance_m=0.02, release_distance_m=0.05)
    r = ROBOT_MODELS["burger"]["radius_m"]
    travel = V * g.config.horizon_s
    assert not g.collision.check(scan_with_point(r + travel + 0.03, 0.0), LDS, V, 0.0)  # 3 cm swept: go
    assert g.collision.check(scan_with_point(r + travel + 0.01, 0.0), LDS, V, 0.0)  # 1 cm: stop
    assert g.collision.check(scan_with_point(r + travel + 0.03, 0.0), LDS, V, 0.0)  # 3 cm: still stopped
    assert not g.collision.check(scan_with_point(r + travel + 0.06, 0.0), LDS, V, 0.0)  # 6 cm: released


def test_swept_clearance_matches_a_brute_force_sweep():
    rng = np.random.default_rng(0)
    geometries = [LDS, ScanGeometry(-2.0862, 0.00614, 681, 0.02, 5.6),
                  ScanGeometry(0.013, 2 * math.pi / 385, 385, 0.0, 100.0)]
    for model in ROBOT_MODELS:
        g = guard(model)
        rad, lx = ROBOT_MODELS[model]["radius_m"], ROBOT_MODELS[model]["lidar_x_m"]
        for geom in geometries:
            ang = geom.angle_min + geom.angle_increment * np.arange(geom.num_ranges)
            for _ in range(40):
                ranges = rng.uniform(0.0, 0.35, geom.num_ranges).astype(np.float32)
                ranges[rng.random(geom.num_ranges) < 0.95] = np.nan
                w = float(rng.choice([-1.5, -0.75, 0.0, 0.75, 1.5]))
                ok = np.isfinite(ranges) & (ranges >= max(geom.range_min, 1e-30))
                px, py = ranges[ok] * np.cos(ang[ok]) + lx, ranges[ok] * np.sin(ang[ok])
                if px.size and float(np.min(np.hypot(px, py))) < rad:
                    continue  # a return inside the body: no meaningful sweep
                best = math.inf
                for t in np.linspace(0.0, g.config.horizon_s, 400)[1:]:
                    cx, cy = ((V / w * math.sin(w * t), V / w * (1 - math.cos(w * t))) if w else (V * t, 0.0))
                    if px.size:
                        best = min(best, float(np.min(np.hypot(px - cx, py - cy))) - rad)
                _, along = g.collision.swept_clearance(ranges, geom, V, w)
                release = g.config.release_distance_m
                if best < release:  # the region where the guard decides: exact
                    assert along == pytest.approx(best, abs=2e-3)
                else:  # farther returns may be skipped, never reported closer than they are
                    assert along >= release - 2e-3


def arc(g, linear, angular, ranges, geometry, names):
    """The collision arc (when on) and the speed limits on one scan alone (no pose, no memory)."""
    scan = read_scan(ranges, geometry, g.max_range_m)
    if g.collision in g.command_rules:
        linear, angular = g.collision.apply(linear, angular, scan, names)
    return g.limits.limit(linear, angular, names)


def test_apply_keeps_rotation_and_reports():
    g = guard()
    r = ROBOT_MODELS["burger"]["radius_m"]
    ev: list[str] = []
    v, w = arc(g, 0.15, 0.75, scan_with_point(r + 0.02, 0.0), LDS, ev)
    assert (v, w) == (0.0, 0.75) and ev == [COLLISION_STOP]
    ev = []
    assert arc(guard(collision_arc=False), 0.15, 0.75, scan_with_point(r + 0.02, 0.0), LDS, ev) == (0.15, 0.75)
    assert ev == []


def test_escape_turn_breaks_a_straight_command_deadlock():
    """Stopped with omega 0 the state never changes: the guard turns toward the open side."""
    r = ROBOT_MODELS["burger"]["radius_m"]
    ranges = scan_with_point(r + 0.03, 0.0)
    ranges[30:60] = 0.4  # front-left is cluttered, front-right (no returns) is open
    g = guard()
    ev: list[str] = []
    v, w = arc(g, 0.15, 0.0, ranges, LDS, ev)
    assert v == 0.0 and w == pytest.approx(-0.75) and ev == [COLLISION_STOP, COLLISION_ESCAPE]
    # the side is kept while the stop holds, even if the scan now looks more open on the left
    ranges2 = scan_with_point(r + 0.03, 0.0)
    ranges2[300:330] = 0.4
    assert arc(g, 0.15, 0.0, ranges2, LDS, [])[1] == pytest.approx(-0.75)
    # a turning policy command passes unchanged; a cleared stop forgets the side
    assert arc(g, 0.15, 1.5, ranges2, LDS, []) == (0.0, 1.5)
    assert arc(g, 0.15, 0.0, np.zeros(360, dtype=np.float32), LDS, []) == (0.15, 0.0)
    assert g.collision.escape_sign == 0.0
    assert arc(g, 0.15, 0.0, ranges2, LDS, [])[1] == pytest.approx(0.75)  # now the left is open
    # configurable rate, and off
    assert arc(guard(escape_angular_rad_s=0.3), 0.15, 0.0, ranges, LDS, [])[1] == pytest.approx(-0.3)
    assert arc(guard(escape_turn=False), 0.15, 0.0, ranges, LDS, []) == (0.0, 0.0)


def test_shield_drives_the_nearest_clear_action_instead_of_stopping():
    """Turning into an obstacle ahead-left: the nearest clear turn rate of the table is taken."""
    rates = (-1.5, -0.75, 0.0, 0.75, 1.5)
    g = SafetyGuard(SafetyConfig(), ROBOT_MODELS["burger"], MAX_RANGE, turn_rates_rad_s=rates)
    r = ROBOT_MODELS["burger"]["radius_m"]
    ranges = scan_with_point(r + 0.03, 0.06)  # just ahead, a little to the left
    ev: list[str] = []
    v, w = arc(g, V, 0.75, ranges, LDS, ev)
    assert ev == [COLLISION_SHIELD] and v == V and w < 0.75
    now, along = g.collision.swept_clearance(ranges, LDS, V, w)
    assert not (along < 0.0 and along < now)  # the substitute is clear
    for w_closer in rates:  # and no rate nearer to the policy's 0.75 is clear
        if abs(w_closer - 0.75) < abs(w - 0.75):
            n2, a2 = g.collision.swept_clearance(ranges, LDS, V, w_closer)
            assert a2 < 0.0 and a2 < n2
    # boxed in (a wall ahead at 3 cm): nothing is clear -> stop, rotation continues
    wall = np.zeros(360, dtype=np.float32)
    for i in range(-60, 61):
        a = math.radians(i)
        wall[i % 360] = (r + 0.03 - ROBOT_MODELS["burger"]["lidar_x_m"]) / math.cos(a)
    ev = []
    assert arc(g, V, 0.75, wall, LDS, ev) == (0.0, 0.75) and ev == [COLLISION_STOP]
    # shield off: the old stop
    off = SafetyGuard(SafetyConfig(shield=False), ROBOT_MODELS["burger"], MAX_RANGE, turn_rates_rad_s=rates)
    ev = []
    assert arc(off, V, 0.75, ranges, LDS, ev) == (0.0, 0.75) and ev == [COLLISION_STOP]


def test_limits_and_non_finite():
    for model, lim in ROBOT_MODELS.items():
        g = guard(model)
        ev: list[str] = []
        v, w = g.limits.limit(10.0, -10.0, ev)
        assert (v, w) == (lim["max_linear_m_s"], -lim["max_angular_rad_s"])
        assert ev == [CLAMP_LINEAR, CLAMP_ANGULAR]
    g = guard(max_linear_m_s=0.1, max_angular_rad_s=0.5)
    ev = []
    assert g.limits.limit(0.15, 0.75, ev) == (0.1, 0.5)
    for bad in (float("nan"), float("inf")):
        ev = []
        assert g.limits.limit(bad, 0.1, ev) == (0.0, 0.0) and ev == [NON_FINITE_COMMAND]
        ev = []
        assert g.limits.limit(0.1, bad, ev) == (0.0, 0.0)
