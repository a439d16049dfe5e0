"""``tb3nav run --transport zenoh``: the runtime controller over Zenoh, no ROS needed.

The same :class:`tb3nav.runtime.controller.Controller` and the same message conversions
(:mod:`tb3nav.runtime.messages`, here with rosbags' message classes) as the rclpy node, over
:class:`tb3nav.bridge.node.ZenohNode`. Topics are the node's (relative, under ``--namespace``):

====================  ================================  ===================================
``scan`` (sub)        sensor_msgs/LaserScan             best effort, latest wins
``odom`` (sub)        nav_msgs/Odometry                 reliable, keep last 10
``goal_pose`` (sub)   geometry_msgs/PoseStamped         reliable, keep last 10
``plan`` (sub|pub)    nav_msgs/Path                     reliable; followed (sub) or, with
                                                        ``--map``, planned here and published
``cmd_vel`` (pub)     geometry_msgs/TwistStamped|Twist  reliable (zenoh RELIABLE, DROP)
``tb3nav/status``     std_msgs/String (JSON)            reliable (the node's ``~/status``)
====================  ================================  ===================================

Clock: ``time.monotonic`` drives staleness (a dead robot or link is detected in real time);
the watchdog runs at ``--watchdog-hz`` and publishes zeros while input is stale. SIGINT /
SIGTERM / an error in the loop: a zero command is published before the session closes.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import signal
import sys
import threading
import time
from typing import Any, Callable

from tb3nav.bridge import codec, wire
from tb3nav.bridge.session import add_session_arguments, build_zenoh_config, open_session, session_config_from_args

NODE_NAME = "tb3nav"
log = logging.getLogger("tb3nav.bridge.runner")


def add_arguments(parser: argparse.ArgumentParser | Any) -> None:
    """The zenoh transport's flags (``tb3nav run`` skips the ones it already defines)."""
    add_session_arguments(parser, group=False)
    parser.add_argument("--flavour", choices=wire.FLAVOURS, default="rmw",
                        help="rmw: rmw_zenoh wire format (robot runs rmw_zenoh_cpp); "
                             "ros2dds: zenoh-bridge-ros2dds keys, no attachment")
    parser.add_argument("--namespace", default="/", help="ROS namespace of the robot's topics (e.g. /tb3_0)")
    parser.add_argument("--node-name", default=NODE_NAME, help="node name seen by ros2 node list")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default $ROS_DOMAIN_ID or 0)")
    parser.add_argument("--key-prefix", default="", help="ros2dds: the bridge's namespace prefix of every key")
    parser.add_argument("--connect-wait", type=float, default=30.0, metavar="S",
                        help="keep retrying the first connection for this long (s; client mode)")
    parser.add_argument("--max-payload", type=int, default=codec.DEFAULT_MAX_PAYLOAD, metavar="BYTES",
                        help="drop (and count) samples larger than this")
    parser.add_argument("--cmd-vel", choices=("stamped", "twist"), default=None,
                        help="cmd_vel type: TwistStamped (Jazzy default) or Twist (Humble)")
    parser.add_argument("--watchdog-hz", type=float, default=None, help="watchdog timer rate (Hz, default 20)")


