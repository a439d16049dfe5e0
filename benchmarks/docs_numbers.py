"""The README and docs speed tables, generated from ``benchmarks/results/*.json``.

``tb3nav bench docs`` rewrites every block between ``<!-- bench:ID:begin -->`` and
``<!-- bench:ID:end -->`` in README.md and docs/*.md from the measured files; ``--check`` only
reports blocks that disagree (exit 1); ``tests/test_docs_numbers.py`` runs the check. Numbers are
never typed into these blocks: rerun the benchmark, then ``tb3nav bench docs``. The blocks
(``BENCHES``) and where each lives: docs/results.md, "Module notes"."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, Callable

from tb3nav.benchmarks import doc_blocks
from tb3nav.benchmarks import results as results_io

REPO = Path(__file__).resolve().parents[1]
DOC_FILES = ("README.md", "docs/sim.md", "docs/export.md", "docs/runtime.md", "docs/bridge.md", "docs/training.md",
             "docs/results.md", "docs/teacher.md", "docs/robot.md")
BENCHES = ("sim", "policy", "runtime", "bridge", "learner", "lockstep")
README_BENCHES = BENCHES[:5]  # the README summary's measurements (lockstep: docs/results.md)
RESULT_FILES = (*BENCHES, "teacher", "guard")  # teacher: a score, not a speed (docs/teacher.md); guard: docs/training.md

# Targets (the issue's): sim 1 env / largest batch env-steps/s and ratio to ir-sim; policy p99
# and speed-up over torch eager; runtime scan -> command p99; bridge round trip p99.
SIM_TARGETS = {"one_env": 10_000, "batch": 100_000, "ratio": 100.0}
POLICY_P99_US, POLICY_SPEEDUP = 50.0, 3.0
RUNTIME_P99_US = 1000.0  # every safety rule, the obstacle memory included (benchmarks/runtime_latency.py)
BRIDGE_P99_MS = 2.0
ORT, EAGER = "onnxruntime OnnxPolicy.act", "torch eager (no_grad)"

PREFIX = "bench:"  # the blocks of this script: bench:ID (tb3nav.benchmarks.doc_blocks)


def _met(ok: bool) -> str:
    return "met" if ok else "**missed**"


def _n(x: float, d: int = 1) -> str:
    return f"{x:,.{d}f}"


def _where(r: dict[str, Any]) -> str:
    """When and on what a result file was measured (from its provenance entry)."""
    p = r.get("provenance", {})
    m = p.get("machine", {})
    rev = (p.get("git_revision") or "?")[:10]
    return (f"`{p.get('command', '?')}`, {p.get('measured_utc', '?')}, {m.get('cpus', '?')} CPUs at load "
            f"{m.get('load_average_1min', '?')}, revision {rev}")


# ---- one renderer per block ---------------------------------------------------------------
def sim_parts(s: dict[str, Any]) -> dict[str, Any]:
    ours = {r["num_envs"]: r["env_steps_per_s"] for r in s["ours"]}
    irs = s.get("irsim", {})
    big = max(ours)
    ratio = s.get("ratio_ours_largest_batch_vs_irsim")
    ok = [ours.get(1, 0) >= SIM_TARGETS["one_env"], ours[big] >= SIM_TARGETS["batch"]]
    if ratio is not None:
        ok.append(ratio >= SIM_TARGETS["ratio"])
    return {"ours": ours, "big": big, "irsim": irs, "ratio": ratio, "met": all(ok)}


def render_sim(res: dict[str, dict]) -> str:
    s = res["sim"]
    p = sim_parts(s)
    rows = ["| simulator | envs | env-steps/s |", "|---|---|---|"]
    rows += [f"| tb3nav (numba, 360 rays) | {n} | {_n(v, 0)} |" for n, v in sorted(p["ours"].items())]
    irs = p["irsim"]
    if "env_steps_per_s" in irs:
        rows.append(f"| ir-sim {irs['version']}, {irs['lidar_beams']} beams, same world | 1 | {_n(irs['env_steps_per_s'], 0)} |")
        tail = (f"Ratio ours ({p['big']} envs) / ir-sim: **{p['ratio']:,.0f}x**; ours (1 env) / ir-sim: "
                f"{s['ratio_ours_1env_vs_irsim']:,.1f}x.")
    else:
        tail = f"ir-sim comparison skipped in this run ({irs.get('skipped', 'not run')})."
    return "\n".join(rows) + (f"\n\n{tail} Targets (1 env >= {SIM_TARGETS['one_env']:,}, {p['big']} envs >= "
                              f"{SIM_TARGETS['batch']:,} env-steps/s, >= {SIM_TARGETS['ratio']:g}x ir-sim): "
                              f"{_met(p['met'])}.\nMeasured by {_where(s)}.\n")


def render_policy(res: dict[str, dict]) -> str:
    d = res["policy"]
    lat = d["latency"]
    rows = ["| variant | p50 us | p99 us | vs torch eager (p50) |", "|---|---|---|---|"]
    for name, r in lat.items():
        extra = f" ({r['compile_s']:.1f} s to compile)" if "compile_s" in r else ""
        rows.append(f"| {name}{extra} | {r['p50_us']:.1f} | {r['p99_us']:.1f} | {r['speedup_p50_vs_eager']:.2f}x |")
    o = lat[ORT]
    rt, tc = d["runtime_process"], d["torch_process"]
    return "\n".join(rows) + (
        f"\n\n{d['calls']:,} single-state calls per variant, {d['threads']} thread(s), model {d['model']}; actions "
        f"agree {100 * d['agreement']:.1f} % with torch. Targets: onnxruntime p99 <= {POLICY_P99_US:g} us "
        f"({o['p99_us']:.1f} us: {_met(o['p99_us'] <= POLICY_P99_US)}), >= {POLICY_SPEEDUP:g}x faster than torch "
        f"eager ({o['speedup_p50_vs_eager']:.1f}x: {_met(o['speedup_p50_vs_eager'] >= POLICY_SPEEDUP)}). Fresh "
        f"process, import + load: runtime {rt['import_s'] + rt['load_s']:.2f} s, {rt['rss_mb']:.1f} MB RSS, torch "
        f"imported: {rt['torch_imported']}; torch + checkpoint {tc['import_s'] + tc['load_s']:.2f} s, "
        f"{tc['rss_mb']:.1f} MB.\nMeasured by {_where(d)}.\n")


def render_runtime(res: dict[str, dict]) -> str:
    r = res["runtime"]
    rows = ["| pipeline | p50 us | p99 us | mean us |", "|---|---|---|---|"]
    for label, key in (("core + onnxruntime", "onnxruntime"), ("core + torch eager", "torch_eager"),
                       (f"core + onnxruntime, per-scan min of {r['replays']} replays (no preemption)",
                        "onnxruntime_min_over_replays"),
                       (f"core + torch eager, per-scan min of {r['replays']} replays", "torch_eager_min_over_replays"),
                       ("core + onnxruntime without the obstacle memory (baseline)", "onnxruntime_no_memory"),
                       ("message path + onnxruntime", "message_path_onnxruntime"),
                       ("LDS-02-like, geometry changing every scan", "lds02_varying_geometry_onnxruntime")):
        s = r[key]
        rows.append(f"| {label} | {s['p50_us']:.1f} | {s['p99_us']:.1f} | {s['mean_us']:.1f} |")
    cm = r.get("compare")
    if cm:  # --compare: a second model through the same onnxruntime pipeline, same run
        name = f"core + onnxruntime, `--compare` {cm['model'].rsplit('/', 1)[-1]} ({_contract(cm['contract'])})"
        for label, key in ((name, "onnxruntime"), (f"`--compare` model, per-scan min of {r['replays']} replays",
                                                   "onnxruntime_min_over_replays")):
            s = cm[key]
            rows.append(f"| {label} | {s['p50_us']:.1f} | {s['p99_us']:.1f} | {s['mean_us']:.1f} |")
    st = r["onnxruntime_stages_us"]
    c = r["fresh_process"]
    o, om = r["onnxruntime"], r["onnxruntime_min_over_replays"]
    return "\n".join(rows) + (
        f"\n\n{r['scans']:,} LDS-01 scans per pipeline, model {r['model'].rsplit('/', 1)[-1]}. torch / onnxruntime: "
        f"x{r['torch_over_onnxruntime_p50']:.2f} at p50, x{r['torch_over_onnxruntime_p99']:.2f} at p99. The "
        f"obstacle memory and its rules add {r['memory_added_p50_us']:.1f} us at p50 (x{r['memory_over_no_memory_p50']:.2f}). Stage "
        f"medians (onnxruntime, us): " + ", ".join(f"{k} {v:.1f}" for k, v in st.items()) + ". Fresh process: "
        f"import {c['import_s']:.2f} s + model load and first scan {c['load_s']:.3f} s, RSS {c['rss_mb']:.1f} MB, "
        f"heavy modules imported: {', '.join(c['heavy_modules']) or 'none'}. Target p99 <= {RUNTIME_P99_US:g} us: "
        f"{_met(o['p99_us'] <= RUNTIME_P99_US)} ({o['p99_us']:.1f} us); without preemption "
        f"{_met(om['p99_us'] <= RUNTIME_P99_US)} ({om['p99_us']:.1f} us)."
        + (f"\n\n{_compare_text(r)}" if cm else "") + f"\nMeasured by {_where(r)}.\n")


def _contract(c: dict[str, Any]) -> str:
    return f"{c['beams']} beams x {c['history_len']} scans, {c['state_dim']} inputs"


def _compare_text(r: dict[str, Any]) -> str:
    """The ``--compare`` sentence: both contracts, the ratios and issue 22's p50 target."""
    cm = r["compare"]
    return (f"`--compare`, the same pipeline in the same run, on the same scans and in the same alternating blocks: "
            f"{r['model'].rsplit('/', 1)[-1]} ({_contract(r['contract'])}) vs {cm['model'].rsplit('/', 1)[-1]} "
            f"({_contract(cm['contract'])}): compare / main x{cm['ratio_p50']:.2f} at p50, x{cm['ratio_p99']:.2f} at "
            f"p99 (per-scan min of replays: x{cm['ratio_min_p50']:.2f}, x{cm['ratio_min_p99']:.2f}); its stage medians "
            f"(us): " + ", ".join(f"{k} {v:.1f}" for k, v in cm["stages_us"].items()) + f". Target (issue 22) p50 "
            f"ratio <= {cm['target_ratio_p50']:g}: {_met(cm['target_met'])} (x{cm['ratio_p50']:.2f}); without "
            f"preemption {_met(cm['target_met_min_over_replays'])} (x{cm['ratio_min_p50']:.2f}).")


