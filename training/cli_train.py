"""``tb3nav train``: train a DDQN policy in the simulator into a run folder."""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from tb3nav.training.train_config import (PRESETS, ConfigError, TrainConfig, flatten, load_config_file, make_config,
                                         parse_set)

# Flags that may change when a run is resumed (stop conditions only).
RESUMABLE_CHANGES = ("episodes", "minutes", "total_steps")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stage", type=int, help="ROBOTIS stage 1-4 (required for a new run)")
    parser.add_argument("--target", choices=("double", "dqn"), help="TD target rule (default double)")
    parser.add_argument("--seed", type=int, help="random seed (default 0)")
    parser.add_argument("--episodes", type=int, help="stop after this many episodes (0 = no limit)")
    parser.add_argument("--minutes", type=float, help="stop after this much wall-clock time (0 = no limit)")
    parser.add_argument("--total-steps", type=int, help="stop after this many env steps (0 = no limit)")
    parser.add_argument("--num-envs", type=int, help="number of vectorized envs")
    parser.add_argument("--guard", action="store_const", const=True, default=None,
                        help="train as deployed: the robot's safety rules (tb3nav.runtime.safety, as eval --guard) "
                             "between policy and simulator (= --set guard=true)")
    parser.add_argument("--config", type=Path, help="JSON/YAML file of config fields")
    parser.add_argument("--preset", choices=PRESETS, default=None, help="fast (default), paper or general")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override any config key (repeatable; dotted, or the flat names of older configs), "
                             "e.g. --set learner.lr=1e-3 --set sim.lidar_noise_sigma_m=0.02")
    parser.add_argument("--out", type=Path, help="run folder, e.g. runs/NAME")
    parser.add_argument("--resume", nargs="?", const=True, default=False, metavar="RUN",
                        help="continue the run in --out (or in RUN) from its last checkpoint")
    parser.add_argument("--refill-replay", action="store_true",
                        help="with --resume of an exact_resume run whose replay file is missing or does not match "
                             "last.pt: continue with an empty replay buffer (a warning; the run is then no longer "
                             "bit-identical to an uninterrupted one)")
    parser.add_argument("--force", action="store_true", help="replace a run already in --out")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--print-config", action="store_true", help="print the resolved config and exit")


def _typed_flags(args: argparse.Namespace) -> dict:
    d = {}
    for flag, key in (("stage", "stage"), ("target", "target"), ("seed", "seed"), ("episodes", "episodes"),
                      ("minutes", "minutes"), ("total_steps", "total_steps"), ("num_envs", "num_envs"),
                      ("guard", "guard")):
        v = getattr(args, flag)
        if v is not None:
            d[key] = v
    return d


def resolve_config(args: argparse.Namespace) -> TrainConfig:
    """The config of a new run from preset, --config, typed flags and --set (in that order)."""
    layers = []
    if args.config is not None:
        layers.append(load_config_file(args.config))
    preset = args.preset or (layers[0].get("preset") if layers and "preset" in layers[0] else "fast")
    layers.append(flatten(_typed_flags(args)))
    layers.append(parse_set(args.overrides))
    if preset != "general" and not any("sim.stage" in layer for layer in layers):
        raise ConfigError("--stage: required for a new run (1-4; the general preset trains on all worlds)")
    return make_config(preset, *layers)


def _resume_config(args: argparse.Namespace, out: Path) -> TrainConfig:
    from tb3nav.training.train_config import flat_dict, with_changes

    path = out / "config.json"
    try:
        saved = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"--resume {out}: cannot read {path} ({exc})") from None
    cfg = TrainConfig.from_dict(saved)
    changes = {**flatten(_typed_flags(args)), **parse_set(args.overrides)}
    if args.preset is not None and args.preset != cfg.preset:
        raise ConfigError(f"--resume: the run uses preset {cfg.preset!r}; --preset cannot change it")
    if args.config is not None:
        raise ConfigError("--resume: --config cannot be combined with --resume (the run's config.json is used)")
    now = flat_dict(cfg)
    bad = {k: v for k, v in changes.items()
           if k not in RESUMABLE_CHANGES and json.loads(json.dumps(v)) != now.get(k)}
    if bad:
        raise ConfigError(
            f"--resume: cannot change {sorted(bad)} of an existing run (only {list(RESUMABLE_CHANGES)})"
        )
    stops = {k: v for k, v in changes.items() if k in RESUMABLE_CHANGES}
    if stops:
        cfg = with_changes(cfg, **stops)
        path.write_text(cfg.to_json() + "\n")
    return cfg


def main(args: argparse.Namespace) -> int:
    from tb3nav.training.checkpoint import CheckpointError, CheckpointWriteError

    resume = bool(args.resume)
    out = args.out
    if isinstance(args.resume, str):
        if out is not None and Path(args.resume) != out:
            print(f"tb3nav train: --resume {args.resume} and --out {out} disagree", file=sys.stderr)
            return 2
        out = Path(args.resume)
    if out is None and not args.print_config:
        print("tb3nav train: --out RUN_FOLDER is required (e.g. --out runs/stage1)", file=sys.stderr)
        return 2
    if resume and args.force:
        print("tb3nav train: --resume and --force exclude each other", file=sys.stderr)
        return 2
    if args.refill_replay and not resume:
        print("tb3nav train: --refill-replay needs --resume", file=sys.stderr)
        return 2
    try:
        cfg = _resume_config(args, out) if resume else resolve_config(args)
    except ConfigError as exc:
        print(f"tb3nav train: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        print(cfg.to_json())
        return 0
    from tb3nav.training.trainer import DeviceError, RunFolderError, Trainer, prepare_run_folder, resolve_device

    try:
        resolve_device(cfg.learner.device)  # device=cuda without a GPU: refused before the run folder is touched
    except DeviceError as exc:
        print(f"tb3nav train: {exc}", file=sys.stderr)
        return 2

    try:
        prepare_run_folder(out, resume=resume, force=args.force)
    except RunFolderError as exc:
        print(f"tb3nav train: {exc}", file=sys.stderr)
        return 2
    command = "tb3nav train " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 1 else ""
    from tb3nav.training.envs import train_env_count

    where = "mixture of worlds" if cfg.worlds == "mixture" else f"stage {cfg.sim.stage}"
    print(f"tb3nav train: {where}, preset {cfg.preset}, target {cfg.target}, seed {cfg.seed}, "
          f"{train_env_count(cfg)} env(s) -> {out}{' (resumed)' if resume else ''}", file=sys.stderr, flush=True)
    try:
        result = Trainer(cfg, out, resume=resume, progress=not args.no_progress, command=command,
                         refill_replay=args.refill_replay).run()
    except (CheckpointError, CheckpointWriteError, ConfigError) as exc:
        print(f"tb3nav train: {exc}", file=sys.stderr)
        return 1
    c = result["counters"]
    print(f"tb3nav train: stopped ({result['stop_reason']}) after {c['episodes']} episodes, "
          f"{c['env_steps']} env steps, {c['wall_s'] / 60:.2f} min; success (last 100 goals/attempts) "
          f"{result['success_rate_100']:.3f}; checkpoint {out / ('last.pt' if result['interrupted'] else 'final.pt')}",
          file=sys.stderr)
    if result["interrupted"]:
        print(f"tb3nav train: interrupted; continue with: tb3nav train --resume {out}", file=sys.stderr)
        return 130
    return 0
