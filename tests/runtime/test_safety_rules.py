"""The review's safety defects, one test each: sparse scans, stale budget, robot model, stamps,
control period, re-sent goals."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from tb3nav.core.contract import ROBOT_MODELS, PolicyContract
from tb3nav.runtime.controller import SCAN_STAMP_SKEW, ZERO, Controller, ControllerConfig
from tb3nav.runtime.safety import (
    BLIND_SCAN, COLLISION_STOP, LIDAR_FAILED, LIDAR_UNPROVEN, OPEN_SPACE_SLOW, SafetyConfig, worst_case_hold,
)
from tb3nav.core.scan import ScanGeometry

LDS = ScanGeometry.lds01()
FULL = PolicyContract().actions.linear_m_s  # 0.15 m/s: the policy's forward speed
STRAIGHT = 2  # omega 0 in the default action table


def drive(policy, t=0.0, pose=(0.0, 0.0, 0.0), goal=(3.0, 0.0), **cfg) -> Controller:
    c = Controller(policy, ControllerConfig(**cfg))
    c.set_goal(*goal, frame_id="odom", now=t)
    c.on_odom(*pose, stamp=t)
    return c


def wall_ahead(dist_from_lidar: float) -> np.ndarray:
    """Only a wall in front (rays -20..20 deg) at this range; everything else out of range (0)."""
    r = np.zeros(360, dtype=np.float32)
    idx = np.r_[0:21, 340:360]
    r[idx] = dist_from_lidar / np.cos(np.deg2rad(np.where(idx < 180, idx, idx - 360)))
    return r


# ---- sparse scans, open space and the obstacle memory ----------------------------------------
def test_near_empty_scan_at_startup_is_capped(fake_policy):
    """359 zeros and one return behind, nothing remembered: unverified open space -> capped."""
    c = drive(fake_policy(fixed=STRAIGHT))
    r = np.zeros(360, dtype=np.float32)
    r[180] = 1.0
    out = c.on_scan(r, LDS, 0.0)
    assert out.status.state == "driving"
    assert out.command.linear_m_s == SafetyConfig().open_space_max_linear_m_s < FULL
    assert OPEN_SPACE_SLOW in out.status.interventions and out.status.rule == OPEN_SPACE_SLOW


def test_a_lidar_never_seen_working_does_not_drive_unless_allowed(fake_policy):
    """Every ray 0.0 from the first scan on (dead from boot, or a hall): zeros named
    lidar_unproven, on the watchdog too, until a return is seen; allow_unproven drives at the cap."""
    c = drive(fake_policy(fixed=STRAIGHT))
    for k in range(3):
        c.on_odom(0.0, 0.0, 0.0, stamp=0.2 * k)
        out = c.on_scan(np.zeros(360, np.float32), LDS, 0.2 * k)
        assert out.command == ZERO and out.status.state == "lidar_unproven" and out.status.rule == LIDAR_UNPROVEN
        tick = c.tick(0.2 * k + 0.05)
        assert tick.command == ZERO and tick.status.state == "lidar_unproven"
    c.on_odom(0.0, 0.0, 0.0, stamp=0.6)
    r = np.zeros(360, np.float32)
    r[180] = 1.0  # the first return: proven (open space, capped)
    out = c.on_scan(r, LDS, 0.6)
    assert out.status.state == "driving" and out.command.linear_m_s == SafetyConfig().open_space_max_linear_m_s
    a = drive(fake_policy(fixed=STRAIGHT), safety=SafetyConfig(allow_unproven=True))
    for k in range(3):
        a.on_odom(0.02 * k, 0.0, 0.0, stamp=0.2 * k)
        out = a.on_scan(np.zeros(360, np.float32), LDS, 0.2 * k)
        assert out.status.state == "driving" and out.command.linear_m_s == SafetyConfig().open_space_max_linear_m_s


def test_open_space_after_a_trusted_lidar_is_capped_too(fake_policy):
    """Returns far away (beyond expect_range_m) then none: open space, capped, not full speed."""
    c = drive(fake_policy(fixed=STRAIGHT))
    far = np.full(360, 3.4, dtype=np.float32) + np.linspace(0, 1e-3, 360, dtype=np.float32)
    assert c.on_scan(far, LDS, 0.0).command.linear_m_s == FULL
    for k in range(1, 4):
        c.on_odom(0.03 * k, 0.0, 0.0, stamp=0.2 * k)
        out = c.on_scan(np.zeros(360, np.float32), LDS, 0.2 * k)
        assert out.status.state == "driving", out.status
        assert out.command.linear_m_s == SafetyConfig().open_space_max_linear_m_s


def test_rep117_all_nan_is_a_blind_lidar(fake_policy):
    c = drive(fake_policy(fixed=STRAIGHT), safety=SafetyConfig(scan_encoding="rep117"))
    out = c.on_scan(np.full(360, np.nan, np.float32), LDS, 0.0)
    assert out.command == ZERO and out.status.state == "lidar_unproven"  # never seen working
    c = drive(fake_policy(fixed=STRAIGHT), safety=SafetyConfig(scan_encoding="rep117", allow_unproven=True))
    out = c.on_scan(np.full(360, np.nan, np.float32), LDS, 0.0)
    assert out.command == ZERO and out.status.state == "lidar_failed" and out.status.rule == BLIND_SCAN
    c.on_odom(0.0, 0.0, 0.0, stamp=0.2)
    out = c.on_scan(np.full(360, np.inf, np.float32), LDS, 0.2)  # REP 117: nothing within range
    assert out.status.state == "driving" and out.command.linear_m_s == SafetyConfig().open_space_max_linear_m_s


def test_lidar_that_stops_seeing_the_walls_has_failed(fake_policy):
    """Walls 2 m around, then every range 0.0 (the issue's dead lidar): stop, lidar_failed, and
    stay stopped (watchdog zeros) until a scan shows the walls again."""
    c = drive(fake_policy(fixed=STRAIGHT))
    walls = np.full(360, 2.0, dtype=np.float32)
    assert c.on_scan(walls, LDS, 0.0).command.linear_m_s == FULL
    for k in range(1, 6):
        c.on_odom(0.0, 0.0, 0.0, stamp=0.2 * k)
        out = c.on_scan(np.zeros(360, np.float32), LDS, 0.2 * k)
        assert out.command == ZERO and out.status.state == "lidar_failed" and out.status.rule == LIDAR_FAILED
        tick = c.tick(0.2 * k + 0.05)
        assert tick.command == ZERO and tick.status.state == "lidar_failed"
    c.on_odom(0.0, 0.0, 0.0, stamp=1.2)
    out = c.on_scan(walls + 1e-3, LDS, 1.2)
    assert out.status.state == "driving" and out.command.linear_m_s == FULL


@pytest.mark.parametrize("scans", [1, 24])
def test_a_dark_post_that_reads_no_return_up_close_still_stops(fake_policy, scans):
    """A post seen 0.25 m ahead whose ray then reads 0.0 (dark or glossy, or too close): not a
    failure, not forgotten while fewer than protect_scans healthy scans read 0.0 on it (it is
    within protect_range_m), and the collision arc stops the robot at the remembered post. At
    protect_scans it is forgotten: a person who stood there and left never blocks for good."""
    p = fake_policy(fixed=STRAIGHT)
    c = drive(p, safety=SafetyConfig(shield=False, escape_turn=False))
    lidar_x = ROBOT_MODELS["burger"]["lidar_x_m"]
    r = np.full(360, 2.0, dtype=np.float32)
    r[0] = 0.25
    assert c.on_scan(r, LDS, 0.0).command.linear_m_s == FULL
    x = 0.09  # the post is now 0.16 m from the lidar, 0.128 m from the base centre
    for k in range(1, scans + 1):
        c.on_odom(x, 0.0, 0.0, stamp=0.2 * k)
        r2 = r + 1e-3 * k
        r2[0] = 0.0
        out = c.on_scan(r2, LDS, 0.2 * k)
        assert out.status.state == "driving" and out.command.linear_m_s == 0.0, out.status
        assert COLLISION_STOP in out.status.interventions
    if scans == 24:
        c.on_odom(x, 0.0, 0.0, stamp=5.0)
        out = c.on_scan(r2 + 0.5, LDS, 5.0)  # the 25th
        assert out.command.linear_m_s == FULL


def test_vanished_return_to_the_side_does_not_block_driving_straight(fake_policy):
    """A post 0.3 m to the left whose ray then reads 0.0: remembered (one missing ray is no
    failure), checked by the collision arc, and straight ahead stays clear."""
    c = drive(fake_policy(fixed=STRAIGHT))
    r = np.full(360, 2.0, dtype=np.float32)
    r[90] = 0.3
    assert c.on_scan(r, LDS, 0.0).command.linear_m_s == FULL
    r = r + 1e-3
    r[90] = 0.0
    c.on_odom(0.0, 0.0, 0.0, stamp=0.2)
    out = c.on_scan(r, LDS, 0.2)
    assert out.command.linear_m_s == FULL and out.status.state == "driving"
    unseen = c.guard.memory.unseen_near(c.pose, 0.5)
    assert unseen.size == 1 and abs(unseen[0] - complex(ROBOT_MODELS["burger"]["lidar_x_m"], 0.3)) < 0.01


# ---- stale budget ---------------------------------------------------------------------------
def test_stale_budget_within_the_guard_look_ahead():
    s = SafetyConfig()
    hold, travel = worst_case_hold(s, 20.0, ROBOT_MODELS["burger"]["max_linear_m_s"])
    assert hold == pytest.approx(0.35) and hold <= s.horizon_s
    assert travel == pytest.approx(0.35 * 0.22)
    from tb3nav.runtime.params import PARAMETERS

    assert PARAMETERS["watchdog_rate_hz"] == 20.0 and PARAMETERS["stale_timeout_s"] == s.stale_timeout_s


def test_watchdog_zero_within_timeout(fake_policy):
    c = drive(fake_policy(fixed=STRAIGHT))
    assert c.on_scan(np.full(360, 2.0, np.float32), LDS, 0.0).command.linear_m_s == FULL
    assert c.tick(0.25) is None
    out = c.tick(0.31)
    assert out.command == ZERO and out.status.state == "stale"


def test_hold_budget_warning(fake_policy, caplog):
    from tb3nav.runtime.loop import log_hold_budget

    log = logging.getLogger("tb3nav.test")
    c = drive(fake_policy(), safety=SafetyConfig(stale_timeout_s=1.0))
    with caplog.at_level(logging.INFO, logger="tb3nav.test"):
        hold, _ = log_hold_budget(log, c, 20.0)
    assert hold == pytest.approx(1.05) and "beyond the collision arc" in caplog.text
    assert c.guard.collision.horizon_s == pytest.approx(1.05)  # the arc sweeps the hold from the start


# ---- robot model ----------------------------------------------------------------------------
def test_robot_model_mismatch_refused_unless_allowed(fake_policy, caplog):
    with pytest.raises(ValueError, match="trained for a burger.*allow-robot-model-mismatch"):
        Controller(fake_policy(), ControllerConfig(robot_model="waffle"))
    with caplog.at_level(logging.WARNING, logger="tb3nav.runtime"):
        c = Controller(fake_policy(), ControllerConfig(robot_model="waffle", allow_robot_model_mismatch=True))
    assert c.guard.collision.radius_m == ROBOT_MODELS["waffle"]["radius_m"] and "running anyway" in caplog.text
    assert Controller(fake_policy(), ControllerConfig(robot_model="burger")).robot_model == "burger"


# ---- stamps ---------------------------------------------------------------------------------
def test_staleness_is_receipt_time_whatever_the_stamps_say(fake_policy):
    c = drive(fake_policy(fixed=STRAIGHT), t=100.0)
    c.on_odom(0.0, 0.0, 0.0, stamp=100.01, now=100.05)
    out = c.on_scan(np.full(360, 2.0, np.float32), LDS, stamp=100.0, now=100.05)
    assert out.command.linear_m_s == FULL
    # 0.05 s old at receipt: stale 0.3 s after receipt (receive time), not 0.3 s after the stamp
    assert c.tick(100.32) is None
    assert c.tick(100.36).status.state == "stale"


def test_stamps_far_in_the_past_or_future_rejected(fake_policy, caplog):
    c = drive(fake_policy(fixed=STRAIGHT), t=100.0)
    scan = np.full(360, 2.0, np.float32)
    assert c.on_scan(scan, LDS, stamp=100.0, now=100.0).command.linear_m_s == FULL
    with caplog.at_level(logging.WARNING, logger="tb3nav.runtime"):
        c.on_odom(0.0, 0.0, 0.0, stamp=100.2, now=100.2)
        out = c.on_scan(scan, LDS, stamp=99.0, now=100.2)  # 1.2 s old: delayed/replayed
        assert out.command == ZERO and SCAN_STAMP_SKEW in out.status.interventions
    assert "1.200 s in the past of the node clock" in caplog.text
    c = drive(fake_policy(fixed=STRAIGHT), t=100.0)
    assert c.on_scan(scan, LDS, stamp=100.0, now=100.0).command.linear_m_s == FULL
    with caplog.at_level(logging.WARNING, logger="tb3nav.runtime"):
        out = c.on_scan(scan, LDS, stamp=102.0, now=100.25)  # from the future
    assert out.command == ZERO and SCAN_STAMP_SKEW in out.status.interventions
    assert "1.750 s in the future of the node clock" in caplog.text


def test_disagreeing_clocks_use_receive_time(fake_policy, caplog):
    """Sim-time stamps on a wall-clock node (the Zenoh demo): not rejected, ages by receipt."""
    with caplog.at_level(logging.INFO, logger="tb3nav.runtime"):
        c = Controller(fake_policy(fixed=STRAIGHT))
        c.set_goal(3.0, 0.0, "odom")
        c.on_odom(0.0, 0.0, 0.0, stamp=0.0, now=5000.0)
        out = c.on_scan(np.full(360, 2.0, np.float32), LDS, stamp=0.0, now=5000.0)
    assert out.command.linear_m_s == FULL and "not judged against it" in caplog.text
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]  # a note, not a warning
    assert c.tick(5000.25) is None and c.tick(5000.31).status.state == "stale"


# ---- control period -------------------------------------------------------------------------
def test_control_period_decimates_fast_scans(fake_policy):
    slow = PolicyContract(control_period_s=1.0)
    p = fake_policy(contract=slow, fixed=STRAIGHT)
    c = drive(p)
    scan = np.full(360, 2.0, np.float32)
    acted = 0
    for k in range(26):  # 5 s of 5 Hz scans (a real lidar's noise), odometry fresh and following
        t = 0.2 * k
        c.on_odom(FULL * t, 0.0, 0.0, stamp=t + 1e-3)
        n = len(p.seen)
        c.on_scan(scan + 1e-4 * k, LDS, t)
        acted += len(p.seen) > n
    assert acted == 6 and c.counters["decimated"] == 20  # once per second, at t = 0, 1, ..., 5


def test_held_command_is_still_guarded_between_periods(fake_policy):
    p = fake_policy(contract=PolicyContract(control_period_s=1.0), fixed=STRAIGHT)
    c = drive(p)
    assert c.on_scan(np.full(360, 2.0, np.float32), LDS, 0.0).command.linear_m_s == FULL
    blocked = np.full(360, 2.0, np.float32)
    blocked[0] = ROBOT_MODELS["burger"]["radius_m"] - ROBOT_MODELS["burger"]["lidar_x_m"] + 0.03
    c.on_odom(0.0, 0.0, 0.0, stamp=0.2)
    out = c.on_scan(blocked, LDS, 0.2)  # decimated, yet the guard stops the held command
    assert out is not None and out.command.linear_m_s == 0.0 and len(p.seen) == 1


# ---- goals ----------------------------------------------------------------------------------
def test_identical_goal_resent_logs_nothing(fake_policy, caplog):
    c = Controller(fake_policy())
    with caplog.at_level(logging.INFO, logger="tb3nav.runtime"):
        for _ in range(5):
            c.set_goal(1.0, 2.0, "odom")
        c.set_goal(1.5, 2.0, "odom")
    assert caplog.text.count("new goal") == 2 and c.counters["goals"] == 2
    assert not math.isnan(c.goal[0])
