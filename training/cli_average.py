"""``tb3nav average``: one checkpoint from the mean weights of several checkpoints of a run.

Stochastic weight averaging (Izmailov et al. 2018) over the snapshots a run keeps
(``keep_checkpoints=true`` writes ``checkpoints/`` in the run folder): the average of a late
stretch of a DQN run acts more steadily than any single snapshot (docs/training.md has the
validation numbers). The result loads, evaluates and exports like any checkpoint.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoints", nargs="+", help="checkpoints (.pt) of ONE run, same contract and network")
    parser.add_argument("--out", required=True, help="the averaged checkpoint to write (.pt)")


def main(args: argparse.Namespace) -> int:
    from tb3nav.training.checkpoint import CheckpointError, average_checkpoints, save_checkpoint

    try:
        ck = average_checkpoints(args.checkpoints)
    except (CheckpointError, FileNotFoundError) as exc:
        print(f"tb3nav average: {exc}", file=sys.stderr)
        return 2
    save_checkpoint(args.out, ck)
    c = ck.get("counters", {})
    print(f"tb3nav average: {len(args.checkpoints)} checkpoints -> {args.out} (last: {c.get('updates', '?')} updates, "
          f"{float(c.get('wall_s', 0.0)) / 60:.1f} training min)")
    return 0
