"""A healthy lidar closed loop (issue 33): `tb3nav run` and `tb3nav mock-robot` as two processes
over Zenoh on 127.0.0.1, watched from a third session (/tb3nav/status, /cmd_vel, the mock's
ground truth), beside issue 20's fault tests (test_sensor_faults_live.py).

Each case a user reproduced from outside: a person walking away, a mover's trail, fast turns
near a pillar with a rotating lidar, a noiseless lidar, a lidar dead from boot, a field of thin
posts. Worlds are Nav2 maps generated in tmp_path (posts drawn into the image, people and
movers in the YAML's ``moving:`` list, :mod:`tb3nav.sim.nav2map`); the halls' walls are beyond
the LDS-01's 3.5 m from every point the robot drives through, so only what the case places is in
range. The runtime runs on sim time (``--use-sim-time``): its rules time themselves on the robot's
clock whatever ``--rate-factor``, and durations here are read from the status stamps (sim s).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tb3nav.bridge import builders, codec, wire
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import SessionConfig, open_session
from tb3nav.sim.worlds import MovingCircle
from tests.bridge.conftest import Watcher

LIDAR_RULES = {"lidar_failed", "lidar_paused", "lidar_unproven", "blind_scan", "scan_frozen"}
GENERAL = Path(__file__).resolve().parents[2] / "models" / "general.onnx"
RATE = "4"  # sim s per wall s
SCAN_PERIOD_S = 0.2  # the mock's LDS-01 at 5 Hz (sim s)
HALL = ((-4.5, 7.5), (-4.5, 4.5))  # x, y (m): the path x in [0, 3] is >= 4.5 m from every wall


def hall(tmp_path: Path, name: str, posts=(), moving=(), bounds=HALL, res: float = 0.025) -> Path:
    """An empty hall (one-cell walls at the border of ``bounds``) with round posts (x, y, r; m)
    drawn into the occupancy image and ``moving`` cylinders in the YAML; returns the YAML."""
    from tb3nav.sim.nav2map import FREE, OCCUPIED, write_nav2_map

    (x0, x1), (y0, y1) = bounds
    cols, rows = round((x1 - x0) / res), round((y1 - y0) / res)
    state = np.full((rows, cols), FREE, dtype=np.int8)
    state[0, :] = state[-1, :] = state[:, 0] = state[:, -1] = OCCUPIED
    cx = x0 + (np.arange(cols) + 0.5) * res
    cy = y0 + (np.arange(rows) + 0.5) * res
    for px, py, r in posts:
        state[np.hypot(cx[None, :] - px, cy[:, None] - py) <= r] = OCCUPIED
    return write_nav2_map(tmp_path / f"{name}.yaml", state, res, (x0, y0, 0.0), moving=tuple(moving))


def loop(radius: float, speed: float, *waypoints: tuple[float, float]) -> MovingCircle:
    return MovingCircle(radius, "loop", waypoints=tuple(waypoints), speed=speed)


class Live:
    """The watcher's session (a listening peer), the two processes, and what was seen."""

    def __init__(self, endpoint: str, procs, wait_until) -> None:
        self.endpoint, self.procs, self.wait_until = endpoint, procs, wait_until
        self.hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
        self.node = ZenohNode(self.hub, "healthy_lidar_watcher")
        self.watch = Watcher(self.node)

    def start(self, model: str | Path, run_args: list[str], mock_args: list[str], runtime_first: bool = False) -> None:
        """``tb3nav run`` (sim time) and ``tb3nav mock-robot``; ``runtime_first``: the mock robot
        (its sim clock, and the movers with it) starts once the runtime is up and listening, so
        the runtime sees the world from its first scan."""
        self.procs.start("runtime", "run", "--transport", "zenoh", "--model", str(model), "--connect", self.endpoint,
                         "--use-sim-time", *run_args)
        if runtime_first:
            assert self.wait_until(lambda: self.watch.states, timeout=90), self.log("runtime")
        self.procs.start("mock", "mock-robot", "--connect", self.endpoint, "--mode", "client", "--rate-factor", RATE,
                         *mock_args)

    def log(self, name: str, lines: int = 25) -> str:
        path = self.procs.folder / f"{name}.log"
        text = path.read_text(errors="replace") if path.is_file() else ""
        return f"\n--- {name}.log (last {lines} lines) ---\n" + "\n".join(text.splitlines()[-lines:])

    def acted(self) -> set[str]:
        """Every state, rule and intervention the runtime's statuses named."""
        out: set[str] = set()
        for _, d in self.watch.status_log:
            out |= {d["state"], d.get("rule", ""), *d.get("interventions", [])}
        return out - {""}

    def longest_s(self, state: str) -> float:
        """The longest run of statuses in ``state``: from its first stamp to the stamp of the next
        status in another state (sim s; an unfinished run counts to the last status)."""
        longest, since, last = 0.0, None, None
        for _, d in self.watch.status_log:
            stamp = d.get("stamp")
            if stamp is None:
                continue
            last = stamp
            if d["state"] == state:
                since = stamp if since is None else since
            elif since is not None:
                longest, since = max(longest, stamp - since), None
        if since is not None:
            longest = max(longest, last - since)
        return longest

    def reached(self, goal: tuple[float, float], timeout: float) -> bool:
        """The runtime says reached, and the mock's ground truth pose a sim second later agrees
        (within the contract's goal tolerance + 5 cm: the command latency after arrival)."""
        from tb3nav.core.contract import PolicyContract

        w = self.watch
        if not self.wait_until(lambda: any(s == "reached" for _, s, _ in w.states), timeout=timeout):
            return False
        assert self.sim_time_passes(1.0, timeout=30), self.log("mock")
        x, y, _ = w.mock_status["pose"]
        return math.hypot(x - goal[0], y - goal[1]) <= PolicyContract().goal_tolerance_m + 0.05

    def sim_time_passes(self, seconds: float, timeout: float = 120.0) -> bool:
        """Wait until the mock robot's sim clock has run ``seconds`` beyond where it is now."""
        t0 = float(self.watch.mock_status.get("t", 0.0))
        return self.wait_until(lambda: float(self.watch.mock_status.get("t", 0.0)) >= t0 + seconds, timeout=timeout)

    def close(self) -> None:
        self.watch.close()
        self.node.close()
        self.hub.close()


