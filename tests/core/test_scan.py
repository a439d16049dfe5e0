"""Scan reduction and cleaning across LDS-01, LDS-02, Gazebo and partial-FOV geometries."""

import math

import numpy as np
import pytest

from tb3nav.core.contract import StateSpec
from tb3nav.core.scan import (
    ScanGeometry,
    ScanReducer,
    clean_ranges,
    geometry_from_laserscan_fields,
)

NEAREST = ScanReducer(StateSpec(reduction="nearest"))
SECTOR = ScanReducer(StateSpec(reduction="sector_min"))
BEAMS = np.radians(np.arange(24) * 15.0)


def wall_scan(angles: np.ndarray) -> np.ndarray:
    """Ranges of a robot at the origin in a 2 m x 2 m square (walls at +-1 m)."""
    c, s = np.abs(np.cos(angles)), np.abs(np.sin(angles))
    with np.errstate(divide="ignore"):
        return np.minimum(np.where(c > 0, 1.0 / c, np.inf), np.where(s > 0, 1.0 / s, np.inf))


def test_lds01_nearest_picks_every_15th_ray():
    g = ScanGeometry.lds01()
    ranges = np.linspace(0.2, 3.4, 360).astype(np.float32)
    beams = NEAREST.reduce(ranges, g)
    assert beams.dtype == np.float32 and beams.shape == (24,)
    np.testing.assert_allclose(beams, ranges[::15])


def test_lds01_sector_min_covers_plus_minus_7_deg():
    g = ScanGeometry.lds01()
    ranges = np.full(360, 3.0, dtype=np.float32)
    ranges[353] = 0.5  # -7 deg: belongs to beam 0
    ranges[8] = 0.7  # +8 deg: belongs to beam 1 (15 - 7)
    ranges[172] = 0.9  # 172 deg: beam 11 (165 +- 7.5)
    beams = SECTOR.reduce(ranges, g)
    assert beams[0] == pytest.approx(0.5)
    assert beams[1] == pytest.approx(0.7)
    assert beams[11] == pytest.approx(0.9)
    assert np.count_nonzero(beams < 3.0) == 3


def test_lds01_zeros_are_no_return():
    """Real LDS-01: up to ~57 % zeros, some values above range_max."""
    rng = np.random.default_rng(0)
    g = ScanGeometry.lds01()
    ranges = wall_scan(np.radians(np.arange(360.0))).astype(np.float32)
    dropped = rng.random(360) < 0.57
    ranges[dropped] = 0.0
    ranges[5] = 4.2  # above range_max -> no return
    cleaned = clean_ranges(ranges, g.range_min, g.range_max, 3.5)
    assert np.all(cleaned[dropped] == 3.5)
    assert cleaned[5] == 3.5
    beams = SECTOR.reduce(ranges, g)
    # every 15 deg sector has some valid return in a 2 m room, so no beam is max range and each
    # is at least the true distance to the wall along its own direction's sector.
    assert np.all(beams >= 1.0 - 1e-6) and np.all(beams <= math.sqrt(2) + 1e-5)


def test_lds02_variable_count_nan_and_offset_angle_min():
    for n in (380, 385, 391):
        inc = 2 * math.pi / n
        angle_min = -0.013
        angles = angle_min + inc * np.arange(n)
        ranges = wall_scan(angles).astype(np.float32)
        ranges[::7] = np.nan  # LDS-02: bins without a return are NaN
        g = geometry_from_laserscan_fields(angle_min, angle_min + (n - 1) * inc, inc, n, 0.0, 100.0)
        beams = NEAREST.reduce(ranges, g)
        truth = wall_scan(BEAMS)
        # nearest ray is within half an increment of the beam: the wall distance barely changes
        ok = np.isfinite(ranges[NEAREST.table(g)])
        np.testing.assert_allclose(beams[ok], truth[ok], atol=0.02)
        assert np.all(beams[~ok] == 3.5)
        sector = SECTOR.reduce(ranges, g)
        assert np.all(sector <= beams + 1e-6)  # min over a sector never exceeds its centre ray


