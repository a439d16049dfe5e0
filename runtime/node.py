"""The ROS 2 node: a thin rclpy adapter around :class:`tb3nav.runtime.controller.Controller`.

rclpy is imported only inside :func:`run` (this module imports without ROS, so the parameter
table and its mapping to a :class:`ControllerConfig` are testable anywhere).

Topics (relative names, so ``--ros-args -r __ns:=/tb3_0`` namespaces them all):

======================  ===============================  ====================================
``scan`` (sub)          sensor_msgs/LaserScan            sensor data QoS: best effort, last 5
``odom`` (sub)          nav_msgs/Odometry                reliable, keep last 10
``goal_pose`` (sub)     geometry_msgs/PoseStamped        reliable, keep last 10 (RViz)
``plan`` (sub)          nav_msgs/Path                    reliable, keep last 1 (Nav2's planner);
                                                         with ``map_yaml`` tb3nav plans itself
                                                         and publishes ``plan`` instead
``cmd_vel`` (pub)       geometry_msgs/TwistStamped       reliable, keep last 10
                        (or Twist: ``cmd_vel_stamped``
                        false)
``~/status`` (pub)      std_msgs/String (JSON)           reliable, keep last 10; with the default
                                                         node name ``<ns>/tb3nav/status``
======================  ===============================  ====================================

Staleness uses the node clock (``use_sim_time`` honoured); the watchdog timer runs on the
steady clock so it fires even when a simulation clock stalls. SIGINT/SIGTERM: a zero command
is published (and waited for) before the node shuts down; an error in the spin loop does the
same and exits non-zero.
"""

from __future__ import annotations

import gc
import math
import signal
import sys
from typing import Any

from tb3nav.runtime.controller import Controller, ControllerConfig, ControlOutput, Policy, parse_goal_arg
from tb3nav.runtime.safety import SafetyConfig, worst_case_hold

NODE_NAME = "tb3nav"
_S = SafetyConfig()

# ROS parameter -> default. The type of the default is the parameter's type; for floats
# 0.0 means "use the contract's / robot model's value" where noted. Safety defaults come
# from SafetyConfig (one source of truth).
PARAMETERS: dict[str, Any] = {
    "goal": "",  # "X,Y" (m, odom frame); empty: wait for goal_pose
    "robot_model": "",  # burger | waffle | waffle_pi; empty: the model's contract
    "allow_robot_model_mismatch": False,  # run a model trained for another robot model
    "odom_frame": "odom",
    "goal_tolerance_m": 0.0,  # 0: the contract's
    "cmd_vel_stamped": True,  # TwistStamped (Jazzy bringup default) or Twist
    "cmd_vel_frame_id": "base_footprint",
    "watchdog_rate_hz": 20.0,
    "status_rate_hz": 1.0,  # status heartbeat when nothing else is published
    "executor": "events",  # rclpy executor: events (C++ EventsExecutor, where available) | single
    "safety_enabled": _S.enabled,
    "stale_timeout_s": _S.stale_timeout_s,
    "collision_guard": _S.collision_guard,
    "stop_distance_m": _S.stop_distance_m,
    "release_distance_m": _S.release_distance_m,
    "horizon_s": _S.horizon_s,
    "max_linear_m_s": 0.0,  # 0: the robot model's limit (lower values only)
    "max_angular_rad_s": 0.0,  # 0: the robot model's limit (lower values only)
    "clock_reset_s": _S.clock_reset_s,
    "refuse_blind_scans": _S.refuse_blind_scans,
    "escape_turn": _S.escape_turn,
    "escape_angular_rad_s": 0.0,  # 0: the contract's slowest non-zero turn
    "shield": _S.shield,
    "map_yaml": "",  # Nav2 map YAML: plan goals on it (tb3nav.runtime.navigator); empty: follow `plan`
    "plan_margin_m": 0.05,  # global planner inflation beyond the robot radius (m)
    "lookahead_m": 0.8,  # path following lookahead (m)
    "path_max_age_s": 5.0,  # refuse `plan` messages older than this vs the odometry stamp (s)
    "sparse_valid_fraction": _S.sparse_valid_fraction,
    "sparse_max_linear_m_s": _S.sparse_max_linear_m_s,
    "near_field_m": _S.near_field_m,
    "memory_s": _S.memory_s,
    "max_stamp_skew_s": _S.max_stamp_skew_s,
}


def _coerce(name: str, value: Any) -> Any:
    default = PARAMETERS[name]
    if isinstance(default, bool):
        if isinstance(value, str):
            return value.strip().lower() in ("1", "true", "yes", "on")
        return bool(value)
    if isinstance(default, float):
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name}: expected a number, got {value!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"parameter {name}: must be finite, got {value!r}")
        return v
    return "" if value is None else str(value)


def resolve_parameters(values: dict[str, Any]) -> dict[str, Any]:
    """Defaults overlaid with ``values`` (coerced to the parameters' types); unknown -> ValueError."""
    unknown = set(values) - set(PARAMETERS)
    if unknown:
        raise ValueError(f"unknown parameter(s) {sorted(unknown)} (known: {sorted(PARAMETERS)})")
    out = dict(PARAMETERS)
    out.update({k: _coerce(k, v) for k, v in values.items()})
    return out


