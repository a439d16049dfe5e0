"""The rclpy node's wiring against a stand-in rclpy (rclpy is not installable here).

This checks the adapter code path (parameters, topics, QoS choices, callbacks -> controller ->
publishers, watchdog, shutdown zero) with a minimal fake of the rclpy API the node uses; message
objects are rosbags' (same fields as rclpy's). The real node is tested in test_node.py where
ROS 2 exists.
"""

from __future__ import annotations

import json
import math
import sys
import types

import numpy as np
import pytest

from tb3nav.runtime import node


class FakeClock:
    t = 100.0

    def __init__(self, clock_type=None):
        self.clock_type = clock_type

    def now(self):
        return types.SimpleNamespace(nanoseconds=int(FakeClock.t * 1e9))


class FakeParam:
    def __init__(self, name, type_=None, value=None):
        self.name, self.value = name, value


class FakeLogger:
    def __init__(self):
        self.lines = []

    def info(self, m):
        self.lines.append(("info", m))

    def warning(self, m):
        self.lines.append(("warning", m))

    def error(self, m):
        self.lines.append(("error", m))


class FakePublisher:
    def __init__(self, msg_type, topic, qos):
        self.msg_type, self.topic, self.qos, self.sent = msg_type, topic, qos, []

    def publish(self, msg):
        self.sent.append(msg)

    def wait_for_all_acked(self, timeout):
        return True


class FakeNode:
    def __init__(self, name, parameter_overrides=None):
        self.name = name
        self._overrides = {p.name: p.value for p in parameter_overrides or []}
        self._params, self.pubs, self.subs, self.timers = {}, {}, {}, []
        self._logger = FakeLogger()
        self._clock = FakeClock()

    def declare_parameter(self, name, value=None, descriptor=None):
        assert descriptor is not None and descriptor.dynamic_typing
        self._params[name] = self._overrides.get(name, value)

    def get_parameter(self, name):
        return types.SimpleNamespace(value=self._params[name])

    def create_publisher(self, msg_type, topic, qos):
        self.pubs[topic] = FakePublisher(msg_type, topic, qos)
        return self.pubs[topic]

    def create_subscription(self, msg_type, topic, cb, qos):
        self.subs[topic] = (msg_type, cb, qos)

    def create_timer(self, period, cb, clock=None):
        self.timers.append((period, cb, clock))

    def get_clock(self):
        return self._clock

    def get_logger(self):
        return self._logger

    def destroy_node(self):
        pass


@pytest.fixture
def fake_rclpy(monkeypatch, ros_msgs):
    T = ros_msgs.T
    mods = {}

    def mod(name, **attrs):
        m = types.ModuleType(name)
        m.__dict__.update(attrs)
        mods[name] = m
        return m

    qos_sensor = types.SimpleNamespace(name="sensor_data", reliability="BEST_EFFORT", depth=5)
    mod("rclpy")
    mod("rclpy.node", Node=FakeNode)
    mod("rclpy.clock", Clock=FakeClock, ClockType=types.SimpleNamespace(STEADY_TIME="steady"))
    mod("rclpy.duration", Duration=lambda seconds: seconds)
    mod("rclpy.parameter", Parameter=FakeParam)
    mod("rclpy.qos", HistoryPolicy=types.SimpleNamespace(KEEP_LAST="KEEP_LAST"),
        ReliabilityPolicy=types.SimpleNamespace(RELIABLE="RELIABLE"),
        QoSProfile=lambda **kw: types.SimpleNamespace(**kw), qos_profile_sensor_data=qos_sensor)
    mod("rcl_interfaces")
    mod("rcl_interfaces.msg", ParameterDescriptor=lambda dynamic_typing=False: types.SimpleNamespace(
        dynamic_typing=dynamic_typing))
    for pkg, names in (("geometry_msgs", ("PoseStamped", "Twist", "TwistStamped", "Vector3", "Pose", "Point",
                                          "Quaternion")),
                       ("nav_msgs", ("Odometry", "Path")), ("sensor_msgs", ("LaserScan",)),
                       ("std_msgs", ("String", "Header")), ("builtin_interfaces", ("Time",))):
        mod(pkg)
        mod(f"{pkg}.msg", **{n: T[f"{pkg}/msg/{n}"] for n in names})
    for name, m in mods.items():
        monkeypatch.setitem(sys.modules, name, m)
    return T


