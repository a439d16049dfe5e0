"""The unicycle's exact arc under a constant command (v m/s, w rad/s), the one home of that
formula: the collision rule's body sweep, the classical baselines' rollouts and the teacher's
primitives use it (the simulator's numba motion kernel integrates the same arc)."""

from __future__ import annotations

import math

import numpy as np

STRAIGHT_EPS = 1e-9  # |w| (rad/s) at or below which the arc is a straight line


def arc_from_origin(linear, angular, t, straight_eps: float = STRAIGHT_EPS) -> tuple[np.ndarray, ...]:
    """(x, y, theta) after ``t`` s on the arc from the origin facing +x (base frame at the start;
    m, rad): ``x = v/w sin(w t)``, ``y = v/w (1 - cos(w t))``, a line when ``|w| <= straight_eps``.
    ``linear``, ``angular`` and ``t`` broadcast (e.g. (A, 1) commands against (1, K) times)."""
    v = np.asarray(linear, dtype=np.float64)
    w = np.asarray(angular, dtype=np.float64)
    th = w * t
    small = np.abs(w) <= straight_eps
    ws = np.where(small, 1.0, w)
    x = np.where(small, v * t, v / ws * np.sin(th))
    y = np.where(small, 0.0, v / ws * (1.0 - np.cos(th)))
    return x, y, th


def arc_step(x: float, y: float, th: float, linear: float, angular: float, dt: float,
             straight_eps: float = STRAIGHT_EPS) -> tuple[float, float, float]:
    """The pose (x, y, theta) after ``dt`` s of (v, w) from the pose (x, y, theta) (any frame; m,
    rad), integrated exactly; for chaining piecewise-constant commands (the teacher's primitives)."""
    if abs(angular) > straight_eps:
        th1 = th + angular * dt
        return (x + linear / angular * (math.sin(th1) - math.sin(th)),
                y - linear / angular * (math.cos(th1) - math.cos(th)), th1)
    return x + linear * dt * math.cos(th), y + linear * dt * math.sin(th), th