def render_bridge(res: dict[str, dict]) -> str:
    b = res["bridge"]
    rt, raw = b["round_trip_ms"]["tb3nav"], b["round_trip_ms"]["raw_zenoh_echo"]
    rows = ["| | p50 | p99 |", "|---|---|---|",
            f"| scan (mock robot) -> `tb3nav run --transport zenoh` process -> cmd_vel back, loopback "
            f"{b['transport']} | {rt['p50']:.2f} ms | {rt['p99']:.2f} ms |",
            f"| raw zenoh echo process, same {b['scan_bytes']}-byte payload (baseline, same run) | "
            f"{raw['p50']:.2f} ms | {raw['p99']:.2f} ms |"]
    inside = b.get("runtime_scan_to_cmd_us")
    if inside:
        rows.append(f"| inside the runtime: zenoh callback -> cmd_vel put | {inside['p50'] / 1e3:.2f} ms | "
                    f"{inside['p99'] / 1e3:.2f} ms |")
    t = b["throughput"]
    return "\n".join(rows) + (
        f"\n\n{rt['n']:,} round trips, model {b['model'].rsplit('/', 1)[-1]}. Target p99 <= {BRIDGE_P99_MS:g} ms: "
        f"{_met(rt['p99'] <= BRIDGE_P99_MS)}. Throughput (scan+odom, serialise + attachment + put into a decoding "
        f"subscriber): {_n(t['tb3nav_publish_msgs_s'], 0)} msgs/s published, {100 * t['tb3nav_delivered_fraction']:.1f} % "
        f"decoded; raw zenoh puts of the pre-serialised bytes {_n(t['raw_zenoh_publish_msgs_s'], 0)} msgs/s.\n"
        f"Measured by {_where(b)}.\n")


