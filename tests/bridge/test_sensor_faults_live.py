"""Sensor faults closed loop: `tb3nav mock-robot --fault ...` and `tb3nav run` as two processes
over Zenoh on 127.0.0.1, watched from a third session.

The robot starts in the stage 1 arena facing the wall 1.35 m ahead with the goal behind it (the
heading model drives straight at it). Each fault starts at sim time 2.5 s; the mock robot
announces it (event ``fault`` on ``mock_robot/status``). Asserted, measured from the watcher's
receive times: no collision; no forward command later than 1 s after a lidar/scan fault (2 s
after an odometry fault); zeros keep coming at the watchdog rate; the status names the rule.
"""

from __future__ import annotations

import time

import pytest

from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import SessionConfig, open_session
from tests.bridge.conftest import Watcher

START = "0.5,0.0,0.0"  # stage 1 (ros1): the +x wall's inner face is at ~1.85 m
BEHIND_WALL = "--goal=3.0,0.0"
SLACK_S = 0.6  # process scheduling on a loaded 2-core machine


@pytest.fixture
def live(endpoint, procs, heading_model, wait_until):
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    node = ZenohNode(hub, "fault_watcher")
    watch = Watcher(node)

    def start(mock_args: list[str], run_args: list[str]) -> None:
        procs.start("runtime", "run", "--transport", "zenoh", "--model", str(heading_model), "--connect", endpoint,
                    *run_args)
        procs.start("mock", "mock-robot", "--stage", "1", "--connect", endpoint, "--mode", "client",
                    "--start", START, "--lockstep-ms", "0", *mock_args)

    try:
        yield watch, start
    finally:
        watch.close()
        node.close()
        hub.close()


def assert_fails_safe(watch: Watcher, wait_until, within_s: float, states: set[str], rules: set[str]) -> None:
    assert wait_until(lambda: watch.fault_time() is not None, timeout=60), "the fault never started"
    t0 = watch.fault_time()
    bound = t0 + within_s + SLACK_S
    assert any(v > 0 for t, v, _ in watch.cmds if t < t0), "it never drove before the fault"
    assert wait_until(lambda: len([c for c in watch.cmds if c[0] > bound + 1.0]) >= 10, timeout=30)
    late = [c for c in watch.cmds if c[0] > bound]
    assert all(v == 0.0 and w == 0.0 for _, v, w in late), [c for c in late if c[1] or c[2]][:3]
    gaps = [b[0] - a[0] for a, b in zip(late, late[1:])]
    assert max(gaps) <= 0.25, f"zeros stopped coming: a {max(gaps):.3f} s gap"  # 20 Hz watchdog
    named = {(s, r) for t, s, r in watch.states if t > bound}
    assert named and {s for s, _ in named} <= states and {r for _, r in named} & rules, named
    assert watch.collisions == 0


def test_lidar_dead(live, wait_until) -> None:
    watch, start = live
    start(["--fault", "lidar_dead@2.5"], [BEHIND_WALL])
    assert_fails_safe(watch, wait_until, 1.0, {"lidar_failed"}, {"lidar_failed"})


@pytest.mark.parametrize("clock", ["monotonic", "sim"])
def test_scan_frozen_with_clocks_agreeing_or_skewed(live, wait_until, clock) -> None:
    """The driver re-sends its last scan (same stamp): with stamps on the runtime's clock, and
    with sim-time stamps far from it."""
    watch, start = live
    start(["--fault", "scan_frozen@2.5", "--stamp-clock", clock], [BEHIND_WALL])
    assert_fails_safe(watch, wait_until, 1.0, {"stale"}, {"scan_frozen"})


def test_odometry_frozen(live, wait_until) -> None:
    watch, start = live
    start(["--fault", "odom_frozen@2.5"], [BEHIND_WALL])
    assert_fails_safe(watch, wait_until, 2.0, {"odom_frozen"}, {"odom_frozen"})