@pytest.fixture
def live(endpoint, procs, wait_until):
    lv = Live(endpoint, procs, wait_until)
    try:
        yield lv
    finally:
        lv.close()


def test_a_person_walking_away_in_an_empty_hall_pauses_at_most_2_s_then_the_goal_is_reached(
        live, tmp_path, heading_model) -> None:
    """Nothing but a person (r 0.2 m) in range, standing 1 m ahead at the start and walking off
    sideways at 1 m/s (out to 30 m, beyond the hall's wall); the goal 3 m ahead. Once the person
    is out of range the scan is empty: ambiguous (a dead lidar looks the same), a pause of at most
    ambiguous_pause_s (+ one scan period), then open space at the cap, and the goal is reached."""
    from tb3nav.runtime.safety import SafetyConfig

    world = hall(tmp_path, "hall_person", moving=[loop(0.2, 1.0, (1.0, 0.0), (1.0, 30.0))])
    live.start(heading_model, ["--goal=3.0,0.0"], ["--world", str(world), "--start=0.0,0.0,0.0"],
               runtime_first=True)
    assert live.reached((3.0, 0.0), timeout=120), live.watch.states[-5:] + [live.log("runtime")]
    acted = live.acted()
    assert "lidar_failed" not in acted, (acted, live.log("runtime"))
    pause = live.longest_s("lidar_paused")
    assert pause <= SafetyConfig().ambiguous_pause_s + SCAN_PERIOD_S + 0.05, (pause, live.log("runtime"))
    assert "open_space_slow" in acted, acted  # the person left: the empty hall was driven at the cap
    assert live.watch.collisions == 0


def test_a_movers_trail_among_a_few_posts_never_stops_the_robot(live, tmp_path, heading_model) -> None:
    """Two movers cross close ahead of the robot (0.6 and 0.5 m/s) and go out of range, in an open
    hall with three posts (r 0.1 m) that stay in range: what the movers left behind reads "no
    return" while the posts still agree, so no lidar rule acts, and the goal is reached."""
    posts = [(1.2, 1.4, 0.1), (-1.0, -0.8, 0.1), (2.4, -1.2, 0.1)]
    movers = [loop(0.25, 0.6, (0.9, -1.5), (0.9, 20.0)), loop(0.2, 0.5, (2.0, 3.0), (2.0, -20.0))]
    world = hall(tmp_path, "hall_movers", posts, movers)
    live.start(heading_model, ["--goal=3.0,0.0"], ["--world", str(world), "--start=0.0,0.0,0.0"],
               runtime_first=True)
    assert live.reached((3.0, 0.0), timeout=120), live.watch.states[-5:] + [live.log("runtime")]
    acted = live.acted()
    assert not acted & LIDAR_RULES, (acted & LIDAR_RULES, live.log("runtime"))
    assert live.watch.collisions == 0


