"""Sensor faults fail safe (issue 20), against the runtime's own classes.

Each fault: no forward command more than 1 s after a lidar/scan fault (2 s after an odometry
fault), zeros keep coming on the watchdog while it lasts, and the status names the rule that
acted. Plus the obstacle memory's clearing rules and the behaviours a mutation probe found
untested.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb3nav.core.contract import ROBOT_MODELS, ActionSpec, PolicyContract, StateSpec
from tb3nav.runtime.controller import FAULT_STATES, ODOM_STAMP_SKEW, ZERO, Controller, ControllerConfig
from tb3nav.runtime.obstacle_memory import ObstacleMemory
from tb3nav.runtime.rules.base import SafetyContext
from tb3nav.runtime.rules.stale import PeriodEstimator
from tb3nav.runtime.safety import (
    CLAMP_LINEAR, LIDAR_FAILED, ODOM_FROZEN, SCAN_FROZEN, STUCK, SafetyConfig, SafetyGuard, build_rules,
)
from tb3nav.core.scan import ScanGeometry, geometry_from_laserscan_fields, read_scan
from tb3nav.runtime.stamps import StampCheck
from tb3nav.core.state import yaw_from_quaternion
from tests.runtime.conftest import guard_step

LDS = ScanGeometry.lds01()
FULL = PolicyContract().actions.linear_m_s
STRAIGHT = 2
WATCHDOG_S = 0.05  # 20 Hz


def arena(x: float, y: float, yaw: float, half: float = 1.5, rng: np.random.Generator | None = None) -> np.ndarray:
    """An LDS-01 scan (0.0 = no return) from (x, y, yaw) inside a square room of half-width
    ``half`` m centred on the origin (lidar at the base centre), with 5 mm noise."""
    a = yaw + np.arange(360) * LDS.angle_increment
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 1e-9, (half - x) / c, np.where(c < -1e-9, (-half - x) / c, np.inf))
        ty = np.where(s > 1e-9, (half - y) / s, np.where(s < -1e-9, (-half - y) / s, np.inf))
    r = np.minimum(tx, ty)
    if rng is not None:
        r = r + rng.normal(0.0, 0.005, 360)
    r[r > 3.5] = 0.0
    return r.astype(np.float32)


class Sim:
    """A burger-sized unicycle in the room, driven by the controller's commands (5 Hz scans,
    20 Hz odometry), with a fault injected from ``fault_t`` on."""

    def __init__(self, goal=(-1.0, 0.0), start=(0.8, 0.0, 0.0), safety: SafetyConfig | None = None,
                 fault: str = "", fault_t: float = 1.0, skew_s: float = 0.0, scan_dt: float = 0.2,
                 contract: PolicyContract | None = None, fixed: int | None = STRAIGHT) -> None:
        from tests.runtime.conftest import FakePolicy

        self.policy = FakePolicy(contract=contract or PolicyContract(), fixed=fixed)
        cfg = ControllerConfig(robot_model="burger", safety=safety or SafetyConfig(),
                               allow_robot_model_mismatch=True)
        self.c = Controller(self.policy, cfg)
        self.c.set_goal(*goal, frame_id="odom", now=0.0)
        self.x, self.y, self.yaw = start
        self.v = self.w = 0.0
        self.t = 0.0
        self.fault, self.fault_t, self.skew_s, self.scan_dt = fault, fault_t, skew_s, scan_dt
        self.rng = np.random.default_rng(7)
        self.cmds: list[tuple[float, float, float, str, str]] = []  # (t, v, w, state, rule)
        self._frozen_scan: tuple[np.ndarray, float] | None = None
        self._odom_pose: tuple[float, float, float] | None = None

    def publish(self, out) -> None:
        if out is not None:
            self.v, self.w = out.command.linear_m_s, out.command.angular_rad_s
            self.cmds.append((self.t, self.v, self.w, out.status.state, out.status.rule))

    def run(self, seconds: float) -> None:
        next_scan = 0.0
        end = self.t + seconds
        while self.t < end - 1e-9:
            faulty = self.t >= self.fault_t
            pose = (self.x, self.y, self.yaw)  # odometry at 20 Hz
            if self.fault == "odom_frozen" and faulty:
                self._odom_pose = self._odom_pose or pose
                pose = self._odom_pose
            stamp = self.t + self.skew_s
            self.publish(self.c.on_odom(*pose, stamp=stamp, now=self.t))
            if self.t >= next_scan - 1e-9:
                next_scan += self.scan_dt
                ranges = arena(self.x, self.y, self.yaw, rng=self.rng)
                if self.fault == "lidar_dead" and faulty:
                    ranges = np.zeros(360, np.float32)
                if self.fault in ("scan_frozen", "scan_frozen_fresh") and faulty:
                    if self._frozen_scan is None:
                        self._frozen_scan = (self._last_ranges, self._last_stamp)
                    ranges = self._frozen_scan[0]
                    if self.fault == "scan_frozen":
                        stamp = self._frozen_scan[1]
                self._last_ranges, self._last_stamp = ranges, stamp
                self.publish(self.c.on_scan(ranges, LDS, stamp=stamp, now=self.t))
            # the watchdog at 20 Hz, physics in 50 ms steps
            self.publish(self.c.tick(self.t))
            self.x += self.v * WATCHDOG_S * math.cos(self.yaw)
            self.y += self.v * WATCHDOG_S * math.sin(self.yaw)
            self.yaw += self.w * WATCHDOG_S
            self.t = round(self.t + WATCHDOG_S, 6)

    def clearance(self) -> float:
        return 1.5 - max(abs(self.x), abs(self.y)) - ROBOT_MODELS["burger"]["radius_m"]

    def forward_after(self, t0: float) -> list:
        return [c for c in self.cmds if c[0] > t0 and c[1] > 0.0]

    def zeros_between(self, t0: float, t1: float) -> list:
        return [c for c in self.cmds if t0 <= c[0] <= t1 and c[1] == 0.0 and c[2] == 0.0]


def assert_fails_safe(sim: Sim, within_s: float, state: str, rule: str) -> None:
    """No forward command later than ``within_s`` after the fault; zeros keep coming; named."""
    t0 = sim.fault_t
    assert not sim.forward_after(t0 + within_s), sim.forward_after(t0 + within_s)[:3]
    assert sim.clearance() > 0.0, "collided"
    late = [c for c in sim.cmds if c[0] > t0 + within_s]
    assert late and all(c[1] == 0.0 and c[2] == 0.0 for c in late)
    # zeros at the watchdog rate: at least one every 0.1 s to the end
    times = [c[0] for c in late]
    assert max(np.diff(times)) <= 0.1 + 1e-9 and sim.t - times[-1] <= 0.1
    assert {(c[3], c[4]) for c in late} == {(state, rule)}, {(c[3], c[4]) for c in late}


def test_the_simulated_room_drives_to_the_wall_without_a_fault():
    """The harness itself: without a fault the robot drives forward (and the guard stops it)."""
    sim = Sim(goal=(1.4, 0.0), start=(0.0, 0.0, 0.0))
    sim.run(12.0)
    assert sim.forward_after(0.0) and sim.clearance() > 0.0
    assert sim.x > 1.0


def test_lidar_dead_stops_and_names_lidar_failed():
    sim = Sim(goal=(2.5, 0.0), start=(0.0, 0.0, 0.0), fault="lidar_dead", fault_t=2.5)
    sim.run(8.0)
    assert sim.forward_after(0.0), "it drove before the fault"
    assert_fails_safe(sim, 1.0, "lidar_failed", LIDAR_FAILED)


@pytest.mark.parametrize("skew_s", [0.0, 100.0])
def test_scan_frozen_same_stamp_stops_with_clocks_agreeing_or_skewed(skew_s):
    sim = Sim(goal=(2.5, 0.0), start=(0.0, 0.0, 0.0), fault="scan_frozen", fault_t=2.5, skew_s=skew_s)
    sim.run(6.0)
    assert sim.forward_after(0.0)
    t0 = sim.fault_t
    assert not sim.forward_after(t0 + 1.0) and sim.clearance() > 0.0
    late = [c for c in sim.cmds if c[0] > t0 + 1.0]
    assert late and all(c[1] == 0.0 for c in late)
    assert max(np.diff([c[0] for c in late])) <= 0.1 + 1e-9
    rules = {c[4] for c in late}
    assert rules <= {SCAN_FROZEN, "stale_scan"} and SCAN_FROZEN in rules, rules


def test_scan_frozen_with_fresh_stamps_stops():
    """The driver re-sends the same ranges with new stamps: frozen after frozen_scan_repeats."""
    sim = Sim(goal=(2.5, 0.0), start=(0.0, 0.0, 0.0), fault="scan_frozen_fresh", fault_t=2.5)
    sim.run(6.0)
    assert_fails_safe(sim, 1.0, "stale", SCAN_FROZEN)


def test_odometry_frozen_stops_within_two_seconds():
    sim = Sim(goal=(2.5, 0.0), start=(-1.0, 0.0, 0.0), fault="odom_frozen", fault_t=2.5)
    sim.run(7.0)
    assert sim.forward_after(0.0)
    assert_fails_safe(sim, 2.0, "odom_frozen", ODOM_FROZEN)


def test_scans_at_3_hz_are_used_as_they_come():
    """No stale zero between 3 Hz scans, and a v2 model's history is never restarted."""
    v2 = PolicyContract(version=2, state=StateSpec(history_len=3, extras=("prev_linear", "prev_angular")),
                        actions=ActionSpec(omegas_rad_s=(-1.5, 0.0, 1.5), linears_m_s=(0.15, 0.15, 0.15)))
    sim = Sim(goal=(-1.2, 0.0), start=(0.5, 0.0, math.pi), scan_dt=1.0 / 3.0, contract=v2, fixed=1)
    sim.run(4.0)
    # from the second scan on the period is known (before it, the 0.3 s default timeout holds)
    settled = [c for c in sim.cmds if c[0] >= 0.66]
    assert settled and all(c[3] == "driving" for c in settled), {c[3] for c in settled}
    assert sim.c.counters["stale"] <= 1
    assert sim.c.guard.stale.scan_timeout() == pytest.approx(0.5, rel=0.05)
    # the history was filled by one reset row only: the last state's three scans differ
    last = sim.policy.seen[-1]
    nb = v2.state.num_beams
    assert not np.array_equal(last[:nb], last[nb:2 * nb])


