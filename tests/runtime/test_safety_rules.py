"""The review's safety defects, one test each: sparse scans, stale budget, robot model, stamps,
control period, re-sent goals."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from tb3nav.runtime.contract import ROBOT_MODELS, PolicyContract
from tb3nav.runtime.controller import SCAN_STAMP_SKEW, ZERO, Controller, ControllerConfig
from tb3nav.runtime.safety import BLIND_SCAN, SafetyConfig, worst_case_hold
from tb3nav.runtime.scan import ScanGeometry
from tb3nav.runtime.scan_memory import SPARSE_SCAN_SLOW, VANISHED_RETURNS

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


# ---- sparse scans ---------------------------------------------------------------------------
def test_near_empty_scan_at_startup_is_slowed(fake_policy):
    """359 zeros and one return behind: the lidar never showed it works -> slow, not 0.15 m/s."""
    c = drive(fake_policy(fixed=STRAIGHT))
    r = np.zeros(360, dtype=np.float32)
    r[180] = 1.0
    out = c.on_scan(r, LDS, 0.0)
    assert out.status.state == "driving"
    assert out.command.linear_m_s == SafetyConfig().sparse_max_linear_m_s < FULL
    assert SPARSE_SCAN_SLOW in out.status.interventions


def test_blind_scan_without_evidence_is_refused(fake_policy):
    c = drive(fake_policy(fixed=STRAIGHT))
    out = c.on_scan(np.zeros(360, np.float32), LDS, 0.0)
    assert out.command == ZERO and BLIND_SCAN in out.status.interventions


def test_open_space_keeps_full_speed_even_blind(fake_policy):
    """A trusted lidar whose returns receded out of the near field by the robot's own motion:
    a hall with every ray beyond 3.5 m drives at full speed (no more stopping short of goals)."""
    c = drive(fake_policy(fixed=STRAIGHT))
    seen = np.full(360, 2.0, dtype=np.float32)  # a normal, trusted scan
    assert c.on_scan(seen, LDS, 0.0).command.linear_m_s == FULL
    for k in range(1, 4):
        c.on_odom(0.03 * k, 0.0, 0.0, stamp=0.2 * k)
        out = c.on_scan(np.zeros(360, np.float32), LDS, 0.2 * k)  # everything beyond 3.5 m
        assert out.status.state == "driving" and out.command.linear_m_s == FULL, out.status
        assert not ({SPARSE_SCAN_SLOW, BLIND_SCAN, VANISHED_RETURNS} & set(out.status.interventions))


def test_far_side_of_an_obstacle_field_drives_on(fake_policy):
    """Returns only behind and far: sparse but explained (nothing near vanished) -> full speed."""
    c = drive(fake_policy(fixed=STRAIGHT))
    c.on_scan(np.full(360, 2.0, dtype=np.float32), LDS, 0.0)
    r = np.zeros(360, dtype=np.float32)
    r[170:190] = 2.5  # 20 of 360 rays: sparse
    c.on_odom(0.03, 0.0, 0.0, stamp=0.2)
    out = c.on_scan(r, LDS, 0.2)
    assert out.command.linear_m_s == FULL and SPARSE_SCAN_SLOW not in out.status.interventions


def test_obstacle_vanishing_into_the_dead_zone_stops(fake_policy):
    """A wall seen ahead that vanishes (0.0) while odometry says the robot cannot have passed
    it is in the lidar's dead zone (or the lidar failed there): the robot slows down and the
    collision guard stops it before the remembered wall, as if it were still seen."""
    p = fake_policy(fixed=STRAIGHT)
    c = drive(p, safety=SafetyConfig(shield=False, escape_turn=False))
    robot = ROBOT_MODELS["burger"]
    wall_x = 0.45  # odom frame; the robot starts at x = 0 facing it
    x, t = 0.0, 0.0
    while wall_x - x - robot["lidar_x_m"] > 0.3:  # approach until the wall is 0.3 m from the lidar
        out = c.on_scan(wall_ahead(wall_x - x - robot["lidar_x_m"]), LDS, t)
        assert out.command.linear_m_s == FULL
        x, t = x + out.command.linear_m_s * 0.2, t + 0.2
        c.on_odom(x, 0.0, 0.0, stamp=t)
    behind = np.zeros(360, np.float32)
    behind[175:185] = 3.0  # from now on nothing valid ahead; a little behind
    stopped = False
    for _ in range(20):
        out = c.on_scan(behind, LDS, t)
        assert VANISHED_RETURNS in out.status.interventions, out.status
        assert out.command.linear_m_s <= SafetyConfig().sparse_max_linear_m_s
        if out.command.linear_m_s == 0.0:
            stopped = "collision_stop" in out.status.interventions
            break
        x, t = x + out.command.linear_m_s * 0.2, t + 0.2
        c.on_odom(x, 0.0, 0.0, stamp=t)
    assert stopped and x + robot["radius_m"] < wall_x  # stopped short of the wall it no longer sees
    # with nothing valid at all: refused as blind (no evidence of open space)
    out = c.on_scan(np.zeros(360, np.float32), LDS, t + 0.2)
    assert out.command == ZERO


def test_vanished_returns_steer_the_guard_not_the_open_side(fake_policy):
    """A vanished return to the left does not block driving straight (guard sweeps the arc)."""
    c = drive(fake_policy(fixed=STRAIGHT))
    r = np.full(360, 2.0, dtype=np.float32)
    r[90] = 0.3  # a post 0.3 m to the left
    assert c.on_scan(r, LDS, 0.0).command.linear_m_s == FULL
    r[90] = 0.0  # it vanishes; the rest of the scan is normal (not sparse)
    c.on_odom(0.0, 0.0, 0.0, stamp=0.2)
    out = c.on_scan(r, LDS, 0.2)
    assert out.command.linear_m_s == FULL and VANISHED_RETURNS in out.status.interventions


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
    assert hold == pytest.approx(1.05) and "beyond the collision guard" in caplog.text


# ---- robot model ----------------------------------------------------------------------------
def test_robot_model_mismatch_refused_unless_allowed(fake_policy, caplog):
    with pytest.raises(ValueError, match="trained for a burger.*allow-robot-model-mismatch"):
        Controller(fake_policy(), ControllerConfig(robot_model="waffle"))
    with caplog.at_level(logging.WARNING, logger="tb3nav.runtime"):
        c = Controller(fake_policy(), ControllerConfig(robot_model="waffle", allow_robot_model_mismatch=True))
    assert c.guard.radius_m == ROBOT_MODELS["waffle"]["radius_m"] and "running anyway" in caplog.text
    assert Controller(fake_policy(), ControllerConfig(robot_model="burger")).robot_model == "burger"


# ---- stamps ---------------------------------------------------------------------------------
def test_stamps_give_data_age_when_clocks_agree(fake_policy):
    c = drive(fake_policy(fixed=STRAIGHT), t=100.0)
    out = c.on_scan(np.full(360, 2.0, np.float32), LDS, stamp=100.0, now=100.05)
    assert out.command.linear_m_s == FULL
    # the data is 0.1 s old at receipt: stale 0.2 s later, not 0.3 s later
    assert c.tick(100.25) is None
    assert c.tick(100.32).status.state == "stale"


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
    with caplog.at_level(logging.WARNING, logger="tb3nav.runtime"):
        c = Controller(fake_policy(fixed=STRAIGHT))
        c.set_goal(3.0, 0.0, "odom")
        c.on_odom(0.0, 0.0, 0.0, stamp=0.0, now=5000.0)
        out = c.on_scan(np.full(360, 2.0, np.float32), LDS, stamp=0.0, now=5000.0)
    assert out.command.linear_m_s == FULL and "receive times" in caplog.text
    assert c.tick(5000.25) is None and c.tick(5000.31).status.state == "stale"


# ---- control period -------------------------------------------------------------------------
def test_control_period_decimates_fast_scans(fake_policy):
    slow = PolicyContract(control_period_s=1.0)
    p = fake_policy(contract=slow, fixed=STRAIGHT)
    c = drive(p)
    scan = np.full(360, 2.0, np.float32)
    acted = 0
    for k in range(26):  # 5 s of 5 Hz scans, odometry fresh
        t = 0.2 * k
        c.on_odom(0.0, 0.0, 0.0, stamp=t)
        n = len(p.seen)
        c.on_scan(scan, LDS, t)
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
