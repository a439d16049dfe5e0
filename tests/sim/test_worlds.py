"""ROBOTIS worlds and goal rules, Nav2 maps (load, classify, raycast vs geometry)."""

import math
from pathlib import Path

import numpy as np
import pytest

from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.goals import GoalSampler, robotis_grid_candidates
from tb3nav.sim.nav2map import EXAMPLE_MAP, OCCUPIED, FREE, UNKNOWN, classify, load_nav2_map, rasterize_world, write_nav2_map
from tb3nav.sim.worlds import STAGE4_GOALS, stage_world


def test_stage_geometry():
    w1 = stage_world(1)
    assert w1.bounds == pytest.approx((-1.85, 1.85, -1.85, 1.85))
    assert len(w1.circles) == 0 and not w1.moving
    w2 = stage_world(2)
    assert sorted(map(tuple, w2.circles[:, :2].round(3))) == [(-0.6, -0.6), (-0.6, 0.6), (0.6, -0.6), (0.6, 0.6)]
    assert np.all(w2.circles[:, 2] == 0.15)
    w3 = stage_world(3)
    assert len(w3.moving) == 4 and all(m.kind == "rotate" and m.omega == 0.5 for m in w3.moving)
    w4 = stage_world(4)
    assert w4.bounds == pytest.approx((-2.35, 2.35, -2.35, 2.35))
    assert len(w4.segments) == 4 * (4 + 8) and len(w4.moving) == 2
    j2 = stage_world(2, "jazzy")
    assert j2.bounds[1] == pytest.approx(2.35)
    assert sorted(map(tuple, j2.circles[:, :2].round(3)))[0] == (-1.0, -1.0)
    assert j2.goal_rule.kind == "uniform"
    with pytest.raises(ValueError, match="stage"):
        stage_world(5)
    with pytest.raises(ValueError, match="variant"):
        stage_world(1, "humble")


def test_robotis_grid_rule():
    rule = stage_world(2).goal_rule
    cand = robotis_grid_candidates(rule)
    # ROBOTIS's loop, written out: randrange(-12, 13) / 10.0, reject |d| <= 0.4 on both axes
    ref = []
    for i in range(-12, 13):
        for j in range(-12, 13):
            gx, gy = i / 10.0, j / 10.0
            near = [(0.6, 0.6), (0.6, -0.6), (-0.6, 0.6), (-0.6, -0.6), (0.0, 0.0)]
            if not any(abs(gx - cx) <= 0.4 and abs(gy - cy) <= 0.4 for cx, cy in near):
                ref.append((gx, gy))
    assert sorted(map(tuple, cand)) == sorted(ref)
    sim = BatchSim(stage_world(2), 2000, seed=0)
    sampler = sim.goals
    rng = np.random.default_rng(1)
    prev = rng.choice(cand, 2000)
    g, idx = sampler.draw(rng, prev, np.full(2000, -1), np.zeros((2000, 2)), np.zeros(2000))
    assert np.all(np.isin(np.round(g * 10), np.arange(-12, 13)))
    assert not np.any((np.abs(g[:, 0] - prev[:, 0]) < 1) & (np.abs(g[:, 1] - prev[:, 1]) < 1))
    for cx, cy in rule.reject_centres:
        assert not np.any((np.abs(g[:, 0] - cx) <= 0.4 + 1e-9) & (np.abs(g[:, 1] - cy) <= 0.4 + 1e-9))


def test_first_goal_and_stage4_list_rule():
    sim = BatchSim(stage_world(4), 500, seed=0)
    assert np.all(sim.goal_x == 0.6) and np.all(sim.goal_y == 0.0) and np.all(sim.goal_index == 0)
    assert (sim.x[0], sim.y[0]) == (-0.7, 0.0) or sim.config.dr.random_start is False
    prev = sim.goal_index.copy()
    for _ in range(20):
        sim.reset_envs(None)
        assert np.all(sim.goal_index != prev)
        np.testing.assert_allclose(np.stack([sim.goal_x, sim.goal_y], 1), np.asarray(STAGE4_GOALS)[sim.goal_index])
        prev = sim.goal_index.copy()
    assert len(np.unique(prev)) == 13


def test_jazzy_uniform_goals():
    sim = BatchSim(stage_world(1, "jazzy"), 1000, seed=0)
    sim.reset_envs(None)
    assert sim.goal_x.min() >= -2.1 and sim.goal_x.max() <= 2.0
    assert sim.goal_y.std() > 1.0