def test_goal_behind_a_wall_gives_up_as_stuck():
    """A goal outside the room (behind its wall): no wandering forever; stuck, goal dropped,
    zeros on the watchdog."""
    cfg = SafetyConfig(progress_time_s=4.0)
    sim = Sim(goal=(3.0, 0.0), start=(0.0, 0.0, 0.0), safety=cfg, fixed=None)
    sim.run(14.0)
    stuck = [c for c in sim.cmds if c[3] == "stuck"]
    assert stuck and stuck[0][4] == STUCK and sim.clearance() > 0.0
    assert sim.c.goal is None
    after = [c for c in sim.cmds if c[0] > stuck[0][0]]
    assert after and all(c[1] == 0.0 and c[2] == 0.0 and c[3] == "stuck" for c in after)
    assert max(np.diff([c[0] for c in after])) <= 0.1 + 1e-9


def test_fault_states_are_the_stopping_states():
    assert FAULT_STATES == {"stale", "error", "lidar_failed", "lidar_unproven", "lidar_paused", "odom_frozen", "stuck"}


# ---- the obstacle memory ----------------------------------------------------------------------
def _reading(ranges) -> object:
    return read_scan(np.asarray(ranges, np.float32), LDS, 3.5)


def _one_return(i: int, r: float, fill: float = 0.0) -> np.ndarray:
    a = np.full(360, fill, np.float32)
    a[i] = r
    return a


