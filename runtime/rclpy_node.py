"""The ROS 2 node: a thin rclpy adapter around :class:`tb3nav.runtime.loop.ControlLoop`.

:class:`Tb3NavNode` declares the parameters (:mod:`tb3nav.runtime.params`), creates the
publishers, subscriptions (topics and QoS: docs/runtime.md, "ROS 2 node") and timers, and hands
every callback to the loop. Only ``--transport ros`` imports this module (it imports rclpy).
Staleness uses the node clock (``use_sim_time``); the watchdog timer runs on the steady clock.
SIGINT/SIGTERM, or an error in the spin loop: a zero command is published (and waited for)
before the node shuts down (non-zero exit on an error)."""

from __future__ import annotations

import gc
import signal
import sys
import time
from typing import Any

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import LaserScan
from std_msgs.msg import String

from tb3nav.runtime import messages
from tb3nav.runtime.controller import Controller, Policy
from tb3nav.runtime.loop import ControlLoop, LoopIO
from tb3nav.runtime.navigator import navigator_from_parameters
from tb3nav.runtime.params import NODE_NAME, PARAMETERS, config_from_parameters, resolve_parameters
from tb3nav.runtime.path_msgs import PathClasses


class Tb3NavNode(Node):
    """The rclpy node (name ``tb3nav``): topics and QoS as in the module doc.

    Args:
        policy: the policy (``OnnxPolicy``).
        overrides: parameters given on the tb3nav command line (they win over ``--params-file``).
    """

    def __init__(self, policy: Policy, overrides: dict[str, Any]) -> None:
        values = resolve_parameters(overrides)
        super().__init__(NODE_NAME, parameter_overrides=[Parameter(k, value=values[k]) for k in overrides])
        dyn = ParameterDescriptor(dynamic_typing=True)
        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default, dyn)
        self.params = resolve_parameters({name: self.get_parameter(name).value for name in PARAMETERS})
        p = self.params
        log = self.get_logger()
        self.controller = Controller(policy, config_from_parameters(p), logger=log)
        self.navigator = navigator_from_parameters(self.controller, p)
        reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
        stamped = bool(p["cmd_vel_stamped"])
        self.cmd_pub = self.create_publisher(TwistStamped if stamped else Twist, "cmd_vel", reliable)
        io = LoopIO(cmd_pub=self.cmd_pub, status_pub=self.create_publisher(String, "~/status", reliable),
                    classes=messages.MessageClasses.from_rclpy(), stamped=stamped, frame_id=p["cmd_vel_frame_id"])
        if self.navigator is not None:  # plan here and show it (RViz, Foxglove)
            io.plan_pub, io.path_classes = self.create_publisher(Path, "plan", reliable), PathClasses.from_rclpy()
        self.loop = ControlLoop(self.controller, io, now=self._now, stamp_now=self._now, log=log,
                                navigator=self.navigator)
        loop = self.loop
        subs = {
            "scan": self.create_subscription(LaserScan, "scan", lambda m: loop.on_scan(m, time.monotonic()),
                                             qos_profile_sensor_data),
            "odom": self.create_subscription(Odometry, "odom", loop.on_odom, reliable),
            "goal_pose": self.create_subscription(PoseStamped, "goal_pose", loop.on_goal, reliable),
        }
        for name, sub in subs.items():
            loop.inputs.set_topic(name, sub.topic_name)
        if self.navigator is None:  # follow Nav2's global path
            self.create_subscription(Path, "plan", loop.on_plan, reliable)
        steady = Clock(clock_type=ClockType.STEADY_TIME)  # fires even when a simulation clock stalls
        self.create_timer(1.0 / max(p["watchdog_rate_hz"], 0.1), loop.watchdog, clock=steady)
        self.create_timer(1.0 / max(p["status_rate_hz"], 0.01), loop.heartbeat, clock=steady)
        if p["goal"]:
            loop.set_goal_arg(p["goal"], p["odom_frame"])
        c = self.controller
        log.info(f"tb3nav: policy {getattr(policy, 'path', policy)!r}, robot {c.robot_model}, cmd_vel "
                 f"{'TwistStamped' if stamped else 'Twist'}, safety {c.config.safety.to_dict()}")
        loop.log_hold_budget(p["watchdog_rate_hz"])

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def shutdown_zero(self, reason: str) -> None:
        """Publish the final zero command and wait (up to 1 s) until it is acknowledged."""
        self.loop.shutdown(reason)
        try:
            self.cmd_pub.wait_for_all_acked(Duration(seconds=1.0))
        except Exception as exc:  # noqa: BLE001
            self.get_logger().error(f"tb3nav: zero command not acknowledged ({exc}); publishing it again")
            self.loop.publish_zero(reason)


def run(policy: Policy, overrides: dict[str, Any], ros_args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM; returns the exit code.

    ``overrides``: parameters given on the tb3nav command line (they win over
    ``--params-file``); ``ros_args``: everything after ``--ros-args``.
    """
    argv = [NODE_NAME] + (["--ros-args", *ros_args] if ros_args else [])
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop_reason: list[str] = []

    def _on_signal(signum: int, _frame: Any) -> None:
        stop_reason.append(signal.Signals(signum).name)

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    rc = 0
    try:
        node = Tb3NavNode(policy, overrides)
        # One executor for the whole run (rclpy.spin_once(node) adds and removes the node, and
        # rebuilds its wait set, on every call): milliseconds per message on a small CPU.
        executor = make_executor(node.params["executor"])
        executor.add_node(node)
        gc.collect()
        gc.freeze()  # long-lived state out of the collector's reach (as the Zenoh runner does)
        while rclpy.ok() and not stop_reason:
            executor.spin_once(timeout_sec=0.1)
    except Exception as exc:  # noqa: BLE001 - always try to stop the robot below
        print(f"tb3nav run: node error: {type(exc).__name__}: {exc}", file=sys.stderr)
        stop_reason.append(f"error: {type(exc).__name__}")
        rc = 1
    finally:
        if node is not None:
            node.shutdown_zero(stop_reason[0] if stop_reason else "shutdown")
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        for s, h in old.items():
            signal.signal(s, h)
        if rclpy.ok():
            rclpy.shutdown()
    return rc


def make_executor(kind: str = "events", context: Any = None) -> Any:
    """An rclpy executor: ``events`` = rclpy's C++ EventsExecutor where this rclpy has it
    (rclpy.experimental; measured here: scan -> cmd_vel p50 2.6 ms vs 8.5 ms with the Python
    SingleThreadedExecutor, same load), else / ``single`` = SingleThreadedExecutor."""
    from rclpy.executors import SingleThreadedExecutor

    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor(context=context)
    elif kind != "single":
        raise ValueError(f"parameter executor: {kind!r} is not 'events' or 'single'")
    return SingleThreadedExecutor(context=context)
