"""``tb3nav eval [MODEL]``: any policy on any world set through the one engine
(:func:`tb3nav.training.rollout.run_set`).

World set (one of): ``--stage N`` (default: the model's stage), ``--worlds procedural_static |
procedural_moving`` (held-out procedural worlds), ``--map YAML [YAML ...]`` (a Nav2 map with
``--scenarios FILE|N``, or several world files with N seeded scenarios each). Policies:
``--policy`` or ``--compare model,dwa,...`` (baselines on MODEL's observation and action
table). ``--json`` writes ``{"sets": {set: {policy: {"summary", "episodes"}}}, ...}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from tb3nav.provenance import atomic_write_text, git_revision, sha256_file

POLICY_CHOICES = ("model", "dwa", "dwa_continuous", "apf", "astar")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", type=Path, nargs="?", default=None,
                        help="checkpoint (.pt) or exported model (.onnx); with --policy optional (its contract is used)")
    parser.add_argument("--policy", choices=POLICY_CHOICES, default="model",
                        help="evaluate MODEL (default) or a classical baseline (training/baselines.py)")
    parser.add_argument("--compare", default=None, metavar="LIST",
                        help="comma list of policies on the same scenarios, e.g. model,dwa,apf,astar (default: --policy)")
    parser.add_argument("--stage", type=int, default=None, help="stage 1-4 (default: the model's stage)")
    parser.add_argument("--worlds", choices=("procedural_static", "procedural_moving"), default=None,
                        help="held-out procedural worlds (one scenario per world, seeds never used in training)")
    parser.add_argument("--map", type=Path, nargs="+", default=None, metavar="YAML",
                        help="a Nav2 map (yaml + pgm) or several world files: local policies follow the global "
                             "planner's path")
    parser.add_argument("--scenarios", default=None, metavar="FILE|N",
                        help="with --map: a scenario file (YAML/CSV, one map) or a number of seeded scenarios per "
                             "map (default: --episodes)")
    parser.add_argument("--episodes", type=int, default=200, help="number of seeded scenarios (each run once)")
    parser.add_argument("--seed", type=int, default=0, help="scenario and simulator seed (same scenarios for every model)")
    parser.add_argument("--variant", choices=("ros1", "jazzy"), default=None,
                        help="stage variant (default: the model's training variant, else ros1)")
    parser.add_argument("--min-distance", type=float, default=5.0, metavar="M",
                        help="with --map and seeded scenarios: straight-line start-goal distance (m)")
    parser.add_argument("--lookahead", type=float, default=0.8, metavar="M", help="path lookahead (m) on maps")
    parser.add_argument("--guard", action="store_true",
                        help="run the robot's safety guard (tb3nav.runtime.safety) between policy and simulator")
    parser.add_argument("--jobs", type=int, default=1, help="processes for --compare (one policy each; default 1)")
    parser.add_argument("--json", type=Path, default=None, help="write the result as JSON")
    parser.add_argument("--plot", type=Path, default=None, help="write a PNG of sample trajectories")
    parser.add_argument("--trajectories", type=int, default=12, help="episodes drawn in --plot")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


class UsageError(ValueError):
    """A bad command line (exit 2)."""


def _names(args: argparse.Namespace) -> list[str]:
    names = [n.strip() for n in (args.compare or args.policy).split(",") if n.strip()]
    bad = [n for n in names if n not in POLICY_CHOICES]
    if bad or not names:
        raise UsageError(f"--compare: unknown policy {bad} (have {', '.join(POLICY_CHOICES)})")
    return names


def build_policy(name: str, model: Path | None):
    """The MODEL, or a baseline on the MODEL's contract (the default contract without one)."""
    from tb3nav.training.baselines import make_baseline
    from tb3nav.training.evaluate import load_policy

    if name == "model":
        if model is None:
            raise UsageError(f"MODEL is required unless --policy {'|'.join(POLICY_CHOICES[1:])} is given")
        return load_policy(model)
    return make_baseline(name, load_policy(model).contract if model is not None else None)


def load_model(args: argparse.Namespace):
    """The loaded MODEL (None without one): its contract is every policy's, its stage and
    training variant decide the stage set (:func:`decide_variant`)."""
    from tb3nav.training.evaluate import load_policy

    return load_policy(args.model) if args.model is not None else None


def decide_variant(args: argparse.Namespace, model: Any, names: list[str]) -> str:
    """The stage variant of EVERY policy of the call: ``--variant``, else the MODEL's training
    variant, else ``ros1``. UsageError when the model is among the policies and was trained on
    another variant than ``--variant`` (it would be judged on worlds it was not trained for)."""
    tc = (getattr(model, "train_config", {}) or {}) if model is not None else {}
    trained = tc.get("variant")
    if args.variant is not None:
        if trained and trained != args.variant and "model" in names:
            raise UsageError(f"--variant {args.variant}: the model {args.model} was trained on the {trained!r} "
                             f"stage worlds; give --variant {trained} (or no --variant) to evaluate it")
        return args.variant
    return str(trained or "ros1")


