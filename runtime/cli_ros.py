"""``tb3nav run``'s runtime half: the shared flags, model loading and the ROS 2 transport.

    tb3nav run models/general.onnx --transport ros [--goal X,Y] [--robot-model burger] [--ros-args ...]
    tb3nav run MODEL --check           # load + validate the model, print the config, exit

``tb3nav.cli_run`` picks the transport: ``ros`` (and ``--check``) runs :func:`main` here, ``zenoh``
runs ``tb3nav.bridge.runner`` (which uses :func:`prepare`). The model is loaded, or refused with
exit 2, before any transport starts; rclpy is imported lazily. Every flag is a parameter
(:data:`tb3nav.runtime.params.PARAMETERS`) and wins over ``--params-file``."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from tb3nav.core.contract import ROBOT_MODELS

# flag dest -> ROS parameter name (only flags the user gave become overrides).
_FLAG_PARAMS = {
    "goal": "goal",
    "robot_model": "robot_model",
    "odom_frame": "odom_frame",
    "goal_tolerance": "goal_tolerance_m",
    "stale_timeout": "stale_timeout_s",
    "stop_distance": "stop_distance_m",
    "release_distance": "release_distance_m",
    "max_linear": "max_linear_m_s",
    "max_angular": "max_angular_rad_s",
    "watchdog_hz": "watchdog_rate_hz",
    "map": "map_yaml",
    "plan_margin": "plan_margin_m",
    "lookahead": "lookahead_m",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags every transport shares (``tb3nav.cli_run`` adds ``--transport`` and the zenoh ones)."""
    parser.add_argument("model", nargs="?", default=None, metavar="MODEL",
                        help="ONNX policy exported by `tb3nav export`, e.g. models/general.onnx")
    parser.add_argument("--model", dest="model_flag", default=None, help=argparse.SUPPRESS)  # the old spelling
    parser.add_argument("--goal", default=None, metavar="X,Y", help="goal in the odom frame (m; write --goal=-1,2 for a negative X); else wait for goal_pose")
    parser.add_argument("--robot-model", choices=sorted(ROBOT_MODELS), default=None,
                        help="robot whose limits/radius/lidar offset apply (default: the model's contract)")
    parser.add_argument("--allow-robot-model-mismatch", action="store_true",
                        help="run a model on a robot model other than its contract's (refused otherwise)")
    parser.add_argument("--odom-frame", default=None, help="name of the odom frame goals must be in (default odom)")
    parser.add_argument("--goal-tolerance", type=float, default=None, metavar="M",
                        help="goal reached radius (m; default: the contract's)")
    parser.add_argument("--cmd-vel", choices=("stamped", "twist"), default=None,
                        help="cmd_vel type: TwistStamped (Jazzy default) or Twist (Humble)")
    parser.add_argument("--stale-timeout", type=float, default=None, metavar="S",
                        help="zero command when scan or odom is older than this (s)")
    parser.add_argument("--stop-distance", type=float, default=None, metavar="M",
                        help="collision arc: stop forward motion at this clearance ahead (m)")
    parser.add_argument("--release-distance", type=float, default=None, metavar="M",
                        help="collision arc: resume once the clearance exceeds this (m)")
    parser.add_argument("--max-linear", type=float, default=None, metavar="M_S",
                        help="lower linear limit than the robot model's (m/s)")
    parser.add_argument("--max-angular", type=float, default=None, metavar="RAD_S",
                        help="lower angular limit than the robot model's (rad/s)")
    parser.add_argument("--no-safety", action="store_true",
                        help="disable every safety rule but the speed limits")
    parser.add_argument("--no-collision-arc", "--no-collision-guard", dest="no_collision_arc", action="store_true",
                        help="disable the collision arc only (--no-collision-guard: its old name)")
    parser.add_argument("--watchdog-hz", type=float, default=None, help="watchdog timer rate (Hz, default 20)")
    parser.add_argument("--map", default=None, metavar="YAML",
                        help="Nav2 map (yaml + pgm): plan each goal on it and publish the path on `plan` "
                             "(else follow a `plan` from Nav2's planner)")
    parser.add_argument("--plan-margin", type=float, default=None, metavar="M",
                        help="global planner: inflation beyond the robot radius (m, default 0.05)")
    parser.add_argument("--lookahead", type=float, default=None, metavar="M",
                        help="path following lookahead (m, default 0.8)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="set any runtime parameter (runtime/params.py, docs/runtime.md), e.g. "
                             "--param progress_time_s=10; repeatable; wins over the flags above")
    parser.add_argument("--check", action="store_true",
                        help="load and validate the model, print contract and controller config, exit")
    parser.add_argument("--ros-args", nargs=argparse.REMAINDER, default=None, dest="ros_args",
                        help="everything after this goes to ROS (e.g. -r __ns:=/tb3_0 -p use_sim_time:=true)")


