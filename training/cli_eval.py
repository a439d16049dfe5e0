"""``tb3nav eval MODEL``: greedy evaluation of a checkpoint (.pt) or ONNX model (.onnx)."""

from __future__ import annotations

import argparse
import json
import math
import shlex
import sys
import time
from pathlib import Path

from tb3nav.provenance import atomic_write_text, git_revision, sha256_file


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", type=Path, nargs="?", default=None,
                        help="checkpoint (.pt) or exported model (.onnx); with --policy optional (its contract is used)")
    parser.add_argument("--policy", choices=("model", "dwa", "apf", "astar"), default="model",
                        help="evaluate MODEL (default) or a classical baseline (training/baselines.py)")
    parser.add_argument("--stage", type=int, default=None, help="stage 1-4 (default: the model's stage)")
    parser.add_argument("--episodes", type=int, default=200, help="number of seeded scenarios (each run once)")
    parser.add_argument("--seed", type=int, default=0, help="scenario seed (same scenarios for every model)")
    parser.add_argument("--variant", choices=("ros1", "jazzy"), default=None,
                        help="world variant (default: the model's training variant, else ros1)")
    parser.add_argument("--json", type=Path, default=None, help="write the result as JSON")
    parser.add_argument("--plot", type=Path, default=None, help="write a PNG of sample trajectories")
    parser.add_argument("--trajectories", type=int, default=12, help="episodes drawn in --plot")
    parser.add_argument("--worlds", choices=("procedural_static", "procedural_moving"), default=None,
                        help="evaluate on held-out procedural worlds (one scenario per world, seeds never "
                             "used in training) instead of a stage; metrics include clearance and time efficiency")
    parser.add_argument("--map", type=Path, default=None, metavar="YAML",
                        help="evaluate on a Nav2 map (yaml + pgm) instead of a stage: local policies follow "
                             "the global planner's path (training/map_eval.py)")
    parser.add_argument("--scenarios", default=None, metavar="FILE|N",
                        help="with --map: a scenario file (YAML/CSV, start pose + goal per line) or a number "
                             "of seeded scenarios (default: --episodes seeded, >= --min-distance apart)")
    parser.add_argument("--compare", default=None, metavar="LIST",
                        help="with --map: comma list of policies on the same scenarios, e.g. model,dwa,apf,astar "
                             "(default: --policy alone)")
    parser.add_argument("--min-distance", type=float, default=5.0, metavar="M",
                        help="with --map and seeded scenarios: straight-line start-goal distance (m)")
    parser.add_argument("--lookahead", type=float, default=0.8, metavar="M", help="with --map: path lookahead (m)")


def _write_json(path: Path, summary: dict) -> None:
    """The summary as JSON (NaN -> null), written atomically."""
    clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in summary.items()}
    atomic_write_text(path, json.dumps(clean, indent=2, sort_keys=True) + "\n")


def _run_info(args: argparse.Namespace, t0: float, model: str) -> dict:
    """What every eval report records about its run: model (and its sha256), wall time (s),
    the command line and the git revision."""
    return {"model": model, "model_sha256": sha256_file(args.model) if args.model else "",
            "eval_wall_s": round(time.perf_counter() - t0, 2),
            "eval_command": "tb3nav eval " + " ".join(shlex.quote(a) for a in sys.argv[2:]),
            "git_revision": git_revision()}


def main(args: argparse.Namespace) -> int:
    from tb3nav.training.baselines import cli_policy
    from tb3nav.training.evaluate import evaluate, load_policy, plot_trajectories

    if args.episodes < 1:
        print(f"tb3nav eval: --episodes must be >= 1, got {args.episodes}", file=sys.stderr)
        return 2
    if args.map is not None:
        return main_map(args)
    try:
        policy = cli_policy(args)  # the MODEL, or a baseline with --policy
    except Exception as exc:  # CheckpointError, PolicyLoadError, FileNotFoundError, ImportError
        print(f"tb3nav eval: {exc}", file=sys.stderr)
        return 2
    if args.worlds:
        return _main_worlds(args, policy)
    stage = args.stage if args.stage is not None else policy.stage
    if stage not in (1, 2, 3, 4):
        print(f"tb3nav eval: --stage must be 1-4 (model stage {policy.stage!r}), got {stage!r}", file=sys.stderr)
        return 2
    tc = getattr(policy, "train_config", {}) or {}
    variant = args.variant or tc.get("variant", "ros1")
    t0 = time.perf_counter()
    try:
        res = evaluate(policy, int(stage), episodes=args.episodes, seed=args.seed, variant=variant,
                       record=args.trajectories)
    except ValueError as exc:
        print(f"tb3nav eval: {exc}", file=sys.stderr)
        return 2
    s = dict(res.summary)
    s.update(_run_info(args, t0, str(args.model) if args.model else args.policy))
    s.update(getattr(policy, "describe", dict)())
    s["model_format"] = ("onnx" if args.model.suffix.lower() == ".onnx" else "checkpoint") if args.model else "baseline"
    ck = getattr(policy, "checkpoint", None)
    if ck is not None:
        s["train_command"] = ck.get("command", "")
        s["train_counters"] = ck.get("counters", {})
        s["train_git_revision"] = ck.get("git_revision", "")
    if tc:
        s["train_config"] = tc
    print(f"stage {stage} ({variant}), {args.episodes} scenarios, seed {args.seed}: success {s['success_rate']:.3f}, "
          f"collision {s['collision_rate']:.3f}, timeout {s['timeout_rate']:.3f}, mean steps to goal "
          f"{s['mean_steps_to_goal']:.1f}, mean path {s['mean_path_length_m']:.2f} m ({s['eval_wall_s']} s)")
    if args.json:
        _write_json(args.json, s)
    if args.plot:
        plot_trajectories(res, args.plot)
        print(f"tb3nav eval: wrote {args.plot}")
    return 0


