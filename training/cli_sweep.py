"""``tb3nav sweep``: a grid of training runs on Ray (resumable), then the study summary."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tb3nav.training.train_config import PRESETS, ConfigError
from tb3nav.training.sweep import SweepError, SweepSpec, overrides_list, parse_seeds, parse_variant, plan, run_sweep


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--spec", type=Path, help="JSON/YAML sweep spec (keys: preset, stages, targets, seeds, "
                                                  "set, variants, eval_episodes, bias_episodes); flags override it")
    parser.add_argument("--preset", choices=PRESETS, help="preset of every run (default paper)")
    parser.add_argument("--stages", help="comma-separated stages, e.g. 1,2")
    parser.add_argument("--targets", help="comma-separated target rules (default double,dqn)")
    parser.add_argument("--seeds", help="seeds: a range 0-9 (inclusive) or a list 0,3,5 (default 0)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="config override of every run (repeatable), e.g. --set episodes=300")
    parser.add_argument("--variant", action="append", default=[], metavar="NAME:KEY=VALUE[;KEY=VALUE]",
                        help="a named set of overrides, one grid axis (repeatable), e.g. "
                             "--variant 'v0:preset=paper_v0' --variant 'sync:target_sync=updates'")
    parser.add_argument("--eval-episodes", type=int, help="greedy eval episodes per finished run (default 200, 0 = off)")
    parser.add_argument("--bias-episodes", type=int, help="value-bias episodes per finished run (default 100, 0 = off)")
    parser.add_argument("--out", type=Path, required=True, help="folder of the run folders, e.g. runs/sweep")
    parser.add_argument("--address", help="Ray cluster address (default: $RAY_ADDRESS, else a local Ray)")
    parser.add_argument("--workers", type=int, help="local Ray: parallel tasks (default: one per core)")
    parser.add_argument("--no-lockstep", action="store_true",
                        help="one Ray task per run (default: paper/paper_v0 runs train in lockstep groups, "
                             "one group per task)")
    parser.add_argument("--group-size", type=int, default=40, help="most runs in one lockstep group (default 40)")
    parser.add_argument("--img", type=Path, help="folder of the summary PNGs (default: --out)")
    parser.add_argument("--prefix", default="sweep", help="file-name prefix of the summary PNGs")
    parser.add_argument("--window", type=int, default=50, help="moving-average window of the curves (episodes)")
    parser.add_argument("--last", type=int, default=100, help="episodes at the end of a run for the final metrics")
    parser.add_argument("--summary-only", action="store_true", help="only build the summary from the run folders")
    parser.add_argument("--dry-run", action="store_true", help="print the plan (run, state) and exit")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def spec_from_args(args: argparse.Namespace) -> SweepSpec:
    """Spec file, then the flags (a flag replaces the file's value; --set/--variant add)."""
    d: dict = {}
    if args.spec is not None:
        d = _load_spec_file(args.spec)
    if args.preset:
        d["preset"] = args.preset
    if args.stages:
        d["stages"] = args.stages
    if args.targets:
        d["targets"] = args.targets
    if args.seeds:
        d["seeds"] = parse_seeds(args.seeds)
    if args.overrides:
        d["set"] = overrides_list(d.get("set", []), "set") + list(args.overrides)
    if args.variant:
        variants = dict(d.get("variants") or {})
        for v in args.variant:
            name, over = parse_variant(v)
            if name in variants:
                raise SweepError(f"--variant {name}: given twice")
            variants[name] = list(over)
        d["variants"] = variants
    if args.eval_episodes is not None:
        d["eval_episodes"] = args.eval_episodes
    if args.bias_episodes is not None:
        d["bias_episodes"] = args.bias_episodes
    return SweepSpec.from_dict(d)


def _load_spec_file(path: Path) -> dict:
    from tb3nav.training.train_config import read_mapping_file

    return read_mapping_file(path, "--spec", SweepError)


def main(args: argparse.Namespace) -> int:
    from tb3nav.training.study import build_summary, format_per_seed, format_table

    try:
        if not args.summary_only:
            spec = spec_from_args(args)
            states = plan(spec, args.out)
            if args.dry_run:
                for job, state in states:
                    print(f"{job.name}\t{state}")
                return 0
            n_done = sum(s == "done" for _, s in states)
            print(f"tb3nav sweep: {len(states)} runs ({n_done} finished, {sum(s == 'resume' for _, s in states)} "
                  f"to resume) -> {args.out}", file=sys.stderr, flush=True)
            if args.group_size < 1:
                raise SweepError(f"--group-size: must be >= 1, got {args.group_size}")
            records = run_sweep(spec, args.out, address=args.address, workers=args.workers,
                                progress=not args.no_progress, lockstep=not args.no_lockstep,
                                group_size=args.group_size)
            bad = [r for r in records if r["status"] != "finished"]
            for r in bad:
                print(f"tb3nav sweep: {r['name']}: {r['status']} {r.get('error', '')}", file=sys.stderr)
    except (SweepError, ConfigError) as exc:
        print(f"tb3nav sweep: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("tb3nav sweep: interrupted; run the same command again to resume (runs continue from their "
              "last checkpoints)", file=sys.stderr)
        return 130
    if not args.out.exists():
        print(f"tb3nav sweep: --out {args.out} does not exist", file=sys.stderr)
        return 2
    summary = build_summary(args.out, args.img, last=args.last, window=args.window, prefix=args.prefix)
    print(format_table(summary))
    print()
    print(format_per_seed(summary))
    print(f"tb3nav sweep: summary {args.out / 'summary.json'}; figures {', '.join(summary['figures'])}",
          file=sys.stderr)
    return 1 if (not args.summary_only and bad) else 0
