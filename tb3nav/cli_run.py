"""``tb3nav run``: choose the transport, then run the policy on a robot.

    tb3nav run --model models/stage1.onnx [--goal X,Y] [--robot-model burger] [--ros-args ...]
    tb3nav run --transport zenoh --model models/stage1.onnx [zenoh flags, see --help]
    tb3nav run --model M --check       # load + validate the model, print the config, exit

``--transport ros`` (and ``--check``): :func:`tb3nav.runtime.cli.main` (rclpy node);
``--transport zenoh``: :func:`tb3nav.bridge.runner.main` (no ROS). The runtime imports no
transport package: the choice is made here, at the top of the layers.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from tb3nav.runtime import cli as runtime_cli


class _SkipExisting:
    """Hands the zenoh runner a parser whose ``add_argument`` skips flags already defined.

    Shared flags (``--model``, ``--goal``, ``--cmd-vel``, ...) keep the runtime's definition; the
    runner reads them from the same ``args``.
    """

    def __init__(self, parser: argparse.ArgumentParser, group: Any) -> None:
        self._parser = parser
        self._group = group

    def add_argument(self, *names: str, **kwargs: Any) -> Any:
        if any(n in self._parser._option_string_actions for n in names):  # noqa: SLF001
            return None
        return self._group.add_argument(*names, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name in ("set_defaults", "get_default", "parse_args", "error", "prog"):
            return getattr(self._parser, name)
        return getattr(self._group, name)


def _zenoh_runner() -> Any:
    """``tb3nav.bridge.runner`` (ImportError without tb3nav[bridge])."""
    from tb3nav.bridge import runner

    return runner


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--transport", choices=("ros", "zenoh"), default="ros",
                        help="ros: rclpy node (needs ROS 2 Jazzy); zenoh: rmw_zenoh wire protocol, no ROS")
    runtime_cli.add_arguments(parser)
    try:
        runner = _zenoh_runner()
    except ImportError:  # the zenoh transport is optional (tb3nav[bridge])
        return
    runner.add_arguments(_SkipExisting(parser, parser.add_argument_group("zenoh transport (--transport zenoh)")))


def main(args: argparse.Namespace) -> int:
    if args.transport == "zenoh" and not args.check:
        try:
            runner = _zenoh_runner()
        except ImportError as exc:
            print(f"tb3nav run --transport zenoh: the Zenoh transport is not available ({exc}); "
                  f"install it with pip install 'tb3nav[bridge]'", file=sys.stderr)
            return 2
        return int(runner.main(args) or 0)
    return runtime_cli.main(args)
