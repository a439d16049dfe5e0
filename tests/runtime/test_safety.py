"""Safety layer: stale input, collision guard (geometry, lidar offset, hysteresis), limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb3nav.runtime.contract import ROBOT_MODELS
from tb3nav.runtime.safety import (
    CLAMP_ANGULAR, CLAMP_LINEAR, COLLISION_ESCAPE, COLLISION_STOP, NO_ODOM, NO_SCAN, NON_FINITE_COMMAND, STALE_ODOM, STALE_SCAN,
    SafetyConfig, SafetyGuard,
)
from tb3nav.runtime.scan import ScanGeometry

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
    assert SafetyConfig().to_dict()["stale_timeout_s"] == 0.5


def test_stale_reasons():
    g = guard()
    assert g.stale_reasons(1.0, None, None) == [NO_SCAN, NO_ODOM]
    assert g.stale_reasons(1.0, 0.9, 0.8) == []
    assert g.stale_reasons(1.0, 0.4, 0.8) == [STALE_SCAN]
    assert g.stale_reasons(1.0, 0.9, 0.3) == [STALE_ODOM]
    assert g.stale_reasons(1.0, 2.0, 0.9) == [STALE_SCAN]  # clock went back
    assert guard(enabled=False).stale_reasons(9.0, None, None) == []


@pytest.mark.parametrize("model", sorted(ROBOT_MODELS))
def test_front_clearance_uses_lidar_offset_and_radius(model):
    g = guard(model)
    r = ROBOT_MODELS[model]["radius_m"]
    ranges = scan_with_point(r + 0.08, 0.0, model)  # 8 cm ahead of the body's front
    assert g.front_clearance(ranges, LDS) == pytest.approx(0.08, abs=1e-3)
    assert g.collision_check(ranges, LDS) is True  # default stop distance 0.10
    assert g.nearest_front_m == pytest.approx(0.08, abs=1e-3)


def test_points_outside_corridor_or_behind_do_not_stop():
    g = guard()
    r = ROBOT_MODELS["burger"]["radius_m"]
    assert not g.collision_check(scan_with_point(0.05, r + 0.08, "burger"), LDS)  # beside, outside corridor
    assert not g.collision_check(scan_with_point(-0.2, 0.0, "burger"), LDS)  # behind
    assert not g.collision_check(scan_with_point(r + 0.3, 0.0, "burger"), LDS)  # far ahead
    assert g.front_clearance(np.zeros(360, np.float32), LDS) == math.inf  # all no-return


def test_invalid_values_never_trigger():
    g = guard()
    for bad in (0.0, -0.05, float("nan"), float("inf"), 0.01):  # 0.01 < range_min 0.12
        ranges = np.full(360, bad, dtype=np.float32)
        assert not g.collision_check(ranges, LDS), bad


def test_hysteresis_release_distance():
    g = guard(stop_distance_m=0.10, release_distance_m=0.15)
    r = ROBOT_MODELS["burger"]["radius_m"]
    assert not g.collision_check(scan_with_point(r + 0.12, 0.0), LDS)  # 12 cm: not yet
    assert g.collision_check(scan_with_point(r + 0.09, 0.0), LDS)  # 9 cm: stop
    assert g.collision_check(scan_with_point(r + 0.12, 0.0), LDS)  # 12 cm: still stopped
    assert not g.collision_check(scan_with_point(r + 0.16, 0.0), LDS)  # 16 cm: released


def test_zone_hit_matches_exact_clearance():
    rng = np.random.default_rng(0)
    geometries = [LDS, ScanGeometry(-2.0862, 0.00614, 681, 0.02, 5.6),
                  ScanGeometry(0.013, 2 * math.pi / 385, 385, 0.0, 100.0)]
    for model in ROBOT_MODELS:
        g = guard(model)
        for geom in geometries:
            for _ in range(150):
                ranges = rng.uniform(0.0, 0.6, geom.num_ranges).astype(np.float32)
                ranges[rng.random(geom.num_ranges) < 0.95] = np.nan
                d = float(rng.uniform(0.0, 0.25))
                assert g.zone_hit(ranges, geom, d) == (g.front_clearance(ranges, geom) < d)


def test_apply_keeps_rotation_and_reports():
    g = guard()
    r = ROBOT_MODELS["burger"]["radius_m"]
    ev: list[str] = []
    v, w = g.apply(0.15, 0.75, scan_with_point(r + 0.05, 0.0), LDS, ev)
    assert (v, w) == (0.0, 0.75) and ev == [COLLISION_STOP]
    ev = []
    assert guard(collision_guard=False).apply(0.15, 0.75, scan_with_point(r + 0.05, 0.0), LDS, ev) == (0.15, 0.75)
    assert ev == []


def test_escape_turn_breaks_a_straight_command_deadlock():
    """Stopped with omega 0 the state never changes: the guard turns toward the open side."""
    r = ROBOT_MODELS["burger"]["radius_m"]
    ranges = scan_with_point(r + 0.05, 0.0)
    ranges[30:60] = 0.4  # front-left is cluttered, front-right (no returns) is open
    g = guard()
    ev: list[str] = []
    v, w = g.apply(0.15, 0.0, ranges, LDS, ev)
    assert v == 0.0 and w == pytest.approx(-0.75) and ev == [COLLISION_STOP, COLLISION_ESCAPE]
    # the side is kept while the stop holds, even if the scan now looks more open on the left
    ranges2 = scan_with_point(r + 0.05, 0.0)
    ranges2[300:330] = 0.4
    assert g.apply(0.15, 0.0, ranges2, LDS, [])[1] == pytest.approx(-0.75)
    # a turning policy command passes unchanged; a cleared stop forgets the side
    assert g.apply(0.15, 1.5, ranges2, LDS, []) == (0.0, 1.5)
    assert g.apply(0.15, 0.0, np.zeros(360, dtype=np.float32), LDS, []) == (0.15, 0.0)
    assert g.escape_sign == 0.0
    assert g.apply(0.15, 0.0, ranges2, LDS, [])[1] == pytest.approx(0.75)  # now the left is open
    # configurable rate, and off
    assert guard(escape_angular_rad_s=0.3).apply(0.15, 0.0, ranges, LDS, [])[1] == pytest.approx(-0.3)
    assert guard(escape_turn=False).apply(0.15, 0.0, ranges, LDS, []) == (0.0, 0.0)


def test_limits_and_non_finite():
    for model, lim in ROBOT_MODELS.items():
        g = guard(model)
        ev: list[str] = []
        v, w = g.limit(10.0, -10.0, ev)
        assert (v, w) == (lim["max_linear_m_s"], -lim["max_angular_rad_s"])
        assert ev == [CLAMP_LINEAR, CLAMP_ANGULAR]
    g = guard(max_linear_m_s=0.1, max_angular_rad_s=0.5)
    ev = []
    assert g.limit(0.15, 0.75, ev) == (0.1, 0.5)
    for bad in (float("nan"), float("inf")):
        ev = []
        assert g.limit(bad, 0.1, ev) == (0.0, 0.0) and ev == [NON_FINITE_COMMAND]
        ev = []
        assert g.limit(0.1, bad, ev) == (0.0, 0.0)