def test_random_start_free_space():
    cfg = SimConfig(stage=2, dr={"random_start": True})
    sim = BatchSim(stage_world(2), 500, config=cfg, seed=0)
    assert sim.clearance().min() >= sim.radius_m + cfg.start_margin_m - 1e-9
    assert np.abs(sim.yaw).max() > 3.0 and sim.x.std() > 0.5


def test_classify_modes():
    px = np.array([[0, 254, 205, 100]], dtype=np.uint8)
    s = classify(px, 0, 0.65, 0.196)
    assert list(s[0]) == [OCCUPIED, FREE, UNKNOWN, UNKNOWN]
    s = classify(px, 1, 0.65, 0.196)
    assert list(s[0]) == [FREE, OCCUPIED, OCCUPIED, UNKNOWN]
    raw = classify(np.array([[0, 100, 255, 50]], dtype=np.uint8), 0, 0.65, 0.196, "raw")
    assert list(raw[0]) == [FREE, OCCUPIED, UNKNOWN, UNKNOWN]


def test_example_map_loads_and_matches_geometry():
    w = load_nav2_map(EXAMPLE_MAP)
    assert w.grid is not None and w.grid.resolution == 0.05
    assert w.grid.state.shape == (104, 104)
    # the rasterised plaza seen from the same pose agrees with the exact geometric world
    geo = BatchSim(stage_world(4), 1, config=SimConfig(lidar_noise_sigma_m=0.0), seed=0)
    grid = BatchSim(w, 1, config=SimConfig(lidar_noise_sigma_m=0.0), seed=0)
    for sim in (geo, grid):
        sim.x[:], sim.y[:], sim.yaw[:] = -0.7, 0.0, 0.3
        sim.t[:] = 1e6  # moving obstacles of the geometric world far along their loop: ignore them
    a = geo.scan()[0]
    b = grid.scan()[0]
    both = (a > 0) & (b > 0)
    assert both.sum() > 300
    err = np.abs(a[both] - b[both])
    assert np.median(err) < 0.05 and np.quantile(err, 0.9) < 0.1