def build_set(args: argparse.Namespace, model: Any, names: list[str] | None = None):
    """The world set of the command line, ONE for every policy of the call (UsageError for a
    bad combination): the MODEL's contract (the default contract without one); a stage set is
    ``--stage`` (default: the model's stage) in :func:`decide_variant`'s variant."""
    from tb3nav.core.contract import PolicyContract
    from tb3nav.training.worldsets import map_set, named_set, stage_set, worlds_set

    names = names if names is not None else _names(args)
    kinds = [k for k in ("stage", "worlds", "map") if getattr(args, k) is not None]
    if len(kinds) > 1:
        raise UsageError(f"give one of --stage, --worlds, --map (got {', '.join('--' + k for k in kinds)})")
    contract = model.contract if model is not None else PolicyContract()
    radius = float(contract.robot["radius_m"])
    if args.map is not None:
        scen = args.scenarios
        if scen is not None and not str(scen).isdigit():
            if len(args.map) > 1:
                raise UsageError("--scenarios FILE: one --map only")
            return map_set(args.map[0], scen, args.seed, args.min_distance, radius)
        n = int(scen) if scen is not None else args.episodes
        if len(args.map) == 1:
            return map_set(args.map[0], n, args.seed, args.min_distance, radius)
        return worlds_set(args.map, n, args.seed, args.min_distance, radius)
    if args.scenarios is not None:
        raise UsageError("--scenarios: only with --map")
    if args.worlds is not None:
        return named_set(args.worlds, args.episodes, args.seed, contract=contract)
    stage = args.stage if args.stage is not None else getattr(model, "stage", None)
    if stage not in (1, 2, 3, 4):
        raise UsageError(f"--stage must be 1-4 (model stage {getattr(model, 'stage', None)!r}), got {stage!r}")
    return stage_set(int(stage), args.episodes, args.seed, contract, decide_variant(args, model, names))


def rollout_config(args: argparse.Namespace, record: int = 0):
    from tb3nav.training.rollout import RolloutConfig

    return RolloutConfig(lookahead_m=args.lookahead, seed=args.seed, record=record)