def test_turning_at_1_5_rad_s_near_a_lone_pillar_with_a_rotating_lidar_is_healthy(live, tmp_path) -> None:
    """A rotating lidar (each ray from the pose of its own time) and 50 ms of odometry lag, the
    robot turning left in place at the contract's 1.5 rad/s for 15 s near a lone pillar (r 0.1 m,
    0.95 m away) in an empty hall: the scans are placed where they were taken, no lidar rule acts.

    Scans at 5.1 Hz (306 rpm, within the LDS-01's 300 +- 10 rpm): turning against the lidar's
    acquisition order, each revolution leaves a 0.3 rad sector at its seam (just ahead) unswept,
    and at exactly 5 Hz every pass of the pillar meets the seam at nearly the same phase (set by
    when the turn started); at 5.1 Hz successive passes meet it at phases 0.36 of a scan apart,
    so within 15 s one scan has the pillar wholly inside the seam, whatever the start."""
    import dataclasses

    from tb3nav.bridge.scripted_policy import write_heading_policy
    from tb3nav.core.contract import ActionSpec, PolicyContract

    contract = PolicyContract()
    spin = write_heading_policy(tmp_path / "spin.onnx", contract=dataclasses.replace(
        contract, actions=ActionSpec(omegas_rad_s=(1.5,), linear_m_s=0.0)))  # one action: (0, 1.5)
    world = hall(tmp_path, "hall_pillar", [(0.9, 0.3, 0.1)])
    live.start(spin, ["--goal=5.0,5.0"], ["--world", str(world), "--start=0.0,0.0,0.0", "--lidar-rotating",
                                          "--odom-lag-ms", "50", "--scan-hz", "5.1"])
    w = live.watch
    assert live.wait_until(lambda: any(c[2] == 1.5 for c in w.cmds), timeout=90), w.states[-5:] + [live.log("runtime")]
    assert live.sim_time_passes(15.0), live.log("mock")
    t_spin = next(t for t, _, om in w.cmds if om == 1.5)
    acted = live.acted()
    paused = sorted({d["message"] for _, d in w.status_log if d["state"] in LIDAR_RULES or d["rule"] in LIDAR_RULES})
    assert not acted & LIDAR_RULES, (
        "a healthy rotating lidar turning left at 1.5 rad/s leaves the revolution's seam (0.3 rad just ahead) "
        "unswept; a scan with the lone pillar inside it has 0 valid rays, and a remembered pillar there must not "
        "count as expected (obstacle_memory: swept rays only) "
        f"(lidar_paused, a zero command, longest {live.longest_s('lidar_paused'):.2f} sim s): {acted & LIDAR_RULES}, "
        f"{paused}" + live.log("runtime", 8))
    late = [c for c in w.cmds if c[0] > t_spin]
    assert late and all(c[1:] == (0.0, 1.5) for c in late), [c for c in late if c[1:] != (0.0, 1.5)][:3]
    assert abs(w.mock_status["cmd"][1] - 1.5) < 1e-9  # the base turns at 1.5 rad/s


def test_a_noiseless_lidar_idling_then_given_a_goal_drives_to_it(live, heading_model) -> None:
    """--lidar-noise 0: bit-identical scans for 3 s while the robot stands with no goal (a
    noiseless simulator, not a frozen driver), then a goal 1.2 m away: it drives and reaches it."""
    w = live.watch
    scans: list[bytes] = []
    live.node.create_subscription("scan", codec.LASER_SCAN, wire.SENSOR_QOS,
                                  callback=lambda rec: scans.append(np.asarray(rec.msg.ranges, np.float32).tobytes()))
    live.start(heading_model, [], ["--stage", "1", "--start=-0.6,0.0,0.0", "--lidar-noise", "0"])
    assert live.wait_until(lambda: any(d["message"] == "no goal" for _, d in w.status_log), timeout=90), \
        w.states[-5:] + [live.log("runtime")]
    t_idle = next(t for t, d in w.status_log if d["message"] == "no goal")
    n0 = len(scans)
    assert live.wait_until(lambda: len(scans) >= n0 + 16, timeout=30)  # > 3 s of scans at 5 Hz
    idle = scans[n0:]
    assert len(set(idle)) == 1, f"{len(set(idle))} different scans: the lidar is not noiseless"
    assert not any(v or om for t, v, om in w.cmds if t > t_idle)
    pub = live.node.create_publisher("goal_pose", codec.POSE_STAMPED, wire.RELIABLE_QOS)
    pub.publish(builders.pose_stamped(0.6, 0.0, float(w.mock_status.get("t", 0.0)), "odom"))
    assert live.wait_until(lambda: any(e["type"] == "reached" for _, e in w.events), timeout=90), \
        (w.states[-5:], live.acted(), live.log("runtime"))
    assert "scan_frozen" not in live.acted(), live.log("runtime")
    assert w.collisions == 0