def render_learner(res: dict[str, dict]) -> str:
    d = res["learner"]
    rows = ["| preset | net, batch | learner updates/s (ms) | baseline: for-loop Adam | speed-up | envs only: env-steps/s "
            "| training loop: env-steps/s, updates/s |", "|---|---|---|---|---|---|---|"]
    for name, r in d["presets"].items():
        u, ms = r["updates_per_s"], r["update_ms"]
        rows.append(f"| `{name}` ({r['num_envs']:.0f} envs) | {'-'.join(str(h) for h in r['hidden'])}, "
                    f"{r['batch_size']:.0f} | {_n(u['fused_adam'], 0)} ({ms['fused_adam']:.2f}) | "
                    f"{_n(u['baseline_unfused_adam'], 0)} ({ms['baseline_unfused_adam']:.2f}) | "
                    f"**{r['speedup_vs_baseline']:.2f}x** | {_n(r['env_steps_per_s_envs_only'], 0)} | "
                    f"{_n(r['train_env_steps_per_s'], 0)}, {_n(r['train_updates_per_s'], 0)} |")
    return "\n".join(rows) + (f"\n\nOne torch thread; {d['seconds']:g} s per measurement, the two learners "
                              f"alternating on the same replay buffer.\nMeasured by {_where(d)}.\n")


def render_guard(res: dict[str, dict]) -> str:
    d = res["guard"]
    off, on = d["mean"]["off"], d["mean"]["on"]
    rows = [f"| `general` preset ({d['num_envs']} envs) | without the guard | with `guard=true` | slower by |",
            "|---|---|---|---|",
            f"| training loop: env-steps/s | {_n(off['train_loop'], 0)} | {_n(on['train_loop'], 0)} | "
            f"**{d['train_loop_cost']:.2f}x** |",
            f"| training loop: updates/s | {_n(off['train_updates'], 0)} | {_n(on['train_updates'], 0)} | "
            f"{off['train_updates'] / on['train_updates']:.2f}x |",
            f"| envs only: env-steps/s | {_n(off['envs_only'], 0)} | {_n(on['envs_only'], 0)} | "
            f"{d['envs_only_cost']:.2f}x |"]
    return "\n".join(rows) + (
        f"\n\nA safety rule acted on the command in {100 * d['acted_share']:.1f} % of the guarded loop's env steps "
        f"(from epsilon 1: mostly random actions). {d['seconds']:g} s per training-loop measurement "
        f"({d['updates_per_step']} updates per step from the first batch on), {d['env_seconds']:g} s envs only, "
        f"{d['rounds']} off/on round(s) in one process, one torch thread.\nMeasured by {_where(d)}.\n")


TEACHER_STATIC_SUCCESS = 0.99  # "close to 100 % on static sets"
TEACHER_NAMES = {"stage1": "stage 1", "stage2": "stage 2", "stage3": "stage 3", "stage4": "stage 4",
                 "procedural_static": "procedural, static", "procedural_moving": "procedural, moving"}


