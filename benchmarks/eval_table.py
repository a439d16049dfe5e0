"""Evaluation suite: learned models vs classical baselines, nominal and under sim-to-real shifts.

Writes ``docs/evaluation.md`` (tables generated here, never edited by hand) and PNGs in
``docs/img/eval_*.png``. For each stage: the shipped model ``models/stage<N>.pt``, the
domain-randomised ``models/stage<N>_dr.pt`` where it exists, DWA (at the contract's speed,
and at the burger's top speed as a separate row), APF and A* + pure pursuit, all on the same
seeded scenarios as ``tb3nav eval`` (``make_scenarios(config, episodes, seed)``), each stage's
scenarios in one batched vector env. The baselines are first tuned by a small grid search on
a different scenario seed (``--tune-seed``). Usage::

    python benchmarks/eval_table.py                       # all stages with a model, 200 episodes
    python benchmarks/eval_table.py --stages 1,2 --episodes 50 --robust-episodes 50
    python benchmarks/eval_table.py --no-tune             # use the code defaults (TUNED)

Nothing heavy is imported at module level.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import platform
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from tb3nav.provenance import git_revision

# ---------------------------------------------------------------- conditions
# name -> (label, sim_overrides, control period (s) or None, max_steps or None)
# Nominal: the simulator's LDS-01 model with sigma 0.01 m (Gazebo's) and nothing else.
ACTUATION_NOISE = {"v_scale_sigma": 0.1, "w_scale_sigma": 0.1, "w_add_sigma_rad_s": 0.1}
CONDITIONS: dict[str, tuple[str, dict, float | None, int | None]] = {
    "nominal": ("nominal (sigma 0.01 m)", {}, None, None),
    "noise0.03": ("range noise sigma 0.03 m", {"lidar_noise_sigma_m": 0.03}, None, None),
    "noise0.05": ("range noise sigma 0.05 m", {"lidar_noise_sigma_m": 0.05}, None, None),
    "drop0.1": ("beam dropout 10 %", {"dr": {"beam_dropout_prob": 0.1}}, None, None),
    "drop0.3": ("beam dropout 30 %", {"dr": {"beam_dropout_prob": 0.3}}, None, None),
    "noise0.03+drop0.3": ("sigma 0.03 m + dropout 30 %",
                          {"lidar_noise_sigma_m": 0.03, "dr": {"beam_dropout_prob": 0.3}}, None, None),
    "lds02": ("LDS-02 scans (~385 rays, NaN)", {"lidar_model": "lds02"}, None, None),
    "latency1": ("one-step action latency", {"dr": {"action_latency_steps": 1}}, None, None),
    "actuation": ("actuation noise (v, w x N(1, 0.1), w + N(0, 0.1))", {"dr": ACTUATION_NOISE}, None, None),
    "period0.1": ("control period 0.1 s (1000 steps)", {}, 0.1, 1000),
}
NOISE_SWEEP = ("nominal", "noise0.03", "noise0.05")
DROPOUT_SWEEP = ("nominal", "drop0.1", "drop0.3")
GOAL_CONDITIONS = ("drop0.3", "noise0.03", "noise0.03+drop0.3")
GOAL_MAX_DROP = 0.05

# ---------------------------------------------------------------- tuning grids
TUNE_GRIDS: dict[str, dict[str, tuple]] = {
    "dwa": {"horizon_s": (1.5, 2.5, 3.5), "w_clearance": (0.2, 0.5), "safety_m": (0.05, 0.08, 0.12, 0.16),
            "w_progress": (0.5, 1.0)},
    "apf": {"k_rep": (0.05, 0.1, 0.2, 0.4), "influence_m": (0.3, 0.5, 0.8), "k_w": (0.5, 1.0, 2.0)},
    "astar": {"margin_m": (0.02, 0.05, 0.08), "lookahead_m": (0.2, 0.3, 0.45), "cost_weight": (0.0, 2.0)},
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=int, default=200, help="scenarios per stage and policy (nominal)")
    parser.add_argument("--robust-episodes", type=int, default=None,
                        help="scenarios per robustness condition (default: --episodes)")
    parser.add_argument("--stages", default="1,2,3,4", help="comma-separated stages (those without a model "
                        "are evaluated for the baselines only)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation scenario seed (tb3nav eval's default)")
    parser.add_argument("--tune-seed", type=int, default=1000, help="scenario seed of the baseline grid search")
    parser.add_argument("--tune-episodes", type=int, default=100, help="scenarios per stage and grid point")
    parser.add_argument("--no-tune", action="store_true", help="skip the grid search, use the code's TUNED values")
    parser.add_argument("--tune-only", action="store_true", help="only run the grid search and print the winners")
    parser.add_argument("--models", type=Path, default=Path("models"), help="folder with stage<N>[_dr].pt")
    parser.add_argument("--out", type=Path, default=Path("docs/evaluation.md"), help="the markdown report")
    parser.add_argument("--img", type=Path, default=Path("docs/img"), help="folder of the PNGs")
    parser.add_argument("--json", type=Path, default=None, help="also write every number as JSON")
    parser.add_argument("--render-json", type=Path, default=None,
                        help="only re-write the markdown from a --json file of an earlier run (same numbers)")
    parser.add_argument("--conditions", default=",".join(CONDITIONS),
                        help=f"robustness conditions (default all: {','.join(CONDITIONS)})")


# ---------------------------------------------------------------- helpers
class Retimed:
    """A policy run at another control period (its contract's period replaced)."""

    def __init__(self, policy: Any, period_s: float) -> None:
        self.inner = policy
        self.contract = dataclasses.replace(policy.contract, control_period_s=float(period_s))

    def act_batch(self, states):
        return self.inner.act_batch(states)

    def bind(self, env) -> None:
        getattr(self.inner, "bind", lambda _e: None)(env)


def run_condition(policy: Any, stage: int, condition: str, episodes: int, seed: int, record: int = 0):
    """``evaluate`` under one of :data:`CONDITIONS` (EvalResult)."""
    from tb3nav.training.evaluate import evaluate

    if condition not in CONDITIONS:
        raise ValueError(f"condition: {condition!r} is not one of {list(CONDITIONS)}")
    _, overrides, period, max_steps = CONDITIONS[condition]
    pol = Retimed(policy, period) if period else policy
    return evaluate(pol, stage, episodes=episodes, seed=seed, max_steps=max_steps,
                    sim_overrides=json.loads(json.dumps(overrides)), record=record)


def default_contract():
    """The contract the training defaults (fast preset) give a model."""
    from tb3nav.training.config import make_config

    return make_config("fast").policy_contract()


def summary_row(res, period_s: float) -> dict[str, Any]:
    s = res.summary
    steps = s["mean_steps_to_goal"]
    return {
        "success": s["success_rate"], "collision": s["collision_rate"], "timeout": s["timeout_rate"],
        "time_s": steps * period_s if steps == steps else math.nan,
        "path_m": s["mean_path_length_m"], "episodes": s["episodes"],
    }


def tune(name: str, contracts: dict[int, Any], stages: list[int], episodes: int, seed: int,
         log=print) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Grid search of one baseline: mean success over ``stages`` on the tuning seed.

    Ties are broken by a lower mean collision rate, then fewer steps to the goal. Returns
    the best parameter dict and every grid point's result.
    """
    import itertools

    from tb3nav.training.baselines import make_baseline
    from tb3nav.training.evaluate import evaluate

    grid = TUNE_GRIDS[name]
    keys = list(grid)
    rows = []
    for values in itertools.product(*(grid[k] for k in keys)):
        params = dict(zip(keys, values))
        succ, coll, steps = [], [], []
        for st in stages:
            res = evaluate(make_baseline(name, contracts[st], **params), st, episodes=episodes, seed=seed, record=0)
            succ.append(res.summary["success_rate"])
            coll.append(res.summary["collision_rate"])
            m = res.summary["mean_steps_to_goal"]
            steps.append(m if m == m else 500.0)
        row = {"params": params, "success": sum(succ) / len(succ), "collision": sum(coll) / len(coll),
               "steps": sum(steps) / len(steps), "per_stage": dict(zip(stages, succ))}
        rows.append(row)
    rows.sort(key=lambda r: (-r["success"], r["collision"], r["steps"]))
    log(f"  tuned {name}: {rows[0]['params']} -> mean success {rows[0]['success']:.3f} "
        f"({len(rows)} grid points)")
    return rows[0]["params"], rows


# ---------------------------------------------------------------- plots
def plot_sweeps(robust: dict, stages: list[int], out: Path) -> Path | None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tb3nav.training.plots import save_figure

    sweeps = [(NOISE_SWEEP, [0.01, 0.03, 0.05], "range noise sigma (m)"),
              (DROPOUT_SWEEP, [0.0, 10.0, 30.0], "beam dropout (%)")]
    fig, axes = plt.subplots(2, len(stages), figsize=(3.6 * len(stages), 6.4), squeeze=False)
    colours = {"model": "C0", "model (DR)": "C3", "dwa": "C1", "apf": "C2", "astar": "C7"}
    for j, st in enumerate(stages):
        for i, (conds, xs, label) in enumerate(sweeps):
            ax = axes[i, j]
            lo = 1.0
            for pol, by_cond in robust.get(st, {}).items():
                pts = [(x, by_cond[c]["success"]) for c, x in zip(conds, xs) if c in by_cond]
                name = "model (DR)" if pol.endswith("_dr") else "model" if pol.startswith("stage") else pol
                if pts:
                    ax.plot(*zip(*pts), "o-", label=name, color=colours.get(name))
                    lo = min(lo, min(p[1] for p in pts))
            ax.set_xlabel(label)
            ax.set_ylim(max(0.0, math.floor((lo - 0.05) * 10) / 10), 1.01)
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel("success rate")
            ax.set_title(f"stage {st}", fontsize=10)
    seen: dict[str, Any] = {}
    for ax in axes.ravel():
        for h, lab in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    handles, labels = list(seen.values()), list(seen)
    if not handles:
        plt.close(fig)
        return None
    fig.legend(handles, labels, loc="lower center", ncol=min(6, len(labels)), fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save_figure(fig, out, dpi=100)


def plot_trajectory_panels(results: dict[str, Any], stage: int, out: Path, n: int = 8) -> Path:
    """One panel per policy: the first ``n`` scenarios of a stage (same starts and goals)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tb3nav.sim.render import draw_trajectories
    from tb3nav.training.plots import save_figure

    names = list(results)
    fig, axes = plt.subplots(1, len(names), figsize=(3.4 * len(names), 3.7), squeeze=False)
    for ax, name in zip(axes[0], names):
        res = results[name]
        trajs = res.trajectories[:n]
        scen = res.scenarios[:len(trajs)]
        draw_trajectories(ax, res.world, trajs, [res.per_episode[k]["outcome"] for k in range(len(trajs))],
                          starts=[(c.start_x, c.start_y) for c in scen], goals=[(c.goal_x, c.goal_y) for c in scen],
                          title=f"{name}: success {res.summary['success_rate']:.2f}", legend=False)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlabel("")
        ax.set_ylabel("")
    fig.suptitle(f"stage {stage}, first {n} scenarios (o start, * goal; green goal, red X collision, "
                 f"orange square timeout)",
                 fontsize=9)
    fig.tight_layout()
    return save_figure(fig, out, dpi=100)


# ---------------------------------------------------------------- markdown
def _pct(x: float) -> str:
    return "-" if x != x else f"{100 * x:.1f}"


def _num(x: float, fmt: str = "{:.1f}") -> str:
    return "-" if x is None or x != x else fmt.format(x)


def write_markdown(report: dict[str, Any], out: Path) -> None:
    L: list[str] = []
    a = report["args"]
    L += ["# Evaluation: learned planner vs classical baselines", "",
          "Generated by `benchmarks/eval_table.py` — every number below comes from that script; "
          "do not edit them by hand. Reproduce with:", "",
          f"    {report['command']}", "",
          f"git revision `{report['git_revision']}`, {report['date']}, {report['machine']}, "
          f"wall time {report['wall_s']:.0f} s.", ""]
    L += ["## How to use", "",
          "    tb3nav eval --policy dwa --stage 2                  # a baseline on tb3nav eval's scenarios",
          "    tb3nav eval models/stage2.pt --policy astar         # a baseline with that model's contract",
          "    tb3nav eval models/stage2.pt --stage 2 --json r.json  # the model itself",
          "    python benchmarks/eval_table.py [--stages 1,2] [--episodes 200] [--robust-episodes N]",
          "        [--conditions nominal,drop0.3,...] [--no-tune | --tune-only] [--json all.json]", "",
          "In code: `tb3nav.training.baselines.make_baseline('dwa' | 'apf' | 'astar', contract, "
          "linear_m_s=None, **params)` gives a policy (`.contract`, `.act_batch(states)`; the A* one also "
          "`.bind(env)`, which `evaluate()` calls once the vector env exists) for "
          "`tb3nav.training.evaluate.evaluate(policy, stage, episodes, seed, sim_overrides=...)`. "
          "`SimConfig(lidar_model=\"lds02\")` builds observations from LDS-02-like scans.", ""]
    L += ["## Set-up", "",
          f"- Scenarios: `make_scenarios(config, episodes, seed)` of `tb3nav eval` (random free start and "
          f"yaw, a goal by the stage's rule >= 0.5 m away, random obstacle phase), seed {a['seed']}, "
          f"{a['episodes']} per stage and policy (robustness: {report['robust_episodes']}); each run once, "
          f"all of a stage in one batched vector env, `reset` mode, 500-step limit (100 s).",
          "- Every policy sees the same observation (the stage's shipped model's contract: 24 beams, "
          "goal distance and heading; its reduction is given per stage) and drives the same robot "
          f"({report['robot']}: radius {report['radius_m']} m) with the same discrete action table "
          f"(omega {report['omegas']} rad/s at a constant {report['linear_m_s']} m/s). The env executes only "
          "these actions, so DWA's velocity search space is exactly that table (no acceleration limits in "
          "the sim, so all of it is in the dynamic window), and APF / pure pursuit map their continuous "
          "omega to the nearest table entry: same action set as the RL policy. There is no continuous-"
          "command row.",
          f"- `dwa@{report['vmax']}` is DWA at the burger's top speed {report['vmax']} m/s (same omegas), a "
          "separate row: the learned models and the other rows use the contract's "
          f"{report['linear_m_s']} m/s.",
          "- `astar` is a map-aware upper bound on the static world, not a fair competitor: it gets the "
          "true pose and the world (`policy.bind(env)`), rasterises the static segments and cylinders "
          "at 0.05 m inflated by the robot radius + a margin, plans 8-connected A* (octile heuristic, "
          "an extra cost near obstacles) per episode and follows the path with pure pursuit, taking the "
          "action nearest to the pure-pursuit omega among those whose arc over 1 s keeps clear of the "
          "static map. It does not use the lidar, so it cannot see the moving cylinders of stages 3-4.",
          "- Time to goal = mean steps to goal x control period, over successful episodes; path length "
          "likewise.", ""]
    # tuning
    L += ["## Baseline tuning", "",
          f"Grid search per baseline on a different scenario seed ({a['tune_seed']}, {a['tune_episodes']} "
          f"scenarios per stage, stages {report['tune_stages']}), one parameter set for all stages, "
          "chosen by the mean success rate (ties: fewer collisions, then fewer steps).", ""]
    if report.get("tuning"):
        for name, t in report["tuning"].items():
            grid = ", ".join(f"`{k}` in {list(v)}" for k, v in TUNE_GRIDS[name].items())
            L.append(f"- **{name}** ({len(t['rows'])} points: {grid}): chosen `{t['best']}`; "
                     f"tuning-seed success {_pct(t['rows'][0]['success'])} % (worst point "
                     f"{_pct(t['rows'][-1]['success'])} %). Code defaults (`TUNED`) "
                     f"{'match' if t['matches_defaults'] else 'differ: ' + str(t['defaults'])}.")
    else:
        L.append("Skipped (`--no-tune`): the code's `TUNED` defaults were used.")
    L.append("")
    # nominal tables
    L += ["## Nominal conditions", ""]
    for st in report["stages"]:
        rows = report["nominal"][st]
        L += [f"### Stage {st}", "", f"Observation: `{report['reductions'][st]}` reduction (the stage's model "
              "contract; every row uses it).", "",
              "| policy | success % | collision % | timeout % | time to goal (s) | path (m) |",
              "|---|---:|---:|---:|---:|---:|"]
        for name, r in rows.items():
            L.append(f"| {name} | {_pct(r['success'])} | {_pct(r['collision'])} | {_pct(r['timeout'])} | "
                     f"{_num(r['time_s'])} | {_num(r['path_m'], '{:.2f}')} |")
        L += ["", f"![stage {st} trajectories](img/eval_trajectories_stage{st}.png)", ""]
    if report["missing_models"]:
        L += [f"No shipped model for stage(s) {report['missing_models']} at the time of this run: "
              "baselines only there.", ""]
    # robustness
    conds = report["conditions"]
    L += ["## Robustness (success %)", "",
          "Each shift alone on the same scenarios; the simulator's domain-randomisation fields "
          "(`SimConfig.dr`) and `lidar_model=\"lds02\"` (a new ray count of "
          "378-392 and end angles jittered by N(0, 0.004 rad) every scan, NaN for no return and "
          "outside the real 0.16-8 m, reported limits 0-100 m, reduced by the runtime's "
          "`ScanReducer` as on the robot). Control period 0.1 s: the policy's contract period "
          "replaced (each action lasts half as long), 1000 steps (same 100 s). Columns:", ""]
    L += [f"- `{c}`: {CONDITIONS[c][0]}" for c in conds]
    L.append("")
    for st in report["stages"]:
        L += [f"### Stage {st}", "", "| policy | " + " | ".join(f"`{c}`" for c in conds) + " |",
              "|---|" + "---:|" * len(conds)]
        for name, by in report["robust"][st].items():
            L.append(f"| {name} | " + " | ".join(_pct(by[c]["success"]) if c in by else "-" for c in conds) + " |")
        L.append("")
    L += ["![success vs noise and dropout](img/eval_robustness.png)", ""]
    # DR model
    if report.get("dr_models"):
        L += ["## The domain-randomised model", "",
              "Same preset, stage and env-step budget as the plain model (`--total-steps` = its env steps), "
              "with `SimConfig.dr` options on. Two DR runs were trained (this one and a stronger one: "
              "`range_noise_sigma_m=0.05, beam_dropout_prob=0.2, v/w_scale_sigma=0.1, w_add_sigma_rad_s=0.05, "
              "control_period_jitter_s=0.02`); the shipped one was picked by mean success over nominal and "
              "the shifts on the tuning seed, not on the evaluation seed. One training seed each: "
              "differences of a few points between runs are within run-to-run noise.", ""]
        for st, info in report["dr_models"].items():
            cnt = info.get("counters") or {}
            L.append(f"- stage {st}: `{info['path']}`, trained with `{info['command']}` "
                     f"({cnt.get('env_steps')} env steps, {_num(cnt.get('wall_s'), '{:.0f}')} s).")
        L.append("")
    # goal
    L += ["## Goal check", "",
          f"Goal: each stage's model beats DWA and APF on success at nominal conditions, and loses at "
          f"most {int(GOAL_MAX_DROP * 100)} points of success under 30 % dropout, under sigma 0.03 m "
          "noise, and under both together.", ""]
    for line in report["goal_lines"]:
        L.append(f"- {line}")
    L.append("")
    out.parent.mkdir(parents=True, exist_ok=True)
    # keep the general model's block (benchmarks/general_table.py) at the top of the file
    old = out.read_text() if out.exists() else ""
    keep = ""
    if "<!-- general-table:begin -->" in old and "<!-- general-table:end -->" in old:
        end = "<!-- general-table:end -->"
        keep = old[old.index("<!-- general-table:begin -->"): old.index(end) + len(end)] + "\n\n"
    out.write_text(keep + "\n".join(L) + "\n")


def goal_lines(report: dict[str, Any]) -> list[str]:
    lines = []
    for st in report["stages"]:
        nominal = report["nominal"][st]
        for model in [m for m in nominal if m.startswith("stage")]:
            s = nominal[model]["success"]
            cmp = {b: ("beats" if s > nominal[b]["success"] else "ties" if s == nominal[b]["success"]
                       else "does NOT beat") for b in ("dwa", "apf") if b in nominal}
            parts = [f"stage {st} `{model}`: nominal {_pct(s)} % vs " + ", ".join(
                f"{b} {_pct(nominal[b]['success'])} % ({v})" for b, v in cmp.items())]
            rob = report["robust"][st].get(model, {})
            drops = []
            ok_all = all(v == "beats" for v in cmp.values())
            tie = all(v in ("beats", "ties") for v in cmp.values()) and not ok_all
            for c in GOAL_CONDITIONS:
                if c in rob and "nominal" in rob:
                    d = rob["nominal"]["success"] - rob[c]["success"]
                    ok = d <= GOAL_MAX_DROP + 1e-12
                    drops.append(f"{c} {-100 * d:+.1f} pts ({'ok' if ok else 'too much'})")
            parts.append("; ".join(drops))
            robust_ok = all("too much" not in d for d in drops)
            parts.append("**holds**" if ok_all and robust_ok else
                         "**does not hold (nominal: a tie, not a win)**" if tie and robust_ok else "**does not hold**")
            lines.append("; ".join(p for p in parts if p))
    return lines or ["no shipped model was evaluated"]


# ---------------------------------------------------------------- main
def main(args: argparse.Namespace) -> int:
    import dataclasses as dc

    from tb3nav.training import baselines as B
    from tb3nav.training.evaluate import load_policy

    t0 = time.perf_counter()
    if args.render_json:
        report = json.loads(args.render_json.read_text())
        for key in ("nominal", "robust", "reductions", "dr_models"):
            report[key] = {int(k): v for k, v in report.get(key, {}).items()}
        report["goal_lines"] = goal_lines(report)
        write_markdown(report, args.out)
        print(f"eval_table: wrote {args.out} from {args.render_json}")
        return 0
    try:
        stages = [int(s) for s in str(args.stages).split(",") if s.strip()]
    except ValueError:
        print(f"eval_table: --stages must be comma-separated integers, got {args.stages!r}", file=sys.stderr)
        return 2
    if not stages or any(s not in (1, 2, 3, 4) for s in stages):
        print(f"eval_table: --stages must be in 1-4, got {args.stages!r}", file=sys.stderr)
        return 2
    conds = [c for c in str(args.conditions).split(",") if c]
    bad = [c for c in conds if c not in CONDITIONS]
    if bad:
        print(f"eval_table: unknown condition(s) {bad} (have {list(CONDITIONS)})", file=sys.stderr)
        return 2
    if "nominal" not in conds:
        conds.insert(0, "nominal")
    if args.episodes < 1 or args.tune_episodes < 1:
        print("eval_table: --episodes and --tune-episodes must be >= 1", file=sys.stderr)
        return 2
    robust_eps = args.robust_episodes or args.episodes

    def log(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.0f} s] {msg}", flush=True)

    # models and contracts
    models: dict[int, dict[str, Any]] = {}
    contracts: dict[int, Any] = {}
    missing = []
    for st in stages:
        models[st] = {}
        for suffix in ("", "_dr"):
            p = args.models / f"stage{st}{suffix}.pt"
            if p.is_file():
                models[st][p.stem] = load_policy(p)
        if not models[st]:
            missing.append(st)
        first = next(iter(models[st].values()), None)
        contracts[st] = first.contract if first is not None else default_contract()
    base_contract = contracts[stages[0]]
    vmax = float(base_contract.robot["max_linear_m_s"])
    log(f"stages {stages}; models: " + ", ".join(f"{st}: {list(m) or 'none'}" for st, m in models.items()))

    # tuning
    tuned: dict[str, dict] = {}
    tuning_report: dict[str, Any] = {}
    defaults = {"dwa": B.TUNED.dwa, "apf": B.TUNED.apf, "astar": B.TUNED.astar}
    if not args.no_tune:
        log(f"tuning baselines on seed {args.tune_seed} ({args.tune_episodes} scenarios per stage)")
        for name in TUNE_GRIDS:
            best, rows = tune(name, contracts, stages, args.tune_episodes, args.tune_seed, log)
            tuned[name] = best
            d = {k: getattr(defaults[name], k) for k in best}
            tuning_report[name] = {"best": best, "rows": rows, "defaults": d, "matches_defaults": d == best}
        if args.tune_only:
            for name, t in tuning_report.items():
                print(f"{name}: best {t['best']} (success {t['rows'][0]['success']:.4f}); code defaults "
                      f"{'match' if t['matches_defaults'] else 'differ: ' + str(t['defaults'])}")
                for r in t["rows"][:5]:
                    print(f"    {r['params']} success {r['success']:.4f} collision {r['collision']:.4f} "
                          f"steps {r['steps']:.1f} per stage {r['per_stage']}")
            return 0

    def baseline(name: str, st: int, linear: float | None = None):
        return B.make_baseline(name, contracts[st], linear_m_s=linear, **tuned.get(name, {}))

    # nominal + robustness
    nominal: dict[int, dict[str, dict]] = {}
    robust: dict[int, dict[str, dict]] = {}
    for st in stages:
        period = contracts[st].control_period_s
        pols: dict[str, Any] = dict(models[st])
        pols["dwa"] = baseline("dwa", st)
        pols[f"dwa@{vmax:g}"] = baseline("dwa", st, vmax)
        pols["apf"] = baseline("apf", st)
        pols["astar"] = baseline("astar", st)
        nominal[st] = {}
        traj = {}
        for name, pol in pols.items():
            res = run_condition(pol, st, "nominal", args.episodes, args.seed, record=8)
            nominal[st][name] = summary_row(res, period)
            if not name.startswith("dwa@"):
                traj[name] = res
        log(f"stage {st} nominal: " + ", ".join(f"{n} {r['success']:.3f}" for n, r in nominal[st].items()))
        plot_trajectory_panels(traj, st, args.img / f"eval_trajectories_stage{st}.png")
        robust[st] = {}
        for name, pol in pols.items():
            if name.startswith("dwa@"):
                continue
            robust[st][name] = {}
            for c in conds:
                if c == "nominal" and robust_eps == args.episodes:
                    robust[st][name][c] = nominal[st][name]
                    continue
                p = CONDITIONS[c][2] or period
                robust[st][name][c] = summary_row(run_condition(pol, st, c, robust_eps, args.seed), p)
            log(f"stage {st} robustness {name}: " + ", ".join(
                f"{c} {r['success']:.2f}" for c, r in robust[st][name].items()))
    plot_sweeps(robust, stages, args.img / "eval_robustness.png")

    dr_models = {}
    for st in stages:
        for name, pol in models[st].items():
            if name.endswith("_dr"):
                ck = getattr(pol, "checkpoint", {}) or {}
                dr_models[st] = {"path": str(args.models / f"{name}.pt"), "command": ck.get("command", "?"),
                                 "counters": {k: ck.get("counters", {}).get(k) for k in ("env_steps", "wall_s")}}
    c0 = base_contract
    report = {
        "args": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items() if k != "func"},
        "command": "python benchmarks/eval_table.py " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "git_revision": git_revision(short=True),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.machine()}, {__import__('os').cpu_count()} CPUs, Python {platform.python_version()}",
        "stages": stages, "conditions": conds, "robust_episodes": robust_eps,
        "reductions": {st: contracts[st].state.reduction for st in stages}, "robot": c0.robot_model, "radius_m": c0.robot["radius_m"],
        "omegas": list(c0.actions.omegas_rad_s), "linear_m_s": c0.actions.linear_m_s, "vmax": vmax,
        "tune_stages": stages, "tuning": tuning_report, "nominal": nominal, "robust": robust,
        "missing_models": missing, "dr_models": dr_models,
    }
    report["goal_lines"] = goal_lines(report)
    report["wall_s"] = time.perf_counter() - t0
    write_markdown(report, args.out)
    log(f"wrote {args.out} and {args.img}/eval_*.png")
    for line in report["goal_lines"]:
        print("goal:", line)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1, default=lambda o: dc.asdict(o) if dc.is_dataclass(o) else str(o)))
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(main(parser.parse_args()))
