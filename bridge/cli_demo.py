"""``tb3nav demo`` (the README's ``make demo``): mock robot + runtime over Zenoh or DDS, driving to goals.

    tb3nav demo [--stage 1] [--goals 5] [--rate-factor 5] [--out out/demo] [--transport ros]

Prints each goal's outcome as it goes and a summary; writes ``demo.mcap`` (all topics, ROS 2
CDR, open it in Foxglove), ``demo_trajectory.png``, ``demo_summary.json`` and the two
processes' logs to ``--out``. Exit 0 only if every goal was reached.
"""

from __future__ import annotations

import argparse
import json
import shlex
import signal
import sys
import threading

from tb3nav.bridge.live_view import add_view_arguments


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stage", type=int, choices=(1, 2, 3, 4), default=1, help="ROBOTIS stage world (without --map)")
    parser.add_argument("--goals", type=int, default=5, help="number of goals to send")
    parser.add_argument("--rate-factor", type=float, default=5.0, help="sim seconds per wall second")
    parser.add_argument("--seed", type=int, default=0, help="seed of the goal sequence and the simulator")
    parser.add_argument("--model", default=None, help="ONNX policy (default: models/general.onnx, the one general model)")
    parser.add_argument("--out", default="out/demo", help="output folder")
    parser.add_argument("--goal-timeout", type=float, default=60.0, metavar="S", help="sim seconds per goal")
    parser.add_argument("--lidar", choices=("lds01", "lds02"), default="lds01", help="lidar the mock robot imitates")
    parser.add_argument("--flavour", choices=("rmw", "ros2dds"), default="rmw",
                        help="zenoh key format: rmw_zenoh's, or zenoh-bridge-ros2dds'")
    parser.add_argument("--cmd-vel", choices=("stamped", "twist"), default="stamped",
                        help="cmd_vel type: TwistStamped (Jazzy) or Twist")
    parser.add_argument("--namespace", default="/", help="ROS namespace of the robot's topics")
    parser.add_argument("--runtime-arg", action="append", default=[], metavar="ARG",
                        help="extra flag for `tb3nav run` (repeatable), e.g. --runtime-arg=--no-collision-arc")
    parser.add_argument("--runtime-command", default=None, metavar="CMD",
                        help="start the runtime's tb3nav with this shell-quoted command instead of this Python's "
                             "(zenoh only; it gets this host's paths), e.g. an aarch64 root: docker/check-arm64.sh")
    parser.add_argument("--no-record", action="store_true", help="do not write the MCAP file")
    parser.add_argument("--map", default=None, metavar="YAML",
                        help="a Nav2 map (e.g. sim/maps/office.yaml): the mock robot drives in it, the runtime "
                             "plans each goal on it (goals >= 5 m apart; default model models/general.onnx)")
    parser.add_argument("--start", default=None, metavar="X,Y,YAW", help="with --map: the start pose (default: seeded)")
    parser.add_argument("--lockstep-ms", type=float, default=None, metavar="MS",
                        help="the mock robot's lockstep wait for each scan's answer (default: its own, 20)")
    parser.add_argument("--transport", choices=("zenoh", "ros"), default="zenoh",
                        help="zenoh (no ROS needed) or ros: rclpy nodes on a loopback DDS graph (tb3nav[ros])")
    add_view_arguments(parser)


def main(args: argparse.Namespace) -> int:
    from tb3nav.bridge.demo import DemoConfig, run_demo

    if args.goals < 1:
        print("tb3nav demo: --goals must be >= 1", file=sys.stderr)
        return 2
    start = None
    if args.start:
        try:
            start = tuple(float(v) for v in args.start.split(","))
            assert len(start) == 3
        except (ValueError, AssertionError):
            print(f"tb3nav demo: --start: expected X,Y,YAW, got {args.start!r}", file=sys.stderr)
            return 2
    cfg = DemoConfig(stage=args.stage, map_yaml=args.map, start=start, goals=args.goals, rate_factor=args.rate_factor, seed=args.seed,
                     model=args.model, out_dir=args.out, goal_timeout_s=args.goal_timeout, lidar=args.lidar,
                     flavour=args.flavour, cmd_vel=args.cmd_vel, namespace=args.namespace,
                     record=not args.no_record, runtime_args=list(args.runtime_arg), transport=args.transport,
                     lockstep_ms=args.lockstep_ms, view_port=args.view_port if args.view else None,
                     runtime_command=shlex.split(args.runtime_command) if args.runtime_command is not None else None)
    stop = threading.Event()

    def on_signal(_signum: int, _frame: object) -> None:
        # the first signal asks run_demo to unwind at its next check (never inside a zenoh or
        # DDS call, whose locks an exception there could leave held); its cleanup stops the
        # children. A second one interrupts at once.
        if stop.is_set():
            raise KeyboardInterrupt
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        result = run_demo(cfg, say=lambda s: print(s, flush=True), stop=stop)
    except KeyboardInterrupt:
        print("tb3nav demo: interrupted; child processes stopped", file=sys.stderr)
        return 130
    except (ValueError, RuntimeError) as exc:
        print(f"tb3nav demo: {exc}", file=sys.stderr)
        return 2
    s = result.summary()
    print(f"summary: {s['reached']}/{s['goals']} goals reached ({s['collisions']} collisions, {s['timeouts']} "
          f"timeouts), mean time to goal {s['mean_time_to_goal_sim_s']} s sim, {s['wall_s']} s wall; "
          f"scan -> cmd_vel at the robot {s['scan_to_cmd_ms']} ms")
    print(f"wrote {s['png']}, {s['mcap']}, {args.out}/demo_summary.json")
    print(json.dumps(s))
    return 0 if result.reached == len(result.outcomes) and result.runtime_alive else 1
