"""``tb3nav bench NAME``: runs one of the benchmarks in ``benchmarks/`` (also runnable as scripts).

Each benchmark module provides ``add_arguments(parser)`` and ``main(args) -> int`` and prints
its numbers (and ratios against a baseline measured in the same run).
"""

from __future__ import annotations

import argparse
import importlib

BENCHMARKS = {
    "sim": "tb3nav.benchmarks.sim_speed",
    "policy": "tb3nav.benchmarks.policy_latency",
    "runtime": "tb3nav.benchmarks.runtime_latency",
    "bridge": "tb3nav.benchmarks.bridge_latency",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bench", metavar="NAME", required=True)
    for name, module_name in BENCHMARKS.items():
        p = sub.add_parser(name, help=f"run {module_name.rsplit('.', 1)[-1]}.py")
        importlib.import_module(module_name).add_arguments(p)
    sub.add_parser("all", help="run every benchmark with its defaults")


def main(args: argparse.Namespace) -> int:
    names = list(BENCHMARKS) if args.bench == "all" else [args.bench]
    rc = 0
    for name in names:
        module = importlib.import_module(BENCHMARKS[name])
        if args.bench == "all":
            p = argparse.ArgumentParser()
            module.add_arguments(p)
            sub_args = p.parse_args([])
        else:
            sub_args = args
        print(f"== bench {name} ==", flush=True)
        rc |= int(module.main(sub_args) or 0)
    return rc
