import math

import numpy as np
import pytest

from tb3nav.core.contract import StateSpec
from tb3nav.core.state import (
    build_state,
    check_goal,
    check_pose,
    goal_distance_heading,
    wrap_angle,
    yaw_from_quaternion,
)

SPEC = StateSpec()


def test_wrap_is_half_open_minus_pi_to_pi():
    np.testing.assert_allclose(wrap_angle([0.0, math.pi, -math.pi, 3 * math.pi, -0.5, 2 * math.pi + 0.1]),
                               [0.0, math.pi, math.pi, math.pi, -0.5, 0.1], atol=1e-12)


def test_heading_sign_positive_means_goal_to_the_left():
    d, h = goal_distance_heading(0.0, 0.0, 0.0, 0.0, 1.0)  # goal at +y, facing +x
    assert d == pytest.approx(1.0) and h == pytest.approx(math.pi / 2)
    _, h = goal_distance_heading(0.0, 0.0, 0.0, 0.0, -1.0)
    assert h == pytest.approx(-math.pi / 2)
    _, h = goal_distance_heading(1.0, 1.0, math.pi / 2, 1.0, 3.0)  # facing the goal
    assert h == pytest.approx(0.0)


def test_heading_wraps_across_pi():
    # facing +x with yaw just below pi, goal slightly to the right of straight behind
    _, h = goal_distance_heading(0.0, 0.0, math.pi - 0.1, 1.0, 0.05)
    assert -math.pi < h <= math.pi
    assert h == pytest.approx(wrap_angle(math.atan2(0.05, 1.0) - (math.pi - 0.1)))


def test_batched_matches_scalar():
    rng = np.random.default_rng(2)
    x, y, yaw, gx, gy = rng.uniform(-3, 3, size=(5, 100))
    d, h = goal_distance_heading(x, y, yaw, gx, gy)
    for i in range(0, 100, 17):
        di, hi = goal_distance_heading(x[i], y[i], yaw[i], gx[i], gy[i])
        assert d[i] == pytest.approx(float(di)) and h[i] == pytest.approx(float(hi))


def test_quaternion_yaw_normalises_and_rejects_bad():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        assert yaw_from_quaternion(*q) == pytest.approx(yaw)
        assert yaw_from_quaternion(*(2.0 * v for v in q)) == pytest.approx(yaw)  # non-unit
    with pytest.raises(ValueError, match="orientation"):
        yaw_from_quaternion(0.0, 0.0, math.nan, 1.0)
    with pytest.raises(ValueError, match="orientation"):
        yaw_from_quaternion(0.0, 0.0, 0.0, 0.0)


def test_state_layout_and_clip():
    beams = np.linspace(0.1, 3.5, 24, dtype=np.float32)
    s = build_state(beams, 9.0, -0.3, SPEC)
    assert s.dtype == np.float32 and s.shape == (26,)
    np.testing.assert_array_equal(s[:24], beams)
    assert s[24] == pytest.approx(SPEC.goal_distance_clip_m)
    assert s[25] == pytest.approx(-0.3)
    out = np.empty(26, dtype=np.float32)
    assert build_state(beams, 1.0, 0.0, SPEC, out=out) is out
    batch = build_state(np.tile(beams, (4, 1)), np.ones(4), np.zeros(4), SPEC)
    assert batch.shape == (4, 26)


def test_bad_state_inputs():
    with pytest.raises(ValueError, match="beams"):
        build_state(np.ones(23, dtype=np.float32), 1.0, 0.0, SPEC)
    with pytest.raises(ValueError, match="beams"):
        build_state(np.full(24, np.nan, dtype=np.float32), 1.0, 0.0, SPEC)
    with pytest.raises(ValueError, match="goal"):
        build_state(np.ones(24, dtype=np.float32), math.nan, 0.0, SPEC)
    with pytest.raises(ValueError, match="out"):
        build_state(np.ones(24, dtype=np.float32), 1.0, 0.0, SPEC, out=np.empty(26, dtype=np.float64))
    with pytest.raises(ValueError, match="pose x"):
        check_pose(math.inf, 0.0, 0.0)
    with pytest.raises(ValueError, match="goal y"):
        check_goal(0.0, math.nan)
