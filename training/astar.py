"""Grid planning for the map-aware baseline: rasterise a world's static obstacles, A* on it.

Frames and units: world frame = odom frame (m). :func:`rasterise` samples the static part of
a :class:`tb3nav.sim.worlds.World` (segments, static circles, an occupancy grid; moving
cylinders are left out) at ``resolution`` m: cell (row, col) has its centre at
``(x0 + (col + 0.5) * res, y0 + (row + 0.5) * res)``; a cell is blocked when the exact
distance from its centre to the nearest static obstacle is below ``inflation_m`` (the robot
radius plus a margin). :func:`astar` is an 8-connected A* with the octile heuristic (numba),
plus an optional per-cell cost that keeps paths away from obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class OccupancyMap:
    """A rasterised static world: ``blocked`` (H, W) bool, ``clearance_m`` (H, W) float (m)."""

    blocked: np.ndarray
    clearance_m: np.ndarray
    resolution: float
    x0: float
    y0: float

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.blocked.shape)  # type: ignore[return-value]

    def cell_of(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) int arrays of world points (clipped into the map)."""
        h, w = self.blocked.shape
        col = np.clip(np.floor((np.asarray(x) - self.x0) / self.resolution).astype(np.int64), 0, w - 1)
        row = np.clip(np.floor((np.asarray(y) - self.y0) / self.resolution).astype(np.int64), 0, h - 1)
        return row, col

    def centre_of(self, row: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of cell centres."""
        return (self.x0 + (np.asarray(col) + 0.5) * self.resolution,
                self.y0 + (np.asarray(row) + 0.5) * self.resolution)


def static_world(world):
    """The world without its moving cylinders."""
    from tb3nav.sim.worlds import World

    return World(world.name, world.segments, world.segment_one_sided, world.circles, (), world.bounds,
                 world.start, world.goal_rule, world.grid, world.stage, world.variant)


def rasterise(world, resolution: float = 0.05, inflation_m: float = 0.15) -> OccupancyMap:
    """The static obstacles of ``world`` on a grid over its bounds (see the module docstring)."""
    from tb3nav.sim.freespace import WorldArrays

    if not (resolution > 0 and math.isfinite(resolution)):
        raise ValueError(f"resolution: must be > 0, got {resolution!r}")
    if not (inflation_m >= 0 and math.isfinite(inflation_m)):
        raise ValueError(f"inflation_m: must be >= 0, got {inflation_m!r}")
    xmin, xmax, ymin, ymax = world.bounds
    w = int(math.ceil((xmax - xmin) / resolution))
    h = int(math.ceil((ymax - ymin) / resolution))
    x0 = 0.5 * (xmin + xmax) - 0.5 * w * resolution
    y0 = 0.5 * (ymin + ymax) - 0.5 * h * resolution
    cx = x0 + (np.arange(w) + 0.5) * resolution
    cy = y0 + (np.arange(h) + 0.5) * resolution
    gx, gy = np.meshgrid(cx, cy)
    arrays = WorldArrays(static_world(world))
    clear = arrays.clearance(gx.ravel(), gy.ravel(), 0.0, grid_max_r=max(1.0, 2 * inflation_m)).reshape(h, w)
    # points beyond the world's free box are outside the arena
    outside = (gx < xmin) | (gx > xmax) | (gy < ymin) | (gy > ymax)
    clear = np.where(outside, 0.0, clear)
    return OccupancyMap(clear < inflation_m, clear, float(resolution), float(x0), float(y0))


@njit(cache=True)
def _astar(blocked, cost, sr, sc, gr, gc):
    h, w = blocked.shape
    n = h * w
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    cap = 8 * n + 16
    hk = np.empty(cap)            # heap keys (f)
    hv = np.empty(cap, dtype=np.int64)  # heap values (cell)
    size = 0
    s = sr * w + sc
    goal = gr * w + gc
    g[s] = 0.0
    dr = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
    dc = np.array([-1, 0, 1, -1, 1, -1, 0, 1])
    step = np.array([1.4142135623730951, 1.0, 1.4142135623730951, 1.0, 1.0, 1.4142135623730951, 1.0,
                     1.4142135623730951])
    # push s
    hk[0] = 0.0
    hv[0] = s
    size = 1
    while size > 0:
        # pop min
        cur = hv[0]
        lastk = hk[size - 1]
        lastv = hv[size - 1]
        size -= 1
        i = 0
        while True:
            l = 2 * i + 1
            if l >= size:
                break
            r = l + 1
            m = l
            if r < size and hk[r] < hk[l]:
                m = r
            if hk[m] < lastk:
                hk[i] = hk[m]
                hv[i] = hv[m]
                i = m
            else:
                break
        if size > 0:
            hk[i] = lastk
            hv[i] = lastv
        if closed[cur]:
            continue
        closed[cur] = True
        if cur == goal:
            break
        r0 = cur // w
        c0 = cur - r0 * w
        for k in range(8):
            r1 = r0 + dr[k]
            c1 = c0 + dc[k]
            if r1 < 0 or r1 >= h or c1 < 0 or c1 >= w:
                continue
            if blocked[r1, c1]:
                continue
            if k != 1 and k != 3 and k != 4 and k != 6:  # diagonal: no corner cutting
                if blocked[r0, c1] or blocked[r1, c0]:
                    continue
            nb = r1 * w + c1
            if closed[nb]:
                continue
            ng = g[cur] + step[k] * (1.0 + cost[r1, c1])
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                ddr = abs(r1 - gr)
                ddc = abs(c1 - gc)
                hh = (ddr + ddc) + (1.4142135623730951 - 2.0) * min(ddr, ddc)
                # push
                j = size
                size += 1
                key = ng + hh
                while j > 0:
                    p = (j - 1) // 2
                    if hk[p] > key:
                        hk[j] = hk[p]
                        hv[j] = hv[p]
                        j = p
                    else:
                        break
                hk[j] = key
                hv[j] = nb
    if parent[goal] < 0 and goal != s:
        return np.empty(0, dtype=np.int64), np.inf
    # walk back
    cnt = 1
    c = goal
    while c != s:
        c = parent[c]
        cnt += 1
    out = np.empty(cnt, dtype=np.int64)
    c = goal
    for k in range(cnt - 1, -1, -1):
        out[k] = c
        if k > 0:
            c = parent[c]
    return out, g[goal]


def astar(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
          cost: np.ndarray | None = None) -> np.ndarray:
    """Cells (K, 2) [row, col] of the cheapest 8-connected path start -> goal (both included).

    Step cost = step length (1 or sqrt 2 cells) x (1 + ``cost`` of the entered cell); no
    diagonal corner cutting past a blocked cell. Empty (0, 2) if the goal is unreachable or
    blocked. The octile heuristic is admissible for cost >= 0, so the path is optimal.
    """
    b = np.ascontiguousarray(blocked, dtype=np.bool_)
    if b.ndim != 2:
        raise ValueError(f"blocked: expected a 2-D grid, got shape {b.shape}")
    h, w = b.shape
    for name, (r, c) in (("start", start), ("goal", goal)):
        if not (0 <= r < h and 0 <= c < w):
            raise ValueError(f"{name}: cell {(r, c)} outside the {h}x{w} grid")
    if b[goal] or b[start]:
        return np.zeros((0, 2), dtype=np.int64)
    cst = np.zeros(b.shape) if cost is None else np.ascontiguousarray(cost, dtype=np.float64)
    if cst.shape != b.shape or np.any(cst < 0):
        raise ValueError("cost: must be a non-negative array of the grid's shape")
    idx, _ = _astar(b, cst, int(start[0]), int(start[1]), int(goal[0]), int(goal[1]))
    return np.stack([idx // w, idx % w], axis=1) if idx.size else np.zeros((0, 2), dtype=np.int64)
