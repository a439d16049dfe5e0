"""Path following (lookahead, pruning, frames, refusals), the global planner and the navigator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb3nav.runtime.controller import PATH_REFUSED, Controller, ControllerConfig
from tb3nav.runtime.global_planner import GridPlanner, PlannerConfig, PlanningError, clearance_cells, path_length
from tb3nav.core.mapfile import FREE, OCCUPIED, MapGrid, load_map_grid, read_pgm
from tb3nav.runtime.navigator import PLAN_FAILED, MapNavigator
from tb3nav.runtime.path_follow import PathFollowConfig, PathFollower, check_path
from tb3nav.core.scan import ScanGeometry

L_PATH = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])  # 2 m east, then 2 m north
GEOM = ScanGeometry.lds01()
OPEN = np.full(360, 3.0, dtype=np.float32)


def test_lookahead_point_on_the_path() -> None:
    f = PathFollower(L_PATH, PathFollowConfig(lookahead_m=0.5))
    assert f.length_m == pytest.approx(4.0)
    assert f.target(0.0, 0.1) == pytest.approx((0.5, 0.0))       # projection 0 + 0.5
    assert f.target(1.8, -0.2) == pytest.approx((2.0, 0.3))      # lookahead turns the corner
    assert f.progress_m == pytest.approx(1.8)
    assert f.target(2.1, 1.9) == pytest.approx((2.0, 2.0))       # less than the lookahead left: the goal
    assert f.goal == (2.0, 2.0) and f.remaining_m == pytest.approx(0.1)


def test_progress_only_moves_forward_and_prunes_passed_poses() -> None:
    f = PathFollower(L_PATH, PathFollowConfig(lookahead_m=0.5))
    f.target(2.0, 1.0)
    assert f.pruned_index == 2                                   # (0,0) and (2,0) passed
    assert f.remaining_points()[0] == pytest.approx([2.0, 1.0])
    assert f.target(0.0, 0.0) == pytest.approx((2.0, 1.5))       # back at the start: no rewind
    assert f.progress_m == pytest.approx(3.0)


def test_search_window_keeps_a_looping_path_from_short_cutting() -> None:
    # a U: out 3 m east, 0.4 m north, 3 m back west; the robot at the start must not jump to the return leg
    u = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 0.4], [0.0, 0.4]])
    f = PathFollower(u, PathFollowConfig(lookahead_m=0.5, search_window_m=1.0))
    assert f.target(0.0, 0.3) == pytest.approx((0.5, 0.0))
    assert f.progress_m == pytest.approx(0.0)


def test_single_pose_and_repeated_poses() -> None:
    assert PathFollower(np.array([[1.0, 2.0]])).target(0.0, 0.0) == (1.0, 2.0)
    f = PathFollower(np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]]), PathFollowConfig(lookahead_m=0.3))
    assert len(f.points) == 2 and f.target(0.0, 0.0) == pytest.approx((0.3, 0.0))


@pytest.mark.parametrize("points,frame,stamp,now,match", [
    (np.zeros((0, 2)), "odom", 1.0, 1.0, "empty"),
    (np.array([[0.0, 0.0], [np.nan, 1.0]]), "odom", 1.0, 1.0, "pose 1 is not finite"),
    (L_PATH, "map", 1.0, 1.0, "frame 'map' is not the odom frame"),
    (L_PATH, "odom", 1.0, 10.0, "stale"),
    (np.zeros((3, 3)), "odom", 1.0, 1.0, "shape"),
])
def test_check_path_refusals(points, frame, stamp, now, match) -> None:
    with pytest.raises(ValueError, match=match):
        check_path(points, frame, stamp, now, {"odom"}, PathFollowConfig(max_age_s=5.0))


def test_check_path_accepts_odom_and_empty_frame() -> None:
    for frame in ("odom", "/odom", ""):
        assert check_path(L_PATH, frame, 1.0, 2.0, {"odom"}, PathFollowConfig()).shape == (3, 2)


def _driving_controller(fake_policy, lookahead: float = 0.5) -> Controller:
    c = Controller(fake_policy(), ControllerConfig(path=PathFollowConfig(lookahead_m=lookahead)))
    c.on_odom(0.0, 0.0, 0.0, 1.0, 1.0)
    return c


def test_controller_drives_toward_the_lookahead_point(fake_policy) -> None:
    c = _driving_controller(fake_policy)
    assert c.set_path(L_PATH, "odom", 1.0, 1.0) is None
    assert c.goal == (2.0, 2.0) and c.path is not None
    c.on_odom(1.8, -0.2, 0.0, 1.1, 1.1)
    out = c.on_scan(OPEN, GEOM, 1.1, 1.1)
    state = c.policy.seen[-1]
    d, h = state[-2], state[-1]
    assert d == pytest.approx(math.hypot(0.2, 0.5), abs=1e-5)        # to (2.0, 0.3), not the goal
    assert h == pytest.approx(math.atan2(0.5, 0.2), abs=1e-5)
    assert out.status.distance_m == pytest.approx(math.hypot(0.2, 2.2), abs=1e-6)  # status: the final goal
    c.on_odom(2.0, 1.9, math.pi / 2, 1.2, 1.2)
    assert c.on_scan(OPEN, GEOM, 1.2, 1.2).status.state == "reached"


def test_new_path_replaces_the_old_and_goal_pose_still_works(fake_policy) -> None:
    c = _driving_controller(fake_policy)
    c.set_path(L_PATH, "odom", 1.0, 1.0)
    c.on_scan(OPEN, GEOM, 1.0, 1.0)
    c.set_path(np.array([[0.0, 0.0], [0.0, -3.0]]), "odom", 1.0, 1.0)
    assert c.goal == (0.0, -3.0) and c.path.progress_m == 0.0
    c.set_goal(1.0, 1.0, "odom", 1.0)
    assert c.path is None and c.goal == (1.0, 1.0)
    c.on_scan(OPEN, GEOM, 1.25, 1.25)  # one control period later (earlier scans are decimated)
    assert c.policy.seen[-1][-2] == pytest.approx(math.sqrt(2.0), abs=1e-5)


@pytest.mark.parametrize("points,frame,stamp", [
    (np.zeros((0, 2)), "odom", 1.0),
    (np.array([[0.0, 0.0], [np.inf, 0.0]]), "odom", 1.0),
    (L_PATH, "map", 1.0),
    (L_PATH, "odom", -10.0),  # 11 s older than the last odometry stamp
])
def test_controller_refuses_bad_paths_with_a_zero_command(fake_policy, points, frame, stamp) -> None:
    c = _driving_controller(fake_policy)
    c.set_goal(1.0, 0.0, "odom", 1.0)
    out = c.set_path(points, frame, stamp, 1.0)
    assert out is not None and out.command.is_zero
    assert PATH_REFUSED in out.status.interventions and "path refused" in out.status.message
    assert c.goal is None and c.path is None


def test_handle_path_message(fake_policy, ros_msgs) -> None:
    from tb3nav.runtime.path_msgs import PathClasses, path_from_msg, path_to_msg

    msg = path_to_msg(L_PATH, "odom", 1.0, PathClasses.from_typestore(ros_msgs.ts))
    back = path_from_msg(msg)
    assert back.frame_id == "odom" and back.stamp == pytest.approx(1.0)
    np.testing.assert_allclose(back.points, L_PATH)
    q = msg.poses[0].pose.orientation
    assert (q.z, q.w) == pytest.approx((0.0, 1.0))                 # first pose faces east
    c = _driving_controller(fake_policy)
    assert c.handle_path(msg, 1.0) is None and c.goal == (2.0, 2.0)
    out = c.handle_path(object(), 1.0)
    assert out.command.is_zero and PATH_REFUSED in out.status.interventions


# ----------------------------------------------------------------------------- planner
def _grid(blocked: np.ndarray, res: float = 0.1) -> MapGrid:
    state = np.where(blocked, OCCUPIED, FREE).astype(np.uint8)
    return MapGrid(state, res, (0.0, 0.0, 0.0), "test", {})


def test_clearance_cells_is_exact_within_reach() -> None:
    b = np.zeros((9, 9), dtype=bool)
    b[4, 4] = True
    c = clearance_cells(b, 3)
    assert c[4, 4] == 0 and c[4, 7] == 3 and c[1, 1] == np.inf and c[5, 6] == pytest.approx(math.sqrt(5))


def test_planner_finds_the_known_shortest_path() -> None:
    # 3 m x 2 m room at 0.1 m, a wall at x = 1.5 m from y = 0 to 1.5 m: the path goes over its top
    b = np.zeros((20, 30), dtype=bool)
    b[:15, 15] = True
    p = GridPlanner(_grid(b), PlannerConfig(robot_radius_m=0.1, margin_m=0.0, cost_weight=0.0))
    path = p.plan((0.55, 0.55), (2.55, 0.55))
    assert path[0] == pytest.approx([0.55, 0.55]) and path[-1] == pytest.approx([2.55, 0.55])
    # inflation 1 cell: the cell above the wall top (row 15) is free; diagonals may not cut the wall's
    # corner, so the best route is 9 diagonals + 2 straight steps up to (15, 15) and the mirror image down
    assert path[:, 1].max() == pytest.approx(1.55)
    assert path_length(path) == pytest.approx((18 * math.sqrt(2) + 4) * 0.1, rel=1e-9)
    assert np.all(p.clearance_m[tuple(np.floor(path[1:-1, ::-1] / 0.1).astype(int).T)] >= 0.1)


def test_planner_errors_name_the_reason() -> None:
    b = np.zeros((20, 30), dtype=bool)
    b[:, 15] = True  # a full wall: the right half is unreachable
    p = GridPlanner(_grid(b), PlannerConfig(robot_radius_m=0.1, margin_m=0.0))
    with pytest.raises(PlanningError, match="unreachable"):
        p.plan((0.5, 0.5), (2.5, 0.5))
    with pytest.raises(PlanningError, match="outside the map"):
        p.plan((0.5, 0.5), (5.0, 0.5))
    with pytest.raises(PlanningError, match="inside an obstacle"):
        p.plan((0.5, 0.5), (1.55, 0.5))
    assert p.plan((0.5, 0.5), (1.0, 1.0))[-1] == pytest.approx([1.0, 1.0])


def test_navigator_unreachable_goal_gives_error_and_zero_command(fake_policy) -> None:
    b = np.zeros((20, 30), dtype=bool)
    b[:, 15] = True
    c = _driving_controller(fake_policy)
    nav = MapNavigator(c, GridPlanner(_grid(b), PlannerConfig(robot_radius_m=0.1, margin_m=0.0)))
    c.on_odom(0.5, 0.5, 0.0, 1.0, 1.0)
    first = nav.set_goal(2.5, 0.5, "odom", 1.0)
    assert first.path is None and first.control.command.is_zero  # stop at once, plan on the next poll
    out = nav.poll(1.0)
    assert out.path is None and out.control.command.is_zero
    assert PLAN_FAILED in out.control.status.interventions and "unreachable" in out.control.status.message
    assert c.goal is None
    nav.set_goal(1.2, 1.5, "odom", 1.0)
    ok = nav.poll(1.0)
    assert ok.control is None and ok.path is not None and c.path is not None and c.goal == (1.2, 1.5)


def test_navigator_waits_for_odometry_and_replans_on_a_stall(fake_policy) -> None:
    b = np.zeros((20, 30), dtype=bool)
    c = Controller(fake_policy())
    nav = MapNavigator(c, GridPlanner(_grid(b), PlannerConfig(robot_radius_m=0.1, margin_m=0.0)))
    out = nav.set_goal(2.5, 1.5, "odom", 0.0)
    assert out.path is None and nav.pending
    c.on_odom(0.5, 0.5, 0.0, 0.0, 0.0)
    assert nav.poll(0.0).path is not None and not nav.pending
    assert nav.poll(5.0).path is None                             # not stalled yet
    c.on_odom(0.6, 0.5, 0.0, 20.0, 20.0)                          # 20 s, 0.1 m of progress
    again = nav.poll(20.0)
    assert again.path is not None and nav.replans == 1 and again.path[0] == pytest.approx([0.6, 0.5])


def test_map_loader_without_the_simulator(tmp_path) -> None:
    """The runtime reads the shipped maps with numpy + PyYAML (same cells as the sim's loader)."""
    from tb3nav.sim.nav2map import OFFICE_MAP, load_nav2_map

    g = load_map_grid(OFFICE_MAP)
    w = load_nav2_map(OFFICE_MAP)
    np.testing.assert_array_equal(g.state, w.grid.state)
    assert g.resolution == 0.05
    ascii_pgm = tmp_path / "a.pgm"
    ascii_pgm.write_text("P2\n# comment\n3 2\n15\n0 15 7\n15 15 0\n")
    np.testing.assert_array_equal(read_pgm(ascii_pgm), [[0, 255, 119], [255, 255, 0]])


def test_robot_path_planning_imports_no_sim_or_torch(onnx_policy_file, tmp_path) -> None:
    """`tb3nav run --map` loads the map and plans with numpy + PyYAML only; a bad map exits 2."""
    import subprocess
    import sys

    from tb3nav.sim.nav2map import OFFICE_MAP

    code = (
        "import sys\n"
        "from tb3nav.runtime.controller import Controller\n"
        "from tb3nav.runtime.navigator import navigator_from_parameters\n"
        "from tb3nav.runtime.policy import OnnxPolicy\n"
        f"c = Controller(OnnxPolicy.load({str(onnx_policy_file)!r}))\n"
        f"nav = navigator_from_parameters(c, {{'map_yaml': {str(OFFICE_MAP)!r}}})\n"
        "p = nav.planner.plan((1.0, 5.0), (14.5, 8.5))\n"
        "heavy = [m for m in ('torch', 'gymnasium', 'numba', 'matplotlib', 'PIL', 'tb3nav.sim') if m in sys.modules]\n"
        "print('HEAVY', heavy, len(p))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "HEAVY []" in r.stdout
    r = subprocess.run([sys.executable, "-m", "tb3nav", "run", "--model", str(onnx_policy_file), "--check", "--map",
                        str(tmp_path / "none.yaml")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--map" in r.stderr and "file not found" in r.stderr
