"""``tb3nav run --transport zenoh``: the runtime's control loop over Zenoh, no ROS needed.

A thin adapter: the rclpy node's :class:`tb3nav.runtime.loop.ControlLoop` (with rosbags' message
classes) over :class:`tb3nav.bridge.zenoh_node.ZenohNode`, on the node's topics (``scan``,
``odom``, ``goal_pose``, ``plan``, ``cmd_vel``, ``tb3nav/status``; QoS: docs/bridge.md, "Module
notes"). Each sample is handed to the loop on zenoh's callback thread (no queue); the main
thread runs the watchdog and heartbeat timers. ``time.monotonic`` drives staleness; header
stamps are wall time. SIGINT / SIGTERM / an error: a zero command before the session closes."""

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
from tb3nav.bridge.live_view import add_view_arguments
from tb3nav.bridge.session import (DEFAULT_ROUTER, add_session_arguments, build_zenoh_config, open_session,
                                   session_config_from_args)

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
    add_view_arguments(parser)
    parser.add_argument("--use-sim-time", action="store_true",
                        help="node clock = /clock (sim time), as ROS's use_sim_time: for a simulator such as "
                             "tb3nav mock-robot, whose stamps are sim time")


class ZenohRunner:
    """Subscribes a :class:`ControlLoop` to a :class:`ZenohNode` and runs its timers.

    ``controller``: a :class:`tb3nav.runtime.controller.Controller`; ``cmd_vel_stamped`` /
    ``cmd_frame_id``: TwistStamped or Twist, and its header frame; ``watchdog_hz``, ``status_rate_hz``;
    ``clock``: the staleness time source (s; steady time or a :class:`SimClock`); ``stamp_clock``: the
    outgoing stamps' clock; ``navigator``: a ``MapNavigator`` (``--map``) or None."""

    def __init__(self, node: Any, controller: Any, cmd_vel_stamped: bool = True,
                 cmd_frame_id: str = "base_footprint", watchdog_hz: float = 20.0,
                 status_rate_hz: float = 1.0, clock: Callable[[], float] = time.monotonic,
                 navigator: Any = None, stamp_clock: Callable[[], float] = time.time):
        from tb3nav.runtime.loop import ControlLoop, LoopIO
        from tb3nav.runtime.messages import MessageClasses

        self.node, self.controller, self.clock = node, controller, clock
        self.stamped = bool(cmd_vel_stamped)
        self.watchdog_period = 1.0 / max(float(watchdog_hz), 0.1)
        self.status_period = 1.0 / max(float(status_rate_hz), 0.01)
        io = LoopIO(cmd_pub=node.create_publisher("cmd_vel", codec.TWIST_STAMPED if self.stamped else codec.TWIST,
                                                  wire.RELIABLE_QOS),
                    status_pub=node.create_publisher(f"{node.name}/status", codec.STRING, wire.RELIABLE_QOS),
                    classes=MessageClasses.from_typestore(codec.typestore()), stamped=self.stamped,
                    frame_id=cmd_frame_id)
        if navigator is not None:  # plan here; publish the path for RViz / Foxglove
            from tb3nav.runtime.path_msgs import PathClasses

            io.plan_pub = node.create_publisher("plan", codec.PATH, wire.RELIABLE_QOS)
            io.path_classes = PathClasses.from_typestore(codec.typestore())
        self.loop = loop = ControlLoop(controller, io, now=clock, stamp_now=stamp_clock, log=log,
                                       navigator=navigator)
        self.scan_sub = node.create_subscription("scan", codec.LASER_SCAN, wire.SENSOR_QOS,
                                                 callback=lambda rec: loop.on_scan(rec.msg, rec.recv_monotonic_s))
        self.odom_sub = node.create_subscription("odom", codec.ODOMETRY, wire.RELIABLE_QOS,
                                                 callback=lambda rec: loop.on_odom(rec.msg))
        self.goal_sub = node.create_subscription("goal_pose", codec.POSE_STAMPED, wire.RELIABLE_QOS,
                                                 callback=lambda rec: loop.on_goal(rec.msg))
        if navigator is None:  # follow a global path from Nav2's planner
            self.plan_sub = node.create_subscription("plan", codec.PATH, wire.RELIABLE_QOS,
                                                     callback=lambda rec: loop.on_plan(rec.msg))
        for name, sub in (("scan", self.scan_sub), ("odom", self.odom_sub), ("goal_pose", self.goal_sub)):
            loop.inputs.set_topic(name, sub.topic)

    def run(self, stop: threading.Event) -> None:
        """The timers until ``stop`` is set: watchdog every ``watchdog_period``, heartbeat every
        ``status_period`` (s, steady clock; a late timer fires once, not to catch up)."""
        now = time.monotonic()
        next_tick, next_beat = now + self.watchdog_period, now + self.status_period
        while not stop.wait(max(0.0, min(next_tick, next_beat) - time.monotonic())):
            now = time.monotonic()
            if now >= next_tick:
                next_tick = max(next_tick + self.watchdog_period, now)
                self.loop.watchdog()
            if now >= next_beat:
                next_beat = max(next_beat + self.status_period, now)
                self.loop.heartbeat()

    def shutdown(self, reason: str) -> None:
        """Final zero command, then a short flush before the session closes."""
        self.loop.shutdown(reason)
        time.sleep(0.05)  # let zenoh's TX thread send it before the session closes

    def stats(self) -> dict[str, Any]:
        """Node counters (per topic), commands sent, and the scan handling latency (zenoh
        callback -> cmd_vel put: decode + controller + serialise + put; microseconds)."""
        d = self.node.stats()
        d.update(self.loop.stats())
        return d


