"""``tb3nav plot``: learning curves (reward, success, max-Q) of run folders, grouped by target."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (with config.json + episodes.csv)")
    parser.add_argument("-o", "--out", type=Path, required=True, help="output PNG")
    parser.add_argument("--metrics", default="reward,success,maxq",
                        help="comma-separated panels: reward, success, maxq, steps")
    parser.add_argument("--window", type=int, default=50, help="moving-average window (episodes)")
    parser.add_argument("--episodes", type=int, default=None, help="plot at most this many episodes")
    parser.add_argument("--title", default=None, help="figure title (default: none)")
    parser.add_argument("--summary", type=Path, default=None, help="also write a JSON summary per group")


def main(args: argparse.Namespace) -> int:
    from tb3nav.training.plots import load_run, plot_runs, summarize

    runs = []
    for r in args.runs:
        try:
            runs.append(load_run(r))
        except (ValueError, OSError, KeyError, json.JSONDecodeError) as exc:
            print(f"tb3nav plot: skipping {r}: {exc}", file=sys.stderr)
    if not runs:
        print("tb3nav plot: no readable runs", file=sys.stderr)
        return 2
    try:
        out = plot_runs(runs, args.out, tuple(m.strip() for m in args.metrics.split(",") if m.strip()),
                        window=args.window, title=args.title, episodes=args.episodes)
    except ValueError as exc:
        print(f"tb3nav plot: {exc}", file=sys.stderr)
        return 2
    summary = summarize(runs)
    for row in summary:
        print(f"stage {row['stage']} {row['target']:6s} seeds {row['seeds']} episodes {row['episodes']}: "
              f"reward(last 200) {row['reward_last'][0]:.1f} +- {row['reward_last'][1]:.1f}, "
              f"success(last 200) {row['success_last'][0]:.3f}, max-Q(last 200) {row['maxq_last'][0]:.1f}")
    if args.summary:
        args.summary.write_text(json.dumps(summary, indent=2) + "\n")
    print(f"tb3nav plot: wrote {out}")
    return 0