def config_from_parameters(values: dict[str, Any]) -> ControllerConfig:
    """A :class:`ControllerConfig` from node parameters (ValueError naming a bad one)."""
    p = resolve_parameters(values)
    safety = SafetyConfig(
        enabled=p["safety_enabled"],
        stale_timeout_s=p["stale_timeout_s"],
        collision_guard=p["collision_guard"],
        stop_distance_m=p["stop_distance_m"],
        release_distance_m=max(p["release_distance_m"], p["stop_distance_m"]),
        horizon_s=p["horizon_s"],
        max_linear_m_s=p["max_linear_m_s"] or None,
        max_angular_rad_s=p["max_angular_rad_s"] or None,
        clock_reset_s=p["clock_reset_s"],
        refuse_blind_scans=p["refuse_blind_scans"],
        escape_turn=p["escape_turn"],
        escape_angular_rad_s=p["escape_angular_rad_s"] or None,
        shield=p["shield"],
        sparse_valid_fraction=p["sparse_valid_fraction"],
        sparse_max_linear_m_s=p["sparse_max_linear_m_s"],
        near_field_m=p["near_field_m"],
        memory_s=p["memory_s"],
        max_stamp_skew_s=p["max_stamp_skew_s"],
    )
    from tb3nav.runtime.path_follow import PathFollowConfig

    return ControllerConfig(
        robot_model=p["robot_model"] or None,
        odom_frame=p["odom_frame"] or "odom",
        goal_tolerance_m=p["goal_tolerance_m"] or None,
        safety=safety,
        path=PathFollowConfig(lookahead_m=p["lookahead_m"], max_age_s=p["path_max_age_s"]),
        allow_robot_model_mismatch=p["allow_robot_model_mismatch"],
    )


def log_hold_budget(log: Any, controller: Controller, watchdog_rate_hz: float) -> tuple[float, float]:
    """Log the worst case a command is held on old data (s, m); warn if beyond the guard's look-ahead."""
    s = controller.config.safety
    hold, travel = worst_case_hold(s, watchdog_rate_hz, controller.guard.max_linear_m_s)
    text = (f"tb3nav: stale input stops the robot within {hold:.2f} s of the last scan/odom (timeout "
            f"{s.stale_timeout_s:g} s + watchdog period {1.0 / watchdog_rate_hz:.3f} s): at most {travel * 100:.1f} cm")
    if s.enabled and hold > s.horizon_s:
        log.warning(f"{text}, beyond the collision guard's {s.horizon_s:g} s look-ahead: lower stale_timeout_s "
                    f"or raise watchdog_rate_hz/horizon_s")
    else:
        log.info(text)
    return hold, travel