def render_teacher(res: dict[str, dict]) -> str:
    d = res["teacher"]
    rows = ["| set | success | collision | timeout | time efficiency | p5 clearance (m) | no safe first step | "
            "goal out of reach | DWA success | DWA collision |", "|---|---|---|---|---|---|---|---|---|---|"]
    checks, rings = [], []
    order = [n for n in TEACHER_NAMES if n in d["sets"]] + sorted(set(d["sets"]) - set(TEACHER_NAMES))
    for name in order:
        r = d["sets"][name]
        dwa = r.get("dwa")
        ds, dc = (f"{100 * dwa['success_rate']:.1f} %", f"{100 * dwa['collision_rate']:.1f} %") if dwa else ("-", "-")
        rows.append(f"| {TEACHER_NAMES.get(name, name)} | {100 * r['success_rate']:.1f} % | "
                    f"{100 * r['collision_rate']:.1f} % | {100 * r['timeout_rate']:.1f} % | {r['time_efficiency']:.3f} | "
                    f"{r['p5_clearance_m']:.3f} | {r['unsafe_at_start']} | {r.get('unreachable', '-')} | {ds} | {dc} |")
        if r.get("ring_reach_m"):
            r_out, r_in = r["ring_reach_m"]
            rings.append(f"on {TEACHER_NAMES.get(name, name)} a robot that starts inside the ring gets no farther "
                         f"than {r_out:.3f} m from its centre, one that starts outside no nearer than {r_in:.3f} m")
        if name in ("stage1", "stage2", "procedural_static"):
            ok = r["success_rate"] >= TEACHER_STATIC_SUCCESS and r["collision_rate"] == 0.0
            checks.append(f"{TEACHER_NAMES[name]} >= {100 * TEACHER_STATIC_SUCCESS:g} % without collisions: {_met(ok)}")
        elif dwa:
            ok = r["success_rate"] > dwa["success_rate"] and r["collision_rate"] < dwa["collision_rate"]
            checks.append(f"{TEACHER_NAMES.get(name, name)} above DWA (success and collisions): {_met(ok)}")
    return "\n".join(rows) + (
        f"\n\n{d['episodes']} scenarios per set (stage scenario seed {d['seed']}, held-out procedural worlds), the "
        f"general contract's {len(d['contract']['actions']['omegas_rad_s'])} actions. \"No safe first step\": "
        f"scenarios where every rollout of the teacher's first search collides (a mover arrives before any "
        f"escape). \"Goal out of reach\": scenarios whose goal no robot at the contract's speed can reach "
        f"(tb3nav.sim.reach: across stage 3's rotating ring; a bound on every planner's success"
        + ("".join(f"; {x}" for x in rings)) + "). Targets: " + "; ".join(checks) + f".\nMeasured by {_where(d)}.\n")


KNOWLEDGE = (("map", "future"), ("map", "constant_velocity"), ("seen", "future"), ("seen", "constant_velocity"))


def render_teacher_knowledge(res: dict[str, dict]) -> str:
    """The teacher's ceiling and labelling speed per knowledge setting: teacher.json (the
    privileged one) and benchmarks/results/teacher/<static>__<movers>.json (``tb3nav bench
    teacher --static-knowledge S --mover-knowledge M``)."""
    files = {("map", "future"): res["teacher"], **res.get("teacher_knowledge", {})}
    rows = ["| set | static obstacles | movers | success | collision | timeout | labels/s | labels per CPU s | "
            "fields computed | seen-map changes (field kept) |", "|---|---|---|---|---|---|---|---|---|---|"]
    measured = []
    for name in TEACHER_NAMES:
        for key in KNOWLEDGE:
            d = files.get(key)
            r = d["sets"].get(name) if d else None
            if r is None:
                continue
            lps = f"{r['labels_per_s']:,.0f}" if r.get("labels_per_s") is not None else "-"
            lpc = f"{r['labels_per_cpu_s']:,.0f}" if r.get("labels_per_cpu_s") is not None else "-"
            changes = f"{r['map_changes']} ({r.get('fields_kept', 0)})" if r.get("map_changes") else "0"
            rows.append(f"| {TEACHER_NAMES[name]} | {key[0]} | {key[1].replace('_', ' ')} | "
                        f"{100 * r['success_rate']:.1f} % | {100 * r['collision_rate']:.1f} % | "
                        f"{100 * r['timeout_rate']:.1f} % | {lps} | {lpc} | {r.get('fields_computed', '-')} | "
                        f"{changes} |")
    for key in KNOWLEDGE:
        d = files.get(key)
        if d is None:
            measured.append(f"- {key[0]} / {key[1]}: not measured")
            continue
        missing = [TEACHER_NAMES[n] for n in TEACHER_NAMES if n not in d["sets"]]
        measured.append(f"- {key[0]} / {key[1]}: {d['episodes']} scenarios per set, {_where(d)}"
                        + (f"; not measured: {', '.join(missing)}" if missing else ""))
    base = files[KNOWLEDGE[0]]["sets"]
    deltas = []
    for name in TEACHER_NAMES:
        parts = []
        for key in KNOWLEDGE[1:]:
            r = files[key]["sets"].get(name) if key in files else None
            if r is None or name not in base:
                continue
            parts.append(f"{key[0]} + {key[1].replace('_', ' ')} {100 * (r['success_rate'] - base[name]['success_rate']):+.1f}"
                         f" / {100 * (r['collision_rate'] - base[name]['collision_rate']):+.1f}")
        if parts:
            deltas.append(f"{TEACHER_NAMES[name]}: " + ", ".join(parts))
    return "\n".join(rows) + (
        "\n\nAgainst the privileged teacher (success / collision, points): " + "; ".join(deltas) + "."
        "\n\nThe same sets, seeds and held-out worlds as the table above. labels/s: states the teacher labelled (every env of a world's batch, at every `act`) per "
        "wall-clock second spent in `act`, one process (it depends on the machine's load, given below); labels per "
        "CPU s: per second of the process's CPU time in `act` (less dependent on the load); fields computed: "
        "cost-to-go fields built (Dijkstra + descent); seen-map changes: env maps whose cost or passability "
        "changed, and (in brackets) those whose field stayed valid (every change beyond what its rollouts "
        "read). Measured by:\n\n"
        + "\n".join(measured) + "\n")


