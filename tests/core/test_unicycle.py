"""core/unicycle: the exact arc, closed form from the origin and chained from a pose."""

from __future__ import annotations

import math

import numpy as np

from tb3nav.core.unicycle import arc_from_origin, arc_step


def test_a_quarter_turn_ends_at_the_turning_circle():
    v, w = 0.15, 0.75  # m/s, rad/s: radius 0.2 m, a quarter turn in pi / 1.5 s
    x, y, th = arc_from_origin(v, w, np.array([math.pi / 2 / w]))
    assert np.allclose([x[0], y[0], th[0]], [0.2, 0.2, math.pi / 2], rtol=1e-12, atol=0)
    x, y, _ = arc_from_origin(v, -w, np.array([math.pi / 2 / w]))  # clockwise: to the right (-y)
    assert np.allclose([x[0], y[0]], [0.2, -0.2], rtol=1e-12)


def test_a_straight_command_is_a_line_and_broadcasts_per_action():
    t = np.array([[0.5, 1.0]])
    x, y, th = arc_from_origin(np.array([[0.1], [0.2]]), np.array([[0.0], [1e-10]]), t)
    assert x.shape == (2, 2) and np.array_equal(x, [[0.05, 0.1], [0.1, 0.2]]) and not y.any()


def test_chained_steps_equal_the_closed_form_from_the_origin():
    rng = np.random.default_rng(3)
    for _ in range(20):
        v, w = float(rng.uniform(0, 0.3)), float(rng.choice([0.0, rng.uniform(-2, 2)]))
        x = y = th = 0.0
        for _ in range(25):
            x, y, th = arc_step(x, y, th, v, w, 0.04)
        cx, cy, cth = arc_from_origin(v, w, np.array([1.0]))
        scale = max(v, 1e-3)
        assert abs(x - cx[0]) < 1e-9 * scale and abs(y - cy[0]) < 1e-9 * scale and abs(th - cth[0]) < 1e-12


def test_a_step_continues_from_the_pose_heading():
    x, y, th = arc_step(1.0, 2.0, math.pi / 2, 0.2, 0.0, 1.0)  # facing +y: straight up
    assert np.allclose([x, y, th], [1.0, 2.2, math.pi / 2], rtol=1e-12)
    x, y, th = arc_step(0.0, 0.0, math.pi, 0.15, 0.75, math.pi / 0.75)  # half turn facing -x: ends at y = -0.4
    assert np.allclose([x, y], [0.0, -0.4], atol=1e-12)