class ZenohRunner:
    """Feeds a controller from a :class:`ZenohNode` and publishes what it returns.

    Args:
        node: the zenoh node (its namespace resolves the relative topics).
        controller: a :class:`tb3nav.runtime.controller.Controller`.
        cmd_vel_stamped: TwistStamped (True) or Twist.
        cmd_frame_id: frame of TwistStamped headers.
        watchdog_hz: rate of ``controller.tick`` (zeros while stale).
        status_rate_hz: status heartbeat when nothing else was published.
        clock: the time source for staleness (s).
    """

    def __init__(self, node: Any, controller: Any, cmd_vel_stamped: bool = True,
                 cmd_frame_id: str = "base_footprint", watchdog_hz: float = 20.0,
                 status_rate_hz: float = 1.0, clock: Callable[[], float] = time.monotonic,
                 navigator: Any = None):
        from tb3nav.runtime import messages

        self.messages = messages
        self.node, self.controller, self.clock = node, controller, clock
        self.classes = messages.MessageClasses.from_typestore(codec.typestore())
        self.stamped = bool(cmd_vel_stamped)
        self.cmd_frame_id = cmd_frame_id
        self.watchdog_period = 1.0 / max(float(watchdog_hz), 0.1)
        self.status_period = 1.0 / max(float(status_rate_hz), 0.01)
        self.scan_sub = node.create_subscription("scan", codec.LASER_SCAN, wire.SENSOR_QOS, depth=1)
        self.odom_sub = node.create_subscription("odom", codec.ODOMETRY, wire.RELIABLE_QOS)
        self.goal_sub = node.create_subscription("goal_pose", codec.POSE_STAMPED, wire.RELIABLE_QOS)
        self.cmd_pub = node.create_publisher(
            "cmd_vel", codec.TWIST_STAMPED if self.stamped else codec.TWIST, wire.RELIABLE_QOS)
        self.status_pub = node.create_publisher(f"{node.name}/status", codec.STRING, wire.RELIABLE_QOS)
        self._handlers = {
            self.scan_sub.topic: controller.handle_laserscan,
            self.odom_sub.topic: controller.handle_odometry,
            self.goal_sub.topic: controller.handle_goal_pose,
        }
        self.navigator = navigator  # tb3nav.runtime.navigator.MapNavigator (--map) or None
        if navigator is None:  # follow a global path from Nav2's planner
            self.plan_sub = node.create_subscription("plan", codec.PATH, wire.RELIABLE_QOS, depth=1)
            self._handlers[self.plan_sub.topic] = controller.handle_path
        else:  # plan here; publish the path for RViz / Foxglove
            from tb3nav.runtime.path_msgs import PathClasses

            self.path_classes = PathClasses.from_typestore(codec.typestore())
            self.plan_pub = node.create_publisher("plan", codec.PATH, wire.RELIABLE_QOS)
            self._handlers[self.goal_sub.topic] = lambda msg, now: self.publish_nav(navigator.handle_goal_pose(msg, now))
        now = clock()
        self._next_tick = now + self.watchdog_period
        self._last_status = now
        self.commands_sent = 0
        self.zeros_sent = 0
        self.scan_latency_s: list[float] = []  # zenoh callback -> cmd_vel put, per answered scan (s)
        self._latency_cap = 100_000

    # ---- publishing ----------------------------------------------------------------
    def _command_msg(self, linear: float, angular: float) -> Any:
        if self.stamped:
            return self.messages.command_to_twist_stamped(linear, angular, time.time(), self.cmd_frame_id,
                                                          self.classes)
        return self.messages.command_to_twist(linear, angular, self.classes)

    def publish(self, out: Any, received_s: float | None = None) -> None:
        """Publish a ControlOutput's command and status (None: nothing).

        ``received_s``: when the input that caused it arrived (time.monotonic), to record the
        runtime's own latency up to the cmd_vel put.
        """
        if out is None:
            return
        cmd = out.command
        self.cmd_pub.publish(self._command_msg(cmd.linear_m_s, cmd.angular_rad_s))
        if received_s is not None and len(self.scan_latency_s) < self._latency_cap:
            self.scan_latency_s.append(time.monotonic() - received_s)
        self.commands_sent += 1
        if cmd.is_zero:
            self.zeros_sent += 1
        self.publish_status(out.status)

    def publish_nav(self, nav: Any) -> Any:
        """Publish a NavOutput's path on ``plan``; returns its ControlOutput (to publish)."""
        if nav.path is not None:
            from tb3nav.runtime.path_msgs import path_to_msg

            self.plan_pub.publish(path_to_msg(nav.path, self.controller.config.odom_frame, time.time(),
                                              self.path_classes))
        return nav.control

    def publish_status(self, status: Any) -> None:
        self.status_pub.publish(self.messages.status_to_string(status, self.classes))
        self._last_status = self.clock()

    def publish_zero(self, reason: str) -> None:
        try:
            self.cmd_pub.publish(self._command_msg(0.0, 0.0))
            self.zeros_sent += 1
        except Exception as exc:  # noqa: BLE001
            log.error(f"tb3nav: cannot publish the zero command ({reason}): {exc}")

    # ---- loop ----------------------------------------------------------------------
    def spin_once(self, timeout: float = 0.05) -> int:
        """Handle what arrived (waiting up to ``timeout`` s, less if the watchdog is due).

        Returns the number of samples handled. Errors give a zero command, never an exception.
        """
        wait = max(0.0, min(timeout, self._next_tick - self.clock()))
        handled = 0
        for rec in self.node.poll(wait):
            handled += 1
            handler = self._handlers.get(rec.topic)
            if handler is None:
                continue
            try:
                is_scan = rec.topic == self.scan_sub.topic
                self.publish(handler(rec.msg, self.clock()), rec.recv_monotonic_s if is_scan else None)
            except Exception as exc:  # noqa: BLE001 - never die with the robot driving
                log.error(f"tb3nav: error handling {rec.topic}: {type(exc).__name__}: {exc}: zero command")
                self.publish_zero("handler error")
        if handled and self.navigator is not None:
            try:
                self.publish(self.publish_nav(self.navigator.poll(self.clock())))
            except Exception as exc:  # noqa: BLE001
                log.error(f"tb3nav: navigator error {type(exc).__name__}: {exc}: zero command")
                self.publish_zero("navigator error")
        now = self.clock()
        if now >= self._next_tick:
            self._next_tick = now + self.watchdog_period
            try:
                self.publish(self.controller.tick(now))
            except Exception as exc:  # noqa: BLE001
                log.error(f"tb3nav: watchdog error {type(exc).__name__}: {exc}: zero command")
                self.publish_zero("watchdog error")
        if now - self._last_status >= self.status_period:
            self.publish_status(self.controller.status)
        return handled

    def run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self.spin_once(0.05)

    def shutdown(self, reason: str) -> None:
        """Final zero command (the controller's ``stop``), then a short flush before close."""
        try:
            self.publish(self.controller.stop(reason, self.clock()))
        except Exception as exc:  # noqa: BLE001
            log.error(f"tb3nav: shutdown zero failed ({exc}); retrying once")
            self.publish_zero(reason)
        time.sleep(0.05)  # let zenoh's TX thread send it before the session closes

    def stats(self) -> dict[str, Any]:
        """Node counters, commands sent, and the scan handling latency (zenoh callback ->
        cmd_vel put, i.e. queue wait + decode + controller + serialise + put; microseconds)."""
        d = self.node.stats()
        d.update(commands_sent=self.commands_sent, zeros_sent=self.zeros_sent)
        lat = sorted(self.scan_latency_s)
        if lat:
            pick = lambda q: round(lat[min(len(lat) - 1, int(q * len(lat)))] * 1e6, 1)  # noqa: E731
            d["scan_to_cmd_us"] = {"n": len(lat), "p50": pick(0.5), "p99": pick(0.99), "max": round(lat[-1] * 1e6, 1)}
        return d


