"""``tb3nav run``: choose the transport, then run the policy on a robot.

    tb3nav run models/general.onnx                    # zenoh (the default): tcp/localhost:7447
    tb3nav run models/general.onnx --transport ros [--goal X,Y] [--ros-args ...]
    tb3nav run MODEL --check                          # load + validate the model, print the config, exit

``zenoh`` (needs no ROS install): :func:`tb3nav.bridge.runner.main`; ``ros`` and ``--check``:
:func:`tb3nav.runtime.cli_ros.main`. The runtime imports no transport: the choice is made here.
Exit codes: 0 after SIGINT/SIGTERM, 2 for a usage or input error, 1 for a runtime failure."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from tb3nav.runtime import cli_ros as runtime_cli


class _SkipExisting:
    """Hands the zenoh runner a parser whose ``add_argument`` skips flags already defined.

    Shared flags (``--model``, ``--goal``, ``--cmd-vel``, ...) keep the runtime's definition; the
    runner reads them from the same ``args``.
    """

    def __init__(self, parser: argparse.ArgumentParser, group: Any) -> None:
        self._parser = parser
        self._group = group

    def add_argument(self, *names: str, **kwargs: Any) -> Any:
        try:
            return self._group.add_argument(*names, **kwargs)
        except argparse.ArgumentError:  # a flag the runtime already defined (argparse checks before adding)
            return None

    def __getattr__(self, name: str) -> Any:
        if name in ("set_defaults", "get_default", "parse_args", "error", "prog"):
            return getattr(self._parser, name)
        return getattr(self._group, name)


def _zenoh_runner() -> Any:
    """``tb3nav.bridge.runner`` (ImportError without tb3nav[bridge])."""
    from tb3nav.bridge import runner

    return runner


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--transport", choices=("zenoh", "ros"), default="zenoh",
                        help="zenoh: rmw_zenoh wire protocol, no ROS needed; ros: rclpy node (needs ROS 2 Jazzy)")
    runtime_cli.add_arguments(parser)
    try:
        runner = _zenoh_runner()
    except ImportError:  # the zenoh transport is optional (tb3nav[bridge])
        return
    runner.add_arguments(_SkipExisting(parser, parser.add_argument_group("zenoh transport (--transport zenoh)")))


def main(args: argparse.Namespace) -> int:
    try:
        runtime_cli.model_argument(args)
    except runtime_cli.RunSetupError as exc:
        print(f"tb3nav run: {exc}", file=sys.stderr)
        return 2
    try:
        return _dispatch(args)
    except KeyboardInterrupt:  # Ctrl-C before a transport installed its handler: nothing was sent yet
        print("tb3nav run: interrupted before the transport started (no command was sent)", file=sys.stderr)
        return 0


def _dispatch(args: argparse.Namespace) -> int:
    if getattr(args, "view", False) and args.transport != "zenoh":
        print("tb3nav run: --view serves the Zenoh transport's topics; with --transport ros use "
              "foxglove_bridge (ros-jazzy-foxglove-bridge)", file=sys.stderr)
        return 2
    if args.transport == "zenoh" and not args.check:
        try:
            runner = _zenoh_runner()
        except ImportError as exc:
            print(f"tb3nav run --transport zenoh: the Zenoh transport is not available ({exc}); "
                  f"install it with pip install 'tb3nav[bridge]'", file=sys.stderr)
            return 2
        return int(runner.main(args) or 0)
    return runtime_cli.main(args)
