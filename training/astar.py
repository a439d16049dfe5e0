"""Grid planning for the map-aware baseline: A* on a world's rasterised static obstacles.

The grid (:class:`OccupancyMap`, :func:`rasterise`, :func:`static_world`) lives in
:mod:`tb3nav.sim.occupancy` (the teacher uses it too) and is imported here for the planners.
:func:`astar` is an 8-connected A* with the octile heuristic (numba), plus an optional
per-cell cost that keeps paths away from obstacles.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tb3nav.sim.kernels import heap_pop, heap_push
from tb3nav.sim.occupancy import OccupancyMap, rasterise, static_world  # noqa: F401 (the planners' grid)

SQRT2 = math.sqrt(2.0)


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
    s = sr * w + sc
    goal = gr * w + gc
    g[s] = 0.0
    dr = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
    dc = np.array([-1, 0, 1, -1, 1, -1, 0, 1])
    step = np.array([1.4142135623730951, 1.0, 1.4142135623730951, 1.0, 1.0, 1.4142135623730951, 1.0,
                     1.4142135623730951])
    size = heap_push(hk, hv, 0, 0.0, s)
    while size > 0:
        _, cur, size = heap_pop(hk, hv, size)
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
                size = heap_push(hk, hv, size, ng + hh, nb)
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
