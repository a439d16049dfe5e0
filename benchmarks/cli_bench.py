"""``tb3nav bench NAME [ARGS]``: runs one of the benchmarks in ``benchmarks/``.

Each benchmark module (also runnable as a script) provides ``add_arguments(parser)`` and
``main(args) -> int``, and prints its numbers with ratios against a baseline measured in the same
run; ``sim``, ``policy``, ``runtime``, ``bridge`` and ``learner`` write ``out/bench/NAME.json``, or
with ``--update-results`` the tracked ``benchmarks/results/NAME.json`` from which ``tb3nav bench
docs`` generates the README and docs tables. Only the chosen module is imported.
"""

from __future__ import annotations

import argparse
import importlib
import sys

BENCHMARKS = {
    "sim": "tb3nav.benchmarks.sim_speed",
    "policy": "tb3nav.benchmarks.policy_latency",
    "runtime": "tb3nav.benchmarks.runtime_latency",
    "bridge": "tb3nav.benchmarks.bridge_latency",
    "learner": "tb3nav.benchmarks.learner_speed",
    "teacher": "tb3nav.benchmarks.teacher_score",  # the privileged teacher on the test sets (~10 min); not in "all"
    "lockstep": "tb3nav.benchmarks.lockstep_speed",  # N runs in lockstep vs N processes (~2 min)
    "guard": "tb3nav.benchmarks.guard_cost",  # training with vs without the safety rules (~3 min); not in "all"
    "eval": "tb3nav.benchmarks.eval_table",  # writes docs/evaluation.md (~15 min); not in "all"
    "docs": "tb3nav.benchmarks.docs_numbers",  # README/docs tables from benchmarks/results/*.json
}
QUICK = ("sim", "policy", "runtime", "bridge")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bench", choices=[*BENCHMARKS, "all"], metavar="NAME",
                        help=f"one of {', '.join(BENCHMARKS)}, or all (= {', '.join(QUICK)}, each with its defaults; "
                             f"all --update-results writes the tracked results)")
    parser.add_argument("bench_args", nargs=argparse.REMAINDER,
                        help="arguments for that benchmark (see tb3nav bench NAME --help)")


def _run(name: str, argv: list[str]) -> int:
    from tb3nav.cli import HelpFormatter

    module = importlib.import_module(BENCHMARKS[name])
    parser = argparse.ArgumentParser(prog=f"tb3nav bench {name}", formatter_class=HelpFormatter)
    module.add_arguments(parser)
    return int(module.main(parser.parse_args(argv)) or 0)


def main(args: argparse.Namespace) -> int:
    if args.bench != "all":
        return _run(args.bench, list(args.bench_args))
    extra = [a for a in args.bench_args if a == "--update-results"]
    unknown = [a for a in args.bench_args if a != "--update-results"]
    if unknown:
        print(f"tb3nav bench all: only --update-results applies to all, got {unknown}", file=sys.stderr)
        return 2
    rc = 0
    for name in QUICK:
        print(f"== bench {name} ==", flush=True)
        rc |= _run(name, extra)
    return rc