def test_memory_clears_only_on_a_valid_return_at_or_beyond_it():
    m = ObstacleMemory(fail_min_rays=1)
    pose = (0.0, 0.0, 0.0)
    m.update(_reading(_one_return(0, 1.0, fill=2.0)), pose)
    assert any(abs(p - 1.0) < 1e-6 for p in m.points_odom)
    # no return on that ray: kept (and, the rest of the scan seeing, no failure for one ray)
    c = m.update(_reading(_one_return(0, 0.0, fill=2.0)), pose)
    assert not c.failed and any(abs(p - 1.0) < 1e-6 for p in m.points_odom)
    assert c.missing_rays == 0  # the neighbouring rays return: not a missing ray
    # something closer on the ray: occluded, kept
    m.update(_reading(_one_return(0, 0.5, fill=2.0)), pose)
    assert any(abs(p - 1.0) < 1e-6 for p in m.points_odom)
    # a valid return beyond it: seen through, cleared
    m.update(_reading(_one_return(0, 1.8, fill=2.0)), pose)
    assert not any(abs(p - 1.0) < 0.02 for p in m.points_odom)


def test_memory_is_never_cleared_by_age_only_by_leaving_the_window():
    """A post (two rays) then only empty scans, never trusted (no pause elapsed): kept."""
    m = ObstacleMemory(window_m=2.0)
    post = _one_return(0, 1.0)
    post[1] = 1.0
    m.update(_reading(post), (0.0, 0.0, 0.0))
    n = len(m)
    for _ in range(1000):  # any number of empty scans later
        assert m.update(_reading(np.zeros(360, np.float32)), (0.0, 0.0, 0.0)).ambiguous
    assert len(m) == n >= 1
    m.update(_reading(np.zeros(360, np.float32)), (-1.5, 0.0, 0.0))  # 2.5 m away: out of the window
    assert len(m) == 0