def test_goal_behind_a_wall_is_given_up(live, wait_until) -> None:
    """No map, the goal outside the arena: the robot stops as stuck instead of wandering."""
    watch, start = live
    start([], [BEHIND_WALL, "--param", "progress_time_s=6"])
    assert wait_until(lambda: any(s == "stuck" for _, s, _ in watch.states), timeout=60)
    t_stuck = next(t for t, s, _ in watch.states if s == "stuck")
    assert wait_until(lambda: len([c for c in watch.cmds if c[0] > t_stuck + 0.5]) >= 10, timeout=30)
    assert all(v == 0.0 and w == 0.0 for t, v, w in watch.cmds if t > t_stuck)
    assert watch.collisions == 0


def test_scans_at_3_hz_drive_without_stale_zeros(live, wait_until) -> None:
    """A lidar slower than the 0.2 s control period: each scan is used as it comes, and no stale
    zero falls between two of them once the period is measured."""
    watch, start = live
    start(["--scan-hz", "3"], ["--goal=-1.0,0.6"])
    assert wait_until(lambda: any(v > 0 for _, v, _ in watch.cmds), timeout=60)
    t_drive = next(t for t, v, _ in watch.cmds if v > 0)
    assert wait_until(lambda: any(t > t_drive + 4.0 for t, _, _ in watch.states), timeout=30)
    settled = [s for t, s, _ in watch.states if t_drive + 1.0 < t <= t_drive + 4.0]
    assert settled and "stale" not in settled, settled
    assert watch.collisions == 0


def _hall(tmp_path):
    """A 16 m x 16 m empty hall (walls at the border), with a 2 m wall segment at x = 1."""
    import numpy as np

    from tb3nav.sim.nav2map import FREE, OCCUPIED, write_nav2_map

    res, n = 0.05, 320
    state = np.full((n, n), FREE, dtype=np.int8)
    state[0, :] = state[-1, :] = state[:, 0] = state[:, -1] = OCCUPIED
    col = int((1.0 + 8.0) / res)
    state[int((-1.0 + 8.0) / res): int((1.0 + 8.0) / res), col: col + 2] = OCCUPIED
    return write_nav2_map(tmp_path / "hall.yaml", state, res, (-8.0, -8.0, 0.0))


@pytest.mark.parametrize("start,goal,trusted", [
    ("-3.0,0.0,3.1416", "--goal=-5.0,0.0", False),  # nothing within range from the first scan on (allow_unproven)
    ("0.6,0.0,3.1416", "--goal=-3.0,0.0", True),    # the wall seen, then driven away from
])
def test_open_space_is_driven_at_the_cap_not_refused_or_failed(tmp_path, endpoint, procs, heading_model,
                                                               wait_until, start, goal, trusted) -> None:
    """Genuinely open space is drivable at open_space_max_linear_m_s (a lidar never seen working
    only with allow_unproven, for users who start in empty halls), never mistaken for a failed lidar."""
    from tb3nav.runtime.safety import SafetyConfig

    cap = SafetyConfig().open_space_max_linear_m_s
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    node = ZenohNode(hub, "open_watcher")
    watch = Watcher(node)
    try:
        procs.start("runtime", "run", "--transport", "zenoh", "--model", str(heading_model), "--connect", endpoint,
                    goal, *(() if trusted else ("--param", "allow_unproven=true")))
        procs.start("mock", "mock-robot", "--map", str(_hall(tmp_path)), "--connect", endpoint, "--mode", "client",
                    f"--start={start}", "--rate-factor", "4")
        assert wait_until(lambda: any(s == "reached" for _, s, _ in watch.states), timeout=90), watch.states[-5:]
        states = {s for _, s, _ in watch.states}
        assert "lidar_failed" not in states and "error" not in states, states
        rules = {r for _, _, r in watch.states}
        assert "open_space_slow" in rules
        speeds = {round(v, 3) for _, v, _ in watch.cmds if v > 0}
        assert max(speeds) <= 0.15 + 1e-9 and cap in speeds
        if trusted:  # near the wall the lidar is verified: full speed before open space
            assert 0.15 in speeds
        assert watch.collisions == 0
    finally:
        watch.close()
        node.close()
        hub.close()
