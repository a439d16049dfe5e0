"""The ``tb3nav`` command: dispatches to each subpackage's command module, lazily.

Only the module of the chosen command is imported, so ``tb3nav run`` never imports torch
or gymnasium. A command module provides::

    def add_arguments(parser: argparse.ArgumentParser) -> None
    def main(args: argparse.Namespace) -> int
"""

from __future__ import annotations

import argparse
import importlib
import sys

from tb3nav import __version__

# name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("tb3nav.sim.cli_sim", "simulator tools: render a world, print world info"),
    "train": ("tb3nav.training.cli_train", "train a DDQN policy in the simulator"),
    "eval": ("tb3nav.training.cli_eval", "evaluate a checkpoint or ONNX model on seeded scenarios"),
    "distill": ("tb3nav.training.cli_distill", "distil the privileged teacher into a student (supervised DAgger)"),
    "average": ("tb3nav.training.cli_average", "average the weights of a run's checkpoints (SWA)"),
    "plot": ("tb3nav.training.cli_plot", "plot learning curves of runs"),
    "sweep": ("tb3nav.training.cli_sweep", "a grid of training runs on Ray (resumable) and the study summary"),
    "export": ("tb3nav.export.cli_export", "export a checkpoint to ONNX with the policy contract"),
    "inspect": ("tb3nav.export.cli_inspect", "print the contract inside an ONNX model"),
    "run": ("tb3nav.cli_run", "run the policy on a robot (Zenoh by default, or ROS 2 with --transport ros)"),
    "mock-robot": ("tb3nav.bridge.cli_mock", "simulated TurtleBot3 behind ROS 2 topics (Zenoh: listens on "
                                             "tcp/127.0.0.1:7447; or --transport ros)"),
    "demo": ("tb3nav.bridge.cli_demo", "mock robot + runtime over Zenoh (or --transport ros), driving to goals"),
    "security": ("tb3nav.bridge.cli_security", "certificates and zenoh access control: who may drive the robot"),
    "bench": ("tb3nav.benchmarks.cli_bench", "benchmarks: sim, policy, runtime, bridge, learner, eval, docs or all "
                                        "(writes out/bench/ unless --update-results)"),
}


EXIT_CODES = "exit codes: 0 success, 1 runtime failure, 2 usage or input error (bad flag, file or model)"


class HelpFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, where it has one the help does not already state."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (action.option_strings and default not in (None, False, [], "", argparse.SUPPRESS)
                and "default" not in text and text is not argparse.SUPPRESS):
            text += " (default: %(default)s)"
        return text


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tb3nav",
        description="Learned local planner for TurtleBot3: train, export, run.",
        epilog=EXIT_CODES,
    )
    parser.add_argument("--version", action="version", version=f"tb3nav {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        parser = _top_parser()
        if not argv:
            parser.print_help()
            return 2
        parser.parse_args(argv)  # handles --help/--version, errors on unknown commands
        return 2
    name, rest = argv[0], argv[1:]
    module_name, help_text = COMMANDS[name]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        print(
            f"tb3nav {name}: this command needs a part of tb3nav that is not installed ({exc}). "
            f"Install the matching extra, e.g. pip install 'tb3nav[train,bridge]'.",
            file=sys.stderr,
        )
        return 2
    parser = argparse.ArgumentParser(prog=f"tb3nav {name}", description=help_text, formatter_class=HelpFormatter,
                                     epilog=EXIT_CODES)
    module.add_arguments(parser)
    args = parser.parse_args(rest)
    return int(module.main(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