def test_rep117_plus_inf_clears_and_minus_inf_is_an_obstacle():
    m = ObstacleMemory(encoding="rep117")
    m.update(_reading(_one_return(0, 1.0, fill=np.inf)), (0.0, 0.0, 0.0))
    assert len(m) == 1
    walls = np.full(360, 2.0, np.float32)
    walls[0] = np.inf  # a healthy scan: +inf on that ray is nothing within range: cleared at once
    m.update(_reading(walls), (0.0, 0.0, 0.0))
    assert not any(abs(p - 1.0) < 0.02 for p in m.points_odom)
    m = ObstacleMemory(encoding="rep117")
    post = _one_return(0, 1.0, fill=np.inf)
    post[1] = 1.0
    m.update(_reading(post), (0.0, 0.0, 0.0))
    n = len(m)
    assert m.update(_reading(np.full(360, np.inf, np.float32)), (0.0, 0.0, 0.0)).ambiguous  # only +inf: kept
    assert len(m) == n >= 1
    m.update(_reading(np.full(360, np.inf, np.float32)), (0.0, 0.0, 0.0), trust_empty=True)  # after the pause
    assert len(m) == 0
    lds = ObstacleMemory(encoding="lds")
    lds.update(_reading(_one_return(0, 1.0, fill=np.inf)), (0.0, 0.0, 0.0))
    lds.update(_reading(np.full(360, np.inf, np.float32)), (0.0, 0.0, 0.0))
    assert len(lds) == 1  # LDS drivers: inf says nothing
    close = np.full(360, np.inf, np.float32)
    close[90] = -np.inf
    m.update(read_scan(close, ScanGeometry(0.0, LDS.angle_increment, 360, 0.12, 3.5), 3.5), (0.0, 0.0, 0.0))
    assert len(m) == 1 and abs(m.points_odom[0] - 0.12j) < 1e-6


def test_memory_consistency_fails_a_dead_lidar_not_a_few_dropouts():
    rng = np.random.default_rng(3)
    m = ObstacleMemory()
    pose = (0.2, -0.1, 0.3)
    m.update(_reading(arena(*pose, rng=rng)), pose)
    drop = arena(*pose, rng=rng)
    drop[rng.choice(360, 20, replace=False)] = 0.0  # 20 dropouts: noise
    c = m.update(_reading(drop), pose)
    assert c.verified and not c.failed and c.missing_rays <= 20
    dead = m.update(_reading(np.zeros(360, np.float32)), pose)
    assert dead.failed and dead.expected_rays > 250 and dead.missing_rays == dead.expected_rays
    assert len(m) == c.remembered  # a failed scan erases nothing


def test_memory_points_follow_the_odom_frame():
    m = ObstacleMemory(lidar_x_m=-0.032)
    m.update(_reading(_one_return(90, 0.5)), (1.0, 2.0, math.pi / 2))  # 0.5 m to the robot's left
    p = m.points_odom[0]
    assert p.real == pytest.approx(1.0 - 0.5) and p.imag == pytest.approx(2.0 - 0.032)


# ---- rules as objects -------------------------------------------------------------------------
def test_rules_are_objects_in_order_and_the_status_names_the_one_that_acted():
    g = SafetyGuard(SafetyConfig(), ROBOT_MODELS["burger"], 3.5)
    names = [type(r).__name__ for r in g.input_rules] + [type(r).__name__ for r in g.command_rules]
    assert names == ["FrozenInputRule", "StaleInputRule", "LidarUnprovenRule", "LidarFailedRule", "OdomFrozenRule",
                     "ProgressRule",
                     "CollisionArcRule", "OpenSpaceRule", "SpeedLimitRule"]
    off = build_rules(SafetyConfig(enabled=False), g)
    assert off == ([], [g.limits])  # the limits are always on