def _run_policy(args: argparse.Namespace, name: str, wset, record: int, show: bool):
    """One policy on the set: (SetResult, policy)."""
    from tb3nav.training.rollout import run_set

    policy = build_policy(name, args.model)
    from tb3nav.training.deployed import guard_factory

    guard = guard_factory(args.guard)
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=wset.episodes, desc=f"{name} {wset.name}", unit="ep", leave=False, dynamic_ncols=True)
    try:
        res = run_set(policy, wset, rollout_config(args, record), guard=guard,
                      progress=bar.update if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    return res, policy


def _job(args: argparse.Namespace, name: str, wset) -> tuple[str, dict, dict]:
    """A --jobs worker: its own policy on the call's world set; returns JSON parts."""
    from tb3nav.training.rollout import result_json

    res, policy = _run_policy(args, name, wset, 0, False)
    return name, result_json(res), _describe(policy, args, name)


def _describe(policy: Any, args: argparse.Namespace, name: str) -> dict[str, Any]:
    from tb3nav.training.baselines import action_set

    d = dict(getattr(policy, "describe", dict)())
    d.setdefault("policy", name)
    d.setdefault("action_set", action_set(policy.contract))
    d["guard"] = "runtime SafetyGuard" if args.guard else None
    d["contract"] = policy.contract.to_dict()
    if name == "model":
        d["model_format"] = "onnx" if args.model.suffix.lower() == ".onnx" else "checkpoint"
        ck = getattr(policy, "checkpoint", None)
        if ck is not None:
            d.update(train_command=ck.get("command", ""), train_counters=ck.get("counters", {}),
                     train_git_revision=ck.get("git_revision", ""))
        tc = getattr(policy, "train_config", {}) or {}
        if tc:
            d["train_config"] = tc
    else:
        d["model_format"] = "baseline"
    return d


def evaluate_cli(args: argparse.Namespace) -> dict[str, Any]:
    """Everything ``tb3nav eval`` computes, as the JSON it writes (raises UsageError / ValueError)."""
    from tb3nav.training.rollout import result_json

    if args.episodes < 1:
        raise UsageError(f"--episodes must be >= 1, got {args.episodes}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    names = _names(args)
    t0 = time.perf_counter()
    wset = build_set(args, load_model(args), names)  # one set for every policy (and every job)
    out: dict[str, dict] = {}
    policies: dict[str, dict] = {}
    plots = {}
    if args.jobs > 1 and len(names) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=min(args.jobs, len(names))) as ex:
            for name, data, desc in ex.map(_job, [args] * len(names), names, [wset] * len(names)):
                out[name], policies[name] = data, desc
    else:
        for name in names:
            res, policy = _run_policy(args, name, wset, args.trajectories if args.plot else 0,
                                      not args.no_progress and sys.stderr.isatty())
            out[name], policies[name] = result_json(res), _describe(policy, args, name)
            plots[name] = res
    stage = wset.worlds[0].stage if wset.kind == "stage" else None
    report = {"sets": {wset.name: out}, "policies": policies, "set_kind": wset.kind, "guidance": wset.guidance,
              "stage": stage, "variant": wset.worlds[0].variant if wset.kind == "stage" else None,
              "episodes": wset.episodes, "seed": args.seed, "config": dataclasses.asdict(rollout_config(args)),
              "model": str(args.model) if args.model else None,
              "model_sha256": sha256_file(args.model) if args.model else "",
              "eval_wall_s": round(time.perf_counter() - t0, 2),
              "eval_command": "tb3nav eval " + " ".join(shlex.quote(a) for a in sys.argv[2:]),
              "git_revision": git_revision()}
    if args.plot and plots:
        plot_results(plots, args.plot, f"{wset.name}: {wset.episodes} scenarios")
    return report


def plot_results(results: dict[str, Any], out: Path, title: str) -> Path:
    """One panel per policy: recorded trajectories (first world of each), planned paths dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tb3nav.sim.outcomes import OUTCOME_CODES
    from tb3nav.sim.render import draw_trajectories
    from tb3nav.training.plots import save_figure

    k = len(results)
    cols = min(k, 2)
    rows = (k + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(7.0 * cols, 4.8 * rows), dpi=110, squeeze=False)
    for ax in axes.ravel()[k:]:
        ax.axis("off")
    for ax, (name, r) in zip(axes.ravel(), results.items()):
        if not r.trajectories:
            ax.axis("off")
            continue
        world = r.trajectories[0][0]
        tr = [(xy, sc, e) for (w, xy, sc), e in zip(r.trajectories, r.episodes) if w is world]
        s = r.summary
        draw_trajectories(ax, world, [xy for xy, _, _ in tr], [OUTCOME_CODES[e["outcome"]] for _, _, e in tr],
                          starts=[(sc.start_x, sc.start_y) for _, sc, _ in tr],
                          goals=[(sc.goal_x, sc.goal_y) for _, sc, _ in tr], paths=r.paths[: len(tr)],
                          title=f"{name}: success {s['success_rate']:.2f}, collision {s['collision_rate']:.2f}, "
                                f"timeout {s['timeout_rate']:.2f}")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out)


def format_table(report: dict[str, Any]) -> str:
    """A markdown table: one row per (set, policy)."""
    def f(v, d: int = 3) -> str:
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{d}f}"

    rows = ["| set | policy | actions | success | success <= 100 s | collision | timeout | time to goal (s) | T/T_opt | "
            "SPL | path (m) | min clear (m) | p5 clear (m) | time eff. (max 0.5) |", "|" + "---|" * 14]
    for sname, res in report["sets"].items():
        for pname, r in res.items():
            s = r["summary"]
            rows.append(f"| {sname} | {pname} | {report['policies'][pname]['action_set']} | {f(s['success_rate'])} | "
                        f"{f(s.get('success_100s_rate'))} | {f(s['collision_rate'])} | {f(s['timeout_rate'])} | {f(s['mean_time_to_goal_s'], 1)} | "
                        f"{f(s['mean_time_ratio'], 2)} | {f(s['spl'])} | {f(s['mean_path_length_m'], 2)} | "
                        f"{f(s['min_clearance_m'])} | {f(s['p5_clearance_m'])} | {f(s['time_efficiency'])} |")
    return "\n".join(rows)


def main(args: argparse.Namespace) -> int:
    try:
        report = evaluate_cli(args)
    except UsageError as exc:
        print(f"tb3nav eval: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError, ImportError) as exc:  # CheckpointError, PolicyLoadError, map/scenario errors
        print(f"tb3nav eval: {exc}", file=sys.stderr)
        return 2
    print(format_table(report))
    print(f"({report['episodes']} scenarios, seed {report['seed']}, {report['eval_wall_s']} s)")
    if args.json:
        atomic_write_text(args.json, json.dumps(report, indent=2, sort_keys=True) + "\n")
        print(f"tb3nav eval: wrote {args.json}")
    if args.plot:
        print(f"tb3nav eval: wrote {args.plot}")
    return 0