def _main_worlds(args: argparse.Namespace, policy) -> int:
    """``--worlds``: a held-out procedural set through :func:`tb3nav.training.eval_sets.evaluate_set`."""
    from tb3nav.training.eval_sets import evaluate_set, named_set

    t0 = time.perf_counter()
    ws = named_set(args.worlds, args.episodes, args.seed)
    from tb3nav.training.baselines import cli_policy

    make = (lambda: policy) if not hasattr(policy, "bind") else (lambda: cli_policy(args))
    s = dict(evaluate_set(make, ws, seed=args.seed).summary)
    s.update(_run_info(args, t0, str(args.model) if args.model else args.policy))
    print(f"{s['set']}: {s['episodes']} worlds: success {s['success_rate']:.3f}, collision {s['collision_rate']:.3f}, "
          f"timeout {s['timeout_rate']:.3f}, time efficiency {s['time_efficiency']:.3f}, p5 clearance "
          f"{s['p5_clearance_m']:.3f} m ({s['eval_wall_s']} s)")
    if args.json:
        _write_json(args.json, s)
    return 0


def main_map(args: argparse.Namespace) -> int:
    """``tb3nav eval --map``: every policy of --compare (or --policy) on the map's scenarios."""
    import argparse as _ap

    from tb3nav.training.baselines import cli_policy
    from tb3nav.training.map_eval import (MapEvalConfig, evaluate_sets, format_table, nav2_world_set, plot_set,
                                          results_to_json, seeded_world_set)

    names = [n.strip() for n in (args.compare or args.policy).split(",") if n.strip()]
    policies = {}
    try:
        for name in names:
            policies[name] = cli_policy(_ap.Namespace(policy=name, model=args.model))
    except Exception as exc:  # noqa: BLE001 - CheckpointError, PolicyLoadError, FileNotFoundError, ValueError
        print(f"tb3nav eval: {exc}", file=sys.stderr)
        return 2
    radius = float(next(iter(policies.values())).contract.robot["radius_m"])
    t0 = time.perf_counter()
    try:
        scen = args.scenarios
        if scen is not None and not str(scen).isdigit():
            wset = nav2_world_set(args.map, scen, radius)
        else:
            from tb3nav.sim.nav2map import load_nav2_map

            n = int(scen) if scen is not None else args.episodes
            wset = seeded_world_set(load_nav2_map(args.map), n, args.seed, args.min_distance, radius)
        cfg = MapEvalConfig(lookahead_m=args.lookahead, seed=args.seed)
        results = evaluate_sets(policies, [wset], cfg)
    except ValueError as exc:  # ScenarioFileError, map errors, unreachable scenarios
        print(f"tb3nav eval: {exc}", file=sys.stderr)
        return 2
    print(format_table(results))
    out = results_to_json(results, cfg)
    out.update(map=str(args.map), scenarios=str(args.scenarios or f"{args.episodes} seeded"), seed=args.seed,
               **_run_info(args, t0, str(args.model) if args.model else ""))
    if args.json:
        atomic_write_text(args.json, json.dumps(out, indent=2, sort_keys=True) + "\n")
        print(f"tb3nav eval: wrote {args.json}")
    if args.plot:
        plot_set(wset.world, results[wset.name], args.plot, title=f"{wset.name}: {len(wset.scenarios)} scenarios")
        print(f"tb3nav eval: wrote {args.plot}")
    return 0
