"""Build the policy state from beams, the robot pose and the goal (pure numpy).

Frames: pose ``(x, y, yaw)`` and goal ``(gx, gy)`` are in the odom frame (m, rad; yaw CCW
from +x). The heading to the goal is the angle of the goal seen from the robot, wrapped to
(-pi, pi], positive = goal to the left. All functions broadcast, so the simulator calls them
on batches ``(N,)`` and the robot on scalars.
"""

from __future__ import annotations

import math

import numpy as np

from tb3nav.core.contract import StateSpec

TWO_PI = 2.0 * math.pi


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles (rad) to (-pi, pi]."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=np.float64), TWO_PI)


def yaw_from_quaternion(qx: float, qy: float, qz: float, qw: float) -> float:
    """Yaw (rad, about +z) of a quaternion; ValueError if it is not finite or near zero.

    A non-unit quaternion is normalised (odometry drivers publish slightly off-unit ones).
    """
    q = (float(qx), float(qy), float(qz), float(qw))
    if not all(math.isfinite(v) for v in q):
        raise ValueError(f"odom orientation: quaternion has non-finite values {q}")
    norm = math.sqrt(sum(v * v for v in q))
    if norm < 1e-6:
        raise ValueError(f"odom orientation: quaternion norm {norm:.3g} is ~0")
    x, y, z, w = (v / norm for v in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def goal_distance_heading(
    x: np.ndarray | float, y: np.ndarray | float, yaw: np.ndarray | float,
    gx: np.ndarray | float, gy: np.ndarray | float,
) -> tuple[np.ndarray, np.ndarray]:
    """Distance (m) and heading (rad, (-pi, pi], + = left) from pose to goal, odom frame."""
    if all(type(v) is float for v in (x, y, yaw, gx, gy)):
        # Scalar fast path (the robot's per-scan call, ~3 us less): math.atan2/hypot agree
        # with numpy's to 1 ulp (float64), i.e. the float32 state is the same.
        dxf, dyf = gx - x, gy - y
        head = math.pi - ((math.pi - (math.atan2(dyf, dxf) - yaw)) % TWO_PI)
        return np.float64(math.hypot(dxf, dyf)), np.float64(head)
    dx = np.asarray(gx, dtype=np.float64) - x
    dy = np.asarray(gy, dtype=np.float64) - y
    return np.hypot(dx, dy), wrap_angle(np.arctan2(dy, dx) - yaw)


def build_state(
    beams: np.ndarray,
    goal_distance_m: np.ndarray | float,
    goal_heading_rad: np.ndarray | float,
    spec: StateSpec,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """The state ``[beams..., distance, heading]`` as float32, shape ``(..., num_beams + 2)``.

    ``beams`` are already reduced and cleaned (see :mod:`tb3nav.core.scan`). The goal
    distance is clipped to ``[0, spec.goal_distance_clip_m]``. ``out`` may be a preallocated
    array to fill (the hot path reuses one).
    """
    b = np.asarray(beams)
    if b.shape[-1:] != (spec.num_beams,):
        raise ValueError(f"beams: expected last dimension {spec.num_beams}, got shape {b.shape}")
    shape = b.shape[:-1] + (spec.state_dim,)
    if out is None:
        out = np.empty(shape, dtype=np.float32)
    elif out.shape != shape or out.dtype != np.float32:
        raise ValueError(f"out: expected float32 array of shape {shape}, got {out.dtype} {out.shape}")
    if b.ndim == 1 and isinstance(goal_distance_m, (float, int)) and isinstance(goal_heading_rad, (float, int)):
        # Scalar fast path (the robot's per-scan call): same checks and result, no numpy
        # scalar round trips (about 10 us less per call).
        d, h = float(goal_distance_m), float(goal_heading_rad)
        if not (math.isfinite(d) and math.isfinite(h)):
            raise ValueError("goal: distance/heading are not finite (check pose and goal)")
        if not np.isfinite(b).all():
            raise ValueError("beams: contain non-finite values (reduce scans with ScanReducer first)")
        out[: spec.num_beams] = b
        out[spec.num_beams] = min(max(d, 0.0), spec.goal_distance_clip_m)
        out[spec.num_beams + 1] = h
        return out
    dist = np.asarray(goal_distance_m)
    head = np.asarray(goal_heading_rad)
    if not (np.all(np.isfinite(dist)) and np.all(np.isfinite(head))):
        raise ValueError("goal: distance/heading are not finite (check pose and goal)")
    if not np.all(np.isfinite(b)):
        raise ValueError("beams: contain non-finite values (reduce scans with ScanReducer first)")
    out[..., : spec.num_beams] = b
    out[..., spec.num_beams] = np.clip(dist, 0.0, spec.goal_distance_clip_m)
    out[..., spec.num_beams + 1] = head
    return out


def check_pose(x: float, y: float, yaw: float) -> None:
    """ValueError naming the field if a pose (odom frame, m/rad) is not finite."""
    for name, v in (("x", x), ("y", y), ("yaw", yaw)):
        if not math.isfinite(v):
            raise ValueError(f"pose {name}: must be finite, got {v}")


def check_goal(gx: float, gy: float) -> None:
    """ValueError naming the field if a goal (odom frame, m) is not finite."""
    for name, v in (("x", gx), ("y", gy)):
        if not math.isfinite(v):
            raise ValueError(f"goal {name}: must be finite, got {v}")


# ---- contract v2: scan history and extras ------------------------------------------------
class ScanHistory:
    """The last ``spec.history_len`` reduced scans of N robots, newest first: ``beams`` (N,
    history_len, num_beams) float32 (m). The simulator holds one for all its envs, the robot
    one with N = 1. ``push`` adds a scan one control period after the last; rows marked by
    :meth:`reset` (start-up, a new episode, stale input) fill every slot with their next scan."""

    def __init__(self, spec: StateSpec, num: int = 1) -> None:
        self.spec = spec
        self.num = int(num)
        self.beams = np.zeros((self.num, spec.history_len, spec.num_beams), dtype=np.float32)
        self.fresh = np.ones(self.num, dtype=bool)

    def reset(self, rows: np.ndarray | slice | None = None) -> None:
        """Mark rows (indices, mask or None = all) to be filled by their next scan."""
        self.fresh[slice(None) if rows is None else rows] = True

    def push(self, beams: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Add the newest reduced scans ``(N, num_beams)`` (or ``(len(rows), num_beams)``).

        Returns the history of those rows ``(n, history_len, num_beams)`` (a view for all rows).
        """
        b = np.asarray(beams, dtype=np.float32).reshape(-1, self.spec.num_beams)
        if rows is None:
            h, fresh = self.beams, self.fresh
            if self.spec.history_len > 1:
                h[:, 1:] = h[:, :-1]
            h[:, 0] = b
            if fresh.any():
                h[fresh] = b[fresh][:, None, :]
                fresh[:] = False
            return h
        rows = np.asarray(rows)
        h = self.beams[rows]
        if self.spec.history_len > 1:
            h[:, 1:] = h[:, :-1]
        h[:, 0] = b
        f = self.fresh[rows]
        if f.any():
            h[f] = b[f][:, None, :]
        self.beams[rows] = h
        self.fresh[rows] = False
        return h


def build_state_v2(
    history: np.ndarray,
    goal_distance_m: np.ndarray | float,
    goal_heading_rad: np.ndarray | float,
    prev_command: np.ndarray | None,
    spec: StateSpec,
) -> np.ndarray:
    """The state of any contract version, float32 ``(..., spec.state_dim)``.

    ``history`` (..., history_len, num_beams): reduced scans, newest first (see
    :class:`ScanHistory`); ``prev_command`` (..., 2): (linear m/s, angular rad/s) sent one
    period earlier, used when ``spec.extras`` lists them. With history_len 1 and no extras this
    is exactly :func:`build_state` (the v1 state).
    """
    h = np.asarray(history, dtype=np.float32)
    if h.shape[-2:] != (spec.history_len, spec.num_beams):
        raise ValueError(f"history: expected trailing shape ({spec.history_len}, {spec.num_beams}), got {h.shape}")
    lead = h.shape[:-2]
    flat = h.reshape(lead + (spec.history_len * spec.num_beams,))
    if spec.is_v1:
        return build_state(flat, goal_distance_m, goal_heading_rad, spec)
    out = np.empty(lead + (spec.state_dim,), dtype=np.float32)
    k = spec.goal_distance_index
    if not np.all(np.isfinite(flat)):
        raise ValueError("beams: contain non-finite values (reduce scans with ScanReducer first)")
    dist = np.asarray(goal_distance_m, dtype=np.float64)
    head = np.asarray(goal_heading_rad, dtype=np.float64)
    if not (np.all(np.isfinite(dist)) and np.all(np.isfinite(head))):
        raise ValueError("goal: distance/heading are not finite (check pose and goal)")
    out[..., :k] = flat
    out[..., k] = np.clip(dist, 0.0, spec.goal_distance_clip_m)
    out[..., k + 1] = head
    if spec.extras:
        if prev_command is None:
            raise ValueError("prev_command: the contract's state needs the previous command")
        pc = np.asarray(prev_command, dtype=np.float64)
        if pc.shape[-1:] != (2,) or not np.all(np.isfinite(pc)):
            raise ValueError(f"prev_command: expected finite (..., 2) (linear, angular), got shape {pc.shape}")
        for j, name in enumerate(spec.extras):
            out[..., k + 2 + j] = pc[..., 0] if name == "prev_linear" else pc[..., 1]
    return out


def set_goal_part(state: np.ndarray, goal_distance_m: np.ndarray, goal_heading_rad: np.ndarray,
                  spec: StateSpec) -> None:
    """Overwrite the goal distance/heading of states (..., state_dim) in place (new goal, same scans)."""
    k = spec.goal_distance_index
    state[..., k] = np.clip(goal_distance_m, 0.0, spec.goal_distance_clip_m)
    state[..., k + 1] = goal_heading_rad
