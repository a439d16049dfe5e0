"""Evaluation suite: learned models vs classical baselines, nominal and under sim-to-real shifts.

Writes ``docs/evaluation.md`` (generated, never edited by hand) and ``docs/img/eval_*.png``: per
stage the shipped model, its domain-randomised model, DWA (two speeds), APF and A* + pure
pursuit on the same seeded scenarios (``training.rollout.run_set``; tuned baselines). Usage::

    python benchmarks/eval_table.py                       # all stages with a model, 200 episodes
    python benchmarks/eval_table.py --render-json benchmarks/results/stage_tables.json  # docs only

Nothing heavy is imported at module level."""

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

from tb3nav.benchmarks import doc_blocks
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
    "period0.1": ("control period 0.1 s", {}, 0.1, None),
}
NOISE_SWEEP = ("nominal", "noise0.03", "noise0.05")
DROPOUT_SWEEP = ("nominal", "drop0.1", "drop0.3")
GOAL_CONDITIONS = ("drop0.3", "noise0.03", "noise0.03+drop0.3")
GOAL_MAX_DROP = 0.05

def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--episodes", type=int, default=200, help="scenarios per stage and policy (nominal)")
    parser.add_argument("--robust-episodes", type=int, default=None,
                        help="scenarios per robustness condition (default: --episodes)")
    parser.add_argument("--stages", default="1,2,3,4", help="comma-separated stages (those without a model "
                        "are evaluated for the baselines only)")
    parser.add_argument("--seed", type=int, default=0, help="evaluation scenario seed (tb3nav eval's default)")
    parser.add_argument("--models", type=Path, default=Path("models"), help="folder with stage<N>[_dr].pt")
    parser.add_argument("--out", type=Path, default=Path("docs/evaluation.md"), help="the markdown report")
    parser.add_argument("--img", type=Path, default=Path("docs/img"), help="folder of the PNGs")
    parser.add_argument("--json", type=Path, default=Path("benchmarks/results/stage_tables.json"),
                        help="every number as JSON (the docs tables are rendered from it)")
    parser.add_argument("--render-json", type=Path, default=None,
                        help="only re-write the markdown from a --json file of an earlier run (same numbers)")
    parser.add_argument("--conditions", default=",".join(CONDITIONS),
                        help=f"robustness conditions (default all: {','.join(CONDITIONS)})")


# ---------------------------------------------------------------- helpers
_SETS: dict[tuple, Any] = {}


def stage_set_for(stage: int, episodes: int, seed: int, contract):
    """The stage's world set (cached: every policy of a stage runs the same scenarios)."""
    from tb3nav.training.worldsets import stage_set

    key = (stage, episodes, seed, contract.robot_model)
    if key not in _SETS:
        _SETS[key] = stage_set(stage, episodes, seed, contract)
    return _SETS[key]


def run_condition(policy: Any, stage: int, condition: str, episodes: int, seed: int, record: int = 0):
    """``run_set`` on the stage under one of :data:`CONDITIONS` (a SetResult)."""
    from tb3nav.training.rollout import RolloutConfig, run_set

    if condition not in CONDITIONS:
        raise ValueError(f"condition: {condition!r} is not one of {list(CONDITIONS)}")
    _, overrides, period, _ = CONDITIONS[condition]
    cfg = RolloutConfig(sim=json.loads(json.dumps(overrides)), control_period_s=period, seed=seed, record=record)
    ws = stage_set_for(stage, episodes, seed, policy.contract)
    from tqdm import tqdm

    with tqdm(total=ws.episodes, desc=f"stage{stage} {getattr(policy, 'name', 'model')} {condition}", unit="ep",
              leave=False, dynamic_ncols=True) as bar:
        return run_set(policy, ws, cfg, progress=bar.update)


def default_contract():
    """The contract the training defaults (fast preset) give a model."""
    from tb3nav.training.train_config import make_config

    return make_config("fast").contract