def test_node_wiring_drive_stale_shutdown(fake_rclpy, fake_policy, ros_msgs):
    n = node._make_node(fake_policy(), {"goal": "1.0,0.0", "stale_timeout_s": 0.5})
    assert set(n.subs) == {"scan", "odom", "goal_pose", "plan"}  # plan: a Nav2 global path to follow
    assert n.subs["scan"][2].name == "sensor_data"  # best effort, keep last 5
    assert n.subs["odom"][2].reliability == "RELIABLE" and n.subs["odom"][2].depth == 10
    assert set(n.pubs) == {"cmd_vel", "~/status"}
    cmd = n.pubs["cmd_vel"]
    assert cmd.msg_type is fake_rclpy["geometry_msgs/msg/TwistStamped"] and cmd.qos.depth == 10
    assert {p for p, _, _ in n.timers} == {0.1, 1.0} and all(c.clock_type == "steady" for _, _, c in n.timers)

    FakeClock.t = 100.0
    n.subs["odom"][1](ros_msgs.odometry(0.0, 0.0, 0.0, t=100.0))
    n.subs["scan"][1](ros_msgs.laserscan(np.full(360, 2.0), t=100.0))
    last = cmd.sent[-1]
    assert last.twist.linear.x > 0 and last.header.frame_id == "base_footprint"
    assert last.header.stamp.sec == 100
    status = json.loads(n.pubs["~/status"].sent[-1].data)
    assert status["state"] == "driving" and status["goal"] == [1.0, 0.0]

    watchdog = next(cb for p, cb, _ in n.timers if p == 0.1)
    FakeClock.t = 100.3
    watchdog()
    assert cmd.sent[-1].twist.linear.x > 0  # fresh: the watchdog says nothing
    FakeClock.t = 101.0
    watchdog()
    assert cmd.sent[-1].twist.linear.x == 0.0 and json.loads(n.pubs["~/status"].sent[-1].data)["state"] == "stale"

    n.subs["goal_pose"][1](ros_msgs.pose_stamped(2.0, 0.0, frame="map"))
    assert cmd.sent[-1].twist.linear.x == 0.0
    assert any("goal refused" in m for _, m in n.get_logger().lines)

    n.shutdown_zero("SIGINT")
    assert cmd.sent[-1].twist.linear.x == 0.0 and cmd.sent[-1].twist.angular.z == 0.0
    assert json.loads(n.pubs["~/status"].sent[-1].data)["state"] == "stopped"


def test_node_twist_parameter_and_callback_errors(fake_rclpy, fake_policy, ros_msgs):
    n = node._make_node(fake_policy(), {"cmd_vel_stamped": False, "robot_model": "waffle"})
    cmd = n.pubs["cmd_vel"]
    assert cmd.msg_type is fake_rclpy["geometry_msgs/msg/Twist"]
    assert n.controller.robot_model == "waffle"
    FakeClock.t = 5.0
    n.subs["scan"][1](object())  # garbage message: zero command, no exception
    assert cmd.sent[-1].linear.x == 0.0 and cmd.sent[-1].angular.z == 0.0
    n._publish = lambda out: (_ for _ in ()).throw(RuntimeError("publisher broke"))  # noqa: SLF001
    n.subs["scan"][1](ros_msgs.laserscan(np.full(360, 2.0), t=5.1))  # must not raise
    assert any("callback error" in m for lvl, m in n.get_logger().lines if lvl == "error")
    heartbeat = next(cb for p, cb, _ in n.timers if p == 1.0)
    before = len(n.pubs["~/status"].sent)
    n._published_since_heartbeat = False  # noqa: SLF001
    heartbeat()
    assert len(n.pubs["~/status"].sent) == before + 1
    assert not math.isnan(json.loads(n.pubs["~/status"].sent[-1].data)["counters"]["scans"])


@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT", "error"])
def test_run_publishes_zero_on_signal_or_error(fake_rclpy, fake_policy, monkeypatch, how):
    import os
    import signal

    rclpy = sys.modules["rclpy"]
    state = {"ok": True, "spins": 0, "init_args": None}
    rclpy.init = lambda args=None, signal_handler_options=None: state.update(init_args=args)
    rclpy.ok = lambda: state["ok"]

    def spin_once(n, timeout_sec=None):
        state["spins"] += 1
        if state["spins"] == 3:
            if how == "error":
                raise RuntimeError("executor failed")
            os.kill(os.getpid(), getattr(signal, how))

    rclpy.spin_once = spin_once
    rclpy.shutdown = lambda: state.update(ok=False)
    monkeypatch.setitem(sys.modules, "rclpy.signals", types.SimpleNamespace(SignalHandlerOptions=types.SimpleNamespace(NO="no")))
    made = []
    real = node._make_node
    monkeypatch.setattr(node, "_make_node", lambda p, o: made.append(real(p, o)) or made[-1])
    before = signal.getsignal(signal.SIGINT)
    rc = node.run(fake_policy(), {"goal": "1,1"}, ["-r", "__ns:=/tb3_0"])
    assert rc == (1 if how == "error" else 0)
    assert state["init_args"] == ["tb3nav", "--ros-args", "-r", "__ns:=/tb3_0"] and state["ok"] is False
    sent = made[0].pubs["cmd_vel"].sent
    assert sent and sent[-1].twist.linear.x == 0.0 and sent[-1].twist.angular.z == 0.0
    assert json.loads(made[0].pubs["~/status"].sent[-1].data)["state"] == "stopped"
    assert signal.getsignal(signal.SIGINT) is before  # handlers restored