DQFD_SETS = ("stage1", "stage2", "stage3", "stage4", "procedural_static", "procedural_moving")


def _recipe(a: dict[str, Any]) -> str:
    r = a.get("recipe")
    if r is None:
        return a.get("recorded", "")
    parts = ["trained with the safety rules (`guard`)"] if r.get("guard") else []
    progress = (r.get("sim") or {}).get("progress") or {}
    if progress.get("mover_penalty"):
        from tb3nav.sim.reward import ProgressRewards

        margin = progress.get("mover_margin_m", ProgressRewards().mover_margin_m)
        parts.append(f"reward: a mover term of {progress['mover_penalty']:g} within {margin:g} m of a mover")
    if r.get("dueling"):
        parts.append("dueling heads (V + A - mean A; the init_from Q kept)")
    if r.get("prioritized"):
        parts.append(f"prioritised replay (alpha {r['per_alpha']:g}, beta {r['per_beta_start']:g} -> 1)")
    if r.get("teacher_explore_start"):
        parts.append(f"the teacher takes {100 * r['teacher_explore_start']:g} % of the actions at first, "
                     f"decaying to 0 over {r['teacher_explore_steps'] / 1e6:g} M env steps")
    if r.get("teacher_label_share"):
        where = " in the worlds without movers" if r.get("teacher_label_worlds") == "static" else ""
        parts.append(f"the teacher labels {100 * r['teacher_label_share']:g} % of the agent's own states{where} "
                     f"(margin loss x {r['margin_weight']:g} ({r['margin']:g}))")
    asked = ("demo_steps", "teacher_explore_start", "teacher_label_share")  # the recipe's names (dqfd_ab.recipe)
    if r.get("teacher") and any(r.get(name) for name in asked):  # settings of a teacher that was asked
        parts.append("teacher " + ", ".join(f"{k} {v:g}" if isinstance(v, (int, float)) else f"{k} {v}"
                                            for k, v in sorted(r["teacher"].items())))
    if not r.get("demo_steps"):
        return ", ".join(parts + ["no demonstrations"])
    return ", ".join(parts + [f"{r['demo_steps']:,} teacher steps, {100 * r['demo_share']:g} % of each batch, "
                              "margin loss " + (f"x {r['margin_weight']:g} ({r['margin']:g})" if r.get("margin_weight")
                                                else "off")
                              + (f", L2 {r['l2_weight']:g}" if r.get("l2_weight") else "")])


def _state(a: dict[str, Any]) -> str:
    st = a.get("state")
    return a.get("recorded", "") if st is None else (
        f"{st['beams']} beams x {st['history_len']} scans ({st['state_dim']} inputs)")


def _distill(a: dict[str, Any]) -> str:
    """A distilled arm's recipe cell: teacher -> student, labels, rounds (``dqfd_ab.distill_record``)."""
    d, st = a.get("distill"), a.get("state")
    if d is None:
        return _recipe(a)
    t = d["teacher"]
    static = {"map": "true map", "seen": "seen map"}.get(t["static_knowledge"], t["static_knowledge"])
    movers = {"future": "movers' future", "constant_velocity": "constant-velocity movers"}.get(
        t["mover_knowledge"], t["mover_knowledge"])
    teacher = "privileged" if (t["static_knowledge"], t["mover_knowledge"]) == ("map", "future") else f"{static}, {movers}"
    net = (f"conv {'-'.join(map(str, d['conv_channels']))} + MLP" if d["conv_channels"] else "MLP") + \
        f" {'-'.join(map(str, d['hidden']))}"
    view = f"{st['beams']} beams x {st['history_len']} scans" if st else "?"
    fit = f", final fit {d['final_fit_updates']:,} updates" if d["final_fit_updates"] else ""
    temp = d.get("soft_temperature_m")  # absent in records assembled before it was kept
    label = f"soft labels at {temp:g} m" if d["label"] == "soft" and temp is not None else f"{d['label']} labels"
    return (f"{teacher} teacher -> {net}, {view}{', previous command' if d['extras'] else ''}; {label}"
            f"{' (final fit)' if d['final_fit_updates'] else ''}; DAgger {d['rounds']} rounds, "
            f"{a.get('labels', 0):,} labels{fit}")


def _render_ab(d: dict[str, Any], name: str, recipe: Callable[[dict[str, Any]], str], what: str) -> str:
    """An A/B table of ``benchmarks/dqfd_ab.py``'s file ``name``: one row per arm (its ``recipe``
    cell, cost and validation row) and the shipped reference (alone, as deployed)."""
    refs = {False: d["reference"]["validation"], True: d["reference"].get("validation_deployed")}

    def cells(v: dict[str, Any]) -> str:
        return " | ".join(f"{100 * v[s][0]:.1f} / {100 * v[s][1]:.1f}" for s in DQFD_SETS)

    rows = [f"| arm | {what} | minutes | env steps | updates | " + " | ".join(TEACHER_NAMES.get(s, s) for s in DQFD_SETS)
            + " | score | vs shipped |", "|---" * (len(DQFD_SETS) + 7) + "|"]
    for a in d["arms"]:
        v, ref = a["validation"], refs[bool(a.get("deployed"))]
        cost = [f"{a['wall_min']:g}" if "wall_min" in a else "-",
                f"{a['env_steps'] / 1e6:.2f} M" if "env_steps" in a else "-",
                f"{a['updates']:,}" if "updates" in a else "-"]
        rows.append(f"| {a['label']} | {recipe(a)} | {' | '.join(cost)} | {cells(v)} | {v['score']:.3f} | "
                    f"{v['score'] - ref['score']:+.3f} |")
    for deployed, ref in refs.items():
        if ref is not None:
            how = "as deployed, " if deployed else ""
            rows.append(f"| shipped `{d['reference']['checkpoint']}`{' as deployed' if deployed else ''} | the "
                        f"reference (the shipped model when measured), {how}scored in the same call | - | - | - | "
                        f"{cells(ref)} | {ref['score']:.3f} | 0 |")
    return "\n".join(rows) + (f"\n\nSuccess / collision (%) per validation set; score = mean success - mean collision; "
                              f"an arm scored as deployed is compared with the shipped model as deployed. "
                              f"{d['note']}\nAssembled by `benchmarks/dqfd_ab.py` (its whole command in "
                              f"`benchmarks/results/{name}.json`), "
                              f"{d['provenance']['measured_utc']}, revision {d['provenance']['git_revision'][:10]}.\n")


