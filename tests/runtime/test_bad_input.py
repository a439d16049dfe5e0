"""Bad input through the message-level entry points: a clear log line and a safe command each."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from tb3nav.runtime.controller import BAD_ODOM, BAD_SCAN, GOAL_REFUSED, ZERO, Controller, ControllerConfig
from tb3nav.runtime.safety import LIDAR_FAILED, SafetyConfig

LOGGER = "tb3nav.runtime"
INC = 2 * math.pi / 360


@pytest.fixture
def ctl(fake_policy, ros_msgs):
    """A controller driving toward (1, 1) with fresh odometry at t = 0."""
    c = Controller(fake_policy())
    c.handle_goal_pose(ros_msgs.pose_stamped(1.0, 1.0, "odom"))
    c.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=0.0))
    return c


def drives(out, c) -> bool:
    cmd = out.command
    return (out.status.state == "driving" and math.isfinite(cmd.linear_m_s) and math.isfinite(cmd.angular_rad_s)
            and cmd.linear_m_s == c.contract.actions.linear_m_s)


def assert_refused(out, caplog, event: str, *words: str):
    assert out is not None and out.command == ZERO
    assert event in out.status.interventions
    text = caplog.text.lower()
    for w in words:
        assert w.lower() in text, (w, caplog.text)


@pytest.mark.parametrize("bad", [0.0, float("nan"), float("inf"), -float("inf"), -1.0, 1e30, 7.0])
def test_invalid_values_are_no_return(ctl, ros_msgs, fake_policy, bad):
    ranges = np.full(360, 2.0, dtype=np.float32)
    ranges[::2] = bad  # half the rays
    out = ctl.handle_laserscan(ros_msgs.laserscan(ranges, t=0.1))
    assert drives(out, ctl)
    beams = ctl.policy.seen[-1][:24]
    assert np.all(np.isfinite(beams)) and beams.max() <= ctl.spec.max_range_m


@pytest.mark.parametrize("bad", [0.0, float("nan"), float("inf"), -1.0])
def test_blind_scan_after_walls_is_a_failed_lidar(ctl, ros_msgs, caplog, bad):
    """Walls seen, then no valid return anywhere (LDS encoding: every bad value is "no return"):
    the lidar failed. From start the same scan is an unproven lidar (zeros), open space (capped)
    only with allow_unproven."""
    assert drives(ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.0), t=0.05)), ctl)
    ctl.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=0.08))
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, bad, dtype=np.float32), t=0.1))
    assert_refused(out, caplog, LIDAR_FAILED, "lidar failed")
    assert out.status.state == "lidar_failed"
    ctl.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=0.15))
    assert drives(ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.001), t=0.2)), ctl)  # recovers
    for allow in (False, True):
        fresh = Controller(ctl.policy, ControllerConfig(safety=SafetyConfig(allow_unproven=allow)))
        fresh.set_goal(1.0, 1.0, "odom", now=0.0)
        fresh.on_odom(0.0, 0.0, 0.0, stamp=0.0)
        out = fresh.handle_laserscan(ros_msgs.laserscan(np.full(360, bad, dtype=np.float32), t=0.1))
        if allow:
            assert out.status.state == "driving"
            assert 0.0 < out.command.linear_m_s <= SafetyConfig().open_space_max_linear_m_s
        else:
            assert out.command == ZERO and out.status.state == "lidar_unproven" == out.status.rule


def test_lds02_variable_lengths_and_angle_min(ctl, ros_msgs):
    rng = np.random.default_rng(3)
    for k, n in enumerate((385, 377, 392, 385, 360)):
        amin = float(rng.uniform(-0.02, 0.02))
        inc = 2 * math.pi / n
        ranges = rng.uniform(0.5, 6.0, n).astype(np.float32)
        ranges[rng.random(n) < 0.2] = np.nan  # LDS-02: NaN for no return
        msg = ros_msgs.laserscan(ranges, t=0.2 * (k + 1), angle_min=amin, angle_increment=inc,
                                 range_min=0.0, range_max=100.0)
        ctl.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=0.2 * (k + 1)))
        assert drives(ctl.handle_laserscan(msg), ctl)
        beams = ctl.policy.seen[-1][:24]
        assert np.all((beams > 0) & (beams <= ctl.spec.max_range_m))


def test_partial_field_of_view_240_degrees(ctl, ros_msgs):
    n = 682
    inc = math.radians(240) / (n - 1)
    msg = ros_msgs.laserscan(np.full(n, 1.0), t=0.1, angle_min=-math.radians(120), angle_increment=inc,
                             range_min=0.02, range_max=5.6)
    assert drives(ctl.handle_laserscan(msg), ctl)
    beams = ctl.policy.seen[-1][:24]
    angles = np.asarray(ctl.spec.beam_angles_deg)
    behind = (angles > 135) & (angles < 225)
    assert np.all(beams[behind] == ctl.spec.max_range_m)  # no rays there: no return
    assert np.all(beams[(angles < 100) | (angles > 260)] == pytest.approx(1.0))


@pytest.mark.parametrize("inc", [0.0, -INC, float("nan")])
def test_bad_angle_increment(ctl, ros_msgs, caplog, inc):
    msg = ros_msgs.laserscan(np.full(360, 2.0), t=0.1, angle_increment=inc, angle_max=2 * math.pi)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_laserscan(msg)
    assert_refused(out, caplog, BAD_SCAN, "angle_increment")


def test_empty_ranges(ctl, ros_msgs, caplog):
    msg = ros_msgs.laserscan(np.zeros(0), t=0.1, angle_max=2 * math.pi - INC)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_laserscan(msg)
    assert_refused(out, caplog, BAD_SCAN, "empty")


def test_ranges_disagree_with_angles(ctl, ros_msgs, caplog):
    msg = ros_msgs.laserscan(np.full(300, 2.0), t=0.1, angle_max=2 * math.pi - INC)  # angles say 360
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_laserscan(msg)
    assert_refused(out, caplog, BAD_SCAN, "disagree", "300")


def test_geometry_ranges_mismatch_at_core_level(ctl, caplog):
    from tb3nav.core.scan import ScanGeometry

    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.on_scan(np.full(100, 2.0, np.float32), ScanGeometry.lds01(), 0.1)
    assert out.command == ZERO and out.status.state == "error" and "expected 360" in caplog.text


def test_odom_non_unit_quaternion_is_normalised(ctl, ros_msgs):
    q = (0.0, 0.0, 3 * math.sin(0.25), 3 * math.cos(0.25))
    assert ctl.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=0.05, quat=q)) is None
    out = ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.0), t=0.1))
    assert out.status.heading_rad == pytest.approx(math.pi / 4 - 0.5)


@pytest.mark.parametrize("q,word", [((float("nan"), 0.0, 0.0, 1.0), "quaternion"), ((0.0, 0.0, 0.0, 0.0), "quaternion")])
def test_odom_bad_quaternion(ctl, ros_msgs, caplog, q, word):
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=0.05, quat=q))
    assert_refused(out, caplog, BAD_ODOM, word)
    assert ctl.status.counters["rejected_odoms"] == 1


def test_odom_nan_position(ctl, ros_msgs, caplog):
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_odometry(ros_msgs.odometry(float("nan"), 0.0, 0.0, t=0.05))
    assert_refused(out, caplog, BAD_ODOM, "position")


@pytest.mark.parametrize("x,frame,word", [(1.0, "map", "'map'"), (float("nan"), "odom", "position.x"),
                                          (float("inf"), "", "position.x")])
def test_bad_goal_refused(ctl, ros_msgs, caplog, x, frame, word):
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_goal_pose(ros_msgs.pose_stamped(x, 1.0, frame=frame))
    assert_refused(out, caplog, GOAL_REFUSED, "goal refused", word)
    assert ctl.goal is None  # the old goal is cancelled, not silently kept
    assert ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.0), t=0.1)) is None  # idle, already stopped


def test_scan_stamp_backwards(ctl, ros_msgs, caplog):
    ctl.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=0.25))
    assert drives(ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.0), t=0.3)), ctl)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.0), t=0.2))
    assert_refused(out, caplog, "scan_stamp_backwards", "backwards")
    assert out.status.counters["rejected_scans"] == 1
    ctl.handle_odometry(ros_msgs.odometry(0.0, 0.0, 0.0, t=0.45))
    assert drives(ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.0), t=0.5)), ctl)


def test_odom_stamp_backwards(ctl, ros_msgs, caplog):
    ctl.handle_odometry(ros_msgs.odometry(0.1, 0.0, 0.0, t=0.3))
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        out = ctl.handle_odometry(ros_msgs.odometry(5.0, 5.0, 0.0, t=0.25))
    assert_refused(out, caplog, "odom_stamp_backwards", "backwards")
    out = ctl.handle_laserscan(ros_msgs.laserscan(np.full(360, 2.0), t=0.35))
    assert out.status.distance_m == pytest.approx(math.hypot(0.9, 1.0))  # the stale pose was not used


def test_clock_reset_is_accepted(fake_policy, caplog):
    from tb3nav.core.scan import ScanGeometry

    c = Controller(fake_policy(), ControllerConfig())
    c.set_goal(1.0, 1.0)
    c.on_odom(0, 0, 0, stamp=100.0)
    c.on_scan(np.full(360, 2.0, np.float32), ScanGeometry.lds01(), 100.0)
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        c.on_odom(0, 0, 0, stamp=0.5)  # simulation reset: time restarts
        out = c.on_scan(np.full(360, 2.0, np.float32), ScanGeometry.lds01(), 0.6)
    assert out.status.state == "driving" and "clock reset" in caplog.text


def test_garbage_message_objects(ctl, caplog):
    class Junk:
        pass

    with caplog.at_level(logging.WARNING, logger=LOGGER):
        assert ctl.handle_laserscan(Junk()).command == ZERO
        assert ctl.handle_odometry(Junk()).command == ZERO
        assert ctl.handle_goal_pose(Junk()).command == ZERO
    assert "scan rejected" in caplog.text and "odom rejected" in caplog.text