def main(args: argparse.Namespace) -> int:
    """Run until SIGINT/SIGTERM (exit 0), or an error (zero command, exit 1)."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s: %(message)s",
                        stream=sys.stderr)
    from tb3nav.runtime.cli import RunSetupError, prepare
    from tb3nav.runtime.controller import parse_goal_arg
    from tb3nav.runtime.node import log_hold_budget, resolve_parameters

    from tb3nav.bridge.node import ZenohNode

    try:
        session_cfg = session_config_from_args(args)
        session_cfg.resolved_mode()
        session_cfg.resolved_file()
        zenoh_conf = build_zenoh_config(session_cfg)  # checks the TLS files before anything starts
        wire.normalize_namespace(args.namespace)
        overrides, config, policy, controller = prepare(args, logger=log)
        params = resolve_parameters(overrides)
        from tb3nav.runtime.navigator import navigator_from_parameters

        navigator = navigator_from_parameters(controller, params)
    except (ValueError, RunSetupError) as exc:
        print(f"tb3nav run: {exc}", file=sys.stderr)
        return 2

    stop = threading.Event()
    stop_reason: list[str] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop_reason.append(signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        session = open_session(session_cfg, wait_s=args.connect_wait, log=log.warning, should_stop=stop.is_set)
    except ValueError as exc:
        print(f"tb3nav run: {exc}", file=sys.stderr)
        return 1
    node = ZenohNode(session, args.node_name, args.namespace, flavour=args.flavour, domain_id=args.domain_id,
                     key_prefix=args.key_prefix, max_payload=args.max_payload, own_session=True)
    runner = None
    audit = None
    rc = 0
    try:
        runner = ZenohRunner(node, controller, cmd_vel_stamped=bool(params["cmd_vel_stamped"]),
                             cmd_frame_id=params["cmd_vel_frame_id"], watchdog_hz=params["watchdog_rate_hz"],
                             status_rate_hz=params["status_rate_hz"], navigator=navigator)
        audit = _link_audit(session, zenoh_conf, runner)
        if params["goal"]:
            gx, gy = parse_goal_arg(params["goal"])
            if navigator is not None:  # planned once odometry arrives
                runner.publish(runner.publish_nav(navigator.set_goal(gx, gy, params["odom_frame"], runner.clock())))
            else:
                runner.publish(controller.set_goal(gx, gy, params["odom_frame"], runner.clock()))
        log.info(f"tb3nav: zenoh {session_cfg.resolved_mode()} session {node.zid}, flavour {node.flavour}, "
                 f"namespace {node.namespace}, domain {node.domain_id}, model {args.model}, robot "
                 f"{controller.robot_model}, cmd_vel {'TwistStamped' if runner.stamped else 'Twist'}")
        log_hold_budget(log, controller, params["watchdog_rate_hz"])
        # Everything loaded so far (typestore, onnxruntime, zenoh, numpy) lives for the whole run:
        # move it out of the collector's reach, so a full collection in the control loop costs
        # microseconds instead of the ~5-9 ms measured with it (the p99 latency tail).
        gc.collect()
        gc.freeze()
        runner.run(stop)
    except Exception as exc:  # noqa: BLE001
        log.error(f"tb3nav: fatal error {type(exc).__name__}: {exc}: zero command and exit")
        stop_reason.append("error")
        rc = 1
    finally:
        if runner is not None:
            runner.shutdown(stop_reason[0] if stop_reason else "shutdown")
            log.info(f"tb3nav: stats {json.dumps(runner.stats(), sort_keys=True)}")
        if audit is not None:
            audit.close()
        node.close()
    return rc


def _link_audit(session: Any, zenoh_conf: Any, runner: ZenohRunner) -> Any:
    """With an access-control list in the config: log each peer that connects and which of the
    runtime's inputs (goal_pose, scan, odom) it may publish (see :class:`tb3nav.bridge.acl.LinkAudit`)."""
    from tb3nav.bridge import acl

    policy = acl.acl_of(zenoh_conf)
    if not policy or not policy.get("enabled"):
        return None
    watched = {s.topic.rsplit("/", 1)[-1]: s.key for s in (runner.goal_sub, runner.scan_sub, runner.odom_sub)}
    return acl.LinkAudit(session, policy, watched, log)