# docs/training.md's A/B blocks: block id -> (the dqfd_ab.py results file, its recipe cell, that column's name)
AB_BLOCKS: dict[str, tuple[str, Callable[[dict[str, Any]], str], str]] = {
    "dqfd": ("dqfd_ab", _recipe, "recipe"), "state": ("state_ab", _state, "state"), "warm": ("warm_ab", _state, "state"),
    "recipes": ("recipes_ab", _recipe, "recipe"), "distill": ("distill_ab", _distill, "teacher -> student")}
# assembled by a script, not `tb3nav bench` (its provenance names the script)
SCRIPT_RESULT_FILES = tuple(f for f, _, _ in AB_BLOCKS.values())


# The paper study's summaries (``tb3nav sweep`` / ``benchmarks/paper_figures.py``, copied next to
# their figures), rendered by training.study: the 100-episode study and the 2000-episode one.
STUDY_SUMMARIES = {"study100": "docs/img/robotis_summary.json", "study2000": "docs/img/robotis2000_summary.json"}


def render_study(summary: dict[str, Any]) -> str:
    """A study summary's tables: cells, Double DQN - DQN tests, and one row per seed."""
    from tb3nav.training.study import format_per_seed, format_table

    return ("\n" + format_table(summary) + "\n\nPer seed (over-estimation = greedy max-Q minus the realised "
            "discounted return, per run):\n\n" + format_per_seed(summary) + "\n\n")


ARM64_RUNS = ("full-run", "cached-run")  # docker/check-arm64.sh --report benchmarks/results/arm64/NAME.json
# the same check on a newer qemu (bookworm-backports), with the host's /proc/cpuinfo and the default
ARM64_OTHER_QEMU = ("qemu10-host-cpuinfo", "qemu10-default")


def render_arm64(res: dict[str, dict]) -> str:
    runs = [res["arm64"][n] for n in ARM64_RUNS]
    first, cached = runs
    rows = ["| step | first run (s) | cached rerun (s) | what it found (the cached rerun) |", "|---|---|---|---|"]
    walls = [{s["step"]: s for s in r["steps"]} for r in runs]
    for step in cached["steps"]:
        name = step["step"]
        full = walls[0].get(name)
        rows.append(f"| {name} | {full['wall_s'] if full else '-'} | {step['wall_s']} | "
                    f"{'PASS' if step['ok'] else 'FAIL'}: {step['detail'].replace('|', '/')} |")
    rows.append(f"| **total** | **{first['wall_s']}** | **{cached['wall_s']}** | {first['verdict']} / "
                f"{cached['verdict']} |")
    h, st = cached["host"], cached["settings"]
    when = "; ".join(f"{n}: `{r.get('command', 'docker/check-arm64.sh')}`, {r['measured_utc']}, load "
                     f"{r['host']['load_average_1min']}, revision {r['git_revision'][:10]}"
                     f"{' with uncommitted changes' if r.get('git_dirty') else ''}" for n, r in zip(ARM64_RUNS, runs))
    return "\n".join(rows) + (
        f"\n\n{h['qemu']}, QEMU_CPU={st['qemu_cpu']}, emulated Cortex-A72 /proc/cpuinfo: {st['emulated_cpuinfo']}, "
        f"Debian {st['suite']}, onnxruntime {st['onnxruntime']}; closed loop: ROBOTIS stage {st['stage']}, "
        f"{st['goals']} goals, x{st['rate_factor']}. {h['cpus']} x86_64 CPUs ({h['kernel']}). "
        f"Generated from `benchmarks/results/arm64/*.json` (`tb3nav bench docs`); {when}.\n\n"
        + "".join(_arm64_other(res["arm64"][n]) for n in ARM64_OTHER_QEMU))


def _arm64_other(r: dict[str, Any]) -> str:
    failed = [s["step"] for s in r["steps"] if not s["ok"]]
    return (f"- {r['host']['qemu']}, `{r.get('command', 'docker/check-arm64.sh')}` (the host's /proc/cpuinfo: "
            f"{not r['settings']['emulated_cpuinfo']}): **{r['verdict']}**"
            f"{' at ' + failed[0] if failed else ''}, {len(r['steps'])} steps in {r['wall_s']} s, "
            f"{r['measured_utc']}, revision {r['git_revision'][:10]}"
            f"{' with uncommitted changes' if r.get('git_dirty') else ''}.\n")


# Steps of one 2000-episode `paper` run: short episodes once the goal is found (~40 steps, as
# paper_v0 did) up to the 501-step timeout while the policy circles (docs/results.md).
STUDY_STEPS_PER_RUN = (80_000, 300_000, 1_000_000)