def model_argument(args: argparse.Namespace) -> str:
    """The MODEL positional (or the old ``--model M``; RunSetupError when neither or both)."""
    pos, flag = getattr(args, "model", None), getattr(args, "model_flag", None)
    if pos and flag and pos != flag:
        raise RunSetupError(f"two models given ({pos} and --model {flag}); give one: tb3nav run MODEL")
    model = pos or flag
    if not model:
        raise RunSetupError("the MODEL argument is missing: tb3nav run MODEL (e.g. models/general.onnx)")
    args.model = model
    return model


def parameter_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """ROS parameters from the flags the user gave (ValueError for a bad goal/limit)."""
    out: dict[str, Any] = {}
    for dest, name in _FLAG_PARAMS.items():
        v = getattr(args, dest, None)
        if v is not None:
            out[name] = v
    if getattr(args, "cmd_vel", None) is not None:
        out["cmd_vel_stamped"] = args.cmd_vel == "stamped"
    if getattr(args, "no_safety", False):
        out["safety_enabled"] = False
    if getattr(args, "no_collision_arc", False):
        out["collision_arc"] = False
    if getattr(args, "allow_robot_model_mismatch", False):
        out["allow_robot_model_mismatch"] = True
    for item in getattr(args, "param", None) or []:
        name, sep, value = str(item).partition("=")
        if not sep or not name.strip():
            raise ValueError(f"--param: expected NAME=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    if "goal" in out:
        from tb3nav.runtime.controller import parse_goal_arg

        parse_goal_arg(out["goal"])  # fail early with the expected format
    return out


class RunSetupError(ValueError):
    """A flag, parameter or model that ``tb3nav run`` refuses before starting a transport."""


def prepare(args: argparse.Namespace, logger: Any = None) -> tuple[dict[str, Any], Any, Any, Any]:
    """(parameter overrides, ControllerConfig, OnnxPolicy, Controller) for ``tb3nav run``.

    Shared by both transports; raises :class:`RunSetupError` naming the bad flag or the model's
    mismatch, so the caller can exit 2 before any transport starts.
    """
    from tb3nav.runtime.controller import Controller
    from tb3nav.runtime.params import config_from_parameters
    from tb3nav.runtime.policy import OnnxPolicy, PolicyLoadError

    model_argument(args)
    try:
        overrides = parameter_overrides(args)
        config = config_from_parameters(overrides)
    except ValueError as exc:
        raise RunSetupError(str(exc)) from None
    try:
        policy = OnnxPolicy.load(args.model)
    except PolicyLoadError as exc:
        raise RunSetupError(f"model refused: {exc}") from None
    try:
        controller = Controller(policy, config, logger=logger)
    except (ValueError, KeyError) as exc:
        raise RunSetupError(f"cannot run {args.model} with this configuration: {exc}") from None
    if overrides.get("map_yaml"):
        from tb3nav.core.mapfile import load_map_grid

        try:
            load_map_grid(overrides["map_yaml"])
        except ValueError as exc:
            raise RunSetupError(f"--map: {exc}") from None
    return overrides, config, policy, controller


def main(args: argparse.Namespace) -> int:
    """``--check``, or the ROS 2 transport (rclpy) until SIGINT/SIGTERM; returns the exit code."""
    try:
        overrides, config, policy, controller = prepare(args)
    except RunSetupError as exc:
        print(f"tb3nav run: {exc}", file=sys.stderr)
        return 2
    if args.check:
        print(json.dumps({
            "model": str(args.model),
            "contract": policy.contract.to_dict(),
            "robot_model": controller.robot_model,
            "controller": config.to_dict(),
            "overrides": overrides,
        }, indent=2, sort_keys=True))
        return 0
    try:
        from tb3nav.runtime import rclpy_node as node
    except ImportError as exc:
        print(f"tb3nav run --transport ros: rclpy is not importable ({exc}). Source a ROS 2 Jazzy install "
              f"first (source /opt/ros/jazzy/setup.bash), or use --transport zenoh.", file=sys.stderr)
        return 2
    return node.run(policy, overrides, getattr(args, "ros_args", None) or [])
