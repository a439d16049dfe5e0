"""A global planner on a Nav2 map for robots without Nav2: inflate, A*, a path in the map frame.

Pure numpy + the standard library (the robot path). :class:`GridPlanner` inflates the blocked
cells by the robot radius plus a margin, adds a soft cost band beyond it and runs an 8-connected
A* (octile heuristic, no corner cutting); ``any_angle`` (the evaluation's optimal path, no band)
runs Theta* (:func:`theta_star`, line of sight by :func:`segment_free`). The project's one grid
planner; why its own and how fast: docs/navigation.md, "Global planner". Frames: the map frame
is taken as the odom frame (no tf); paths are (K, 2) arrays (m) from the start to the exact goal."""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from tb3nav.core.mapfile import MapGrid, load_map_grid

SQRT2 = math.sqrt(2.0)


class PlanningError(ValueError):
    """No path: the start or goal is outside the map or blocked, or the goal is unreachable."""


@dataclass(frozen=True)
class PlannerConfig:
    """Global planner parameters (m).

    robot_radius_m: the robot's radius; margin_m: extra inflation beyond it (a path cell keeps
    at least radius + margin from every obstacle cell); cost_band_m / cost_weight: cells within
    cost_band_m beyond the inflation cost up to cost_weight extra per step (0 = shortest path);
    unknown: ``occupied`` (never plan through unmapped cells) or ``free``; start_snap_m: a start
    inside the inflation (robot close to a wall) moves to the nearest free cell within this;
    any_angle: Theta* (the any-angle shortest path on the grid; ignores the cost band).
    """

    robot_radius_m: float = 0.105
    margin_m: float = 0.05
    cost_band_m: float = 0.3
    cost_weight: float = 3.0
    unknown: str = "occupied"
    start_snap_m: float = 0.3
    any_angle: bool = False

    def __post_init__(self) -> None:
        for name in ("robot_radius_m", "margin_m", "cost_band_m", "cost_weight", "start_snap_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be finite and >= 0, got {v}")
        if self.unknown not in ("occupied", "free"):
            raise ValueError(f"unknown: must be 'occupied' or 'free', got {self.unknown!r}")


def clearance_cells(blocked: np.ndarray, max_cells: int) -> np.ndarray:
    """(H, W) distance (in cells, centre to centre) from each cell to the nearest blocked cell,
    exact up to ``max_cells`` (farther cells read ``inf``); cells outside the grid count as free."""
    b = np.asarray(blocked, dtype=bool)
    h, w = b.shape
    out = np.where(b, 0.0, np.inf)
    r = int(max_cells)
    pad = np.pad(b, r, constant_values=False)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            d = math.hypot(dy, dx)
            if d == 0.0 or d > r:
                continue
            shifted = pad[r + dy:r + dy + h, r + dx:r + dx + w]
            np.minimum(out, np.where(shifted, d, np.inf), out=out)
    return out