def render_lockstep(res: dict[str, dict]) -> str:
    d = res["lockstep"]
    rows = ["| runs N | lockstep: env-steps/s summed over runs (one process) | separate runs: env-steps/s "
            "(processes at once) | speed-up |", "|---|---|---|---|"]
    for r in d["rows"]:
        lk, sp = r["lockstep"], r["separate"]
        rows.append(f"| {r['num_runs']} | {_n(lk['env_steps_per_s'], 0)} ({_n(lk['env_steps_per_s'] / r['num_runs'], 0)} "
                    f"per run) | {_n(sp['env_steps_per_s'], 0)} ({sp['processes']}) | **{r['speedup']:.1f}x** |")
    big = max(d["rows"], key=lambda r: r["num_runs"])
    rate = big["lockstep"]["env_steps_per_s"]
    est = ", ".join(f"{s // 1000:,} k steps per run: {40 * s / rate / 3600:,.1f} h (stages 1-2) / "
                    f"{80 * s / rate / 3600:,.1f} h (stages 1-4)" for s in STUDY_STEPS_PER_RUN)
    return "\n".join(rows) + (
        f"\n\nStage {d['stage']}, `{d['preset']}` preset, seeds 0..N-1 alternating Double DQN / DQN, each run "
        f"{d['seconds']:g} s of training; separate runs as `tb3nav sweep --no-lockstep` runs them, one process per "
        f"core. Target >= {d['target_speedup_40']:g}x at N = {big['num_runs']}: "
        f"{_met(big['speedup'] >= d['target_speedup_40'])} ({big['speedup']:.1f}x). The study (10 seeds x 2 rules "
        f"x 2000 episodes per stage) at the N = {big['num_runs']} rate, {_n(rate, 0)} env-steps/s: {est}."
        f"\nMeasured by {_where(d)}.\n")


def render_speed(res: dict[str, dict]) -> str:
    """The README's summary table: one or two rows per benchmark."""
    s, p = res["sim"], sim_parts(res["sim"])
    ours, irs = p["ours"], p["irsim"]
    sim_meas = "; ".join(f"{n} env{'s' if n > 1 else ''} {_n(v, 0)}" for n, v in sorted(ours.items()) if n != p["big"])
    sim_meas += f"; **{p['big']} envs {_n(ours[p['big']], 0)}**"
    sim_base = (f"ir-sim {irs['version']}, {irs['lidar_beams']} beams: {_n(irs['env_steps_per_s'], 0)} -> "
                f"**{p['ratio']:,.0f}x**") if "env_steps_per_s" in irs else f"ir-sim: skipped ({irs.get('skipped', '?')})"
    pol = res["policy"]
    lat = pol["latency"]
    o, e = lat[ORT], lat[EAGER]
    others = "; ".join(f"{k.split(' ')[0].replace('torch.', '')} {v['p50_us']:.1f}" for k, v in lat.items()
                       if k.startswith("torch.") and k != EAGER)
    rp, tp = pol["runtime_process"], pol["torch_process"]
    r = res["runtime"]
    ro, rte, rc = r["onnxruntime"], r["torch_eager"], r["fresh_process"]
    rom, rtm = r["onnxruntime_min_over_replays"], r["torch_eager_min_over_replays"]
    b = res["bridge"]
    brt, braw, bt = b["round_trip_ms"]["tb3nav"], b["round_trip_ms"]["raw_zenoh_echo"], b["throughput"]
    lg = res["learner"]["presets"]["general"]
    rows = [
        "| benchmark | measured | baseline in the same run | target |", "|---|---|---|---|",
        f"| `sim`: env-steps/s, stage {s['stage']}, full 360-ray LDS model | {sim_meas} | {sim_base} | "
        f">= 10 k, >= 100 k, >= 100x: {_met(p['met'])} |",
        f"| `policy`: single-state inference | onnxruntime p50 {o['p50_us']:.1f} us, **p99 {o['p99_us']:.1f} us** | "
        f"torch eager p50 {e['p50_us']:.1f} us (**{o['speedup_p50_vs_eager']:.1f}x** slower); {others} | "
        f"p99 <= {POLICY_P99_US:g} us, >= {POLICY_SPEEDUP:g}x: "
        f"{_met(o['p99_us'] <= POLICY_P99_US and o['speedup_p50_vs_eager'] >= POLICY_SPEEDUP)} |",
        f"| `policy`: fresh process (import + load) | {rp['import_s'] + rp['load_s']:.2f} s, {rp['rss_mb']:.1f} MB RSS, "
        f"torch imported: {rp['torch_imported']} | torch + checkpoint: {tp['import_s'] + tp['load_s']:.2f} s, "
        f"{tp['rss_mb']:.1f} MB | — |",
        f"| `runtime`: LDS-01 scan in -> command out (reduce, state, policy, safety) | p50 {ro['p50_us']:.1f} us, "
        f"**p99 {ro['p99_us']:.1f} us**; without preemption (per-scan min of {r['replays']} replays) p50 "
        f"{rom['p50_us']:.1f}, **p99 {rom['p99_us']:.1f} us** | same pipeline with torch eager: p50 {rte['p50_us']:.1f}, "
        f"p99 {rte['p99_us']:.1f} us; without preemption p99 {rtm['p99_us']:.1f} us | p99 <= {RUNTIME_P99_US:g} us: "
        f"{_met(ro['p99_us'] <= RUNTIME_P99_US)}; without preemption: {_met(rom['p99_us'] <= RUNTIME_P99_US)} |",
        f"| `runtime`: process | import + load {rc['import_s'] + rc['load_s']:.2f} s, RSS {rc['rss_mb']:.1f} MB, "
        f"heavy modules: {', '.join(rc['heavy_modules']) or 'none'} | — | <= 1 s, <= 120 MB: "
        f"{_met(rc['import_s'] + rc['load_s'] <= 1.0 and rc['rss_mb'] <= 120.0)} |",
        f"| `bridge`: scan -> cmd_vel round trip over loopback Zenoh | p50 {brt['p50']:.2f} ms, **p99 {brt['p99']:.2f} "
        f"ms** | raw zenoh echo p50 {braw['p50']:.2f}, p99 {braw['p99']:.2f} ms | p99 <= {BRIDGE_P99_MS:g} ms: "
        f"{_met(brt['p99'] <= BRIDGE_P99_MS)} |",
        f"| `learner`: TD updates/s, `general` preset (256-256, batch 256) | "
        f"{_n(lg['updates_per_s']['fused_adam'], 0)}/s ({lg['update_ms']['fused_adam']:.2f} ms); training loop "
        f"{_n(lg['train_env_steps_per_s'], 0)} env-steps/s | for-loop Adam {_n(lg['updates_per_s']['baseline_unfused_adam'], 0)}/s: "
        f"**{lg['speedup_vs_baseline']:.2f}x** | faster than before: {_met(lg['speedup_vs_baseline'] > 1.0)} |",
        f"| `bridge`: scan + odom throughput | {_n(bt['tb3nav_publish_msgs_s'], 0)} msgs/s published, "
        f"{100 * bt['tb3nav_delivered_fraction']:.1f} % decoded | raw zenoh puts {_n(bt['raw_zenoh_publish_msgs_s'], 0)}/s | — |",
    ]
    when = "\n".join(f"- `{n}`: {_where(res[n])}" for n in README_BENCHES)
    return "\n".join(rows) + f"\n\nGenerated from `benchmarks/results/*.json` (`tb3nav bench docs`); measured:\n\n{when}\n"


