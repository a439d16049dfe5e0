"""The paper's comparison: DQN vs Double DQN over seeds, run as a ``tb3nav sweep`` on Ray.

Builds the grid (stages x {double, dqn} x seeds [x variants]) with the ``paper`` preset, runs it
(:func:`tb3nav.training.sweep.run_sweep`, local or ``--address``; finished runs skipped) and writes
the study summary (:func:`tb3nav.training.study.build_summary`) and figures; imports nothing heavy::

    python benchmarks/paper_figures.py --measure                 # steps/s of the preset, estimate
    python benchmarks/paper_figures.py --seeds 0-9 --stages 1,2  # run (or continue), then summarise
    python benchmarks/paper_figures.py --plot-only               # only the summary from the folders"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stages", default="1,2", help="comma-separated stages (default 1,2)")
    parser.add_argument("--targets", default="double,dqn", help="comma-separated target rules")
    parser.add_argument("--seeds", default="0-9", help="seeds: a range 0-9 or a list 0,3,5 (default 0-9)")
    parser.add_argument("--episodes", type=int, default=2000, help="episodes per run (paper: 2000)")
    parser.add_argument("--preset", default="paper", help="preset of every run (default paper)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="config override of every run (repeatable)")
    parser.add_argument("--variant", action="append", default=[], metavar="NAME:KEY=VALUE[;KEY=VALUE]",
                        help="a named set of overrides as one more grid axis (repeatable)")
    parser.add_argument("--runs", type=Path, default=Path("runs/paper"), help="folder of the run folders")
    parser.add_argument("--img", type=Path, default=Path("docs/img"), help="folder of the PNGs")
    parser.add_argument("--prefix", default="paper", help="file-name prefix of the PNGs")
    parser.add_argument("--last", type=int, default=100, help="episodes at the end of a run for the final metrics")
    parser.add_argument("--window", type=int, default=50, help="moving-average window of the curves (episodes)")
    parser.add_argument("--eval-episodes", type=int, default=200, help="greedy eval episodes per run (0 = off)")
    parser.add_argument("--bias-episodes", type=int, default=100, help="value-bias episodes per run (0 = off)")
    parser.add_argument("--address", help="Ray cluster address (default: $RAY_ADDRESS, else a local Ray)")
    parser.add_argument("--workers", type=int, help="local Ray: parallel runs (default: one per core)")
    parser.add_argument("--plot-only", action="store_true", help="only the summary from existing run folders")
    parser.add_argument("--measure", action="store_true",
                        help="measure the preset's env-steps/s on stage 1 and estimate the total")


def build_spec(args: argparse.Namespace):
    """The sweep spec of the comparison (raises SweepError on a bad key or value)."""
    from tb3nav.training.sweep import SweepSpec, parse_variant

    variants = dict(parse_variant(v) for v in args.variant)
    return SweepSpec.from_dict({
        "preset": args.preset, "stages": args.stages, "targets": args.targets, "seeds": args.seeds,
        "set": [f"episodes={args.episodes}", "tensorboard=false", *args.overrides],
        "variants": {k: list(v) for k, v in variants.items()},
        "eval_episodes": args.eval_episodes, "bias_episodes": args.bias_episodes,
    })


def _measure(args: argparse.Namespace) -> int:
    """Steps/s of the preset (1 env, 1 update/step), and the implied sweep time."""
    import tempfile

    from tb3nav.training.train_config import make_config, parse_set
    from tb3nav.training.trainer import Trainer, prepare_run_folder

    rates = {}
    for target in ("double", "dqn"):
        with tempfile.TemporaryDirectory() as d:
            cfg = make_config(args.preset, {"stage": 1, "target": target},
                              parse_set(["episodes=0", "total_steps=4000", "tensorboard=false", *args.overrides]))
            prepare_run_folder(Path(d) / "r", False, False)
            t = time.perf_counter()
            res = Trainer(cfg, Path(d) / "r", progress=False).run()
            dt = time.perf_counter() - t
            rates[target] = res["counters"]["env_steps"] / dt
            print(f"{args.preset} preset, stage 1, target {target}: {rates[target]:.0f} env-steps/s "
                  f"(4000 steps incl. start-up, 1 env, 1 update per step)")
    jobs = len(build_spec(args).jobs())
    workers = args.workers or 2
    for steps_per_ep in (50, 100, 250):
        total = jobs * args.episodes * steps_per_ep
        hours = total / (min(rates.values()) * workers) / 3600
        print(f"  estimate: {jobs} runs x {args.episodes} episodes x {steps_per_ep} steps/episode = {total:,} "
              f"steps -> {hours:.1f} h on {workers} workers")
    return 0


def main(args: argparse.Namespace) -> int:
    from tb3nav.training.study import build_summary, format_per_seed, format_table
    from tb3nav.training.sweep import SweepError, run_sweep

    if args.measure:
        return _measure(args)
    try:
        spec = build_spec(args)
        if not args.plot_only:
            records = run_sweep(spec, args.runs, address=args.address, workers=args.workers)
            for r in records:
                if r["status"] != "finished":
                    print(f"paper_figures: {r['name']}: {r['status']} {r.get('error', '')}", file=sys.stderr)
    except SweepError as exc:
        print(f"paper_figures: {exc}", file=sys.stderr)
        return 2
    summary = build_summary(args.runs, args.img, last=args.last, window=args.window, prefix=args.prefix)
    print(format_table(summary))
    print()
    print(format_per_seed(summary))
    print(f"paper_figures: wrote {args.runs / 'summary.json'} and {', '.join(summary['figures'])}")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