def run(policy: Policy, overrides: dict[str, Any], ros_args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM; returns the exit code.

    ``overrides``: parameters given on the tb3nav command line (they win over
    ``--params-file``); ``ros_args``: everything after ``--ros-args``.
    """
    try:
        import rclpy
        from rclpy.signals import SignalHandlerOptions
    except ImportError as exc:
        print(
            f"tb3nav run --transport ros: rclpy is not importable ({exc}). Source a ROS 2 Jazzy "
            f"install first (source /opt/ros/jazzy/setup.bash), or use --transport zenoh.",
            file=sys.stderr,
        )
        return 2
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
        node = _make_node(policy, overrides)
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


def _make_node(policy: Policy, overrides: dict[str, Any]) -> Any:
    """Build the rclpy node (classes defined here so that rclpy is imported lazily)."""
    from rclpy.clock import Clock, ClockType
    from rclpy.duration import Duration
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from rcl_interfaces.msg import ParameterDescriptor
    from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
    from nav_msgs.msg import Odometry, Path
    from sensor_msgs.msg import LaserScan
    from std_msgs.msg import String

    from tb3nav.runtime import messages

    class Tb3NavNode(Node):
        def __init__(self) -> None:
            values = resolve_parameters(overrides)
            super().__init__(
                NODE_NAME,
                parameter_overrides=[Parameter(k, value=values[k]) for k in overrides],
            )
            dyn = ParameterDescriptor(dynamic_typing=True)
            for name, default in PARAMETERS.items():
                self.declare_parameter(name, default, dyn)
            params = {name: self.get_parameter(name).value for name in PARAMETERS}
            self.params = resolve_parameters(params)
            self.controller = Controller(policy, config_from_parameters(self.params), logger=self.get_logger())
            self.classes = messages.MessageClasses.from_rclpy()
            from tb3nav.runtime.navigator import navigator_from_parameters
            from tb3nav.runtime.path_msgs import PathClasses, path_to_msg

            self.navigator = navigator_from_parameters(self.controller, self.params)
            self._path_to_msg, self._path_classes = path_to_msg, PathClasses.from_rclpy()
            reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=10)
            self.stamped = bool(self.params["cmd_vel_stamped"])
            self.cmd_pub = self.create_publisher(TwistStamped if self.stamped else Twist, "cmd_vel", reliable)
            self.status_pub = self.create_publisher(String, "~/status", reliable)
            self.create_subscription(LaserScan, "scan", self._on_scan, qos_profile_sensor_data)
            self.create_subscription(Odometry, "odom", self._on_odom, reliable)
            self.create_subscription(PoseStamped, "goal_pose", self._on_goal, reliable)
            if self.navigator is None:  # follow Nav2's global path
                self.create_subscription(Path, "plan", self._on_plan, reliable)
            else:  # plan here and show it (RViz, Foxglove)
                self.plan_pub = self.create_publisher(Path, "plan", reliable)
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(1.0 / max(self.params["watchdog_rate_hz"], 0.1), self._on_tick, clock=steady)
            self.create_timer(1.0 / max(self.params["status_rate_hz"], 0.01), self._on_heartbeat, clock=steady)
            self._published_since_heartbeat = False
            if self.params["goal"]:
                gx, gy = parse_goal_arg(self.params["goal"])
                if self.navigator is not None:
                    self._publish_nav(self.navigator.set_goal(gx, gy, self.params["odom_frame"], self._now()))
                else:
                    self._publish(self.controller.set_goal(gx, gy, self.params["odom_frame"], self._now()))
            c = self.controller
            self.get_logger().info(
                f"tb3nav: policy {getattr(policy, 'path', policy)!r}, robot {c.robot_model}, cmd_vel "
                f"{'TwistStamped' if self.stamped else 'Twist'}, safety {c.config.safety.to_dict()}"
            )
            log_hold_budget(self.get_logger(), c, self.params["watchdog_rate_hz"])

        def _now(self) -> float:
            return self.get_clock().now().nanoseconds * 1e-9

        def _guard(self, fn: Any, msg: Any) -> None:
            try:
                self._publish(fn(msg, self._now()))
            except Exception as exc:  # noqa: BLE001 - never let a callback kill the node
                self.get_logger().error(f"tb3nav: callback error {type(exc).__name__}: {exc}: zero command")
                self._publish_zero("callback error")

        def _on_scan(self, msg: Any) -> None:
            self._guard(self.controller.handle_laserscan, msg)
            self._poll_nav()

        def _on_odom(self, msg: Any) -> None:
            self._guard(self.controller.handle_odometry, msg)
            self._poll_nav()

        def _on_goal(self, msg: Any) -> None:
            if self.navigator is None:
                self._guard(self.controller.handle_goal_pose, msg)
            else:
                self._guard(lambda m, now: self._publish_nav(self.navigator.handle_goal_pose(m, now)), msg)
                self._poll_nav()  # plan now (after the zero command went out)

        def _on_plan(self, msg: Any) -> None:
            self._guard(self.controller.handle_path, msg)

        def _poll_nav(self) -> None:
            if self.navigator is not None:
                self._guard(lambda _m, now: self._publish_nav(self.navigator.poll(now)), None)

        def _publish_nav(self, nav: Any) -> None:
            if nav.path is not None:
                self.plan_pub.publish(self._path_to_msg(nav.path, self.controller.config.odom_frame, self._now(),
                                                        self._path_classes))
            self._publish(nav.control)

        def _on_tick(self) -> None:
            self._guard(lambda _m, now: self.controller.tick(now), None)

        def _on_heartbeat(self) -> None:
            if not self._published_since_heartbeat:
                self.status_pub.publish(messages.status_to_string(self.controller.status, self.classes))
            self._published_since_heartbeat = False

        def _command_msg(self, linear: float, angular: float) -> Any:
            if self.stamped:
                return messages.command_to_twist_stamped(
                    linear, angular, self._now(), self.params["cmd_vel_frame_id"], self.classes)
            return messages.command_to_twist(linear, angular, self.classes)

        def _publish(self, out: ControlOutput | None) -> None:
            if out is None:
                return
            self.cmd_pub.publish(self._command_msg(out.command.linear_m_s, out.command.angular_rad_s))
            self.status_pub.publish(messages.status_to_string(out.status, self.classes))
            self._published_since_heartbeat = True

        def _publish_zero(self, reason: str) -> None:
            try:
                self.cmd_pub.publish(self._command_msg(0.0, 0.0))
            except Exception as exc:  # noqa: BLE001
                self.get_logger().error(f"tb3nav: cannot publish the zero command ({reason}): {exc}")

        def shutdown_zero(self, reason: str) -> None:
            """Publish the final zero command and wait (up to 1 s) until it is acknowledged."""
            try:
                self._publish(self.controller.stop(reason, self._now()))
                self.cmd_pub.wait_for_all_acked(Duration(seconds=1.0))
            except Exception as exc:  # noqa: BLE001
                self.get_logger().error(f"tb3nav: shutdown zero failed ({exc}); retrying once")
                self._publish_zero(reason)

    return Tb3NavNode()
