"""ControlLoop: the loop both transports run (publishing, heartbeat, errors -> zero, shutdown)."""

from __future__ import annotations

import json
import logging

import pytest

from tb3nav.runtime.controller import Controller, ControllerConfig
from tb3nav.runtime.loop import ControlLoop, LoopIO
from tb3nav.runtime.messages import MessageClasses
from tb3nav.runtime.safety import SafetyConfig


class Pub:
    """Records what is published."""

    def __init__(self) -> None:
        self.msgs: list = []

    def publish(self, msg) -> None:
        self.msgs.append(msg)


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def rig(fake_policy, ros_msgs):
    clock = Clock()
    io = LoopIO(cmd_pub=Pub(), status_pub=Pub(), classes=MessageClasses.from_typestore(ros_msgs.ts))
    ctl = Controller(fake_policy(), ControllerConfig(safety=SafetyConfig(stale_timeout_s=0.5)))
    loop = ControlLoop(ctl, io, now=clock, stamp_now=lambda: 1234.5, log=logging.getLogger("tb3nav.test"))
    return loop, io, clock, ros_msgs


def statuses(io: LoopIO) -> list[dict]:
    return [json.loads(m.data) for m in io.status_pub.msgs]


def test_scan_answers_with_command_and_status(rig):
    loop, io, clock, m = rig
    loop.set_goal_arg("2.0,0.0", "odom")
    loop.on_odom(m.odometry(0.0, 0.0, 0.0, t=clock.t))
    loop.on_scan(m.laserscan([2.0] * 360, t=clock.t), received_s=0.0)
    cmd = io.cmd_pub.msgs[-1]
    assert cmd.twist.linear.x > 0 and cmd.header.stamp.sec == 1234 and cmd.header.frame_id == "base_footprint"
    assert statuses(io)[-1]["state"] == "driving"
    s = loop.stats()
    assert s["commands_sent"] == 1 and s["zeros_sent"] == 0 and s["scan_to_cmd_us"]["n"] == 1


def test_heartbeat_only_when_nothing_was_published(rig):
    loop, io, clock, m = rig
    loop.heartbeat()  # nothing published yet: the idle status goes out
    assert len(io.status_pub.msgs) == 1 and statuses(io)[-1]["state"] == "idle"
    loop.set_goal_arg("2.0,0.0", "odom")
    loop.on_odom(m.odometry(0.0, 0.0, 0.0, t=clock.t))
    loop.on_scan(m.laserscan([2.0] * 360, t=clock.t))
    n = len(io.status_pub.msgs)
    loop.heartbeat()  # a status went out since the last heartbeat: none now
    assert len(io.status_pub.msgs) == n
    loop.heartbeat()
    assert len(io.status_pub.msgs) == n + 1


def test_watchdog_zero_when_input_goes_stale(rig):
    loop, io, clock, m = rig
    loop.set_goal_arg("2.0,0.0", "odom")
    loop.on_odom(m.odometry(0.0, 0.0, 0.0, t=clock.t))
    loop.on_scan(m.laserscan([2.0] * 360, t=clock.t))
    clock.t += 1.0
    loop.watchdog()
    assert io.cmd_pub.msgs[-1].twist.linear.x == 0.0 and statuses(io)[-1]["state"] == "stale"


def test_callback_error_publishes_a_zero(rig, monkeypatch):
    loop, io, clock, m = rig

    def boom(*_a, **_k):
        raise RuntimeError("broken")

    monkeypatch.setattr(loop.controller, "handle_odometry", boom)
    loop.on_odom(m.odometry(0.0, 0.0, 0.0, t=clock.t))  # does not raise
    cmd = io.cmd_pub.msgs[-1]
    assert (cmd.twist.linear.x, cmd.twist.angular.z) == (0.0, 0.0) and loop.stats()["zeros_sent"] == 1


def test_shutdown_is_a_final_zero_and_later_input_is_ignored(rig):
    loop, io, clock, m = rig
    loop.set_goal_arg("2.0,0.0", "odom")
    loop.on_odom(m.odometry(0.0, 0.0, 0.0, t=clock.t))
    loop.on_scan(m.laserscan([2.0] * 360, t=clock.t))
    loop.shutdown("SIGTERM")
    assert io.cmd_pub.msgs[-1].twist.linear.x == 0.0 and statuses(io)[-1]["state"] == "stopped"
    n = len(io.cmd_pub.msgs)
    loop.on_scan(m.laserscan([2.0] * 360, t=clock.t + 0.2))
    assert len(io.cmd_pub.msgs) == n


def test_twist_when_not_stamped(fake_policy, ros_msgs):
    io = LoopIO(cmd_pub=Pub(), status_pub=Pub(), classes=MessageClasses.from_typestore(ros_msgs.ts), stamped=False)
    loop = ControlLoop(Controller(fake_policy()), io, now=lambda: 0.0, stamp_now=lambda: 0.0,
                       log=logging.getLogger("tb3nav.test"))
    loop.publish_zero("test")
    assert type(io.cmd_pub.msgs[-1]).__name__.endswith("Twist") and not hasattr(io.cmd_pub.msgs[-1], "header")
