"""The static part of a world as a clearance raster: the exact clearance of each cell centre (m).

World frame = odom frame (m). :func:`rasterise` samples a world's static obstacles (moving
cylinders left out) at ``resolution`` m on ``MapGrid``'s cell convention; a cell is blocked when
its centre is nearer than ``inflation_m`` to an obstacle. The teacher's cost-to-go needs the
clearance itself; the occupancy grid is :class:`tb3nav.core.mapfile.MapGrid`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tb3nav.core.mapfile import FREE, OCCUPIED, MapGrid, grid_centres
from tb3nav.sim.freespace import WorldArrays
from tb3nav.sim.worlds import World, static_world


@dataclass(frozen=True)
class ClearanceRaster:
    """A rasterised static world: ``blocked`` (H, W) bool, ``clearance_m`` (H, W) float (m)."""

    blocked: np.ndarray
    clearance_m: np.ndarray
    resolution: float
    x0: float
    y0: float

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.blocked.shape)  # type: ignore[return-value]

    @cached_property
    def grid(self) -> MapGrid:
        """The raster as the project's grid (``blocked`` -> OCCUPIED, origin (x0, y0), yaw 0):
        its cell convention is this raster's."""
        return MapGrid(np.where(self.blocked, OCCUPIED, FREE).astype(np.uint8), self.resolution,
                       (self.x0, self.y0, 0.0), "clearance raster", {})

    def cell_of(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) int arrays of world points (clipped into the map): ``MapGrid.cell_index``."""
        return self.grid.cell_index(x, y)

    def centre_of(self, row: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World (x, y) of cell centres: ``MapGrid.cell_centre``."""
        return self.grid.cell_centre(row, col)


def _cells(world: World, resolution: float) -> tuple[np.ndarray, np.ndarray, float, float, np.ndarray]:
    """Cell-centre coordinates (H, W) of a grid over the world's bounds, its origin (x0, y0) and
    the cells whose centre lies beyond the bounds (outside the arena)."""
    if not (resolution > 0 and math.isfinite(resolution)):
        raise ValueError(f"resolution: must be > 0, got {resolution!r}")
    xmin, xmax, ymin, ymax = world.bounds
    w = int(math.ceil((xmax - xmin) / resolution))
    h = int(math.ceil((ymax - ymin) / resolution))
    x0 = 0.5 * (xmin + xmax) - 0.5 * w * resolution
    y0 = 0.5 * (ymin + ymax) - 0.5 * h * resolution
    gx, gy = grid_centres(h, w, resolution, x0, y0)
    outside = (gx < xmin) | (gx > xmax) | (gy < ymin) | (gy > ymax)
    return gx, gy, float(x0), float(y0), outside


def rasterise(world: World, resolution: float = 0.05, inflation_m: float = 0.15) -> ClearanceRaster:
    """The static obstacles of ``world`` on a grid over its bounds (see the module docstring)."""
    if not (inflation_m >= 0 and math.isfinite(inflation_m)):
        raise ValueError(f"inflation_m: must be >= 0, got {inflation_m!r}")
    gx, gy, x0, y0, outside = _cells(world, resolution)
    arrays = WorldArrays(static_world(world))
    clear = arrays.clearance(gx.ravel(), gy.ravel(), 0.0, grid_max_r=max(1.0, 2 * inflation_m)).reshape(gx.shape)
    clear = np.where(outside, 0.0, clear)  # points beyond the world's free box are outside the arena
    return ClearanceRaster(clear < inflation_m, clear, float(resolution), x0, y0)


def unknown_raster(world: World, resolution: float = 0.05, clearance_m: float = 1.0,
                   inflation_m: float = 0.15) -> ClearanceRaster:
    """The same grid as :func:`rasterise` with nothing seen yet: ``clearance_m`` at every cell
    inside the world's bounds (unknown space is free), 0 beyond them (the map's extent is known)."""
    if not (clearance_m >= 0 and math.isfinite(clearance_m)):
        raise ValueError(f"clearance_m: must be >= 0, got {clearance_m!r}")
    gx, _, x0, y0, outside = _cells(world, resolution)
    clear = np.where(outside, 0.0, float(clearance_m))
    return ClearanceRaster(clear < inflation_m, clear, float(resolution), x0, y0)
