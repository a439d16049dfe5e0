"""Path following for the local planner: a lookahead point on a global path (pure numpy; m, s, odom frame).

A global planner (Nav2's ``plan``, or :mod:`tb3nav.runtime.global_planner`) gives a polyline; the
policy still sees one goal. :class:`PathFollower` projects the robot onto the path within
``search_window_m`` ahead of its progress (which only moves forward) and returns the point
``lookahead_m`` beyond it, or the last pose (the final goal); docs/navigation.md, "Path
following". :func:`check_path` refuses empty, NaN, unknown-frame or stale paths (ValueError)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PathFollowConfig:
    """Path following parameters.

    lookahead_m: arc length from the robot's projection to the goal given to the policy (m).
    search_window_m: how far ahead of the current progress the projection may jump (m).
    max_age_s: a path whose header stamp is older than this (adapter clock) is refused (s;
        0 = no age check).
    max_poses: more poses than this are refused (a malformed or hostile message).
    """

    lookahead_m: float = 0.8
    search_window_m: float = 2.0
    max_age_s: float = 5.0
    max_poses: int = 100_000

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lookahead_m) and self.lookahead_m > 0):
            raise ValueError(f"lookahead_m: must be > 0, got {self.lookahead_m}")
        if not (math.isfinite(self.search_window_m) and self.search_window_m > 0):
            raise ValueError(f"search_window_m: must be > 0, got {self.search_window_m}")
        if not (math.isfinite(self.max_age_s) and self.max_age_s >= 0):
            raise ValueError(f"max_age_s: must be >= 0, got {self.max_age_s}")
        if self.max_poses < 1:
            raise ValueError(f"max_poses: must be >= 1, got {self.max_poses}")


def check_path(points, frame_id: str, stamp: float | None, now: float | None, frames: set[str] | frozenset[str],
               config: PathFollowConfig) -> np.ndarray:
    """The (K, 2) float64 points of a usable path; ValueError naming why it is not.

    ``frames``: the frame names taken as the odom frame (an empty ``frame_id`` is accepted);
    ``stamp``/``now``: header stamp and adapter clock (s) for the age check.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.size == 0:
        raise ValueError("path is empty")
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"path points: expected shape (K, 2), got {p.shape}")
    if len(p) > config.max_poses:
        raise ValueError(f"path has {len(p)} poses, more than max_poses {config.max_poses}")
    bad = ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = int(np.nonzero(bad)[0][0])
        raise ValueError(f"path pose {i} is not finite ({p[i, 0]}, {p[i, 1]})")
    frame = frame_id[1:] if frame_id.startswith("/") else frame_id
    if frame and frame not in frames:
        raise ValueError(f"path frame {frame_id!r} is not the odom frame {sorted(frames)} (tb3nav does no tf: "
                         f"plan in the odom frame)")
    if config.max_age_s > 0 and stamp is not None and now is not None:
        age = float(now) - float(stamp)
        if not math.isfinite(age):
            raise ValueError(f"path stamp {stamp} is not finite")
        if age > config.max_age_s:
            raise ValueError(f"path is stale: stamp {age:.2f} s old (max_age_s {config.max_age_s})")
    return p


class PathFollower:
    """Tracks progress along one path and yields the lookahead goal (see the module docstring).

    Args:
        points: (K, 2) path in the odom frame (m), already checked (:func:`check_path`).
        config: lookahead and window.
    """

    def __init__(self, points: np.ndarray, config: PathFollowConfig | None = None) -> None:
        self.config = config or PathFollowConfig()
        p = np.asarray(points, dtype=np.float64)
        keep = np.ones(len(p), dtype=bool)
        keep[1:] = np.hypot(*np.diff(p, axis=0).T) > 1e-9  # drop repeated poses
        self.points = p[keep]
        seg = np.diff(self.points, axis=0)
        self._seg = seg
        self._len = np.hypot(seg[:, 0], seg[:, 1])
        self.cum = np.concatenate([[0.0], np.cumsum(self._len)])
        self.length_m = float(self.cum[-1])
        self.progress_m = 0.0
        self._seg_i = 0

    @property
    def goal(self) -> tuple[float, float]:
        """The path's last pose (the final goal, odom frame, m)."""
        return float(self.points[-1, 0]), float(self.points[-1, 1])

    @property
    def remaining_m(self) -> float:
        """Arc length from the progress point to the end (m)."""
        return self.length_m - self.progress_m

    @property
    def pruned_index(self) -> int:
        """Index of the first pose not yet passed (poses before it are pruned)."""
        return self._seg_i + 1 if len(self.points) > 1 else 0

    def remaining_points(self) -> np.ndarray:
        """The path from the progress point on (the pruned path, e.g. to publish)."""
        return np.concatenate([[self.point_at(self.progress_m)], self.points[self.pruned_index:]])

    def point_at(self, s: float) -> np.ndarray:
        """The path point at arc length ``s`` (clipped to [0, length])."""
        if len(self.points) == 1:
            return self.points[0].copy()
        s = min(max(float(s), 0.0), self.length_m)
        i = int(np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, len(self._len) - 1))
        t = (s - self.cum[i]) / self._len[i] if self._len[i] > 0 else 0.0
        return self.points[i] + min(max(t, 0.0), 1.0) * self._seg[i]

    def update(self, x: float, y: float) -> float:
        """Project (x, y) onto the path within the search window ahead; returns the progress (m)."""
        if len(self.points) == 1:
            return 0.0
        c = self.config
        hi = int(np.searchsorted(self.cum, self.progress_m + c.search_window_m, side="right"))
        lo = self._seg_i
        hi = max(lo + 1, min(hi, len(self._len)))
        a = self.points[lo:hi]
        d = self._seg[lo:hi]
        l2 = np.maximum(self._len[lo:hi] ** 2, 1e-18)
        t = np.clip(((x - a[:, 0]) * d[:, 0] + (y - a[:, 1]) * d[:, 1]) / l2, 0.0, 1.0)
        px, py = a[:, 0] + t * d[:, 0], a[:, 1] + t * d[:, 1]
        dist = np.hypot(px - x, py - y)
        j = int(dist.argmin())
        s = float(self.cum[lo + j] + t[j] * self._len[lo + j])
        if s >= self.progress_m:
            self.progress_m = s
            self._seg_i = lo + j
        return self.progress_m

    def target(self, x: float, y: float) -> tuple[float, float]:
        """The goal for the policy at robot position (x, y): the lookahead point (odom, m)."""
        s = self.update(x, y)
        p = self.point_at(s + self.config.lookahead_m)
        return float(p[0]), float(p[1])
