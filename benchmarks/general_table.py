"""The general model against the classical planners on every world set: JSON records
(``benchmarks/results/general/*.json``, one per policy x set x condition) and the tables of
``docs/evaluation.md`` generated from them.

Sets: stages 1-4 and held-out procedural worlds (static, moving), 200 scenarios each. Policies:
the shipped model (ONNX) and DWA, continuous DWA, APF, A* on its observation and action table.
Conditions: nominal, noise + dropout, LDS-02, and ``deployed`` (the runtime's safety rules, a
rotating lidar, 50 ms odometry lag). Usage: ``--policies dwa,apf,astar`` / ``--policies model
--model models/general.onnx`` / ``--render``; docs/results.md, "Module notes"."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from tb3nav.benchmarks import doc_blocks
from tb3nav.training.deployed import DEPLOYED_SIM

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "benchmarks" / "results" / "general"
NAME = "general-table"  # its docs block: <!-- general-table:begin --> ... <!-- general-table:end -->
TOPT_BEFORE = REPO / "benchmarks" / "results" / "general_topt_8connected.json"
MOVED_KEYS = ("mean_optimal_path_m", "mean_time_ratio", "spl")
SETS = ("stage1", "stage2", "stage3", "stage4", "procedural_static", "procedural_moving")
CONDITIONS: dict[str, tuple[str, dict]] = {
    "nominal": ("nominal", {}),
    "noise_dropout": ("noise sigma 0.03 m + 30 % dropped returns",
                      {"lidar_noise_sigma_m": 0.03, "dr": {"beam_dropout_prob": 0.3}}),
    "lds02": ("LDS-02 scans", {"lidar_model": "lds02"}),
    "deployed": ("as deployed: the runtime's safety rules (training/deployed.py) between policy and sim, a "
                 "rotating lidar and 50 ms odometry lag", DEPLOYED_SIM),
}
POLICY_CONDITIONS = ("nominal", "deployed")  # what every policy runs; the robustness conditions are the model's
TARGET_SUCCESS = {"stage1": 0.99, "stage2": 0.99, "stage3": 0.90, "stage4": 0.97, "procedural_moving": 0.90}
CLEARANCE_SETS = ("stage1", "stage2", "stage4", "procedural_static")


POLICIES = ("model", "dwa", "dwa_continuous", "apf", "astar")
NAMES = {"model": "general (learned)", "dwa": "DWA", "dwa_continuous": "DWA, continuous (v, w) (*)",
         "apf": "APF", "astar": "A* + pure pursuit"}


def make_policy(policy: str, model):
    """The loaded model, or a baseline on the MODEL's contract (its observation and action table)."""
    from tb3nav.training.baselines import make_baseline

    return model if policy == "model" else make_baseline(policy, model.contract)