def summary_row(res, period_s: float | None = None) -> dict[str, Any]:
    s = res.summary
    return {"success": s["success_rate"], "success_100s": s["success_100s_rate"], "collision": s["collision_rate"],
            "timeout": s["timeout_rate"],
            "time_s": s["mean_time_to_goal_s"], "path_m": s["mean_path_length_m"], "spl": s["spl"],
            "time_ratio": s["mean_time_ratio"], "p5_clearance_m": s["p5_clearance_m"], "episodes": s["episodes"]}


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
        from tb3nav.sim.outcomes import OUTCOME_CODES

        trajs = [xy for _, xy, _ in res.trajectories[:n]]
        scen = [sc for _, _, sc in res.trajectories[:n]]
        world = res.trajectories[0][0]
        draw_trajectories(ax, world, trajs, [OUTCOME_CODES[res.episodes[k]["outcome"]] for k in range(len(trajs))],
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


def markdown_text(report: dict[str, Any]) -> str:
    """The stage tables (everything after the general block of docs/evaluation.md)."""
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
          "        [--conditions nominal,drop0.3,...] [--json benchmarks/results/stage_tables.json]",
          "    python benchmarks/eval_table.py --render-json benchmarks/results/stage_tables.json", "",
          "In code: `tb3nav.training.baselines.make_baseline(name, contract, **params)` gives a policy "
          "(`.contract`, `.act_batch(states)`; A* also `.bind(sim)`) for "
          "`tb3nav.training.rollout.run_set(policy, tb3nav.training.worldsets.stage_set(stage, n, seed, "
          "contract), RolloutConfig(sim=...))`.", ""]
    L += ["## Set-up", "",
          f"- Scenarios: `make_scenarios(config, episodes, seed)` of `tb3nav eval` (random free start and "
          f"yaw, a goal by the stage's rule >= 0.5 m away, random obstacle phase), seed {a['seed']}, "
          f"{a['episodes']} per stage and policy (robustness: {report['robust_episodes']}); each run once, "
          f"all of a stage in one batched simulator (`training.rollout.run_set`); step limit per scenario "
          f"max(100 s, 10 T_opt).",
          "- Every policy sees the same observation (the stage's shipped model's contract: 24 beams, "
          "goal distance and heading; its reduction is given per stage) and drives the same robot "
          f"({report['robot']}: radius {report['radius_m']} m) with the same discrete action table "
          f"(omega {report['omegas']} rad/s at a constant {report['linear_m_s']} m/s). The env executes only "
          "these actions, so DWA's velocity search space is exactly that table (no acceleration limits in "
          "the sim, so all of it is in the dynamic window), and APF / pure pursuit map their continuous "
          "command to the nearest table entry: same action set as the RL policy.",
          f"- `dwa@{report['vmax']}` is DWA at the burger's top speed {report['vmax']} m/s (same omegas), a "
          "separate row: the learned models and the other rows use the contract's "
          f"{report['linear_m_s']} m/s.",
          "- `astar` is a map-aware upper bound on the static world, not a fair competitor: it gets the "
          "true pose and the world (`policy.bind(sim)`), plans with the runtime's `GridPlanner` (the robot's "
          "`--map` planner: 8-connected A*, octile heuristic) on the static segments and cylinders rasterised "
          "at 0.05 m, inflated by the robot radius + a margin, per episode, and follows the path with pure "
          "pursuit, taking the action nearest to the pure-pursuit command among those whose arc over 1 s "
          "keeps clear of the static map. It does not use the lidar, so it cannot see the moving cylinders "
          "of stages 3-4.",
          "- Time to goal = mean steps to goal x control period, over successful episodes; path length "
          "likewise; SPL = mean of success x optimal / max(path, optimal) over all episodes.", ""]
    # tuning
    from tb3nav.training import baselines as B

    L += ["## Baseline parameters", ""]
    if B.TUNING_FILE.exists():
        t = json.loads(B.TUNING_FILE.read_text())
        L += [f"The code defaults of every baseline are the winners of `{t['command']}` "
              f"(`benchmarks/results/baseline_tuning.json`; {t['note']}); `tests/training/test_baselines.py` "
              "fails if they drift. The stage tables use the same parameters on each stage model's own "
              "action table.", ""]
        for name, x in t["baselines"].items():
            grid = ", ".join(f"`{k}` in {list(v)}" for k, v in x["grid"].items())
            L.append(f"- **{name}** ({len(x['rows'])} points: {grid}): `{x['best']}`, validation score "
                     f"{x['rows'][0]['score']:.3f}.")
    L.append("")
    # nominal tables
    L += ["## Nominal conditions", ""]
    for st in report["stages"]:
        rows = report["nominal"][st]
        L += [f"### Stage {st}", "", f"Observation: `{report['reductions'][st]}` reduction (the stage's model "
              "contract; every row uses it).", "",
              "| policy | success % | success <= 100 s % | collision % | timeout % | time to goal (s) | path (m) | SPL |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
        for name, r in rows.items():
            L.append(f"| {name} | {_pct(r['success'])} | {_pct(r.get('success_100s', math.nan))} | {_pct(r['collision'])} | {_pct(r['timeout'])} | "
                     f"{_num(r['time_s'])} | {_num(r['path_m'], '{:.2f}')} | {_num(r.get('spl'), '{:.3f}')} |")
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
          "replaced (each action lasts half as long; the step limits are in time, so twice the steps). "
          "Columns:", ""]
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
    return "\n".join(L) + "\n"


STAGE = "stage-tables"  # <!-- stage-tables:begin --> to the end of the file (no end marker)


def stage_block(text: str) -> str | None:
    """The stage tables part of docs/evaluation.md (after its begin marker), None if absent."""
    return doc_blocks.read_tail(text, STAGE)


def load_report(path: Path) -> dict[str, Any]:
    report = json.loads(Path(path).read_text())
    for key in ("nominal", "robust", "reductions", "dr_models"):
        report[key] = {int(k): v for k, v in report.get(key, {}).items()}
    report["goal_lines"] = goal_lines(report)
    return report


def write_markdown(report: dict[str, Any], out: Path) -> None:
    """Rewrite the stage part of ``out``, keeping the general block (general_table.py) and the
    hand-written text between them."""
    out.parent.mkdir(parents=True, exist_ok=True)
    old = out.read_text() if out.exists() else ""
    if stage_block(old) is None:  # a first write: after the general block (dropping the rest), else alone
        general_end = doc_blocks.markers("general-table")[1]
        head = old[: old.index(general_end) + len(general_end)] + "\n\n" if general_end in old else ""
        old = head + doc_blocks.markers(STAGE)[0] + "\n"
    out.write_text(doc_blocks.replace_tail(old, STAGE, markdown_text(report)))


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
        report = load_report(args.render_json)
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
    if args.episodes < 1:
        print("eval_table: --episodes must be >= 1", file=sys.stderr)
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

    def baseline(name: str, st: int, linear: float | None = None):
        return B.make_baseline(name, contracts[st], linear_m_s=linear)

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
        "nominal": nominal, "robust": robust,
        "missing_models": missing, "dr_models": dr_models,
    }
    report["goal_lines"] = goal_lines(report)
    report["wall_s"] = time.perf_counter() - t0
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1, default=lambda o: dc.asdict(o) if dc.is_dataclass(o) else str(o)))
    write_markdown(load_report(args.json) if args.json else report, args.out)
    log(f"wrote {args.out} and {args.img}/eval_*.png")
    for line in report["goal_lines"]:
        print("goal:", line)
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(main(parser.parse_args()))
