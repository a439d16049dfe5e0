"""``tb3nav distill``: supervised DAgger from the privileged teacher into a student (training/distill.py)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tb3nav.training.train_config import PRESETS, ConfigError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", choices=PRESETS, default="general",
                        help="the TrainConfig preset of the worlds, contract and student network")
    parser.add_argument("--out", type=Path, required=True, help="run folder, e.g. runs/NAME")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="DistillConfig field (rounds=4, label=soft, ...) or train.X for a TrainConfig field "
                             "(train.hidden=[256,256], train.teacher.horizon_s=4.8); repeatable")
    parser.add_argument("--workers", type=int, default=None,
                        help="Ray labelling workers (default: one per core; 0 = label in this process); the "
                             "dataset is the same bytes whatever this is")
    parser.add_argument("--address", default=None, help="a Ray cluster address (default: a local Ray on 127.0.0.1)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --out (kept chunks, last.pt); with --set rounds=N (more than the "
                             "run's) it goes on with more DAgger rounds")
    parser.add_argument("--refit", type=int, default=0, metavar="UPDATES",
                        help="after the run (or of a finished one, with --resume): that many more updates of final.pt "
                             "on the whole dataset, learning rate on a cosine to 0 -> refit-UPDATES.pt")
    parser.add_argument("--refit-label", choices=("hard", "soft"), default=None,
                        help="the refit's label mode (default: the run's); writes refit-LABEL-UPDATES.pt")
    parser.add_argument("--refit-temperature", type=float, default=None, metavar="M",
                        help="the refit's soft-label temperature in m of primitive cost (default: the run's); "
                             "writes refit-soft-tM-UPDATES.pt")
    parser.add_argument("--q-head", default=None, metavar="NAME.pt",
                        help="write NAME-qhead.pt next to --out's NAME.pt: the student's output layer mapped onto the "
                             "reward scale (Q = q-scale x logit + q-offset), the start of a Double DQN fine-tune "
                             "(tb3nav train --set init_from=...); nothing else runs")
    parser.add_argument("--q-scale", type=float, default=0.02, help="Q per logit (default 0.02)")
    parser.add_argument("--q-offset", type=float, default=0.8, help="Q of a zero logit (default 0.8)")
    parser.add_argument("--print-config", action="store_true", help="print the resolved config and exit")


def main(args: argparse.Namespace) -> int:
    import os

    from tb3nav.training.distill import (DistillConfig, Distiller, RunFolderExists, parse_distill_set, q_head_checkpoint,
                                         refit_config)

    if args.q_head:
        src = args.out / args.q_head
        try:
            dst = q_head_checkpoint(src, src.with_name(src.stem + "-qhead.pt"), args.q_scale, args.q_offset)
        except (ConfigError, OSError, ValueError) as exc:
            print(f"tb3nav distill: {exc}", file=sys.stderr)
            return 2
        print(f"wrote {dst}")
        return 0
    try:
        over = parse_distill_set(args.overrides)
        if args.resume and (args.out / "config.json").exists():
            saved = json.loads((args.out / "config.json").read_text())["distill"]
            if set(over) - {"rounds"}:
                raise ConfigError("--resume: the config is the run's own (config.json); only --set rounds=N "
                                  "(more rounds than the run's) may be given")
            dcfg = DistillConfig.from_dict({**saved, **over})
        else:
            dcfg = DistillConfig.from_dict({"preset": args.preset, **over})
        if args.refit > 0:  # a bad final fit is refused before the run, not after it
            refit_config(dcfg, args.refit_label, args.refit_temperature)
    except ConfigError as exc:
        print(f"tb3nav distill: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print(json.dumps({"distill": dcfg.to_dict(), "train": dcfg.train_config().to_dict()}, indent=2, sort_keys=True))
        return 0
    workers = (os.cpu_count() or 1) if args.workers is None else int(args.workers)
    try:
        d = Distiller(dcfg, args.out, workers=workers, address=args.address, resume=args.resume)
    except (RunFolderExists, ConfigError) as exc:
        print(f"tb3nav distill: {exc}", file=sys.stderr)
        return 2
    report = d.run()
    if args.refit > 0:
        d.refit(int(args.refit), args.refit_label, args.refit_temperature)
    print(json.dumps(report["summary"], indent=1))
    return 0
