"""``tb3nav mock-robot``: a simulated TurtleBot3 behind ROS 2 topics over Zenoh or DDS (rclpy).

    tb3nav mock-robot --stage 2           # listens on tcp/127.0.0.1:7447: `tb3nav run MODEL` finds it
    tb3nav mock-robot --world sim/maps/plaza.yaml --lidar lds02 --cmd-vel twist
    tb3nav mock-robot --stage 1 --lidar-rotating --odom-lag-ms 50    # a spinning LDS, lagged odometry
    tb3nav mock-robot --transport ros --stage 2 --namespace /tb3_0    # rclpy (tb3nav[ros])

Topics: :mod:`tb3nav.bridge.mock_robot`. Runs until SIGINT/SIGTERM (or ``--duration`` sim s) and
prints a JSON summary line. Exit 2: a bad flag, map or start pose; 1: no session (port taken)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from typing import Any

from tb3nav.bridge import wire
from tb3nav.bridge.session import (DEFAULT_ROBOT_LISTEN, add_session_arguments, build_zenoh_config, open_session,
                                   robot_defaults, session_config_from_args)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--transport", choices=("zenoh", "ros"), default="zenoh",
                        help="zenoh: rmw_zenoh wire protocol, no ROS; ros: an rclpy node on DDS (tb3nav[ros])")
    parser.add_argument("--stage", type=int, choices=(1, 2, 3, 4), default=1, help="ROBOTIS stage world")
    parser.add_argument("--variant", choices=("ros1", "jazzy"), default="ros1", help="stage geometry")
    parser.add_argument("--world", "--map", dest="world", default=None, metavar="FILE",
                        help="a Nav2 map YAML (yaml + pgm) instead of a stage")
    parser.add_argument("--start", default=None, metavar="X,Y,YAW",
                        help="start pose (m, m, rad; map frame = odom); default: the world's start")
    parser.add_argument("--rate-factor", type=float, default=1.0, help="sim seconds per wall second")
    parser.add_argument("--lidar", choices=("lds01", "lds02"), default="lds01", help="lidar driver to imitate")
    parser.add_argument("--cmd-vel", choices=("stamped", "twist"), default="stamped",
                        help="cmd_vel type: TwistStamped (Jazzy bringup) or Twist")
    parser.add_argument("--robot-model", choices=("burger", "waffle", "waffle_pi"), default="burger",
                        help="limits, radius and the /tf_static offsets of this TurtleBot3")
    parser.add_argument("--seed", type=int, default=0, help="seed of the lidar noise and the start pose")
    parser.add_argument("--namespace", default="/", help="ROS namespace of the robot's topics")
    parser.add_argument("--flavour", choices=wire.FLAVOURS, default="rmw",
                        help="rmw: rmw_zenoh keys and attachments; ros2dds: zenoh-bridge-ros2dds keys")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS domain id (default $ROS_DOMAIN_ID or 0)")
    parser.add_argument("--lockstep-ms", type=float, default=20.0, metavar="MS",
                        help="after a scan, hold the sim clock up to this long for the answering cmd_vel "
                             "while the controller answers scans (0 = off, pure real-time pacing)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop after this much sim time (default: run until Ctrl-C)")
    parser.add_argument("--fault", action="append", default=[], metavar="KIND@T",
                        help="inject a sensor fault from sim time T on (repeatable): lidar_dead, scan_frozen, "
                             "scan_frozen_fresh, odom_frozen (tb3nav.sim.faults)")
    parser.add_argument("--scan-hz", type=float, default=5.0, help="lidar scan rate (sim Hz)")
    parser.add_argument("--lidar-noise", type=float, default=None, metavar="M",
                        help="range noise sigma of the lidar (m; default 0.01; 0 = noiseless: bit-identical "
                             "scans while nothing moves)")
    parser.add_argument("--lidar-rotating", action="store_true",
                        help="cast each ray from the pose of its own time in the revolution (LDS driver "
                             "convention: stamp = revolution start, rays published in reverse acquisition order)")
    parser.add_argument("--odom-lag-ms", type=float, default=0.0, metavar="MS",
                        help="odometry lag: each odometry is stamped at its pose's true time and published "
                             "this much later (sim ms; e.g. 50)")
    parser.add_argument("--stamp-clock", choices=("sim", "monotonic"), default="sim",
                        help="header stamps: sim time from 0, or this machine's monotonic "
                             "clock (agrees with a tb3nav run on the same machine)")
    add_session_arguments(parser, robot=True)
    parser.add_argument("--ros-args", nargs=argparse.REMAINDER, default=None, dest="ros_args",
                        help="--transport ros: everything after this goes to ROS (e.g. -r __ns:=/tb3_0; "
                             "ros2 launch's Node adds it)")


def main(args: argparse.Namespace) -> int:
    from tb3nav.bridge.mock_robot import MockRobot, MockRobotConfig
    from tb3nav.bridge.zenoh_node import ZenohNode

    try:
        start = None
        if args.start:
            try:
                start = tuple(float(v) for v in args.start.split(","))
            except ValueError:
                raise ValueError(f"--start: expected X,Y,YAW in m, m, rad, got {args.start!r}") from None
            if len(start) != 3:
                raise ValueError(f"--start: expected X,Y,YAW in m, m, rad, got {args.start!r}")
        noise = {} if args.lidar_noise is None else {"lidar_noise_sigma_m": args.lidar_noise}
        cfg = MockRobotConfig(stage=args.stage, variant=args.variant, world_yaml=args.world, start=start,
                              rate_factor=args.rate_factor, lidar=args.lidar, cmd_vel=args.cmd_vel,
                              robot_model=args.robot_model, seed=args.seed, lockstep_s=args.lockstep_ms / 1000.0,
                              faults=tuple(args.fault), scan_hz=args.scan_hz,
                              stamp_clock=args.stamp_clock, lidar_rotating=args.lidar_rotating,
                              odom_lag_s=args.odom_lag_ms / 1000.0, **noise)
        if args.transport == "ros":
            return _main_ros(args, cfg)
        session_cfg = robot_defaults(session_config_from_args(args))
        build_zenoh_config(session_cfg)  # mode, config file and TLS files checked: exit 2 naming the problem
    except ValueError as exc:
        print(f"tb3nav mock-robot: {exc}", file=sys.stderr)
        return 2
    try:
        session = open_session(session_cfg)
    except ValueError as exc:
        hint = ""
        if session_cfg.listen == [DEFAULT_ROBOT_LISTEN]:
            hint = (f"\n  {DEFAULT_ROBOT_LISTEN} is probably taken (a zenoh router such as rmw_zenohd, or another "
                    f"mock robot): join it with --connect tcp/localhost:7447, or listen elsewhere with "
                    f"--listen tcp/127.0.0.1:PORT (and give tb3nav run --connect tcp/127.0.0.1:PORT)")
        print(f"tb3nav mock-robot: {exc}{hint}", file=sys.stderr)
        return 1
    stop = threading.Event()

    def on_signal(_signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = ZenohNode(session, "tb3_mock_robot", args.namespace, flavour=args.flavour,
                     domain_id=args.domain_id, own_session=True)
    try:
        try:
            robot = MockRobot(node, cfg)
        except ValueError as exc:  # a bad map or start pose
            print(f"tb3nav mock-robot: {exc}", file=sys.stderr)
            return 2
        print(f"tb3nav mock-robot: {robot.world.name}, {cfg.lidar}, cmd_vel {cfg.cmd_vel}, x{cfg.rate_factor} "
              f"real time, zenoh {session_cfg.resolved_mode()} {node.zid} listen {session_cfg.listen} "
              f"connect {session_cfg.connect}", file=sys.stderr, flush=True)
        print("tb3nav mock-robot: stamps are sim time (/clock): run the planner with tb3nav run MODEL --use-sim-time",
              file=sys.stderr, flush=True)
        for note in robot.notes:
            print(f"tb3nav mock-robot: {note}", file=sys.stderr, flush=True)
        print(json.dumps(robot.serve(stop, args.duration)), flush=True)
    finally:
        node.close()
    return 0


def _main_ros(args: argparse.Namespace, cfg: Any) -> int:
    from tb3nav.bridge.ros_mock import run_ros_mock

    return run_ros_mock(cfg, namespace=args.namespace, domain_id=args.domain_id, duration_s=args.duration,
                        ros_args=args.ros_args)