RENDERERS: dict[str, Callable[[dict[str, dict]], str]] = {
    "speed": render_speed, "sim": render_sim, "policy": render_policy, "runtime": render_runtime,
    "bridge": render_bridge, "learner": render_learner, "lockstep": render_lockstep, "teacher": render_teacher,
    "arm64": render_arm64, "guard": render_guard, "teacher-knowledge": render_teacher_knowledge,
    **{block: (lambda res, f=f, cell=cell, col=col: _render_ab(res[f], f, cell, col))
       for block, (f, cell, col) in AB_BLOCKS.items()},
    **{name: (lambda res, name=name: render_study(res[name])) for name in STUDY_SUMMARIES},
}


# ---- the blocks in the files ------------------------------------------------------------------
def load_results(folder: str | Path | None = None) -> dict[str, dict]:
    res = {name: results_io.load(name, folder) for name in (*RESULT_FILES, *SCRIPT_RESULT_FILES)}
    knowledge = Path(folder if folder is not None else results_io.default_path("teacher").parent) / "teacher"
    res["teacher_knowledge"] = {tuple(p.stem.split("__")): json.loads(p.read_text())
                                for p in sorted(knowledge.glob("*__*.json"))}
    arm64 = Path(folder if folder is not None else results_io.default_path("arm64").parent) / "arm64"
    res["arm64"] = {name: results_io.load(name, arm64) for name in (*ARM64_RUNS, *ARM64_OTHER_QEMU)}
    repo = Path(folder).resolve().parents[1] if folder is not None else REPO  # <repo>/benchmarks/results
    for name, rel in STUDY_SUMMARIES.items():
        res[name] = json.loads((repo / rel).read_text())
    return res


def blocks(text: str) -> list[tuple[str, str]]:
    """(id, body) of every ``bench:ID`` block in a markdown text."""
    return [(name[len(PREFIX):], body) for name, body in doc_blocks.blocks(text, PREFIX)]


def render_file(text: str, res: dict[str, dict]) -> str:
    """``text`` with every ``bench:ID`` block regenerated (ValueError for an unknown ID)."""
    def render(bid: str) -> str:
        if bid not in RENDERERS:
            raise ValueError(f"bench block {bid!r}: unknown (one of {sorted(RENDERERS)})")
        return RENDERERS[bid](res)

    return doc_blocks.replace_blocks(text, render, PREFIX)


def stale_files(repo: Path = REPO, res: dict[str, dict] | None = None) -> list[str]:
    """Files whose blocks differ from the results (empty: the docs agree with the measurements)."""
    res = load_results(repo / "benchmarks" / "results") if res is None else res
    return [f for f in DOC_FILES if (repo / f).read_text() != render_file((repo / f).read_text(), res)]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--check", action="store_true", help="only report the files whose numbers disagree (exit 1)")


def main(args: argparse.Namespace) -> int:
    res = load_results()
    if args.check:
        stale = stale_files(REPO, res)
        for f in stale:
            print(f"{f}: its bench blocks disagree with benchmarks/results/*.json (run `tb3nav bench docs`)")
        return 1 if stale else 0
    for f in DOC_FILES:
        path = REPO / f
        text = path.read_text()
        new = render_file(text, res)
        if new != text:
            path.write_text(new)
            print(f"updated {f}")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
