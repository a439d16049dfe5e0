"""A simulated TurtleBot3 behind the real ROS 2 topics over Zenoh (like a Jazzy bringup).

One robot of :class:`tb3nav.sim.batch_sim.BatchSim` (world = odom frame), driven by the commands
it receives, publishing what a TurtleBot3 publishes: ``scan`` (LDS-01 or LDS-02 like their
drivers), ``odom`` (20 Hz), ``/tf``, ``/tf_static``, ``/clock`` and the ground truth
``mock_robot/status``; it holds the last ``cmd_vel`` with no timeout (OpenCR). The topic table,
the rotating lidar's stamps and the tf notes: docs/bridge.md, "Module notes". Time: physics
steps of ``physics_dt_s`` sim s, paced at ``rate_factor`` x real time; stamps are sim time."""

from __future__ import annotations

import gc
import json
import math
import threading
import time
from collections import deque
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from tb3nav.bridge import builders, codec, wire

LIDARS = ("lds01", "lds02")
# The fixed joints of turtlebot3_description (urdf/turtlebot3_<model>.urdf): (parent, child,
# (x, y, z) m), no rotation. base_footprint is on the floor under the wheel axle centre.
STATIC_FRAMES: dict[str, tuple[tuple[str, str, tuple[float, float, float]], ...]] = {
    "burger": (("base_footprint", "base_link", (0.0, 0.0, 0.010)), ("base_link", "base_scan", (-0.032, 0.0, 0.172))),
    "waffle": (("base_footprint", "base_link", (0.0, 0.0, 0.010)), ("base_link", "base_scan", (-0.064, 0.0, 0.122))),
    "waffle_pi": (("base_footprint", "base_link", (0.0, 0.0, 0.010)),
                  ("base_link", "base_scan", (-0.064, 0.0, 0.122))),
}
TF_QOS = wire.TopicQos(reliable=True, depth=100)
TF_STATIC_QOS = wire.TopicQos(reliable=True, depth=1, transient_local=True)
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class MockRobotConfig:
    """The mock robot's parameters (sim s, Hz, m; map = odom frame).

    The world (``stage`` / ``variant`` / ``world_yaml``, a map YAML winning) and ``start`` pose;
    ``rate_factor`` (sim s per wall s), ``lidar``, ``cmd_vel``, ``robot_model``; the publication rates;
    ``physics_dt_s``; ``lidar_noise_sigma_m`` (0: noiseless); ``lockstep_s`` (hold the sim clock this
    long for the cmd_vel answering a scan, 0 = off); ``faults`` (``KIND@T``); ``stamp_clock`` (``sim`` |
    ``monotonic``); ``lidar_rotating``; ``odom_lag_s``. Each in full: docs/bridge.md, "Module notes"."""

    stage: int = 1
    variant: str = "ros1"
    world_yaml: str | None = None
    rate_factor: float = 1.0
    lidar: str = "lds01"
    cmd_vel: str = "stamped"
    robot_model: str = "burger"
    seed: int = 0
    scan_hz: float = 5.0
    odom_hz: float = 20.0
    clock_hz: float = 20.0
    status_hz: float = 2.0
    physics_dt_s: float = 0.01
    lidar_noise_sigma_m: float = 0.01
    lockstep_s: float = 0.02
    start: tuple[float, float, float] | None = None
    tf_static_period_s: float = 1.0
    faults: tuple[str, ...] = ()
    stamp_clock: str = "sim"
    lidar_rotating: bool = False
    odom_lag_s: float = 0.0

    def __post_init__(self) -> None:
        if self.start is not None and (len(self.start) != 3 or not all(math.isfinite(float(v)) for v in self.start)):
            raise ValueError(f"start: expected finite (x, y, yaw), got {self.start!r}")
        if not (math.isfinite(self.rate_factor) and self.rate_factor > 0):
            raise ValueError(f"rate_factor: must be > 0, got {self.rate_factor}")
        if self.lidar not in LIDARS:
            raise ValueError(f"lidar: {self.lidar!r} is not one of {LIDARS}")
        if self.cmd_vel not in ("stamped", "twist"):
            raise ValueError(f"cmd_vel: {self.cmd_vel!r} is not 'stamped' or 'twist'")
        from tb3nav.sim.faults import SensorFault

        for spec in self.faults:
            SensorFault.parse(spec)
        if self.stamp_clock not in ("sim", "monotonic"):
            raise ValueError(f"stamp_clock: {self.stamp_clock!r} is not 'sim' or 'monotonic'")
        if not (math.isfinite(self.lockstep_s) and self.lockstep_s >= 0):
            raise ValueError(f"lockstep_s: must be >= 0, got {self.lockstep_s}")
        if not (math.isfinite(self.lidar_noise_sigma_m) and self.lidar_noise_sigma_m >= 0):
            raise ValueError(f"lidar_noise_sigma_m: must be >= 0 m, got {self.lidar_noise_sigma_m}")
        if not (math.isfinite(self.odom_lag_s) and 0.0 <= self.odom_lag_s <= 1.0):
            raise ValueError(f"odom_lag_s: must be in [0, 1] s, got {self.odom_lag_s}")
        if self.robot_model not in STATIC_FRAMES:
            raise ValueError(f"robot_model: {self.robot_model!r} is not one of {sorted(STATIC_FRAMES)}")
        for name in ("scan_hz", "odom_hz", "clock_hz", "status_hz", "physics_dt_s", "tf_static_period_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be > 0, got {v}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def firmware_command(v: float, w: float, max_v: float, max_w: float) -> tuple[float, float]:
    """What the TurtleBot3 firmware does with a cmd_vel: non-finite -> 0, truncate to 0.01, clamp."""
    out = []
    for x, lim in ((v, max_v), (w, max_w)):
        x = float(x)
        if not math.isfinite(x):
            x = 0.0
        x = math.trunc(round(x * 100.0, 6)) / 100.0
        out.append(min(max(x, -lim), lim))
    return out[0], out[1]


class MockRobot:
    """The simulated robot on a :class:`tb3nav.bridge.zenoh_node.ZenohNode` (see the module doc)."""

    def __init__(self, node: Any, config: MockRobotConfig | None = None):
        from tb3nav.core.contract import PolicyContract
        from tb3nav.sim.sim_config import SimConfig
        from tb3nav.sim.batch_sim import BatchSim
        from tb3nav.sim.nav2map import load_nav2_map
        from tb3nav.sim.worlds import stage_world

        self.config = cfg = config or MockRobotConfig()
        self.node = node
        self.world = load_nav2_map(cfg.world_yaml) if cfg.world_yaml else stage_world(cfg.stage, cfg.variant)
        self.contract = PolicyContract(robot_model=cfg.robot_model)
        sim_cfg = SimConfig(stage=cfg.stage, variant=cfg.variant, contract=self.contract,
                            lidar_noise_sigma_m=cfg.lidar_noise_sigma_m, kernel_dispatch="serial",
                            lidar_rotating=cfg.lidar_rotating, lidar_scan_time_s=1.0 / cfg.scan_hz,
                            odom_lag_s=cfg.odom_lag_s)
        # the motion record covers a revolution plus the lag: one segment per physics step (two in contact)
        record = int(math.ceil(2.0 * (1.0 / cfg.scan_hz + cfg.odom_lag_s) / cfg.physics_dt_s)) + 8
        self.sim = BatchSim(self.world, 1, sim_cfg, seed=cfg.seed, motion_record=record)
        if cfg.world_yaml:  # the world file's movers start at their first waypoint (world clock = sim time)
            self.sim.t[0] = 0.0
        if cfg.start is not None:
            self._place(*cfg.start)
        self.rng = np.random.default_rng(cfg.seed + 1)
        from tb3nav.sim.faults import FaultInjector, SensorFault

        self.faults = FaultInjector([SensorFault.parse(f) for f in cfg.faults])
        robot = self.contract.robot
        self.max_v, self.max_w = float(robot["max_linear_m_s"]), float(robot["max_angular_rad_s"])
        self.goal_tolerance_m = float(self.contract.goal_tolerance_m)
        # topics
        self.scan_pub = node.create_publisher("scan", codec.LASER_SCAN, wire.SENSOR_QOS)
        self.odom_pub = node.create_publisher("odom", codec.ODOMETRY, wire.RELIABLE_QOS)
        self.status_pub = node.create_publisher("mock_robot/status", codec.STRING, wire.RELIABLE_QOS)
        self.clock_pub = node.create_publisher("/clock", codec.CLOCK, wire.TopicQos(reliable=False, depth=1))
        self.notes: list[str] = []
        try:
            self.tf_pub = node.create_publisher("/tf", codec.TF_MESSAGE, TF_QOS)
            self.tf_static_pub = node.create_publisher("/tf_static", codec.TF_MESSAGE, TF_STATIC_QOS)
        except ValueError as exc:  # rclpy without tf2_msgs
            self.tf_pub = self.tf_static_pub = None
            self.notes.append(f"/tf and /tf_static not published: {exc}")
        cmd_type = codec.TWIST_STAMPED if cfg.cmd_vel == "stamped" else codec.TWIST
        self.cmd_sub = node.create_subscription("cmd_vel", cmd_type, wire.RELIABLE_QOS)
        self.goal_sub = node.create_subscription("goal_pose", codec.POSE_STAMPED, wire.RELIABLE_QOS)
        # state (sim time s, odom frame)
        self.t = 0.0
        self.v = 0.0
        self.w = 0.0
        self.commands_received = 0
        self.scans_published = 0
        self.collisions = 0
        self.in_contact = False
        self.goal: tuple[float, float] | None = None
        self.goal_id = 0
        self.goal_set_t = 0.0
        self.goal_reached = False
        self.goals_reached = 0
        self.goal_collisions = 0
        self.path: list[tuple[float, float, float]] = [self.pose()]
        self.events: list[dict[str, Any]] = []
        self._pending_events: list[dict[str, Any]] = []
        self._next = {"scan": 0.0, "odom": 0.0, "clock": 0.0, "status": 0.0, "tf_static": 0.0}
        self._wall0: float | None = None
        self._cmds_at_last_scan = 0
        self.lockstep_waits = 0
        self.lockstep_timeouts = 0
        self.last_cmd_wall: float | None = None
        # scan -> cmd_vel latency (wall s): from publishing a scan to receiving the next command
        self._scan_sent_wall: float | None = None
        self.scan_to_cmd_s: deque[float] = deque(maxlen=100_000)

    # ---- state ---------------------------------------------------------------------
    def _place(self, x: float, y: float, yaw: float) -> None:
        """Put the robot at (x, y, yaw) (world frame); ValueError if it would touch an obstacle."""
        clear = float(self.sim.arrays.clearance([x], [y], float(self.sim.t[0]), grid_max_r=1.0)[0])
        if clear <= self.sim.radius_m:
            raise ValueError(f"start ({x}, {y}): {clear:.3f} m from an obstacle in {self.world.name}, less than the "
                             f"robot radius {self.sim.radius_m} m")
        self.sim.x[0], self.sim.y[0], self.sim.yaw[0] = float(x), float(y), float(yaw)
        self.sim.path_length[0] = 0.0

    def pose(self) -> tuple[float, float, float]:
        return float(self.sim.x[0]), float(self.sim.y[0]), float(self.sim.yaw[0])

    def odom_sample(self) -> tuple[float, float, float, float, float]:
        """(x, y, yaw, v, w) the odometry published now reports: the true pose and command of
        ``odom_lag_s`` ago (odom frame; m, rad, m/s, rad/s)."""
        if self.config.odom_lag_s <= 0:
            return (*self.pose(), self.v, self.w)
        x, y, yaw, v, w = self.sim.past_poses([self.config.odom_lag_s])[0, 0]
        return float(x), float(y), float(yaw), float(v), float(w)

    def achieved_rate_factor(self) -> float | None:
        if self._wall0 is None:
            return None
        wall = time.monotonic() - self._wall0
        return self.t / wall if wall > 0 else None

    # ---- inputs --------------------------------------------------------------------
    def _handle_inputs(self, timeout: float = 0.0) -> None:
        for rec in self.node.poll(timeout):
            if rec.topic == self.cmd_sub.topic:
                v, w = builders.twist_of(rec.msg)
                self.v, self.w = firmware_command(v, w, self.max_v, self.max_w)
                self.commands_received += 1
                self.last_cmd_wall = time.monotonic()
                if self._scan_sent_wall is not None:
                    rx = getattr(rec, "recv_monotonic_s", None) or self.last_cmd_wall
                    self.scan_to_cmd_s.append(max(0.0, rx - self._scan_sent_wall))
                    self._scan_sent_wall = None
            elif rec.topic == self.goal_sub.topic:
                p = rec.msg.pose.position
                gx, gy = float(p.x), float(p.y)
                if not (math.isfinite(gx) and math.isfinite(gy)):
                    continue
                self.goal = (gx, gy)
                self.goal_id += 1
                self.goal_set_t = self.t
                self.goal_reached = False
                self.sim.set_goal([0], gx, gy)
                self._event("goal_set", goal=[gx, gy])

    def _event(self, kind: str, **fields: Any) -> None:
        ev = {"type": kind, "t": round(self.t, 4), "goal_id": self.goal_id, **fields}
        self.events.append(ev)
        self._pending_events.append(ev)

    # ---- outputs -------------------------------------------------------------------
    def _stamp(self, ago_s: float = 0.0) -> float:
        """The header stamp (s) of a scan or odometry message of ``ago_s`` sim s before now: sim
        time, or this machine's monotonic clock (``ago_s`` / rate_factor wall s before now)."""
        if self.config.stamp_clock == "monotonic":
            return time.monotonic() - ago_s / self.config.rate_factor
        return self.t - ago_s

    def _scan_timing(self, n: int) -> tuple[float, float, float]:
        """(stamp, time_increment, scan_time) of a scan of n rays sensed now (stamp clock units)."""
        period = 1.0 / self.config.scan_hz
        if not self.config.lidar_rotating:  # every ray at the stamp: no timing claimed (the runtime reads
            return self._stamp(), 0.0, 0.0  # a scan_time or time_increment as rays spread over a revolution)
        wall = self.config.rate_factor if self.config.stamp_clock == "monotonic" else 1.0
        return self._stamp(period), period / n / wall, period / wall

    def make_scan(self) -> Any:
        cfg = self.config
        if cfg.lidar == "lds01":
            g = self.sim.geometry
            stamp, dt_ray, scan_time = self._scan_timing(g.num_ranges)
            ranges, stamp = self.faults.scan(self.sim.scan()[0], stamp, self.t)
            intensities = np.where(ranges > 0, np.float32(100.0), np.float32(0.0))
            return builders.laserscan(ranges, g.angle_min, g.angle_increment, g.range_min, g.range_max,
                                      stamp, "base_scan", scan_time=scan_time, intensities=intensities,
                                      time_increment=dt_ray)
        # LDS-02 (ld08_driver): the count and the end angles vary from scan to scan.
        n = int(self.rng.integers(378, 393))
        amin = float(self.rng.normal(0.0, 0.004))
        amax = TWO_PI + float(self.rng.normal(0.0, 0.004))
        inc = (amax - amin) / (n - 1)
        angles = amin + inc * np.arange(n)
        ranges = self.sim.scan(angles, range_min=0.16, range_max=8.0)[0].astype(np.float32)
        intensities = np.where(ranges > 0, np.float32(200.0), np.float32(0.0))
        ranges[ranges == 0.0] = np.nan
        stamp, dt_ray, scan_time = self._scan_timing(n)
        ranges, stamp = self.faults.scan(ranges, stamp, self.t, no_return=np.nan)
        if ranges.size != n:  # a frozen LDS-02 scan keeps the geometry it had
            n = ranges.size
            inc = (amax - amin) / (n - 1)
            dt_ray = scan_time / n if dt_ray else 0.0
        return builders.laserscan(ranges, amin, inc, 0.0, 100.0, stamp, "base_scan",
                                  scan_time=scan_time, intensities=intensities, time_increment=dt_ray)

    def static_transforms(self) -> Any:
        """The TFMessage of /tf_static: :data:`STATIC_FRAMES` of the robot model, stamped now."""
        return builders.tf_message([builders.transform_stamped(parent, child, *xyz, 0.0, self._stamp())
                                    for parent, child, xyz in STATIC_FRAMES[self.config.robot_model]])

    def status_dict(self) -> dict[str, Any]:
        x, y, yaw = self.pose()
        return {
            "t": round(self.t, 4), "pose": [x, y, yaw], "cmd": [self.v, self.w],
            "goal": None if self.goal is None else list(self.goal), "goal_id": self.goal_id,
            "goal_reached": self.goal_reached, "goals_reached": self.goals_reached,
            "collisions": self.collisions, "in_contact": self.in_contact,
            "commands_received": self.commands_received, "scans_published": self.scans_published,
            "rate_factor": self.config.rate_factor, "achieved_rate_factor": self.achieved_rate_factor(),
            "lockstep_waits": self.lockstep_waits, "lockstep_timeouts": self.lockstep_timeouts,
            "scan_to_cmd_ms": self.latency_summary_ms(),
            "events": list(self._pending_events),
        }

    def latency_summary_ms(self) -> dict[str, float | int | None]:
        """scan -> cmd_vel latency measured here (wall ms): count, p50, p99, max."""
        n = len(self.scan_to_cmd_s)
        if n == 0:
            return {"n": 0, "p50": None, "p99": None, "max": None}
        ms = np.asarray(self.scan_to_cmd_s, dtype=np.float64) * 1e3
        return {"n": n, "p50": round(float(np.percentile(ms, 50)), 3),
                "p99": round(float(np.percentile(ms, 99)), 3), "max": round(float(ms.max()), 3)}

    def _publish_status(self) -> None:
        self.status_pub.publish(builders.string(json.dumps(self.status_dict(), allow_nan=False)))
        self._pending_events.clear()

    def _due(self, name: str, hz: float) -> bool:
        if self.t + 1e-9 >= self._next[name]:
            self._next[name] += 1.0 / hz
            if self._next[name] <= self.t:  # fell behind: do not burst
                self._next[name] = self.t + 1.0 / hz
            return True
        return False

    # ---- stepping ------------------------------------------------------------------
    def step(self) -> None:
        """One physics step: read commands/goals, move, publish what is due."""
        cfg = self.config
        self._handle_inputs()
        collided = bool(self.sim.step_velocity(self.v, self.w, cfg.physics_dt_s)[0])
        if collided and self.w != 0.0:
            # In contact the simulator stops the whole motion; a real TurtleBot3 can still turn
            # in place (its wheels slip on the forward part), so apply the rotation alone.
            self.sim.step_velocity(0.0, self.w, cfg.physics_dt_s)
        self.t += cfg.physics_dt_s
        if collided and not self.in_contact:
            self.collisions += 1
            if self.goal is not None and not self.goal_reached:
                self.goal_collisions += 1
            self._event("collision", pose=list(self.pose()))
        self.in_contact = collided
        x, y, yaw = self.pose()
        if self.goal is not None and not self.goal_reached:
            if math.hypot(self.goal[0] - x, self.goal[1] - y) <= self.goal_tolerance_m:
                self.goal_reached = True
                self.goals_reached += 1
                self._event("reached", goal=list(self.goal), time_s=round(self.t - self.goal_set_t, 3))
        if self._due("odom", cfg.odom_hz):
            ox, oy, oyaw, ov, ow = self.odom_sample()
            ox, oy, oyaw, ov, ow = self.faults.odom(self.t, ox, oy, oyaw, ov, ow)
            stamp = self._stamp(cfg.odom_lag_s)
            self.odom_pub.publish(builders.odometry(ox, oy, oyaw, ov, ow, stamp))
            if self.tf_pub is not None:  # as turtlebot3_node: the transform of the odometry it publishes
                self.tf_pub.publish(builders.tf_message([
                    builders.transform_stamped("odom", "base_footprint", ox, oy, 0.0, oyaw, stamp)]))
            self.path.append((x, y, yaw))
        if self.tf_static_pub is not None and self._due("tf_static", 1.0 / cfg.tf_static_period_s):
            self.tf_static_pub.publish(self.static_transforms())
        if self._due("clock", cfg.clock_hz):
            self.clock_pub.publish(builders.clock(self.t))
        if self._due("scan", cfg.scan_hz):
            answering = self.commands_received > self._cmds_at_last_scan
            self._cmds_at_last_scan = self.commands_received
            scan = self.make_scan()
            self._scan_sent_wall = time.monotonic()
            self.scan_pub.publish(scan)
            self.scans_published += 1
            if answering and cfg.lockstep_s > 0:
                self._await_command(cfg.lockstep_s)
        for kind in self.faults.newly_started(self.t):
            self._event("fault", fault=kind)
        if self._pending_events or self._due("status", cfg.status_hz):
            self._publish_status()

    def _await_command(self, limit_s: float) -> None:
        """Hold the sim clock until a cmd_vel arrives (at most ``limit_s`` wall s)."""
        n0 = self.commands_received
        end = time.monotonic() + limit_s
        while self.commands_received == n0:
            left = end - time.monotonic()
            if left <= 0:
                self.lockstep_timeouts += 1
                return
            self._handle_inputs(left)
        self.lockstep_waits += 1

    def serve(self, stop: threading.Event, max_sim_time_s: float | None = None) -> dict[str, Any]:
        """:meth:`run` as a long-lived process does it; returns the exit summary (status and node stats)."""
        gc.collect()
        gc.freeze()  # long-lived state out of the collector's reach: no multi-ms pauses in the loop
        self.run(stop, max_sim_time_s)
        summary = {k: v for k, v in self.status_dict().items() if k != "events"}
        return {"mock_robot": summary, "stats": self.node.stats()}

    def run(self, stop: threading.Event, max_sim_time_s: float | None = None) -> None:
        """Step paced at ``rate_factor`` x real time until ``stop`` is set (or the time limit)."""
        self._wall0 = pace0 = time.monotonic()
        t0 = self.t
        while not stop.is_set():
            if max_sim_time_s is not None and self.t >= max_sim_time_s:
                break
            self.step()
            target = pace0 + (self.t - t0) / self.config.rate_factor
            delay = target - time.monotonic()
            if delay > 0:
                stop.wait(delay)
            elif delay < -0.5:  # far behind (CPU contention): do not try to catch up
                pace0 = time.monotonic() - (self.t - t0) / self.config.rate_factor