def test_a_lidar_dead_from_boot_never_drives_into_the_wall(live, heading_model) -> None:
    """--fault lidar_dead@0: every range 0.0 from the first scan, facing the stage 1 wall 1.35 m
    ahead with the goal behind it (the heading model drives straight at it): zeros named
    lidar_unproven at the watchdog rate, never a forward command, no collision (15 sim s: at the
    open-space cap it would have hit the wall by then)."""
    w = live.watch
    live.start(heading_model, ["--goal=3.0,0.0"], ["--stage", "1", "--start=0.5,0.0,0.0", "--fault", "lidar_dead@0"])
    assert live.wait_until(lambda: any(s == "lidar_unproven" for _, s, _ in w.states), timeout=90), \
        w.states[-5:] + [live.log("runtime")]
    t0 = next(t for t, s, _ in w.states if s == "lidar_unproven")
    assert live.sim_time_passes(15.0), live.log("mock")
    assert not any(v > 0 for _, v, _ in w.cmds), [c for c in w.cmds if c[1] > 0][:3]
    after = [(s, r) for t, s, r in w.states if t >= t0]
    assert set(after) == {("lidar_unproven", "lidar_unproven")}, set(after)
    late = [c for c in w.cmds if c[0] > t0]
    assert len(late) >= 20 and all(v == 0.0 and om == 0.0 for _, v, om in late)
    gaps = [b[0] - a[0] for a, b in zip(late, late[1:])]
    assert max(gaps) <= 0.25, f"zeros stopped coming: a {max(gaps):.3f} s gap"  # 20 Hz watchdog
    assert w.collisions == 0 and abs(w.mock_status["pose"][0] - 0.5) < 1e-6, w.mock_status


def thin_post_field(seed: int) -> list[tuple[float, float, float]]:
    """40 posts (r 0.075 m) in x 0.6-9.5, y -1.5-1.5 m, >= 0.7 m apart (the robot can pass between
    any two), none within 0.5 m of the goal (10, 0): tests/runtime/test_healthy_lidar.py's field."""
    rng = np.random.default_rng(seed)
    posts: list[tuple[float, float]] = []
    while len(posts) < 40:
        x, y = rng.uniform(0.6, 9.5), rng.uniform(-1.5, 1.5)
        if math.hypot(x - 10.0, y) < 0.5 or any(math.hypot(x - p[0], y - p[1]) < 0.7 for p in posts):
            continue
        posts.append((x, y))
    return [(x, y, 0.075) for x, y in posts]


def test_a_field_of_thin_posts_is_crossed_with_no_rule_acting(live, tmp_path) -> None:
    """A generated 10 m field of thin posts (seed 11), odometry at 20 Hz with 50 ms lag, scans at
    5 Hz from a rotating lidar, driven by the shipped general model: the goal is reached, nothing
    is hit, and no lidar rule nor the progress rule (stuck) acts."""
    if not GENERAL.is_file():
        pytest.skip(f"{GENERAL} not shipped in this checkout")
    world = hall(tmp_path, "post_field", thin_post_field(11), bounds=((-4.0, 14.0), (-4.5, 4.5)))
    live.start(GENERAL, ["--goal=10.0,0.0"], ["--world", str(world), "--start=0.0,0.0,0.0", "--lidar-rotating",
                                              "--odom-lag-ms", "50"])
    assert live.reached((10.0, 0.0), timeout=240), (live.watch.states[-5:], live.acted(), live.log("runtime"))
    acted = live.acted()
    assert not acted & (LIDAR_RULES | {"stuck"}), (acted, live.log("runtime"))
    assert live.watch.collisions == 0
