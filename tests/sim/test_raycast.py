"""Exactness of the LDS model against analytic distances (circles, segments, grid cells)."""

import math

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.core.scan import ScanGeometry
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.worlds import GoalRule, World

RULE = GoalRule("uniform", low=-0.5, high=0.5)


def make_world(segments=(), circles=(), one_sided=None, bounds=(-5, 5, -5, 5)):
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    return World("test", seg, np.zeros(len(seg), bool) if one_sided is None else one_sided,
                 np.asarray(circles, dtype=float).reshape(-1, 3), (), bounds, (0.0, 0.0, 0.0), RULE)


def noiseless_sim(world, n=1, **kw):
    cfg = SimConfig(lidar_noise_sigma_m=0.0, **kw)
    sim = BatchSim(world, n, config=cfg, seed=0)
    return sim


def place(sim, x, y, yaw):
    sim.x[:] = x
    sim.y[:] = y
    sim.yaw[:] = yaw


def ray_circle(ox, oy, ang, cx, cy, r):
    dx, dy = math.cos(ang), math.sin(ang)
    fx, fy = ox - cx, oy - cy
    b = fx * dx + fy * dy
    c = fx * fx + fy * fy - r * r
    disc = b * b - c
    if disc < 0:
        return math.inf
    t = -b - math.sqrt(disc)
    return t if t > 0 else math.inf


def ray_segment(ox, oy, ang, x1, y1, x2, y2):
    dx, dy = math.cos(ang), math.sin(ang)
    ex, ey = x2 - x1, y2 - y1
    den = dx * ey - dy * ex
    if abs(den) < 1e-15:
        return math.inf
    wx, wy = x1 - ox, y1 - oy
    t = (wx * ey - wy * ex) / den
    s = (wx * dy - wy * dx) / den
    return t if (t > 0 and 0 <= s <= 1) else math.inf


def lds_expected(dist):
    g = ScanGeometry.lds01()
    d = np.asarray(dist)
    return np.where((d >= g.range_min) & (d <= g.range_max), d, 0.0)


@pytest.mark.parametrize("pose", [(0.0, 0.0, 0.0), (0.3, -0.2, 1.0), (-0.7, 0.4, -2.5)])
def test_circles_exact(pose):
    circles = [(1.0, 0.5, 0.15), (-1.2, -0.3, 0.31), (0.2, 2.0, 0.1), (0.0, -3.3, 0.2)]
    sim = noiseless_sim(make_world(circles=circles))
    place(sim, *pose)
    scan = sim.scan()[0]
    lx = PolicyContract().robot["lidar_x_m"]
    ox, oy = pose[0] + lx * math.cos(pose[2]), pose[1] + lx * math.sin(pose[2])
    exp = []
    for ang in sim.ray_angles:
        a = ang + pose[2]
        exp.append(min(ray_circle(ox, oy, a, *c) for c in circles))
    np.testing.assert_allclose(scan, lds_expected(exp), atol=2e-6)
    assert (scan > 0).sum() > 10


@pytest.mark.parametrize("one_sided", [False, True])
def test_segments_exact_and_backface_culling(one_sided):
    # a closed CCW box plus a free two-sided segment
    from tb3nav.sim.worlds import box_faces

    box = box_faces(1.2, 0.3, 0.4, 1.0, 0.3)
    free = np.array([[-1.0, -2.0, -2.0, 1.0]])
    seg = np.concatenate([box, free])
    flags = np.array([one_sided] * 4 + [False])
    sim = noiseless_sim(make_world(segments=seg, one_sided=flags))
    place(sim, 0.1, -0.1, 0.3)
    scan = sim.scan()[0]
    lx = PolicyContract().robot["lidar_x_m"]
    ox, oy = 0.1 + lx * math.cos(0.3), -0.1 + lx * math.sin(0.3)
    exp = [min(ray_segment(ox, oy, a + 0.3, *s) for s in seg) for a in sim.ray_angles]
    np.testing.assert_allclose(scan, lds_expected(exp), atol=2e-6)
    assert (scan > 0).sum() > 30


def test_range_limits_give_zero_like_the_driver():
    g = ScanGeometry.lds01()
    far = noiseless_sim(make_world(circles=[(g.range_max + 0.5, 0.0, 0.2)]))
    place(far, 0.0, 0.0, 0.0)
    s = far.scan()[0]
    assert np.all(s == 0.0)  # hit at ~range_max+0.33 m -> no return
    near = noiseless_sim(make_world(segments=[(0.05, -1, 0.05, 1)]))
    place(near, 0.0, 0.0, 0.0)
    s = near.scan()[0]
    # forward ray: 0.05 - lidar_x = 0.082 m < range_min -> 0.0; sideways rays hit farther
    assert s[0] == 0.0
    assert s.dtype == np.float32


def test_noise_statistics():
    sim = BatchSim(make_world(circles=[(1.5, 0.0, 0.3)]), 256, config=SimConfig(lidar_noise_sigma_m=0.01), seed=1)
    place(sim, 0.0, 0.0, 0.0)
    s = sim.scan()[:, 0].astype(float)
    true = 1.5 - 0.3 - PolicyContract().robot["lidar_x_m"]
    assert abs(s.mean() - true) < 0.003
    assert 0.007 < s.std() < 0.013


def test_custom_angles_uniform_and_nonuniform_agree():
    world = make_world(segments=[(2, -3, 2, 3), (-3, 2.5, 3, 2.5)], circles=[(-1, -1, 0.3)])
    sim = noiseless_sim(world)
    place(sim, 0.2, 0.1, 0.7)
    ang = 0.01 + 2 * math.pi / 385 * np.arange(385)
    a = sim.scan(ang, 0.0, 8.0)[0]
    rng = np.random.default_rng(0)
    perm = rng.permutation(385)
    b = sim.scan(ang[perm], 0.0, 8.0)[0]
    np.testing.assert_allclose(a[perm], b, atol=1e-6)
    assert (a > 0).sum() > 150


def test_grid_dda_exact_cell_boundaries():
    from tb3nav.core.mapfile import MapGrid

    res = 0.05
    blocked = np.zeros((80, 80), np.uint8)
    blocked[:, 60] = 1  # a wall of cells at local x in [3.0, 3.05)
    blocked[10, :] = 1  # wall at local y in [0.5, 0.55)
    grid = MapGrid(blocked.copy(), res, (-1.0, -1.0, 0.0), "test", {})  # state: 1 = occupied
    world = World("g", np.zeros((0, 4)), np.zeros(0, bool), np.zeros((0, 3)), (), (-1, 3, -1, 3),
                  (0.0, 0.0, 0.0), RULE, grid=grid)
    sim = noiseless_sim(world)
    place(sim, 0.032, 0.3, 0.0)  # lidar at world (0.0, 0.3) = local (1.0, 1.3)
    s = sim.scan()[0]
    assert s[0] == pytest.approx(2.0, abs=1e-6)      # forward: local x 3.0
    assert s[270] == pytest.approx(0.75, abs=1e-6)   # right (-y): local y 0.55 -> 1.3 - 0.55
    a = math.radians(30)
    assert s[30] == pytest.approx(2.0 / math.cos(a), abs=1e-5)
