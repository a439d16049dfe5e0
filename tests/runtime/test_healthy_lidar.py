"""The safety layer never stops a healthy robot for good, and never drives a lidar it has not
seen work (issue 33): each case a user reproduced from outside, against the runtime's own
classes in a small world (tests/runtime/lidar_world.py), plus the fixes found in the code.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tb3nav.core.contract import ROBOT_MODELS
from tb3nav.runtime.controller import ZERO, Controller, ControllerConfig
from tb3nav.runtime.obstacle_memory import ObstacleMemory
from tb3nav.runtime.odometry import OdomHistory
from tb3nav.runtime.rules.base import SafetyContext
from tb3nav.runtime.rules.collision import CollisionArcRule
from tb3nav.runtime.rules.progress import ProgressRule
from tb3nav.runtime.safety import SafetyConfig, SafetyGuard, worst_case_hold
from tb3nav.core.scan import ScanGeometry, ray_times, read_scan
from tests.runtime.conftest import FakePolicy, guard_step
from tests.runtime.lidar_world import LDS, LIDAR_X, RADIUS, Disc, World, fixed

LIDAR_RULES = {"lidar_failed", "lidar_paused", "lidar_unproven", "blind_scan", "scan_frozen"}
PAUSE = SafetyConfig().ambiguous_pause_s


def controller(goal=None, policy=None, **safety) -> Controller:
    c = Controller(policy or FakePolicy(), ControllerConfig(robot_model="burger", safety=SafetyConfig(**safety)))
    if goal is not None:
        c.set_goal(*goal, frame_id="odom", now=0.0)
    return c


def reached(world: World) -> bool:
    return "reached" in world.states()


# ---- the cases from outside ------------------------------------------------------------------
def test_a_person_walking_away_in_an_empty_hall_pauses_at_most_2_s_then_the_goal_is_reached():
    """Nothing else in range; a person 1 m ahead walks off sideways at 1 m/s from t = 2 s. Once
    they are out of range the scan is empty: ambiguous (it could be a dead lidar), a pause of at
    most ambiguous_pause_s, then open space at the cap, and the goal 3 m ahead is reached."""
    person = Disc(0.2, lambda t: (1.0, 0.0) if t < 2.0 else (1.0, 1.0 * (t - 2.0)))
    w = World(controller((3.0, 0.0)), [person])
    w.run(45.0)
    assert reached(w) and not w.collided
    assert "lidar_failed" not in w.rules()
    assert w.longest_stop_s({"lidar_paused"}) <= PAUSE + 0.05
    cap = SafetyConfig().open_space_max_linear_m_s
    assert any(abs(c[1] - cap) < 1e-9 for c in w.cmds)


def test_a_movers_trail_never_latches_lidar_failed():
    """Open space with three posts; a cylinder crosses 0.7 m ahead and drives off out of range:
    what it left behind reads "no return" while the posts still agree, so the lidar stays trusted
    (no lidar rule acts) and the goal is reached."""
    mover = Disc(0.25, lambda t: (0.9 + 0.0 * t, -1.5 + 0.6 * t))
    posts = [Disc(0.1, fixed(x, y)) for x, y in ((1.2, 1.4), (-1.0, -0.8), (2.4, -1.2))]
    w = World(controller((3.0, 0.0)), [mover, *posts])
    w.run(45.0)
    assert not (w.rules() & LIDAR_RULES), w.rules()
    assert reached(w)


@pytest.mark.parametrize("lag_s,bearing", [(0.0, 0.32), (0.05, 0.32), (0.0, 0.1), (0.05, 0.2), (0.0, 0.45),
                                           (0.0, 1.0)])
def test_turning_at_1_5_rad_s_near_a_lone_pillar_with_a_rotating_lidar_is_healthy(lag_s, bearing):
    """Each ray taken at its own time during a turn at the contract's 1.5 rad/s, odometry lagging
    by ``lag_s``, a lone pillar 0.95 m away: the scans are placed where they were taken, and a
    pillar in the seam a turning revolution leaves unswept is not missing, so no lidar rule acts."""
    pillar = Disc(0.1, fixed(0.95 * math.cos(bearing), 0.95 * math.sin(bearing)))
    w = World(controller((5.0, 5.0), FakePolicy(fixed=4)), [pillar], rotating=True, odom_lag_s=lag_s)
    w.run(13.0)
    assert not (w.rules() & LIDAR_RULES), w.rules()
    turning = [c for c in w.cmds if c[2] == 1.5]
    assert len(turning) > 30


def test_a_noiseless_lidar_standing_still_then_given_a_goal_drives_to_it():
    """Bit-identical scans for 3 s while the robot stands with no goal (a noiseless simulator),
    then a goal 1.2 m away: not a frozen driver; the robot drives and reaches it."""
    c = controller()
    w = World(c, room=1.6, pose=(-0.6, 0.0, 0.0), noise_m=0.0)
    w.run(3.0)
    c.set_goal(0.6, 0.0, frame_id="odom", now=w.t)
    w.run(20.0)
    assert "scan_frozen" not in w.rules() and reached(w)


def test_a_lidar_dead_from_boot_never_drives_into_the_wall():
    """Every range 0.0 from the first scan, a wall 1.35 m ahead, the goal behind it: zeros named
    lidar_unproven on the watchdog, no forward command ever."""
    dead = lambda t, r: np.zeros_like(r)  # noqa: E731
    w = World(controller((2.0, 0.0)), room=1.35 + RADIUS - 0.01 + LIDAR_X + 0.0, lidar=dead)
    w.run(8.0)
    assert not w.forward_after(0.0) and not w.collided
    late = [c for c in w.cmds if c[0] > 1.0]
    assert late and {(c[3], c[4]) for c in late} == {("lidar_unproven", "lidar_unproven")}
    times = [c[0] for c in late]
    assert max(np.diff(times)) <= 0.05 + 1e-9


@pytest.mark.parametrize("encoding,fill", [("lds", 0.0), ("rep117", np.inf), ("lds", np.nan)])
def test_an_unproven_lidar_after_a_clock_reset_or_all_inf_does_not_drive(encoding, fill):
    """A lidar that has never returned since start (all 0.0, all NaN, or REP 117's all +inf) does
    not drive; nor after a clock reset, which clears what was proven."""
    c = controller((2.0, 0.0), scan_encoding=encoding)
    dead = np.full(360, fill, np.float32)
    for k in range(3):
        c.on_odom(0.0, 0.0, 0.0, stamp=100.0 + 0.2 * k)
        out = c.on_scan(dead, LDS, stamp=100.0 + 0.2 * k)
        assert out.command == ZERO and out.status.state == "lidar_unproven"
    walls = np.full(360, 1.5, np.float32) + np.linspace(0.0, 1e-3, 360, dtype=np.float32)
    c.on_odom(0.0, 0.0, 0.0, stamp=100.8)
    assert c.on_scan(walls, LDS, stamp=100.8).command.linear_m_s > 0.0  # proven
    for k in range(3):  # the clock jumps back 100 s (a simulation reset): trust is earned again
        c.on_odom(0.0, 0.0, 0.0, stamp=0.2 * k)
        out = c.on_scan(dead, LDS, stamp=0.2 * k)
        assert out.command == ZERO and out.status.state == "lidar_unproven", out.status


@pytest.mark.parametrize("seed", [11, 12])
def test_a_field_of_thin_posts_is_crossed_with_no_lidar_rule_acting(seed):
    """A generated 10 m field of posts (radius 0.075 m, seeded), odometry at 20 Hz, scans at
    5 Hz from a rotating lidar with 50 ms of odometry lag, driven by the shipped general model:
    the goal is reached, nothing is hit, and no rule on the lidar (nor the progress rule) acts."""
    from tb3nav.runtime.policy import OnnxPolicy

    policy = OnnxPolicy.load(str(Path(__file__).resolve().parents[2] / "models" / "general.onnx"))
    rng = np.random.default_rng(seed)
    posts: list[tuple[float, float]] = []
    while len(posts) < 40:
        x, y = rng.uniform(0.6, 9.5), rng.uniform(-1.5, 1.5)
        if math.hypot(x - 10.0, y) < 0.5 or any(math.hypot(x - p[0], y - p[1]) < 0.7 for p in posts):
            continue  # posts apart (the robot can pass between any two), none on the goal
        posts.append((x, y))
    w = World(controller((10.0, 0.0), policy), [Disc(0.075, fixed(x, y)) for x, y in posts], rotating=True,
              odom_lag_s=0.05)
    w.run(120.0)
    assert reached(w) and not w.collided
    assert not (w.rules() & (LIDAR_RULES | {"stuck"})), w.rules()


# ---- the fixes found in the code -----------------------------------------------------------
def test_the_hold_comes_from_the_learned_timeout_and_the_arc_horizon_covers_it(caplog):
    """Scans at 3 Hz: the scan timeout learns 0.5 s, the worst-case hold 0.55 s; it is logged,
    with a warning beyond the configured 0.4 s horizon, which the collision arc stretches to."""
    c = controller((3.0, 0.0))
    cfg = c.config.safety
    assert worst_case_hold(cfg, 20.0, 0.15, 0.5)[0] == pytest.approx(0.55)
    assert worst_case_hold(cfg, 20.0, 0.15)[0] == pytest.approx(0.35)
    walls = np.full(360, 3.0, np.float32)
    with caplog.at_level(logging.INFO, logger="tb3nav.runtime"):
        for k in range(8):
            t = k / 3.0
            c.on_odom(0.0, 0.0, 0.0, stamp=t)
            c.on_scan(walls + np.float32(1e-3 * k), LDS, stamp=t)
    assert c.guard.stale.scan_timeout() == pytest.approx(0.5, abs=1e-6)
    assert c.guard.hold_s == pytest.approx(0.55, abs=1e-6)
    assert c.guard.collision.horizon_s == pytest.approx(0.55, abs=1e-6)
    warned = [r for r in caplog.records if r.levelno == logging.WARNING and "worst-case hold" in r.getMessage()]
    assert len(warned) == 1 and "0.55" in warned[0].getMessage()


def test_a_point_inside_the_body_never_masks_a_real_obstacle_ahead():
    """A box ahead alone stops forward motion; the same box plus a point 3.4 cm inside the disc
    (a ghost, a dead-zone return) still stops, and the inside point is reported."""
    rule = CollisionArcRule(radius_m=RADIUS, lidar_x_m=0.0)
    box = np.full(360, 0.0, np.float32)
    box[355:360] = box[0:6] = RADIUS + 0.03
    scan = read_scan(box, LDS, 3.5)
    assert rule.apply(0.15, 0.0, scan, [])[0] == 0.0
    rule.reset()
    ghost = box.copy()
    ghost[90] = RADIUS - 0.034
    names: list[str] = []
    scan = read_scan(ghost, ScanGeometry(0.0, LDS.angle_increment, 360, 0.01, 3.5), 3.5)
    assert rule.apply(0.15, 0.0, scan, names)[0] == 0.0 and "collision_stop" in names
    assert rule.inside_points == 1


def test_rep117_plus_inf_never_clears_a_point_in_the_blind_zone():
    """A post remembered 0.13 m ahead of the lidar; the robot creeps 3 cm closer, inside range_min
    (0.12 m): its ray reads +inf (nothing within range, REP 117), which says nothing there."""
    m = ObstacleMemory(encoding="rep117")
    walls = np.full(360, 2.0, np.float32)
    first = walls.copy()
    first[0] = 0.13
    m.update(read_scan(first, LDS, 3.5), (0.0, 0.0, 0.0))
    later = walls + np.float32(1e-3)
    later[0] = np.inf
    m.update(read_scan(later, LDS, 3.5), (0.03, 0.0, 0.0))
    assert any(abs(p - 0.13) < 1e-6 for p in m.points_odom)


def test_a_clockwise_lidar_is_driven_like_the_same_scan_counter_clockwise(ros_msgs):
    """A real-format LaserScan with a negative angle_increment (the rays run clockwise): its
    rays are reversed, and the policy sees exactly the beams of the counter-clockwise scan."""
    ranges = (1.0 + 0.5 * np.sin(np.radians(np.arange(360)) * 3)).astype(np.float32)
    inc = 2 * math.pi / 360
    states = []
    for cw in (False, True):
        p = FakePolicy()
        c = Controller(p, ControllerConfig(robot_model="burger"))
        c.set_goal(2.0, 0.5, "odom", now=0.0)
        c.on_odom(0.0, 0.0, 0.0, stamp=0.0)
        if cw:  # ray k at angle -k * inc: the scan's ray k is the counter-clockwise ray (360 - k) % 360
            msg = ros_msgs.laserscan(np.roll(ranges[::-1], 1), t=0.1, angle_min=0.0, angle_increment=-inc,
                                     angle_max=-359 * inc)
        else:
            msg = ros_msgs.laserscan(ranges, t=0.1)
        out = c.handle_laserscan(msg, now=0.1)
        assert out.status.state == "driving", out.status
        states.append(p.seen[-1])
    np.testing.assert_array_equal(states[0], states[1])


def test_progress_is_displacement_so_a_detour_away_from_the_goal_is_progress():
    """Nav2's progress checker: a detour driving away from the goal for 30 s at 0.10 m/s is
    progress; turning in place for 21 s of driving is not (stuck, goal dropped)."""
    rule = ProgressRule(0.5, 20.0)
    ctx = SafetyContext(ObstacleMemory())
    for k in range(300):  # 30 s, 10 Hz, straight away from a goal at +x
        ctx.pose = (-0.01 * k, 0.0, math.pi)
        rule.observe_progress(ctx, 0.1 * k)
        assert rule.check(ctx, 0.1 * k) is None
    rule.reset()
    for k in range(215):  # turning in place
        ctx.pose = (0.0, 0.0, 0.3 * k)
        rule.observe_progress(ctx, 0.1 * k)
    verdict = rule.check(ctx, 21.5)
    assert verdict is not None and verdict.drop_goal and verdict.rule == "stuck"
    rule.reset()  # standing, held by the collision arc (a mover in the way): the time counts half
    ctx.held = True
    for k in range(500):
        rule.observe_progress(ctx, 0.1 * k)
        if rule.check(ctx, 0.1 * k) is not None:
            break
    assert 39.5 <= 0.1 * k <= 40.5, k


def test_each_ray_is_placed_at_the_pose_of_its_own_time():
    """The LDS driver's reversed acquisition order: message ray i is taken (N-1-i) time
    increments after the stamp; its pose comes from the odometry history, interpolated, and
    never extrapolated more than 100 ms beyond the newest odometry."""
    g = ScanGeometry(0.0, LDS.angle_increment, 360, 0.12, 3.5, time_increment=0.2 / 360)
    t = ray_times(g, 10.0, "reversed")
    assert t[359] == pytest.approx(10.0) and t[0] == pytest.approx(10.0 + 359 * 0.2 / 360)
    assert ray_times(g, 10.0, "forward")[0] == pytest.approx(10.0)
    assert ray_times(ScanGeometry(0.0, 0.1, 10), 1.0, "forward", 0.5)[1] == pytest.approx(1.05)  # scan_time 0
    h = OdomHistory()
    for k in range(5):  # turning at 1.5 rad/s, 20 Hz
        h.add(10.0 + 0.05 * k, 0.0, 0.0, 1.5 * 0.05 * k)
    poses = h.poses_at(np.array([10.025, 10.2, 10.5]))
    assert poses[0, 2] == pytest.approx(1.5 * 0.025)
    assert poses[1, 2] == pytest.approx(1.5 * 0.2)  # 0 .. 0.2 s: inside
    assert poses[2, 2] == pytest.approx(1.5 * 0.3)  # 0.5 s asked: 0.2 s + at most 0.1 s extrapolated


def test_a_frozen_driver_is_frozen_while_moving_and_a_new_goal_is_a_way_back():
    """Bit-identical scans with fresh stamps while the robot moves: scan_frozen, held (not
    released by the robot standing after the stop); a new goal starts the rule again."""
    c = controller((3.0, 0.0), policy=FakePolicy(fixed=2))
    scan = np.full(360, 2.5, np.float32)
    outs = []
    for k in range(8):
        c.on_odom(0.03 * min(k, 4), 0.0, 0.0, stamp=0.2 * k)  # moves, then stands (stopped)
        outs.append(c.on_scan(scan, LDS, stamp=0.2 * k))
    rules = [o.status.rule if o is not None else None for o in outs]
    assert rules[3:] == ["scan_frozen"] * 5, rules
    c.set_goal(2.0, 0.0, frame_id="odom", now=1.7)
    c.on_odom(0.12, 0.0, 0.0, stamp=1.8)
    out = c.on_scan(scan, LDS, stamp=1.8)
    assert out.status.state == "driving"


# ---- randomised scenes ----------------------------------------------------------------------
scenes = st.tuples(st.floats(1.6, 2.6), st.integers(0, 3), st.integers(0, 10_000), st.floats(1.0, 9.0))


def _scene(room: float, movers: int, seed: int, fail_at: float | None) -> World:
    rng = np.random.default_rng(seed)
    discs = []
    for _ in range(movers):
        cx, cy, ax, ay = rng.uniform(-0.8, 0.8), rng.uniform(-0.8, 0.8), rng.uniform(0.2, 0.7), rng.uniform(0.2, 0.7)
        f, ph = rng.uniform(0.2, 0.6), rng.uniform(0, 2 * math.pi)
        discs.append(Disc(0.12, lambda t, cx=cx, cy=cy, ax=ax, ay=ay, f=f, ph=ph:
                          (cx + ax * math.sin(f * t + ph), cy + ay * math.cos(f * t + ph))))
    dead = None if fail_at is None else (lambda t, r: np.zeros_like(r) if t >= fail_at else r)
    goal = (rng.uniform(-room + 0.4, room - 0.4), rng.uniform(-room + 0.4, room - 0.4))
    return World(controller(goal), discs, room=room, pose=(0.0, 0.0, rng.uniform(-3, 3)), lidar=dead,
                 rotating=bool(seed % 2), odom_lag_s=0.05 * (seed % 3 == 0), seed=seed)


@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(scenes)
def test_random_scenes_with_movers_and_a_healthy_lidar_never_stop_long(scene):
    """No input-rule STOP on a healthy lidar lasts longer than the documented pause."""
    room, movers, seed, _ = scene
    w = _scene(room, movers, seed, None)
    w.run(12.0)
    assert w.longest_stop_s() <= PAUSE + 0.05, (w.rules(), w.longest_stop_s())
    assert "lidar_failed" not in w.rules()


@settings(max_examples=12, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(scenes)
def test_random_scenes_with_a_lidar_failing_at_a_random_time_stop_within_1_s(scene):
    """The lidar dies at a random time: no forward command more than 1 s after it."""
    room, movers, seed, fail_at = scene
    w = _scene(room, movers, seed, fail_at)
    w.run(fail_at + 4.0)
    late = w.forward_after(fail_at + 1.0)
    assert not late, late[:3]


@pytest.mark.parametrize("timed", [True, False])
def test_guard_step_places_rays_by_the_odometry_history_it_is_given(timed):
    """SafetyGuard.step with an odometry history: the rays of a scan taken while turning at
    1.5 rad/s enter the memory where they were taken (the remembered pillar stays a pillar); a
    scan that does not say its timing is taken as instantaneous, and the same turn smears it."""
    g = SafetyGuard.for_contract(SafetyConfig(), FakePolicy().contract, "burger")
    h = g.odom  # the guard's own history: every odometry message the robot received
    pillar = complex(0.9, 0.3)
    for k in range(40):
        t = 0.05 * k
        h.add(t, 0.0, 0.0, 1.5 * t)
        if k % 4 == 0 and k >= 4:
            w = World(controller(), [Disc(0.1, fixed(pillar.real, pillar.imag))], rotating=True, noise_m=0.0)
            w._poses = [(s, 0.0, 0.0, 1.5 * s) for s in np.arange(0.0, t + 1e-9, 0.005)]
            w.t = t
            ranges, stamp = w.scan()
            guard_step(g, ranges, w.geometry if timed else LDS, h.latest[1], t, 0.0, 1.5, stamp=stamp, odom_stamp=h.latest[0])
    err = np.abs(np.abs(g.memory.points_odom - pillar) - 0.1).max()
    assert (err < 0.02) if timed else (err > 0.05), err


def test_the_collision_arc_sees_the_scan_from_now_on_the_stamps_clock():
    """Stamps on the robot's wall clock, 1.8e9 s ahead of the runtime's monotonic clock, turning at
    1.5 rad/s: the scan is placed for the base pose of the newest odometry (+ its age), not the
    oldest pose of the history (found in the code: 'now' is the adapter's clock)."""
    c = controller((5.0, 5.0), policy=FakePolicy(fixed=4))
    skew = 1.8e9
    walls = np.full(360, 2.0, np.float32)
    for k in range(60):
        t = 0.05 * k
        c.on_odom(0.0, 0.0, 1.5 * t, stamp=skew + t, now=t)
        if k % 4 == 0:
            c.on_scan(walls + np.float32(1e-3 * k), ScanGeometry(0.0, LDS.angle_increment, 360, 0.12, 3.5,
                                                                  time_increment=0.2 / 360), stamp=skew + t - 0.2, now=t)
    yaw_now = c.guard.ctx.pose_now[2]
    assert yaw_now == pytest.approx(1.5 * 2.8, abs=1e-6)  # the newest odometry (received with this scan)