def test_map_errors(tmp_path: Path):
    bad = tmp_path / "m.yaml"
    bad.write_text("image: nope.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(ValueError, match="not found"):
        load_nav2_map(bad)
    bad.write_text("image: x.pgm\norigin: [0, 0, 0]\n")
    with pytest.raises(ValueError, match="resolution"):
        load_nav2_map(bad)
    bad.write_text("image: x.pgm\nresolution: 0.05\norigin: [0, 0]\n")
    with pytest.raises(ValueError, match="origin"):
        load_nav2_map(bad)
    with pytest.raises(ValueError, match="file not found"):
        load_nav2_map(tmp_path / "missing.yaml")


def test_map_origin_yaw_and_custom_map(tmp_path: Path):
    # a 2 m x 1 m room, map frame rotated by 90 deg: its long side runs along world y
    res = 0.05
    state = np.full((20, 40), FREE, np.uint8)
    state[0, :] = state[-1, :] = state[:, 0] = state[:, -1] = OCCUPIED
    yaml_path = write_nav2_map(tmp_path / "room.yaml", state, res, (0.5, -1.0, math.pi / 2))
    w = load_nav2_map(yaml_path)
    sim = BatchSim(w, 1, config=SimConfig(lidar_noise_sigma_m=0.0), seed=0)
    # the room centre in the grid frame is (1.0, 0.5) -> world (0.5 - 0.5, -1.0 + 1.0) = (0, 0)
    sim.x[:], sim.y[:], sim.yaw[:] = 0.032, 0.0, 0.0  # lidar at the centre, looking along world +x
    s = sim.scan()[0]
    # world +x is grid -y: inner face of the row-0 wall at grid y = 0.05 -> 0.45 m away
    assert s[0] == pytest.approx(0.45, abs=1e-6)
    assert s[90] == pytest.approx(0.95, abs=1e-6)  # world +y = grid +x: face at x = 1.95
    assert s[180] == pytest.approx(0.45, abs=1e-6)
    st, origin = rasterize_world(stage_world(1), 0.05)
    assert (st == OCCUPIED).any() and (st == FREE).any() and (st == UNKNOWN).any()


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_grid_edges_equal_dda(tmp_path: Path, yaw):
    """Raycasting a map by its merged boundary edges gives the DDA's exact cell-boundary hits."""
    rng = np.random.default_rng(3)
    state = np.full((60, 70), FREE, np.uint8)
    state[0, :] = state[-1, :] = state[:, 0] = state[:, -1] = OCCUPIED
    for _ in range(25):  # random blocks and single cells
        r, c = rng.integers(2, 55), rng.integers(2, 65)
        state[r:r + rng.integers(1, 5), c:c + rng.integers(1, 5)] = OCCUPIED
    state[30:33, 5:8] = UNKNOWN
    y = write_nav2_map(tmp_path / "r.yaml", state, 0.05, (-1.0, -0.5, yaw))
    w = load_nav2_map(y)
    cfg = dict(lidar_noise_sigma_m=0.0)
    dda = BatchSim(w, 16, config=SimConfig(grid_rays="dda", **cfg), seed=0)
    edges = BatchSim(w, 16, config=SimConfig(grid_rays="edges", **cfg), seed=0)
    assert dda.arrays.grid_rays == "dda" and edges.arrays.grid_rays.startswith("edges")
    edges.x[:], edges.y[:], edges.yaw[:] = dda.x, dda.y, dda.yaw
    a, b = dda.scan(), edges.scan()
    assert (a > 0).mean() > 0.5
    close = np.isclose(a, b, rtol=0, atol=1e-6)
    assert close.mean() > 0.998  # rays through a cell corner may differ (ties)


def test_world_yaml_moving_cylinders_round_trip_and_are_seen(tmp_path: Path):
    """A map YAML's optional ``moving:`` list: loop cylinders written, read back equal, placed by
    the world clock (first waypoint at t = 0) and seen by the lidar through the map."""
    from tb3nav.sim.worlds import MovingCircle

    state = np.full((100, 100), FREE, np.uint8)
    state[0, :] = state[-1, :] = state[:, 0] = state[:, -1] = OCCUPIED
    person = MovingCircle(0.2, "loop", waypoints=((1.0, 0.0), (1.0, 6.0)), speed=1.0)
    y = write_nav2_map(tmp_path / "m.yaml", state, 0.05, (-2.5, -2.5, 0.0), moving=(person,))
    w = load_nav2_map(y)
    assert w.moving == (person,) and w.grid is not None
    assert w.moving_positions(0.0)[0] == pytest.approx([1.0, 0.0])
    assert w.moving_positions(2.5)[0] == pytest.approx([1.0, 2.5])
    assert w.moving_positions(8.0)[0] == pytest.approx([1.0, 4.0])  # 6 m out, then 2 m back
    sim = BatchSim(w, 1, config=SimConfig(lidar_noise_sigma_m=0.0), seed=0)
    sim.t[:] = 0.0
    sim.x[:], sim.y[:], sim.yaw[:] = 0.032, 0.0, 0.0  # the lidar (0.032 m behind the centre) at the origin
    assert sim.scan()[0, 0] == pytest.approx(0.8, abs=1e-6)  # the person's front, 1 m - r ahead
    sim.t[:] = 2.5
    assert sim.scan()[0, 0] == pytest.approx(2.45, abs=1e-6)  # gone: the map's wall
    plain = write_nav2_map(tmp_path / "p.yaml", state, 0.05, (-2.5, -2.5, 0.0))
    assert load_nav2_map(plain).moving == () and "moving" not in plain.read_text()


@pytest.mark.parametrize("entry,match", [
    ("5", "moving must be a list"),
    ("[{radius: 0.2, waypoints: [[0, 0], [1, 0]]}]", r"moving\[0\]: expected exactly the keys"),
    ("[{radius: 0.2, waypoints: [[0, 0], [1, 0]], speed: 1, omega: 2}]", r"moving\[0\]: expected exactly"),
    ("[{radius: 0.2, waypoints: [[0, 0]], speed: 1}]", r"moving\[0\].waypoints: need at least 2"),
    ("[{radius: 0.2, waypoints: [[0, 0], [1]], speed: 1}]", r"moving\[0\].waypoints: need at least 2"),
    ("[{radius: 0.2, waypoints: [[0, 0], [0, 0]], speed: 1}]", "consecutive points"),
    ("[{radius: 0.2, waypoints: [[0, 0], [.nan, 0]], speed: 1}]", "finite"),
    ("[{radius: 0, waypoints: [[0, 0], [1, 0]], speed: 1}]", r"moving\[0\].radius"),
    ("[{radius: 0.2, waypoints: [[0, 0], [1, 0]], speed: -1}]", r"moving\[0\].speed"),
    ("[{radius: a, waypoints: [[0, 0], [1, 0]], speed: 1}]", "must be numbers"),
])
def test_world_yaml_moving_errors_name_the_entry_and_field(tmp_path: Path, entry, match):
    state = np.full((20, 20), FREE, np.uint8)
    y = write_nav2_map(tmp_path / "m.yaml", state, 0.05, (0.0, 0.0, 0.0))
    y.write_text(y.read_text() + f"moving: {entry}\n")
    with pytest.raises(ValueError, match=match):
        load_nav2_map(y)
