"""Clearance queries and free-space sampling for a :class:`~tb3nav.sim.worlds.World`.

Clearance is the distance (m) from a point to the nearest obstacle (walls, static and moving
cylinders at a world time, blocked grid cells), computed with the same kernel the physics
uses for collisions, so a sampled pose with clearance > robot radius never starts in contact.
"""

from __future__ import annotations

import numpy as np

from tb3nav.sim import kernels
from tb3nav.sim.worlds import World, grid_blocked, grid_params


# Grids whose blocked-cell boundary merges into at most this many straight edges are raycast
# as one-sided segments (exactly the same hits, much faster); others by DDA over the cells.
MAX_GRID_EDGE_SEGMENTS = 1500


class WorldArrays:
    """The world packed as contiguous arrays for the kernels (built once per world).

    ``seg``/``grid`` are used for collisions and clearance; ``ray_seg``/``ray_one_sided``/
    ``ray_grid`` for raycasting (a grid may be replaced by its boundary edges there).
    """

    def __init__(self, world: World, grid_rays: str = "auto") -> None:
        if grid_rays not in ("auto", "dda", "edges"):
            raise ValueError(f"grid_rays: {grid_rays!r} is not auto, dda or edges")
        self.world = world
        self.seg = np.ascontiguousarray(world.segments, dtype=np.float64)
        self.one_sided = np.ascontiguousarray(world.segment_one_sided, dtype=np.bool_)
        self.circ = np.ascontiguousarray(world.circles, dtype=np.float64)
        self.mkind, self.mparam, self.mrad, self.wp, self.wpcum = world.packed_moving()
        self.ray_seg, self.ray_one_sided = self.seg, self.one_sided
        self.grid_rays = "none"
        if world.grid is not None:
            self.grid = grid_blocked(world)
            self.gp = grid_params(world.grid)
            self.ray_grid = self.grid
            self.grid_rays = "dda"
            if grid_rays != "dda":
                from tb3nav.sim.nav2map import grid_boundary_segments

                edges = grid_boundary_segments(self.grid)
                if grid_rays == "edges" or len(edges) <= MAX_GRID_EDGE_SEGMENTS:
                    g = world.grid
                    ox, oy, oyaw = g.origin
                    c, s = np.cos(oyaw), np.sin(oyaw)
                    e = edges * g.resolution
                    wx1, wy1 = ox + c * e[:, 0] - s * e[:, 1], oy + s * e[:, 0] + c * e[:, 1]
                    wx2, wy2 = ox + c * e[:, 2] - s * e[:, 3], oy + s * e[:, 2] + c * e[:, 3]
                    world_edges = np.stack([wx1, wy1, wx2, wy2], axis=1)
                    self.ray_seg = np.ascontiguousarray(np.concatenate([self.seg, world_edges]))
                    self.ray_one_sided = np.ascontiguousarray(
                        np.concatenate([self.one_sided, np.ones(len(world_edges), dtype=np.bool_)]))
                    self.ray_grid = np.zeros((0, 0), dtype=np.uint8)
                    self.grid_rays = f"edges ({len(world_edges)})"
        else:
            self.grid = np.zeros((0, 0), dtype=np.uint8)
            self.gp = np.zeros(7, dtype=np.float64)
            self.ray_grid = self.grid

    def clearance(self, px: np.ndarray, py: np.ndarray, t: np.ndarray | float = 0.0,
                  grid_max_r: float = 1.0, movers_only: bool = False) -> np.ndarray:
        """Clearance (m) of points (n,) at world times t; grid distances capped at grid_max_r.
        ``movers_only``: the distance to the nearest moving cylinder's surface alone
        (``kernels.INF`` in a world without movers)."""
        px = np.ascontiguousarray(px, dtype=np.float64).reshape(-1)
        py = np.ascontiguousarray(py, dtype=np.float64).reshape(-1)
        tt = np.ascontiguousarray(np.broadcast_to(np.asarray(t, dtype=np.float64), px.shape))
        out = np.empty(px.shape, dtype=np.float64)
        seg, circ, grid = (self.seg[:0], self.circ[:0], self.grid[:0]) if movers_only else (self.seg, self.circ, self.grid)
        kernels.clearance_points(px, py, tt, seg, circ, self.mkind, self.mparam, self.mrad,
                                 self.wp, self.wpcum, grid, self.gp, float(grid_max_r), out)
        return out


class FreeSpaceSampler:
    """Uniform samples of points with a given clearance, inside ``world.bounds``.

    For grid worlds candidates are drawn from the known-free cells (uniform inside a cell);
    for geometric worlds uniformly in the bounds. Rejection sampling, vectorised.
    """

    def __init__(self, arrays: WorldArrays) -> None:
        self.arrays = arrays
        w = arrays.world
        self._cells = None
        if w.grid is not None:
            rows, cols = np.nonzero(w.grid.state == 0)
            if rows.size == 0:
                raise ValueError(f"map {w.grid.source or w.name}: has no free cells")
            self._cells = (rows, cols)

    def _candidates(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        w = self.arrays.world
        if self._cells is None:
            xmin, xmax, ymin, ymax = w.bounds
            return rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)
        rows, cols = self._cells
        j = rng.integers(0, rows.size, n)
        g = w.grid
        ox, oy, oyaw = g.origin
        lx = (cols[j] + rng.uniform(0.0, 1.0, n)) * g.resolution
        ly = (rows[j] + rng.uniform(0.0, 1.0, n)) * g.resolution
        c, s = np.cos(oyaw), np.sin(oyaw)
        return ox + c * lx - s * ly, oy + s * lx + c * ly

    def sample(self, rng: np.random.Generator, n: int, clearance_m: float,
               t: np.ndarray | float = 0.0, accept=None, max_rounds: int = 200) -> np.ndarray:
        """(n, 2) points with clearance >= clearance_m at world times t (scalar or (n,)).

        ``accept(idx, px, py) -> bool mask`` adds a condition (e.g. distance from the robot).
        Raises ValueError if no such point is found (clearance too large for the world).
        """
        out = np.empty((n, 2), dtype=np.float64)
        todo = np.arange(n)
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (n,))
        for _ in range(max_rounds):
            if todo.size == 0:
                return out
            px, py = self._candidates(rng, todo.size)
            ok = self.arrays.clearance(px, py, t[todo], grid_max_r=clearance_m + 1e-6) >= clearance_m
            if accept is not None:
                ok &= accept(todo, px, py)
            out[todo[ok]] = np.stack([px[ok], py[ok]], axis=1)
            todo = todo[~ok]
        if todo.size:
            raise ValueError(
                f"world {self.arrays.world.name}: found no free point with clearance {clearance_m} m "
                f"after {max_rounds} rounds (lower the clearance or check the map)"
            )
        return out