def progress_bar(total: int, desc: str):
    """A tqdm bar (stderr) for one set: ``bar.update(k)`` as episodes end."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", leave=False, dynamic_ncols=True)


_SETS: dict[tuple, Any] = {}


def run_one(pol: str, s: str, c: str, episodes: int, seed: int, model: str) -> str:
    """One (policy, set, condition): runs it and writes its JSON file; returns the printed line."""
    from tb3nav.training.baselines import action_set
    from tb3nav.training.evaluate import load_policy
    from tb3nav.training.rollout import RolloutConfig, result_json, run_set
    from tb3nav.training.worldsets import named_set

    loaded = load_policy(model)
    key = (s, episodes, seed)
    if key not in _SETS:
        _SETS[key] = named_set(s, episodes, seed, contract=loaded.contract)
    ws = _SETS[key]
    t0 = time.perf_counter()
    plot = pol == "model" and c == "nominal" and s.startswith("procedural")
    policy = make_policy(pol, loaded)
    cfg = RolloutConfig(sim=json.loads(json.dumps(CONDITIONS[c][1])), seed=seed, record=8 if plot else 0)
    from tb3nav.training.deployed import guard_factory

    guard = guard_factory(c == "deployed")
    with progress_bar(ws.episodes, f"{pol} {s} {c}") as bar:
        res = run_set(policy, ws, cfg, guard=guard, progress=bar.update)
    if plot:
        plot_worlds(res, REPO / "docs" / "img" / f"general_{s}.png", f"general model, held-out {s.replace('_', ' ')}")
    summary = dict(res.summary, policy=pol, condition=c, model=model if pol == "model" else None,
                   variant=ws.worlds[0].variant if ws.kind == "stage" else None,
                   action_set=getattr(policy, "action_set", lambda: action_set(policy.contract))(),
                   config=getattr(policy, "describe", dict)().get("config", {}),
                   seed=seed, wall_s=round(time.perf_counter() - t0, 1))
    data = result_json(res)
    data["summary"] = {**data["summary"], **{k: v for k, v in summary.items() if k not in data["summary"]}}
    (RESULTS / f"{pol}__{s}__{c}.json").write_text(json.dumps(data, indent=1) + "\n")
    return (f"{pol:14s} {s:18s} {c:14s} success {summary['success_rate']:.3f} collision "
            f"{summary['collision_rate']:.3f} SPL {summary['spl']:.3f} p5 clearance "
            f"{summary['p5_clearance_m']:.3f} m ({summary['wall_s']} s)")


def verify(policies: list[str], sets: list[str], conditions: list[str], episodes: int, seed: int,
           model: str) -> list[str]:
    """Recompute the first ``episodes`` scenarios of each procedural (policy, set, condition) (a
    stage set: all its stored scenarios, whose draw depends on their number) and compare their
    per-episode records with the stored ones (a refactor that changes no outcome reproduces them
    exactly); returns one line per file, ``differs`` naming a mismatch."""
    from tb3nav.training.deployed import guard_factory
    from tb3nav.training.evaluate import load_policy
    from tb3nav.training.rollout import RolloutConfig, result_json, run_set
    from tb3nav.training.worldsets import named_set

    loaded = load_policy(model)
    lines = []
    for p, s, c in ((p, s, c) for s in sets for p in policies for c in conditions):
        stored = json.loads((RESULTS / f"{p}__{s}__{c}.json").read_text())["episodes"]
        n = min(episodes, len(stored)) if s.startswith("procedural") else len(stored)
        ws = named_set(s, n, seed, contract=loaded.contract)
        cfg = RolloutConfig(sim=json.loads(json.dumps(CONDITIONS[c][1])), seed=seed, record=0)
        res = run_set(make_policy(p, loaded), ws, cfg, guard=guard_factory(c == "deployed"))
        eps = json.loads(json.dumps(result_json(res)["episodes"]))
        same = eps == stored[:n]
        lines.append(f"{p} {s} {c}: {n} episodes {'reproduce the stored records' if same else 'differ from the stored records'}")
    return lines


def run(policies: list[str], sets: list[str], conditions: list[str], episodes: int, seed: int,
        model: str | None, force: bool, jobs: int = 1) -> None:
    """Every (policy, set, condition) without a JSON file (all with ``force``); ``jobs`` processes."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    todo = [(p, s, c) for p in policies for s in sets
            for c in (conditions if p == "model" else [c for c in conditions if c in POLICY_CONDITIONS])
            if force or not (RESULTS / f"{p}__{s}__{c}.json").exists()]
    if jobs <= 1:
        for p, s, c in todo:
            print(run_one(p, s, c, episodes, seed, model), flush=True)
        return
    from concurrent.futures import ProcessPoolExecutor

    n = len(todo)
    with ProcessPoolExecutor(max_workers=jobs) as ex:
        for line in ex.map(run_one, *zip(*todo), [episodes] * n, [seed] * n, [model] * n):
            print(line, flush=True)


