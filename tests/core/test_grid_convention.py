"""One raster cell convention: MapGrid's (cell (row, col) covers [col res, (col+1) res) x
[row res, (row+1) res) from the origin); the teacher's clearance raster and the world
rasteriser use it."""

from __future__ import annotations

import numpy as np

from tb3nav.core.mapfile import MapGrid, grid_centres
from tb3nav.sim.occupancy import rasterise
from tb3nav.sim.worlds import stage_world


def test_cell_index_floors_and_clips_and_the_centre_lies_in_its_cell():
    g = MapGrid(np.zeros((4, 6), dtype=np.uint8), 0.5, (-1.0, 2.0, 0.0), "t", {})
    r, c = g.cell_index(np.array([-1.0, -0.51, 1.99, 9.0, -9.0]), np.array([2.0, 2.49, 3.5, 2.1, 9.0]))
    assert r.tolist() == [0, 0, 3, 0, 3] and c.tolist() == [0, 0, 5, 5, 0]
    x, y = g.cell_centre(np.array([0, 3]), np.array([0, 5]))
    assert np.allclose(x, [-0.75, 1.75]) and np.allclose(y, [2.25, 3.75])
    gx, gy = grid_centres(4, 6, 0.5, -1.0, 2.0)
    assert gx.shape == (4, 6) and np.array_equal(g.cell_index(gx, gy)[1], np.tile(np.arange(6), (4, 1)))


def test_the_clearance_raster_is_a_map_grid():
    r = rasterise(stage_world(2), 0.05, 0.15)
    assert r.grid.state.shape == r.blocked.shape and r.grid.origin == (r.x0, r.y0, 0.0)
    rng = np.random.default_rng(1)
    xmin, xmax, ymin, ymax = stage_world(2).bounds
    x, y = rng.uniform(xmin, xmax, 500), rng.uniform(ymin, ymax, 500)
    row, col = r.cell_of(x, y)
    cx, cy = r.centre_of(row, col)
    inside = (np.abs(cx - x) <= 0.025 + 1e-12) & (np.abs(cy - y) <= 0.025 + 1e-12)
    assert inside.all()  # the points are within the raster: each lies in the cell found for it
    assert np.array_equal(r.grid.blocked(), r.blocked)