def astar_grid(free: np.ndarray, cost: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[int]:
    """Flat cell indices of the cheapest 8-connected path start -> goal (both included), or
    ``[]`` when unreachable. ``free`` (H, W) bool, ``cost`` (H, W) extra cost >= 0 per step."""
    h, w = free.shape
    fr = free.ravel().tolist()
    cs = (1.0 + cost.ravel()).tolist()
    s = start[0] * w + start[1]
    g_idx = goal[0] * w + goal[1]
    gr, gc = goal
    g = {s: 0.0}
    parent = {s: -1}
    closed = bytearray(h * w)
    heap = [(0.0, s)]
    moves = ((-1, -1, SQRT2), (-1, 0, 1.0), (-1, 1, SQRT2), (0, -1, 1.0), (0, 1, 1.0),
             (1, -1, SQRT2), (1, 0, 1.0), (1, 1, SQRT2))
    k2 = SQRT2 - 2.0
    while heap:
        _, cur = heapq.heappop(heap)
        if closed[cur]:
            continue
        closed[cur] = 1
        if cur == g_idx:
            break
        r0, c0 = divmod(cur, w)
        gcur = g[cur]
        for dr, dc, step in moves:
            r1, c1 = r0 + dr, c0 + dc
            if r1 < 0 or r1 >= h or c1 < 0 or c1 >= w:
                continue
            nb = r1 * w + c1
            if not fr[nb] or closed[nb]:
                continue
            if dr and dc and not (fr[r0 * w + c1] and fr[r1 * w + c0]):
                continue  # no corner cutting
            ng = gcur + step * cs[nb]
            if ng < g.get(nb, math.inf):
                g[nb] = ng
                parent[nb] = cur
                ddr, ddc = abs(r1 - gr), abs(c1 - gc)
                heapq.heappush(heap, (ng + ddr + ddc + k2 * min(ddr, ddc), nb))
    if g_idx not in parent:
        return []
    out = [g_idx]
    while out[-1] != s:
        out.append(parent[out[-1]])
    return out[::-1]


def segment_free(free: np.ndarray, a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether the segment a -> b ((row, col) float cell coordinates: cell (r, c) covers
    [r, r + 1) x [c, c + 1)) touches only free cells of ``free`` (H, W); where it passes
    exactly through a cell corner, both side cells must be free too (as A*'s no corner cutting).
    Outside the grid counts as blocked. Exact grid traversal (Amanatides & Woo 1987)."""
    h, w = free.shape
    r0, c0 = float(a[0]), float(a[1])
    r1, c1 = float(b[0]), float(b[1])
    r, c = int(math.floor(r0)), int(math.floor(c0))
    re, ce = int(math.floor(r1)), int(math.floor(c1))
    if not (0 <= r < h and 0 <= c < w and 0 <= re < h and 0 <= ce < w) or not free[r, c]:
        return False
    dr, dc = r1 - r0, c1 - c0
    sr, sc = (1 if dr > 0 else -1), (1 if dc > 0 else -1)
    inf = math.inf
    t_dr = abs(1.0 / dr) if dr else inf  # segment parameter per row crossed
    t_dc = abs(1.0 / dc) if dc else inf
    t_r = ((r + 1 - r0) if dr > 0 else (r0 - r)) * t_dr if dr else inf  # next row boundary
    t_c = ((c + 1 - c0) if dc > 0 else (c0 - c)) * t_dc if dc else inf
    eps = 1e-9
    while (r, c) != (re, ce):
        if abs(t_r - t_c) < eps:  # through a corner: the diagonal cell and both side cells
            if t_r > 1.0:
                break
            if not (0 <= r + sr < h and 0 <= c + sc < w) or not (free[r + sr, c] and free[r, c + sc]):
                return False
            r, c = r + sr, c + sc
            t_r += t_dr
            t_c += t_dc
        elif t_r < t_c:
            if t_r > 1.0:
                break
            r += sr
            t_r += t_dr
        else:
            if t_c > 1.0:
                break
            c += sc
            t_c += t_dc
        if not (0 <= r < h and 0 <= c < w) or not free[r, c]:
            return False
    return True


def theta_star(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
               start_pt: tuple[float, float] | None = None,
               goal_pt: tuple[float, float] | None = None) -> list[tuple[float, float]]:
    """Any-angle shortest path (Theta*, Nash et al. 2007) on ``free`` (H, W): 8-connected A*
    whose node keeps the parent's parent when it sees the neighbour (:func:`segment_free`), so
    vertices sit on obstacle corners. Returns the (row, col) cell-coordinate vertices from
    ``start_pt`` (default: the start cell's centre) to ``goal_pt`` (default: the goal cell's
    centre), or ``[]`` when unreachable. Euclidean heuristic (consistent)."""
    h, w = free.shape
    fr = free.ravel().tolist()
    s = start[0] * w + start[1]
    g_idx = goal[0] * w + goal[1]
    sp = (float(start_pt[0]), float(start_pt[1])) if start_pt is not None else (start[0] + 0.5, start[1] + 0.5)
    gp = (float(goal_pt[0]), float(goal_pt[1])) if goal_pt is not None else (goal[0] + 0.5, goal[1] + 0.5)

    def pt(i: int) -> tuple[float, float]:
        if i == s:
            return sp
        if i == g_idx:
            return gp
        r, c = divmod(i, w)
        return (r + 0.5, c + 0.5)

    g = {s: 0.0}
    parent = {s: s}
    closed = bytearray(h * w)
    heap = [(math.dist(sp, gp), s)]
    moves = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))
    while heap:
        _, cur = heapq.heappop(heap)
        if closed[cur]:
            continue
        closed[cur] = 1
        if cur == g_idx:
            break
        r0, c0 = divmod(cur, w)
        pc = pt(cur)
        par = parent[cur]
        pp, gpar, gcur = pt(par), g[par], g[cur]
        for dr, dc in moves:
            r1, c1 = r0 + dr, c0 + dc
            if r1 < 0 or r1 >= h or c1 < 0 or c1 >= w:
                continue
            nb = r1 * w + c1
            if not fr[nb] or closed[nb]:
                continue
            if dr and dc and not (fr[r0 * w + c1] and fr[r1 * w + c0]):
                continue  # no corner cutting
            q = pt(nb)
            if par != cur and segment_free(free, pp, q):
                ng, np_ = gpar + math.dist(pp, q), par
            elif segment_free(free, pc, q):
                ng, np_ = gcur + math.dist(pc, q), cur
            else:
                continue
            if ng < g.get(nb, math.inf):
                g[nb] = ng
                parent[nb] = np_
                heapq.heappush(heap, (ng + math.dist(q, gp), nb))
    if not closed[g_idx] and g_idx != s:
        return []
    out = [g_idx]
    while out[-1] != s:
        out.append(parent[out[-1]])
    return [pt(i) for i in out[::-1]] if g_idx != s else [sp, gp]


def path_length(points: np.ndarray) -> float:
    """Length (m) of a (K, 2) polyline."""
    p = np.asarray(points, dtype=np.float64)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


class GridPlanner:
    """Plans on one Nav2 map (see the module docstring)."""

    def __init__(self, grid: MapGrid, config: PlannerConfig | None = None) -> None:
        self.grid = grid
        self.config = c = config or PlannerConfig()
        res = grid.resolution
        blocked = grid.blocked(c.unknown)
        self.inflation_cells = (c.robot_radius_m + c.margin_m) / res
        reach = int(math.ceil(self.inflation_cells + c.cost_band_m / res)) + 1
        self.clearance_m = clearance_cells(blocked, reach) * res
        infl = c.robot_radius_m + c.margin_m
        self.free = self.clearance_m >= infl
        if c.cost_band_m > 0 and c.cost_weight > 0:
            band = np.clip(1.0 - (self.clearance_m - infl) / c.cost_band_m, 0.0, 1.0)
            self.cost = c.cost_weight * np.where(np.isfinite(self.clearance_m), band, 0.0)
        else:
            self.cost = np.zeros(blocked.shape)
        self.plans = 0

    @classmethod
    def from_yaml(cls, yaml_path: str, config: PlannerConfig | None = None) -> "GridPlanner":
        return cls(load_map_grid(yaml_path), config)

    def cell(self, x: float, y: float, name: str) -> tuple[int, int]:
        """The (row, col) of a map-frame point; PlanningError when outside the map."""
        r, c = self.grid.world_to_cell(x, y)
        h, w = self.free.shape
        ri, ci = int(math.floor(float(r))), int(math.floor(float(c)))
        if not (0 <= ri < h and 0 <= ci < w):
            raise PlanningError(f"{name} ({x:.3f}, {y:.3f}) is outside the map {self.grid.source}")
        return ri, ci

    def _snap(self, rc: tuple[int, int], radius_m: float) -> tuple[int, int] | None:
        if self.free[rc]:
            return rc
        k = int(math.ceil(radius_m / self.grid.resolution))
        h, w = self.free.shape
        r0, r1, c0, c1 = max(0, rc[0] - k), min(h, rc[0] + k + 1), max(0, rc[1] - k), min(w, rc[1] + k + 1)
        rows, cols = np.nonzero(self.free[r0:r1, c0:c1])
        if rows.size == 0:
            return None
        d = np.hypot(rows + r0 - rc[0], cols + c0 - rc[1])
        j = int(d.argmin())
        if d[j] * self.grid.resolution > radius_m:
            return None
        return int(rows[j] + r0), int(cols[j] + c0)

    def plan(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> np.ndarray:
        """(K, 2) path (map frame, m) from ``start_xy`` to ``goal_xy``; PlanningError naming why
        there is none (outside the map, inside an obstacle, unreachable)."""
        sx, sy = (float(v) for v in start_xy)
        gx, gy = (float(v) for v in goal_xy)
        for name, (x, y) in (("start", (sx, sy)), ("goal", (gx, gy))):
            if not (math.isfinite(x) and math.isfinite(y)):
                raise PlanningError(f"{name}: must be finite, got ({x}, {y})")
        s = self.cell(sx, sy, "start")
        g = self.cell(gx, gy, "goal")
        infl = self.config.robot_radius_m + self.config.margin_m
        if not self.free[g]:
            raise PlanningError(f"goal ({gx:.3f}, {gy:.3f}) is inside an obstacle or too close to one (clearance "
                                f"{min(self.clearance_m[g], 9.99):.2f} m < robot radius + margin {infl:.2f} m)")
        s2 = self._snap(s, self.config.start_snap_m)
        if s2 is None:
            raise PlanningError(f"start ({sx:.3f}, {sy:.3f}) is inside an obstacle (no free cell within "
                                f"{self.config.start_snap_m} m)")
        if self.config.any_angle:
            return self._any_angle(s2, g, (sx, sy), (gx, gy), snapped=s2 != s)
        cells = astar_grid(self.free, self.cost, s2, g)
        self.plans += 1
        if not cells:
            raise PlanningError(f"goal ({gx:.3f}, {gy:.3f}) is unreachable from ({sx:.3f}, {sy:.3f}) on "
                                f"{self.grid.source} (inflated by {infl:.2f} m)")
        w = self.free.shape[1]
        idx = np.asarray(cells, dtype=np.int64)
        px, py = self.grid.cell_centre(idx // w, idx % w)
        mid = np.stack([px, py], axis=1)[1:-1]
        return np.concatenate([[[sx, sy]], mid, [[gx, gy]]])

    def _any_angle(self, s: tuple[int, int], g: tuple[int, int], start_xy: tuple[float, float],
                   goal_xy: tuple[float, float], snapped: bool) -> np.ndarray:
        """Theta* from the exact start (snapped: from the snapped cell's centre, after a straight
        step from the start) to the exact goal; (K, 2) map frame (m)."""
        gp = tuple(float(v) for v in self.grid.world_to_cell(*goal_xy))
        sp = None if snapped else tuple(float(v) for v in self.grid.world_to_cell(*start_xy))
        pts = theta_star(self.free, s, g, sp, gp)
        self.plans += 1
        if not pts:
            infl = self.config.robot_radius_m + self.config.margin_m
            raise PlanningError(f"goal ({goal_xy[0]:.3f}, {goal_xy[1]:.3f}) is unreachable from "
                                f"({start_xy[0]:.3f}, {start_xy[1]:.3f}) on {self.grid.source} (inflated by {infl:.2f} m)")
        rc = np.asarray(pts, dtype=np.float64)
        px, py = self.grid.cell_centre(rc[:, 0] - 0.5, rc[:, 1] - 0.5)
        xy = np.stack([px, py], axis=1)
        xy[-1] = goal_xy
        if snapped:
            return np.concatenate([[start_xy], xy])
        xy[0] = start_xy
        return xy