class SimClock:
    """``--use-sim-time``: the node clock is the last ``/clock`` message (sim s; 0 before the
    first), as a ROS node with ``use_sim_time`` sees it. Staleness is then judged in sim time, and
    sim-time stamps (``tb3nav mock-robot``, Gazebo) are compared with a clock they agree with.
    A simulator that stops publishing ``/clock`` freezes this clock (as in ROS): use it with
    simulators only."""

    def __init__(self) -> None:
        self.t = 0.0
        self.received = 0

    def on_clock(self, rec: Any) -> None:
        self.t = codec.stamp_to_sec(rec.msg.clock)
        self.received += 1

    def __call__(self) -> float:
        return self.t


def main(args: argparse.Namespace) -> int:
    """Run until SIGINT/SIGTERM (exit 0), or an error (zero command, exit 1)."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s: %(message)s",
                        stream=sys.stderr)
    from tb3nav.runtime.cli_ros import RunSetupError, prepare
    from tb3nav.runtime.params import resolve_parameters

    from tb3nav.bridge.zenoh_node import ZenohNode

    stop = threading.Event()
    stop_reason: list[str] = []

    def on_signal(signum: int, _frame: Any) -> None:
        stop_reason.append(signal.Signals(signum).name)
        stop.set()

    # first: a Ctrl-C while the model loads or zenoh connects ends the start-up cleanly (exit 0)
    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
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
    endpoints = session_cfg.connect or session_cfg.listen or (
        [f"the endpoints of {session_cfg.resolved_file()}"] if session_cfg.resolved_file() else [DEFAULT_ROUTER])
    if not stop.is_set():
        log.info(f"tb3nav: zenoh {session_cfg.resolved_mode()} connecting to {', '.join(endpoints)} "
                 f"(waiting up to {args.connect_wait:g} s)")
    try:
        session = open_session(session_cfg, wait_s=args.connect_wait, log=log.warning, should_stop=stop.is_set)
    except ValueError as exc:
        if stop.is_set():
            print(f"tb3nav run: {stop_reason[0]} while connecting: no session was open, so no command was sent",
                  file=sys.stderr)
            return 0
        print(f"tb3nav run: {exc}", file=sys.stderr)
        return 1
    node = ZenohNode(session, args.node_name, args.namespace, flavour=args.flavour, domain_id=args.domain_id,
                     key_prefix=args.key_prefix, max_payload=args.max_payload, own_session=True)
    runner = None
    audit = None
    view = None
    rc = 0
    try:
        clocks: dict[str, Any] = {}
        if args.use_sim_time:
            sim_clock = SimClock()
            node.create_subscription("/clock", codec.CLOCK, wire.TopicQos(reliable=False, depth=1),
                                     callback=sim_clock.on_clock)
            clocks = {"clock": sim_clock, "stamp_clock": sim_clock}
        runner = ZenohRunner(node, controller, cmd_vel_stamped=bool(params["cmd_vel_stamped"]),
                             cmd_frame_id=params["cmd_vel_frame_id"], watchdog_hz=params["watchdog_rate_hz"],
                             status_rate_hz=params["status_rate_hz"], navigator=navigator, **clocks)
        audit = _link_audit(session, zenoh_conf, runner)
        if args.view:
            view = _live_view(node, runner, args.view_port)
        if params["goal"]:
            runner.loop.set_goal_arg(params["goal"], params["odom_frame"])
        log.info(f"tb3nav: zenoh {session_cfg.resolved_mode()} session {node.zid}, flavour {node.flavour}, "
                 f"namespace {node.namespace}, domain {node.domain_id}, model {args.model}, robot "
                 f"{controller.robot_model}, cmd_vel {'TwistStamped' if runner.stamped else 'Twist'}")
        runner.loop.log_hold_budget(params["watchdog_rate_hz"])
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
        if view is not None:
            view.close()
    return rc


def _live_view(node: Any, runner: ZenohRunner, port: int) -> Any:
    """``--view``: a :class:`tb3nav.bridge.live_view.LiveView` fed by subscriptions (on the same
    session) to the runtime's inputs, its outputs (cmd_vel, plan, status) and the robot's tf.
    Each costs one decode per message on zenoh's callback threads."""
    from tb3nav.bridge.live_view import VIEW_TOPICS, LiveView

    topics = {"scan": (codec.LASER_SCAN, wire.SENSOR_QOS), "odom": (codec.ODOMETRY, wire.RELIABLE_QOS),
              "goal_pose": (codec.POSE_STAMPED, wire.RELIABLE_QOS), "plan": (codec.PATH, wire.RELIABLE_QOS),
              "cmd_vel": (codec.TWIST_STAMPED if runner.stamped else codec.TWIST, wire.RELIABLE_QOS),
              f"{node.name}/status": (codec.STRING, wire.RELIABLE_QOS)}
    topics.update({t: (typename, wire.RELIABLE_QOS) for t, typename in VIEW_TOPICS.items()})
    view = LiveView(port, topics={node.resolve(t): typename for t, (typename, _) in topics.items()})
    for topic, (typename, qos) in topics.items():
        node.create_subscription(topic, typename, qos, callback=view.write_received)
    log.info(f"tb3nav: live view on {view.url} (Foxglove: Open connection -> Foxglove WebSocket)")
    return view


def _link_audit(session: Any, zenoh_conf: Any, runner: ZenohRunner) -> Any:
    """With an access-control list in the config: log each peer that connects and which of the
    runtime's inputs (goal_pose, scan, odom) it may publish (see :class:`tb3nav.bridge.acl.LinkAudit`)."""
    from tb3nav.bridge import acl

    policy = acl.acl_of(zenoh_conf)
    if not policy or not policy.get("enabled"):
        return None
    watched = {s.topic.rsplit("/", 1)[-1]: s.key for s in (runner.goal_sub, runner.scan_sub, runner.odom_sub)}
    return acl.LinkAudit(session, policy, watched, log)
