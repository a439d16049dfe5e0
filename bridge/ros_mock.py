"""``tb3nav mock-robot --transport ros``: the mock robot as an rclpy node on DDS.

The same simulation and topics as :mod:`tb3nav.bridge.mock_robot` (LaserScan with sensor-data
QoS, odom, cmd_vel held forever like the OpenCR firmware, /clock, ``mock_robot/status``
ground truth), on a :class:`tb3nav.bridge.ros_node.RosNode` instead of a Zenoh node, so
``tb3nav run --transport ros`` and any ROS 2 tool (``ros2 topic echo``, RViz) can drive it.

DDS traffic follows the environment: ``ROS_DOMAIN_ID`` and, for a loopback-only graph,
``FASTRTPS_DEFAULT_PROFILES_FILE`` = :data:`tb3nav.runtime.dds.LOOPBACK_PROFILE` (docs/runtime.md).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
from typing import Any

from tb3nav.bridge.mock_robot import MockRobot, MockRobotConfig


def run_ros_mock(cfg: MockRobotConfig, namespace: str = "/", domain_id: int | None = None,
                 duration_s: float | None = None, ros_args: list[str] | None = None) -> int:
    """Run the mock robot on rclpy until SIGINT/SIGTERM (or ``duration_s`` sim s); prints a
    JSON summary line at exit. ``ros_args``: after ``--ros-args`` (remaps such as ``__ns``, as
    ``ros2 launch`` passes them). Returns the exit code (2: rclpy not importable)."""
    from tb3nav.bridge.ros_node import RosNode

    stop = threading.Event()

    def on_signal(_signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        node = RosNode("tb3_mock_robot", namespace, domain_id=domain_id, ros_args=ros_args)
    except ImportError as exc:
        print(f"tb3nav mock-robot --transport ros: rclpy is not importable ({exc}); install "
              f"tb3nav[ros] or source a ROS 2 Jazzy install", file=sys.stderr)
        return 2
    try:
        robot = MockRobot(node, cfg)
        print(f"tb3nav mock-robot: {robot.world.name}, {cfg.lidar}, cmd_vel {cfg.cmd_vel}, x{cfg.rate_factor} "
              f"real time, rclpy node {node.zid} domain {node.domain_id} (profile "
              f"{os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', 'Fast DDS default')})", file=sys.stderr, flush=True)
        for note in robot.notes:
            print(f"tb3nav mock-robot: {note}", file=sys.stderr, flush=True)
        print(json.dumps(robot.serve(stop, duration_s)), flush=True)
    finally:
        node.close()
    return 0