def plot_worlds(res, path: Path, title: str) -> None:
    """The recorded episodes, one held-out world per panel (goal green, collision red, timeout orange)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from tb3nav.sim.render import draw_trajectories

    n = len(res.trajectories)
    fig, axes = plt.subplots(2, (n + 1) // 2, figsize=(3.2 * ((n + 1) // 2), 6.4), dpi=90)
    from tb3nav.sim.outcomes import OUTCOME_CODES

    outcomes = {p["world"]: OUTCOME_CODES[p["outcome"]] for p in res.episodes}
    for ax, (world, xy, scen) in zip(axes.flat, res.trajectories):
        draw_trajectories(ax, world, [xy], [outcomes.get(world.name, 0)], starts=[(scen.start_x, scen.start_y)],
                          goals=[(scen.goal_x, scen.goal_y)], title=world.name, legend=False)
        ax.title.set_fontsize(7)
        ax.tick_params(labelsize=6)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)


def _load(folder: Path = RESULTS) -> dict[tuple[str, str, str], dict]:
    """``{(policy, set, condition): summary}``, every metric recomputed from the stored episodes."""
    from tb3nav.training.rollout import summarise

    out = {}
    for f in sorted(Path(folder).glob("*.json")):
        d = json.loads(f.read_text())
        s = {**d["summary"], **summarise(d["episodes"])}
        out[(s["policy"], s["set"], s["condition"])] = s
    return out


def _episodes(folder: Path = RESULTS) -> dict[tuple[str, str, str], list[dict]]:
    """``{(policy, set, condition): per-episode records}`` of the JSON files in ``folder``."""
    out = {}
    for f in sorted(Path(folder).glob("*.json")):
        d = json.loads(f.read_text())
        s = d["summary"]
        out[(s["policy"], s["set"], s["condition"])] = d["episodes"]
    return out


# Rules that must never act on a healthy simulated lidar (issue 33).
HEALTHY_LIDAR_RULES = ("lidar_failed", "blind_scan", "scan_frozen")


def rules_text(summary: dict) -> str:
    """``name steps (episodes)`` of every rule that acted, most steps first ("-" none; "?" records
    from before the counts)."""
    steps, eps = summary.get("rule_steps"), summary.get("rule_episodes") or {}
    if steps is None:
        return "?"
    if not steps:
        return "-"
    return ", ".join(f"{k} {v} ({eps.get(k, 0)})" for k, v in sorted(steps.items(), key=lambda kv: (-kv[1], kv[0])))


def stuck_vs_alone(deployed: list[dict], alone: list[dict] | None) -> str:
    """Stuck episodes as deployed, and how many of them did NOT time out when the policy ran alone
    (the same scenario: world and index); "-" without an alone run."""
    stuck = [(e["world"], e["scenario"]) for e in deployed if e["outcome"] == "stuck"]
    if alone is None:
        return f"{len(stuck)} (-)"
    by = {(e["world"], e["scenario"]): e["outcome"] for e in alone}
    return f"{len(stuck)} ({sum(by.get(k) != 'timeout' for k in stuck)})"


def _f(v: float, pct: bool = False) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    return f"{100 * v:.1f} %" if pct else f"{v:.3f}"


def render_text(folder: Path = RESULTS) -> str:
    """The markdown block of docs/evaluation.md, from the JSON files in ``folder``."""
    r = _load(folder)
    n = sorted({x["episodes"] for x in r.values()})
    lines = ["## The general model against the classical planners", "",
             "Generated by `python benchmarks/general_table.py --render` from "
             "`benchmarks/results/general/*.json` (never edited by hand; every number is recomputed from the "
             f"per-episode records stored there). {'/'.join(map(str, n))} seeded scenarios per set; "
             "procedural sets are held-out worlds (seeds below the training range). Every row runs on the "
             "model's observation and action table (column 'actions'), except the DWA row marked (*), which "
             "sends continuous (v, w) commands within the acceleration limits (max 0.15 m/s; the simulator "
             "accepts those from baselines only). T_opt = the optimal path / 0.15 m/s, the optimal path being "
             "the any-angle shortest path (Theta*, vertices on the corners) on the static world's 5 cm grid "
             "inflated by the robot radius + 0.05 m, no cost band (the straight line where that is free); "
             "T/T_opt is the mean over successes (below 1 is possible: an episode ends within the 0.2 m goal "
             "tolerance); SPL = mean of success x optimal / max(path, optimal) (Anderson et al. 2018). An "
             "episode ends at the goal, in a collision or at its step limit max(100 s, 10 T_opt); 'success "
             "<= 100 s' counts only the successes within 100 s (one horizon for every scenario). Clearance: robot disc to nearest obstacle (m), min = smallest over "
             "all episodes, p5 = mean of each episode's 5th percentile. Time efficiency = success x T_opt / "
             "clip(T, 2 T_opt, 8 T_opt): **saturates at 0.5** (any success within 2 T_opt scores 0.5), kept "
             "for comparison with earlier tables.", ""]
    model = next((s.get("model") for (p, _, _), s in r.items() if p == "model"), None)
    if model:
        lines += [f"Model: `{model}`.", ""]
    lines += ["| set | policy | actions | success | success <= 100 s | collision | timeout | time to goal (s) | T/T_opt "
              "| SPL | path (m) | min clearance | p5 clearance | time efficiency (max 0.5) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in SETS:
        for p in POLICIES:
            x = r.get((p, s, "nominal"))
            if x is None:
                continue
            lines.append(f"| {s} | {NAMES[p]} | {x.get('action_set', '-')} | {_f(x['success_rate'], True)} | "
                         f"{_f(x['success_100s_rate'], True)} | {_f(x['collision_rate'], True)} | {_f(x['timeout_rate'], True)} | "
                         f"{_f(x['mean_time_to_goal_s'])} | {_f(x['mean_time_ratio'])} | {_f(x['spl'])} | "
                         f"{_f(x['mean_path_length_m'])} | {_f(x['min_clearance_m'])} | {_f(x['p5_clearance_m'])} | "
                         f"{_f(x['time_efficiency'])} |")
    deployed = [(s, p) for s in SETS for p in POLICIES if (p, s, "deployed") in r]
    if deployed:
        eps = _episodes(folder)
        lines += ["", "### Alone and as deployed", "",
                  "The same scenarios with the robot's own safety rules between the policy and the simulator "
                  "(`training/deployed.py` runs the runtime's `SafetyGuard` per env, the same rule objects the "
                  "robot runs: collision arc with shield and escape turn, obstacle memory, lidar and open-space "
                  "rules, the progress checker, limits), and the robot's sensor timing: a rotating lidar (each ray "
                  "cast from the pose of its own time in the 0.2 s revolution, stamped at its start; the policy "
                  "sees that scan too) and odometry 50 ms late at 20 Hz (the guard places each ray by it; the "
                  "policy's goal distance and heading come from it). The alone runs are the nominal column "
                  "(an instantaneous lidar, the true pose). Alone -> as deployed. 'Drove into it': collisions in "
                  "which the robot was sent forward in the step of the contact; 'held by a rule': collisions while "
                  "an input rule held the robot (e.g. `lidar_failed` standing in a mover's path); the rest came "
                  "while it turned in place or stood of its own accord, a mover striking it (each a share of all "
                  "episodes). 'Stuck': the progress checker dropped the goal (no 0.5 m from a checkpoint in 20 s "
                  "of driving), a failure.", "",
                  "| set | policy | success | collision | drove into it | held by a rule | timeout | stuck | T/T_opt "
                  "| SPL | p5 clearance |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for s, p in deployed:
            a, d = r.get((p, s, "nominal")), r[(p, s, "deployed")]

            def pair(k: str, pct: bool = False) -> str:
                return f"{_f(a.get(k), pct) if a else '-'} -> {_f(d.get(k), pct)}"
            lines.append(f"| {s} | {NAMES[p]} | {pair('success_rate', True)} | {pair('collision_rate', True)} | "
                         f"{pair('collision_driving_rate', True)} | {_f(d.get('collision_held_rate'), True)} | "
                         f"{pair('timeout_rate', True)} | {_f(d.get('stuck_rate'), True)} | "
                         f"{pair('mean_time_ratio')} | {pair('spl')} | {pair('p5_clearance_m')} |")
        lines += ["", "#### What the rules did as deployed", "",
                  "Per set: the steps in which each rule acted (in how many episodes), from `GuardStep.names`. "
                  f"On a healthy simulated lidar {', '.join(f'`{k}`' for k in HEALTHY_LIDAR_RULES)} must act 0 "
                  "times; 'stuck (not a timeout alone)': goals the progress checker dropped, and how many of those "
                  "scenarios did not time out when the policy ran alone (should be 0); collisions held by a "
                  "rule, per state.", "",
                  "| set | policy | rules that acted: steps (episodes) | healthy-lidar rules (steps) "
                  "| stuck (not a timeout alone) | collisions held by |",
                  "|---|---|---|---|---|---|"]
        for s, p in deployed:
            d = r[(p, s, "deployed")]
            bad = sum((d.get("rule_steps") or {}).get(k, 0) for k in HEALTHY_LIDAR_RULES)
            held = ", ".join(f"{k} {v}" for k, v in (d.get("collision_held_by") or {}).items()) or "-"
            lines.append(f"| {s} | {NAMES[p]} | {rules_text(d)} | {bad if 'rule_steps' in d else '?'} | "
                         f"{stuck_vs_alone(eps[(p, s, 'deployed')], eps.get((p, s, 'nominal')))} | {held} |")
    lines += teacher_lines(r)
    lines += moved_lines(r)
    lines += ["", "### Targets", "", "| target | measured | met |", "|---|---|---|"]
    for s in SETS:
        m = r.get(("model", s, "nominal"))
        if m is None:
            continue
        if s in TARGET_SUCCESS:
            t = TARGET_SUCCESS[s]
            lines.append(f"| {s} success >= {t:.2f} | {m['success_rate']:.3f} | {'yes' if m['success_rate'] >= t else '**no**'} |")
        base = [r[(p, s, "nominal")] for p in ("dwa", "apf") if (p, s, "nominal") in r]
        if base:
            bs = max(b["success_rate"] for b in base)
            bc = min(b["collision_rate"] for b in base)
            be = max(b["spl"] for b in base)
            lines.append(f"| {s} success >= best of DWA/APF ({bs:.3f}) | {m['success_rate']:.3f} | {'yes' if m['success_rate'] >= bs else '**no**'} |")
            lines.append(f"| {s} collision <= best of DWA/APF ({bc:.3f}) | {m['collision_rate']:.3f} | {'yes' if m['collision_rate'] <= bc else '**no**'} |")
            lines.append(f"| {s} SPL >= best of DWA/APF ({be:.3f}) | {m['spl']:.3f} | {'yes' if m['spl'] >= be else '**no**'} |")
        if s in CLEARANCE_SETS:
            lines.append(f"| {s} p5 clearance >= 0.05 m | {m['p5_clearance_m']:.3f} | {'yes' if m['p5_clearance_m'] >= 0.05 else '**no**'} |")
        for c in ("noise_dropout", "lds02"):
            x = r.get(("model", s, c))
            if x is not None:
                drop = 100 * (m["success_rate"] - x["success_rate"])
                lines.append(f"| {s} {CONDITIONS[c][0]}: at most 2 points lost | {drop:+.1f} points lost | {'yes' if drop <= 2.0 else '**no**'} |")
    for s in ("procedural_static", "procedural_moving"):
        if (REPO / "docs" / "img" / f"general_{s}.png").exists():
            lines += ["", f"![general model on held-out {s}](img/general_{s}.png)"]
    return "\n".join(lines) + "\n"


TEACHERS = {"privileged (true map, movers' future)": REPO / "benchmarks" / "results" / "teacher.json",
            "observable (seen map, constant-velocity movers)":
                REPO / "benchmarks" / "results" / "teacher" / "seen__constant_velocity.json"}


def _rel(path: Path) -> str:
    return str(path.relative_to(REPO)) if path.is_relative_to(REPO) else str(path)


def teacher_lines(r: dict) -> list[str]:
    """The teacher rows (``tb3nav bench teacher`` on the same test sets and scenarios) and the
    model's success over the teacher's, alone and as deployed; [] when no teacher file exists."""
    teachers = {name: json.loads(path.read_text()) for name, path in TEACHERS.items() if path.exists()}
    if not teachers:
        return []
    lines = ["", "### Against the teacher", "",
             "The teacher (`tb3nav.sim.teacher`, docs/teacher.md) on the same scenarios, from "
             + ", ".join(f"`{_rel(p)}`" for p in TEACHERS.values() if p.exists())
             + " (`tb3nav bench teacher`); student / teacher = the model's success over the teacher's.", "",
             "| set | teacher | teacher success | teacher collision | model success alone / deployed "
             "| student / teacher, alone | student / teacher, deployed |", "|---|---|---|---|---|---|---|"]
    for s in SETS:
        m, d = r.get(("model", s, "nominal")), r.get(("model", s, "deployed"))
        for name, rep in teachers.items():
            x = rep.get("sets", {}).get(s)
            if x is None or m is None or rep.get("episodes") != m.get("episodes"):
                continue
            ts = x["success_rate"]

            def ratio(y: dict | None) -> str:
                return "-" if y is None or ts <= 0 else f"{y['success_rate'] / ts:.2f}"
            lines.append(f"| {s} | {name} | {_f(ts, True)} | {_f(x['collision_rate'], True)} | "
                         f"{_f(m['success_rate'], True)} / {_f(d['success_rate'], True) if d else '-'} | "
                         f"{ratio(m)} | {ratio(d)} |")
    return lines


def snapshot_topt(path: Path = TOPT_BEFORE, folder: Path = RESULTS) -> dict:
    """Write every nominal row's T_opt path (m), T/T_opt and SPL of the records in ``folder``
    (run once, before regenerating them with a new optimal planner)."""
    snap = {f"{p}/{s}": {k: x[k] for k in MOVED_KEYS} for (p, s, c), x in _load(folder).items() if c == "nominal"}
    path.write_text(json.dumps(snap, indent=1, sort_keys=True) + "\n")
    return snap


def moved_lines(r: dict, before_path: Path = TOPT_BEFORE) -> list[str]:
    """The markdown of how T_opt, T/T_opt and SPL moved from the 8-connected A* T_opt (the
    snapshot) to the any-angle one (the current records); [] without a snapshot."""
    if not Path(before_path).exists():
        return []
    before = json.loads(Path(before_path).read_text())
    now, was = r.get(("model", "stage1", "nominal")), before.get("model/stage1")
    by = ""
    if now and was and now["mean_optimal_path_m"] != was["mean_optimal_path_m"]:
        pct = 100 * (was["mean_optimal_path_m"] / now["mean_optimal_path_m"] - 1)
        by = f" (on the empty stage 1 arena its mean length was {pct:.1f} % above the any-angle path's, the straight line there)"
    lines = ["", "### T_opt: the any-angle shortest path (issue 36)", "",
             f"Until issue 36, T_opt's path was the 8-connected A* path through cell centres, unsmoothed: longer "
             f"than the shortest path{by}, so most successes drove "
             "'shorter than optimal', SPL was clipped at 1 and T/T_opt read below 1. Now it is the any-angle "
             "path above. Before (`benchmarks/results/general_topt_8connected.json`) -> now (the records), "
             "nominal rows; 'not regenerated' marks records still carrying the old T_opt.", "",
             "| set | policy | mean T_opt path (m) | T/T_opt | SPL |", "|---|---|---|---|---|"]
    for s in SETS:
        for p in POLICIES:
            x, b = r.get((p, s, "nominal")), before.get(f"{p}/{s}")
            if x is None or b is None:
                continue
            same = abs(x["mean_optimal_path_m"] - b["mean_optimal_path_m"]) < 1e-9
            cells = [f"{_f(b[k])} -> {_f(x[k])}" for k in MOVED_KEYS]
            lines.append(f"| {s} | {NAMES[p]} | " + " | ".join(cells) + (" (not regenerated) |" if same else " |"))
    return lines


def render(path: Path) -> str:
    text = render_text()
    write_block(path, text)
    return text


def block_of(path: Path) -> str | None:
    """The text between the general-table markers of ``path`` (None if absent)."""
    return doc_blocks.read_block(Path(path).read_text(), NAME)


def write_block(path: Path, text: str) -> None:
    """Put ``text`` between the general-table markers of ``path`` (at the top if absent),
    keeping the rest of the file (e.g. benchmarks/eval_table.py's tables)."""
    old = path.read_text() if path.exists() else ""
    if doc_blocks.read_block(old, NAME) is not None:
        new = doc_blocks.replace_block(old, NAME, text)
    else:
        new = doc_blocks.wrap(NAME, text) + ("\n" + old if old else "")
    path.write_text(new)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policies", default=",".join(POLICIES))
    parser.add_argument("--sets", default=",".join(SETS))
    parser.add_argument("--conditions", default=",".join(CONDITIONS))
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=2027, help="scenario seed of the stage sets")
    parser.add_argument("--model", default="models/general.onnx")
    parser.add_argument("--force", action="store_true", help="recompute cached results")
    parser.add_argument("--jobs", type=int, default=1, help="processes (one (policy, set, condition) each)")
    parser.add_argument("--render", action="store_true", help="only write the markdown from the JSON files")
    parser.add_argument("--verify", action="store_true",
                        help="recompute --policies/--sets/--conditions (the first --episodes of a procedural set, a "
                             "stage set whole) and compare with the stored records; exit 1 if any differs")
    parser.add_argument("--snapshot-topt", action="store_true",
                        help=f"write {TOPT_BEFORE.name} (T_opt, T/T_opt, SPL of the current records) and stop")
    parser.add_argument("--out", default="docs/evaluation.md")
    parser.add_argument("--write-eval", default=None, metavar="JSON",
                        help="also write the model's eval report (e.g. models/general.eval.json) with the "
                             "train command/config/counters of --checkpoint and every set's summary")
    parser.add_argument("--checkpoint", default="models/general.pt", help="the checkpoint the model was exported from")
    parser.add_argument("--train-command", default=None, help="the run's first command (default: the checkpoint's last)")
    parser.add_argument("--train-note", default="", help="how the run went (resumes, ...), stored in the report")