def test_a_stop_wins_over_a_limit():
    """Open-space LIMIT and a lidar STOP at once: the STOP names the state and the rule."""
    g = SafetyGuard(SafetyConfig(), ROBOT_MODELS["burger"], 3.5)
    pose = (0.0, 0.0, 0.0)
    first = guard_step(g, arena(*pose), LDS, pose, 0.0, 0.15, 0.0)
    assert first.state == "" and first.linear == 0.15
    step = guard_step(g, np.zeros(360, np.float32), LDS, pose, 0.2, 0.15, 0.0)
    assert (step.linear, step.angular, step.state, step.names) == (0.0, 0.0, "lidar_failed", [LIDAR_FAILED])


def test_a_new_rule_is_a_class_the_controller_does_not_know():
    """Adding a rule object to the guard changes the decision without touching the controller."""
    from tests.runtime.conftest import FakePolicy

    from tb3nav.runtime.rules.base import LIMIT, CommandRule

    class Crawl(CommandRule):
        name = "crawl"

        def filter(self, ctx: SafetyContext, linear, angular, names):
            names.append(self.name)
            return min(linear, 0.02), angular

    c = Controller(FakePolicy(fixed=STRAIGHT))
    c.guard.command_rules.insert(0, Crawl())
    c.set_goal(1.0, 0.0, "odom", now=0.0)
    c.on_odom(0.0, 0.0, 0.0, stamp=0.0)
    out = c.on_scan(arena(0.0, 0.0, 0.0), LDS, 0.0)
    assert out.command.linear_m_s == 0.02 and out.status.rule == "crawl" and LIMIT == "limit"


# ---- what a mutation probe found untested ----------------------------------------------------
def test_stamp_check_adopts_a_clock_change_only_after_a_streak():
    s = StampCheck("scan", max_skew_s=0.5, switch_after=3)
    assert s.check(100.0, 100.0).reject is None and s.agree is True
    for k in range(2):  # far-off stamps are rejected until the streak is long enough
        assert s.check(200.0 + k, 100.1 + k * 0.1).reject is not None
    r = s.check(202.0, 100.3)
    assert r.reject is None and r.note.startswith("clock change") and s.agree is False
    # one stamp that happens to agree again does not switch back
    assert s.check(100.4, 100.4).reject is None and s.agree is False


def test_odometry_far_off_the_node_clock_is_rejected(fake_policy):
    c = Controller(fake_policy(fixed=STRAIGHT))
    c.set_goal(1.0, 0.0, "odom", now=10.0)
    assert c.on_odom(0.0, 0.0, 0.0, stamp=10.0, now=10.0) is None
    out = c.on_odom(0.1, 0.0, 0.0, stamp=11.0, now=10.1)  # 0.9 s in the future
    assert out.command == ZERO and ODOM_STAMP_SKEW in out.status.interventions
    assert c.pose == (0.0, 0.0, 0.0)


def test_reverse_speed_is_clamped_to_minus_the_limit():
    g = SafetyGuard(SafetyConfig(), ROBOT_MODELS["burger"], 3.5)
    names: list[str] = []
    assert g.limits.limit(-1.0, 0.0, names) == (-ROBOT_MODELS["burger"]["max_linear_m_s"], 0.0)
    assert names == [CLAMP_LINEAR]


def test_a_new_goal_resets_the_rules_per_goal_state(fake_policy):
    c = Controller(fake_policy(fixed=STRAIGHT))
    c.set_goal(1.0, 0.0, "odom", now=0.0)
    c.guard.collision.active, c.guard.collision.escape_sign = True, -1.0
    progress = next(r for r in c.guard.input_rules if r.name == STUCK)
    progress.stuck = True
    c.set_goal(2.0, 0.0, "odom", now=0.1)
    assert (c.guard.collision.active, c.guard.collision.escape_sign, progress.stuck) == (False, 0.0, False)


def test_yaw_of_a_quaternion_with_roll_and_pitch():
    """A tilted robot (roll 0.2, pitch -0.1, yaw 0.7): the yaw, not a mix of the angles."""
    roll, pitch, yaw = 0.2, -0.1, 0.7
    cr, sr, cp, sp, cy, sy = (math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2),
                              math.cos(yaw / 2), math.sin(yaw / 2))
    qw, qx = cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy
    qy, qz = cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy
    assert yaw_from_quaternion(qx, qy, qz, qw) == pytest.approx(yaw, abs=1e-9)


def test_a_driver_with_an_exclusive_angle_max_is_accepted():
    inc = 2 * math.pi / 360
    g = geometry_from_laserscan_fields(0.0, 360 * inc, inc, 360, 0.12, 3.5)  # angle_max one past the last ray
    assert g.num_ranges == 360 and g.angle_increment == inc
    with pytest.raises(ValueError, match="disagree"):
        geometry_from_laserscan_fields(0.0, 363 * inc, inc, 360, 0.12, 3.5)


