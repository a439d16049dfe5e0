"""Live on real rclpy (tb3nav[ros]): `tb3nav run --transport ros` as a process on a loopback DDS
graph, driven by a stand-in robot in this process (a RosNode publishing scan/odom/clock) or by
`tb3nav mock-robot --transport ros`. Every wait is on an event with a generous timeout."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from tb3nav.bridge import builders, codec, wire
from tb3nav.bridge.ros_node import RosNode
from tb3nav.core.contract import PolicyContract

REPO = Path(__file__).resolve().parents[2]
STARTUP_S = 90.0  # generous: imports and discovery on a loaded 2-core CI machine
FULL = PolicyContract().actions.linear_m_s


class Robot:
    """A stand-in TurtleBot3 on rclpy: publishes scan (5 Hz) and odom (20 Hz), optionally /clock
    (sim time), records cmd_vel and the runtime's status."""

    def __init__(self, domain: int, namespace: str = "/", stamped: bool = True, reliable_scan: bool = False,
                 sim_time0: float | None = None) -> None:
        self.node = RosNode("test_robot", namespace, domain_id=domain)
        self.cmd_type = codec.TWIST_STAMPED if stamped else codec.TWIST
        self.scan_pub = self.node.create_publisher(
            "scan", codec.LASER_SCAN, wire.TopicQos(reliable=True, depth=5) if reliable_scan else wire.SENSOR_QOS)
        self.odom_pub = self.node.create_publisher("odom", codec.ODOMETRY, wire.RELIABLE_QOS)
        self.goal_pub = self.node.create_publisher("goal_pose", codec.POSE_STAMPED, wire.RELIABLE_QOS)
        self.clock_pub = self.node.create_publisher("/clock", codec.CLOCK, wire.TopicQos(reliable=False, depth=1))
        self.cmd_sub = self.node.create_subscription("cmd_vel", self.cmd_type, wire.RELIABLE_QOS, depth=1000)
        self.status_sub = self.node.create_subscription("tb3nav/status", codec.STRING, wire.RELIABLE_QOS, depth=1000)
        self.sim_time0 = sim_time0
        self.t0 = time.monotonic()
        self.cmds: list[tuple[float, float, float]] = []  # (monotonic s, v, w)
        self.statuses: list[dict] = []
        self.scans = True
        self.ranges = np.full(360, 2.0, dtype=np.float32)
        self._rng = np.random.default_rng(0)
        self._next = {"scan": 0.0, "odom": 0.0}

    def now(self) -> float:
        """The robot's stamp clock: wall time (clocks agree with the runtime) or sim time."""
        if self.sim_time0 is not None:
            return self.sim_time0 + (time.monotonic() - self.t0)
        return time.time()

    def step(self) -> None:
        t = time.monotonic()
        stamp = self.now()
        if self.sim_time0 is not None:
            self.clock_pub.publish(builders.clock(stamp))
        if t >= self._next["odom"]:
            self.odom_pub.publish(builders.odometry(0.0, 0.0, 0.0, 0.0, 0.0, stamp))
            self._next["odom"] = t + 0.05
        if self.scans and t >= self._next["scan"]:
            g = (0.0, 2 * math.pi / 360, 0.12, 3.5)
            noisy = self.ranges + self._rng.normal(0.0, 0.005, 360).astype(np.float32)  # a real lidar's noise
            self.scan_pub.publish(builders.laserscan(noisy, *g, stamp, "base_scan", scan_time=0.2))
            self._next["scan"] = t + 0.2
        for rec in self.node.poll(0.01):
            if rec.topic == self.cmd_sub.topic:
                self.cmds.append((time.monotonic(), *builders.twist_of(rec.msg)))
            elif rec.topic == self.status_sub.topic:
                self.statuses.append(json.loads(rec.msg.data))

    def until(self, pred: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while not pred():
            assert time.monotonic() < end, f"timed out waiting for {what}"
            self.step()

    def drives(self) -> bool:
        return any(v > 0 for _, v, _ in self.cmds)

    def close(self) -> None:
        self.node.close()


class Runtime:
    """`tb3nav run --transport ros` as a child process (log in a file)."""

    def __init__(self, tmp: Path, *args: str, model: str | None = None) -> None:
        self.log_path = tmp / "runtime.log"
        self._log = open(self.log_path, "wb")
        model = model or str(REPO / "models" / "stage1.onnx")
        self.proc = subprocess.Popen([sys.executable, "-m", "tb3nav", "run", "--transport", "ros", "--model", model,
                                      *args], stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            self._log.close()


@pytest.fixture
def live(ros_domain, tmp_path):
    """Start a robot stand-in and a runtime; everything is stopped at the end."""
    made: list = []

    def start(*run_args: str, robot_kw: dict | None = None, model: str | None = None) -> tuple[Robot, Runtime]:
        robot = Robot(ros_domain, **(robot_kw or {}))
        rt = Runtime(tmp_path, *run_args, model=model)
        made.append((robot, rt))
        return robot, rt

    yield start
    for robot, rt in made:
        rt.stop(signal.SIGKILL) if rt.proc.poll() is None else None
        robot.close()


def _last_is_zero(robot: Robot) -> bool:
    return bool(robot.cmds) and robot.cmds[-1][1:] == (0.0, 0.0)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_leaves_a_zero_command(live, sig):
    robot, rt = live("--goal", "3,0")
    robot.until(robot.drives, STARTUP_S, "a forward command")
    robot.until(lambda: "tb3nav: receiving /scan" in rt.log(), 30.0, "the inputs report on rclpy")
    rc = rt.stop(sig)
    robot.until(lambda: _last_is_zero(robot), 10.0, "the final zero command")
    assert rc == 0 and f"stopping ({signal.Signals(sig).name}): zero command" in rt.log()


def test_stale_scans_give_a_zero_command_within_the_timeout(live):
    robot, rt = live("--goal", "3,0")
    robot.until(robot.drives, STARTUP_S, "a forward command")
    robot.scans = False  # the lidar stops; odometry goes on
    n0 = len(robot.statuses)
    robot.until(lambda: any(s["state"] == "stale" for s in robot.statuses[n0:]), 10.0, "a stale status")
    stale = next(s for s in robot.statuses[n0:] if s["state"] == "stale")
    assert stale["command"] == [0.0, 0.0] and "stale_scan" in stale["interventions"]
    age = float(stale["message"].split("scan age ")[1].split(" s")[0])
    # the zero left because the 0.3 s timeout passed, at the first watchdog tick after it (the exact
    # budget, 0.35 s, is unit-tested on the controller; 1 s of slack for a loaded machine)
    assert 0.3 <= age <= 0.3 + 1.0  # printed to the ms
    assert _last_is_zero(robot)
    rt.stop()


@pytest.mark.parametrize("stamped", [True, False])
def test_twist_and_twist_stamped(live, stamped):
    robot, rt = live("--goal", "3,0", "--cmd-vel", "stamped" if stamped else "twist",
                     robot_kw={"stamped": stamped})
    robot.until(robot.drives, STARTUP_S, "a forward command")
    assert max(v for _, v, _ in robot.cmds) == pytest.approx(FULL)
    rt.stop()


def test_namespace_remap(live):
    robot, rt = live("--goal", "3,0", "--ros-args", "-r", "__ns:=/tb3_0", robot_kw={"namespace": "/tb3_0"})
    robot.until(robot.drives, STARTUP_S, "a forward command on /tb3_0/cmd_vel")
    assert robot.cmd_sub.topic == "/tb3_0/cmd_vel" and robot.status_sub.topic == "/tb3_0/tb3nav/status"
    rt.stop()


def test_use_sim_time_with_clock(live):
    robot, rt = live("--goal", "3,0", "--ros-args", "-p", "use_sim_time:=true", robot_kw={"sim_time0": 1000.0})
    robot.until(lambda: any(s["state"] == "driving" for s in robot.statuses), STARTUP_S, "driving on sim time")
    s = next(s for s in robot.statuses if s["state"] == "driving")
    assert 1000.0 <= s["stamp"] < 1000.0 + STARTUP_S + 60  # the node clock is /clock, not wall time
    assert "stamps agree with the node clock" in rt.log()  # sim-time stamps judged against sim time
    rt.stop()


def test_reliable_scan_publisher_still_connects(live):
    robot, rt = live("--goal", "3,0", robot_kw={"reliable_scan": True})
    robot.until(robot.drives, STARTUP_S, "a forward command from reliable scans")
    rt.stop()


def test_params_file_and_overrides(live, tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text("/**/tb3nav:\n  ros__parameters:\n    stale_timeout_s: 0.25\n    max_linear_m_s: 0.1\n"
                      "    goal: '3,0'\n")
    robot, rt = live("--max-linear", "0.12", "--ros-args", "--params-file", str(params))
    robot.until(robot.drives, STARTUP_S, "a forward command")
    assert max(v for _, v, _ in robot.cmds) == pytest.approx(0.12)  # the flag wins over the file
    log = rt.log()
    assert "'stale_timeout_s': 0.25" in log and "'max_linear_m_s': 0.12" in log  # the file's, the flag's
    assert "new goal (3.000, 0.000)" in log  # goal from the file
    rt.stop()


@pytest.mark.parametrize("x,frame,word", [(float("nan"), "odom", "position.x"), (1.0, "map", "'map'")])
def test_malformed_goal_refused_and_nothing_moves(live, x, frame, word):
    robot, rt = live()
    robot.until(lambda: bool(robot.statuses), STARTUP_S, "the runtime's first status")
    robot.until(lambda: robot.goal_pub.subscription_count() > 0, 30.0, "goal_pose matched")
    robot.goal_pub.publish(builders.pose_stamped(x, 1.0, robot.now(), frame))
    robot.until(lambda: "goal refused" in rt.log(), 30.0, "the refusal log line")
    end = time.monotonic() + 1.0  # a second of scans after the refusal: still nothing moves
    robot.until(lambda: time.monotonic() > end, 10.0, "a second of scans")
    assert word in rt.log() and all(v == 0.0 and w == 0.0 for _, v, w in robot.cmds)
    rt.stop()


# ---- the whole loop on DDS: mock robot and runtime, two processes ----------------------------
@pytest.mark.parametrize("stage,goals", [(1, 3), (2, 5)])
def test_goals_reached_over_dds(ros_domain, tmp_path, stage, goals):
    from tb3nav.bridge.demo import DemoConfig, run_demo

    # lockstep up to 1 s: the simulation waits for the answer to each scan, so the outcome does not
    # depend on how loaded the machine is (the latency itself is measured, not asserted)
    res = run_demo(DemoConfig(stage=stage, goals=goals, rate_factor=2.0, out_dir=str(tmp_path), transport="ros",
                              png=False, lockstep_ms=1000.0), say=print)
    s = res.summary()
    print(f"DDS stage {stage}: {s['reached']}/{s['goals']} reached, scan->cmd_vel at the mock robot "
          f"{res.mock_status.get('scan_to_cmd_ms') if res.mock_status else None}")
    assert res.reached == goals and res.runtime_alive, s