def main(args: argparse.Namespace) -> int:
    if args.verify:
        lines = verify([p for p in args.policies.split(",") if p], [s for s in args.sets.split(",") if s],
                       [c for c in args.conditions.split(",") if c], args.episodes, args.seed, args.model)
        print("\n".join(lines))
        return 1 if any("differ" in ln for ln in lines) else 0
    if args.snapshot_topt:
        print(f"wrote {TOPT_BEFORE} ({len(snapshot_topt())} rows)")
        return 0
    if not args.render:
        run([p for p in args.policies.split(",") if p], [s for s in args.sets.split(",") if s],
            [c for c in args.conditions.split(",") if c], args.episodes, args.seed, args.model, args.force, args.jobs)
    print(render(Path(args.out)))
    if args.write_eval:
        write_eval(Path(args.write_eval), args)
    return 0


def write_eval(path: Path, args: argparse.Namespace) -> None:
    """The shipped model's report: how it was trained (from the checkpoint) and evaluated."""
    import shlex
    import sys

    import torch

    from tb3nav.provenance import git_revision, sha256_file

    ck = torch.load(args.checkpoint, map_location="cpu", weights_only=True)
    sets = {f"{s}/{c}": v for (p, s, c), v in _load().items() if p == "model"}
    report = {
        "model": args.model, "model_sha256": sha256_file(args.checkpoint),  # the checkpoint's (tb3nav export checks it)
        "checkpoint": args.checkpoint,
        "averaged_from": ck.get("averaged_from", []),
        "train_command": args.train_command or ck.get("command", ""), "train_last_command": ck.get("command", ""),
        "train_note": args.train_note, "train_config": json.loads(ck["config"]) if isinstance(ck.get("config"), str) else ck.get("config"),
        "train_counters": ck.get("counters", {}), "train_git_revision": ck.get("git_revision", ""),
        "eval_command": "python benchmarks/general_table.py " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
        "eval_seed": args.seed, "episodes_per_set": args.episodes, "git_revision": git_revision(),
        "sets": sets,
    }
    nominal = {k.split("/")[0]: v for k, v in sets.items() if k.endswith("/nominal")}
    if nominal:
        report["success_rate"] = {k: v["success_rate"] for k, v in nominal.items()}
    clean = json.loads(json.dumps(report, default=str).replace("NaN", "null"))
    path.write_text(json.dumps(clean, indent=2, sort_keys=True) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__)
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