def test_period_estimator_is_the_median_interval():
    p = PeriodEstimator()
    for t in (0.0, 0.33, 0.67, 1.0, 5.0, 5.33):  # one 4 s gap among 1/3 s intervals
        p.observe(t)
    assert p.period == pytest.approx(0.333, abs=0.01)


def test_unseen_points_are_handed_over_in_the_base_frame():
    """A remembered point 0.5 m ahead of a robot facing +y (odom) is at base x = +0.5, y = 0."""
    m = ObstacleMemory()
    pose = (1.0, 2.0, math.pi / 2)
    m.update(_reading(_one_return(0, 0.5)), pose)  # straight ahead: odom (1.0, 2.5)
    m.update(_reading(np.zeros(360, np.float32)), pose)  # not seen again (one ray: no failure)
    z = m.unseen_near(pose, 1.0)
    assert z.size == 1 and z[0].real == pytest.approx(0.5) and z[0].imag == pytest.approx(0.0, abs=1e-9)


def test_a_scan_is_frozen_only_when_it_repeats_every_one_of_the_last_scans():
    from tb3nav.runtime.rules.frozen import FrozenInputRule

    f = FrozenInputRule(repeats=3)
    a, b, c = (np.full(360, v, np.float32) for v in (1.0, 1.1, 1.2))
    moving = [(0.05 * t, 0.0, 0.0) for t in range(8)]
    assert all(f.scan_is_new(s, 360, moving[t]) for t, s in enumerate((a, b, c, a, b, c)))  # repeats one, not all
    f2 = FrozenInputRule(repeats=3)
    assert all(f2.scan_is_new(a, 360, moving[t]) for t in range(3))
    assert not f2.scan_is_new(a, 360, moving[3]) and "bit-identical" in f2.scan_frozen
    assert f2.scan_is_new(np.zeros(360, np.float32), 0, moving[4])  # below min_valid: no identity test


def test_a_repeated_stamp_freezes_the_input_until_a_new_stamp_comes():
    """Stamps are judged once (``StreamStamps``): a scan re-sent with its stamp STOPs (scan_frozen)
    and the next new stamp ends it; one repeated odometry stamp is harmless, two STOP
    (odom_frozen_stamp) and a new one ends it. Bit-identical scans of a robot standing still
    (a noiseless simulator) with new stamps are never frozen."""
    from tb3nav.runtime.rules.frozen import ODOM_FROZEN_STAMP
    from tb3nav.runtime.safety import COMMAND, SILENT, STOPPED, Proposal

    g = SafetyGuard(SafetyConfig(), ROBOT_MODELS["burger"], 3.5)
    pose = (0.0, 0.0, 0.0)  # standing (the proposal is a zero: the odometry-frozen rule stays out of it)
    ranges = np.full(360, 1.2, np.float32)  # noiseless: the same ranges every scan

    def scan(stamp: float):
        return g.step(read_scan(ranges, LDS, 3.5), stamp, stamp + 0.01, propose=lambda: Proposal(0.0, 0.0))

    g.on_odom(pose, 0.0, 0.0)
    assert scan(0.0).outcome == COMMAND
    g.on_odom(pose, 0.2, 0.2)
    frozen = g.step(read_scan(ranges, LDS, 3.5), 0.0, 0.21, propose=lambda: Proposal(0.0, 0.0))  # re-sent
    assert (frozen.outcome, frozen.names, frozen.frozen) == (STOPPED, [SCAN_FROZEN], True)
    g.on_odom(pose, 0.4, 0.4)
    for k in range(2, 8):  # new stamps end it, and identical ranges while standing stay new
        step = scan(0.2 * k)
        assert (step.outcome, step.names) == (COMMAND, []), (k, step)
        g.on_odom(pose, 0.2 * k + 0.1, 0.2 * k + 0.1)
    last = g.odom_stamps.last
    assert g.on_odom(pose, last, 1.52).outcome == SILENT  # one duplicate of the last odometry stamp
    stop = g.on_odom(pose, last, 1.54)
    assert (stop.outcome, stop.names) == (STOPPED, [ODOM_FROZEN_STAMP])
    assert g.on_odom(pose, 1.56, 1.56).outcome == SILENT  # a new stamp ends it
    assert scan(1.6).outcome == COMMAND