def test_gazebo_geometry_matches_lds01_beams():
    n, inc = 360, 6.28 / 359
    angles = inc * np.arange(n)
    ranges = wall_scan(angles).astype(np.float32)
    g = geometry_from_laserscan_fields(0.0, 6.28, inc, n, 0.12, 3.5)
    np.testing.assert_allclose(NEAREST.reduce(ranges, g), wall_scan(BEAMS), atol=0.03)


def test_partial_fov_lidar_has_no_return_behind():
    """A 240 degree Hokuyo centred on forward: beams outside +-120 deg see nothing."""
    n = 682
    inc = math.radians(240) / (n - 1)
    angle_min = -math.radians(120)
    ranges = np.full(n, 1.0, dtype=np.float32)
    g = ScanGeometry(angle_min, inc, n, 0.02, 5.6)
    for reducer in (NEAREST, SECTOR):
        beams = reducer.reduce(ranges, g)
        behind = (np.degrees(BEAMS) > 127.5) & (np.degrees(BEAMS) < 232.5)
        assert np.all(beams[behind] == 3.5)
        assert np.all(beams[~behind] == 1.0)


def test_batch_equals_rowwise():
    rng = np.random.default_rng(1)
    g = ScanGeometry.lds01()
    batch = rng.uniform(0, 4, size=(7, 360)).astype(np.float32)
    batch[rng.random(batch.shape) < 0.2] = 0.0
    for reducer in (NEAREST, SECTOR):
        out = reducer.reduce(batch, g)
        assert out.shape == (7, 24)
        for i in range(7):
            np.testing.assert_array_equal(out[i], reducer.reduce(batch[i], g))


def test_cleaning_rule():
    r = np.array([0.0, np.nan, np.inf, -np.inf, -1.0, 0.05, 0.12, 1.0, 3.5, 3.6, 1e30], dtype=np.float32)
    out = clean_ranges(r, 0.12, 3.5, 3.5)
    np.testing.assert_array_equal(out, np.array([3.5, 3.5, 3.5, 3.5, 3.5, 3.5, 0.12, 1.0, 3.5, 3.5, 3.5], dtype=np.float32))
    # a sensor with range_min 0.0 (LDS-02) still treats 0.0 as no return; clip valid to max range
    out = clean_ranges(np.array([0.0, 0.01, 7.9], dtype=np.float32), 0.0, 100.0, 3.5)
    np.testing.assert_array_equal(out, np.array([3.5, 0.01, 3.5], dtype=np.float32))


def test_all_invalid_scan_is_valid_input():
    g = ScanGeometry.lds01()
    for reducer in (NEAREST, SECTOR):
        beams = reducer.reduce(np.zeros(360, dtype=np.float32), g)
        assert np.all(beams == 3.5)
        beams = reducer.reduce(np.full(360, np.nan, dtype=np.float32), g)
        assert np.all(beams == 3.5)


@pytest.mark.parametrize(
    "geometry, n, field",
    [
        (ScanGeometry(0.0, 0.0, 360, 0.12, 3.5), 360, "angle_increment"),
        (ScanGeometry(0.0, -0.01, 360, 0.12, 3.5), 360, "angle_increment"),
        (ScanGeometry(math.nan, 0.01, 360, 0.12, 3.5), 360, "angle_min"),
        (ScanGeometry(0.0, 0.0175, 0, 0.12, 3.5), 0, "empty"),
        (ScanGeometry(0.0, 0.0175, 360, 0.12, 3.5), 359, "expected 360"),
        (ScanGeometry(0.0, 0.1, 360, 0.12, 3.5), 360, "full turn"),
        (ScanGeometry(0.0, 0.0175, 360, 3.5, 0.12), 360, "range_min"),
    ],
)
def test_bad_geometry_raises_value_error_naming_field(geometry, n, field):
    with pytest.raises(ValueError, match=field):
        NEAREST.reduce(np.ones(n, dtype=np.float32), geometry)


def test_len_disagreeing_with_angles():
    with pytest.raises(ValueError, match="disagree"):
        geometry_from_laserscan_fields(0.0, 2 * math.pi - 2 * math.pi / 360, 2 * math.pi / 360, 300, 0.12, 3.5)
    with pytest.raises(ValueError, match="angle_max"):
        geometry_from_laserscan_fields(0.0, math.inf, 0.01, 300, 0.12, 3.5)
