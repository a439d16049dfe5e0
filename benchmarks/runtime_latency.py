"""Runtime latency: scan in -> command out through the controller core, onnxruntime vs torch.

The same pipeline (:class:`tb3nav.runtime.controller.Controller`: reduce, state, policy, command,
every safety rule) on the same LDS-01 scans with ``OnnxPolicy`` and training's ``TorchPolicy``,
and without the obstacle memory, alternating blocks (>= 10,000 scans each), ``--replays`` times
(the per-scan minimum drops other processes' preemption); also the message path, a fresh
process's import + load + RSS, and ``--compare CHECKPOINT`` (a second model). Run: ``tb3nav bench
runtime`` (``--json``, ``--update-results``); details: docs/results.md, "Module notes"."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tb3nav.benchmarks import results as results_io
from tb3nav.benchmarks.models import resolve_model

TARGET_P99_US = 1000.0  # issue 20: every rule, the obstacle memory included: well under 1 ms
TARGET_NO_MEMORY_P99_US = 100.0  # the pipeline before the memory (issue 5's target)
TARGET_RSS_MB = 120.0
TARGET_LOAD_S = 1.0
TARGET_COMPARE_P50_RATIO = 1.5  # issue 22: per-scan p50 with a v3 model <= 1.5x today's v2 model's


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="checkpoint (default: models/stage1.pt, else a fresh untrained one)")
    parser.add_argument("--compare", type=Path, default=None, metavar="CHECKPOINT",
                        help="also time this checkpoint's model through the same onnxruntime pipeline, in the "
                             "same run and blocks, and report its p50/p99 over --checkpoint's "
                             f"(target: p50 ratio <= {TARGET_COMPARE_P50_RATIO:g})")
    parser.add_argument("--scans", type=int, default=10_000, help="timed scans per variant (default 10000)")
    parser.add_argument("--warmup", type=int, default=1_000, help="warm-up scans per variant (default 1000)")
    parser.add_argument("--block", type=int, default=500, help="scans per alternating block (default 500)")
    parser.add_argument("--replays", type=int, default=5,
                        help="replay the timed scans this often with fresh controllers; the per-scan minimum "
                             "over replays removes other processes' preemption (default 5)")
    results_io.add_json_argument(parser, "runtime")


# ---- helpers ------------------------------------------------------------------------------
def _stats(ns) -> dict[str, float]:
    import numpy as np

    us = np.asarray(ns, dtype=np.float64) / 1e3
    return {"p50_us": float(np.percentile(us, 50)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(us.mean()), "max_us": float(us.max()), "scans": int(us.size)}


STEP_M = 0.03  # odometry advance per scan: 0.15 m/s at 5 Hz


def make_scans(n: int, seed: int = 0):
    """``n`` LDS-01-like scans (float32, 360) along a drive down a 2 m wide corridor with posts
    (radius 0.1 m, every 1.5 m, 0.5 m off the centre line), the robot at x = STEP_M * i, y = 0,
    yaw 0: what the obstacle memory sees on a real drive. 1 cm noise, 5 % dropouts (0.0), no
    return beyond 3.5 m (0.0), ~1 % over range_max."""
    import numpy as np

    rng = np.random.default_rng(seed)
    a = np.arange(360) * (2 * np.pi / 360)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore", invalid="ignore"):
        wall = np.where(np.abs(s) > 1e-9, 1.0 / np.abs(s), np.inf)  # y = +-1 from y = 0
    out = np.empty((n, 360), np.float32)
    for i in range(n):
        x0 = STEP_M * i
        r = wall.copy()
        k0 = int(np.floor((x0 - 4.0) / 1.5))
        for k in range(k0, k0 + 7):
            for py in (0.5, -0.5):
                dx, dy = 1.5 * k - x0, py
                b = dx * c + dy * s  # ray-circle: t^2 - 2 b t + (|d|^2 - rad^2) = 0
                disc = b * b - (dx * dx + dy * dy - 0.01)
                hit = (disc >= 0) & (b > 0)
                t = np.where(hit, b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
                r = np.minimum(r, t)
        r = r + rng.normal(0.0, 0.01, 360)
        r[(r > 3.5) | (rng.random(360) < 0.05)] = 0.0
        over = rng.random(360) < 0.01
        r[over] = rng.uniform(3.5, 4.2, int(over.sum()))
        out[i] = r
    return out


def contract_summary(contract) -> dict:
    """What sets a model's per-scan cost: beams, scans of history, state size, actions."""
    st = contract.state
    return {"version": contract.version, "beams": st.num_beams, "history_len": st.history_len,
            "extras": list(st.extras), "state_dim": st.state_dim, "num_actions": contract.actions.num_actions}


GOAL = (1.0e4, 0.0)  # far down the corridor: every scan makes progress
COMPARE = "onnxruntime_compare"  # the --compare model's variant: the onnxruntime pipeline with its weights


def _controller(policy, lidar_check: bool = True):
    """A controller with every safety rule (``lidar_check=False``: without the obstacle memory,
    the lidar-failed and open-space rules: the baseline that prices them)."""
    from tb3nav.runtime.controller import Controller, ControllerConfig
    from tb3nav.runtime.safety import SafetyConfig

    c = Controller(policy, ControllerConfig(safety=SafetyConfig(lidar_check=lidar_check)))
    c.set_goal(*GOAL, "odom", now=0.0)
    return c


def _time_pipeline(ctl, scans, geometry, clock, first: int = 0) -> list[int]:
    """Per-scan on_scan latency (ns) of ``scans``, scans ``first, first + 1, ...`` of one drive:
    stamped every 0.2 s from 0 (the blocks of a replay continue one drive, so a model's scan
    history and the obstacle memory run on without restarts), fresh odometry (the corridor pose
    of that scan) before every scan (not timed)."""
    out = []
    for i in range(len(scans)):
        t = (first + i) * 0.2
        ctl.on_odom(STEP_M * (first + i), 0.0, 0.0, t, t)
        r = scans[i]
        a = clock()
        res = ctl.on_scan(r, geometry, t, t)
        out.append(clock() - a)
        if res is None or res.status.state != "driving":
            raise RuntimeError(f"benchmark pipeline did not drive: {res and res.status.message}")
    return out


_CHILD = r"""
import sys, time, json
t0 = time.perf_counter()
import numpy as np
from tb3nav.runtime.controller import Controller
from tb3nav.runtime.policy import OnnxPolicy
from tb3nav.core.scan import ScanGeometry
t1 = time.perf_counter()
policy = OnnxPolicy.load(sys.argv[1])
ctl = Controller(policy)
ctl.set_goal(1.0e4, 0.0)
g = ScanGeometry.lds01()
r = np.full(360, 2.0, np.float32)
ctl.on_odom(0.0, 0.0, 0.0, 0.0)
ctl.on_scan(r, g, 0.0)
t2 = time.perf_counter()
rng = np.random.default_rng(0)
for i in range(1000):
    ctl.on_odom(0.03 * i, 0.0, 0.0, 0.2 * i + 0.1)
    ctl.on_scan(rng.uniform(0.2, 3.4, 360).astype(np.float32), g, 0.2 * i + 0.1)
status = dict(l.split(':', 1) for l in open('/proc/self/status') if ':' in l)
rss, hwm = (int(status[k].split()[0]) / 1024 for k in ('VmRSS', 'VmHWM'))
heavy = [m for m in ("torch", "gymnasium", "numba", "matplotlib", "onnx") if m in sys.modules]
print(json.dumps({"import_s": t1 - t0, "load_s": t2 - t1, "rss_mb": rss, "peak_rss_mb": hwm, "heavy_modules": heavy}))
"""


def _fresh_process(model: Path) -> dict:
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", _CHILD, str(model)], capture_output=True, text=True, timeout=120)
    wall = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"runtime subprocess failed: {r.stderr[-2000:]}")
    d = json.loads(r.stdout.strip().splitlines()[-1])
    d["process_wall_s"] = wall
    return d


def run(args: argparse.Namespace) -> dict:
    import numpy as np

    from tb3nav.runtime import messages
    from tb3nav.runtime.policy import OnnxPolicy
    from tb3nav.core.scan import ScanGeometry

    import torch

    torch.set_num_threads(1)
    from tb3nav.training.evaluate import TorchPolicy

    n = max(int(args.scans), 1)
    with tempfile.TemporaryDirectory(prefix="tb3nav-bench-runtime-") as d:
        checkpoint, model, _ = resolve_model(args.checkpoint, Path(d))
        onnx_policy = OnnxPolicy.load(model)
        torch_policy = TorchPolicy(checkpoint)  # the same weights, torch eager, argmax of the Q-values
        policies = {"onnxruntime": onnx_policy, "torch_eager": torch_policy, "onnxruntime_no_memory": onnx_policy}
        if args.compare is not None:  # its own temp dir: a fresh export must not overwrite the main one's
            (Path(d) / "compare").mkdir()
            compare_checkpoint, compare_model, _ = resolve_model(args.compare, Path(d) / "compare")
            policies[COMPARE] = OnnxPolicy.load(compare_model)
        geometry = ScanGeometry.lds01()
        scans = make_scans(n + args.warmup)
        clock = time.perf_counter_ns
        replays = max(1, int(args.replays))
        lat: dict[str, list[list[int]]] = {k: [] for k in policies}
        stage: dict[str, list[dict]] = {k: [] for k in policies}
        for r in range(replays):  # the same scans through fresh controllers
            ctl = {name: _controller(p, lidar_check=not name.endswith("no_memory")) for name, p in policies.items()}
            for name, c in ctl.items():  # warm-up
                _time_pipeline(c, scans[: args.warmup], geometry, clock)
            if r == 0:  # same weights -> same actions on the same states
                agree = np.mean([onnx_policy.act(s) == torch_policy.act(s)
                                 for s in onnx_policy_states(ctl["onnxruntime"], scans[:500], geometry)])
            for name in ctl:
                lat[name].append([])
            for start in range(args.warmup, args.warmup + n, args.block):
                block = scans[start: min(start + args.block, args.warmup + n)]
                order = list(ctl.items()) if (start // args.block + r) % 2 == 0 else list(ctl.items())[::-1]
                for name, c in order:
                    lat[name][-1] += _time_pipeline(c, block, geometry, clock, first=start)
                    stage[name].append(dict(c.status.timings_us))
        # message path: rosbags LaserScan in -> rosbags TwistStamped out
        msg_ns = _message_path(_controller(onnx_policy), scans[: min(n, 5000)], messages, clock)
        lds02_ns = _lds02(_controller(onnx_policy), min(n, 2000), clock)
        child = _fresh_process(model)
        compare_child = _fresh_process(compare_model) if COMPARE in policies else None
    import os

    res = {
        "load_average_1min": os.getloadavg()[0],
        "cpus": os.cpu_count(),
        "model": str(checkpoint),
        "scans": n,
        "action_agreement": float(agree),
        "replays": replays,
        "onnxruntime": _stats(lat["onnxruntime"][0]),
        "torch_eager": _stats(lat["torch_eager"][0]),
        # per scan, the fastest of the replays: the pipeline's own cost without preemption
        "onnxruntime_min_over_replays": _stats(np.min(lat["onnxruntime"], axis=0)),
        "torch_eager_min_over_replays": _stats(np.min(lat["torch_eager"], axis=0)),
        "onnxruntime_no_memory": _stats(lat["onnxruntime_no_memory"][0]),
        "onnxruntime_no_memory_min_over_replays": _stats(np.min(lat["onnxruntime_no_memory"], axis=0)),
        "message_path_onnxruntime": _stats(msg_ns),
        "lds02_varying_geometry_onnxruntime": _stats(lds02_ns),
        "fresh_process": child,
    }
    res["torch_over_onnxruntime_p50"] = res["torch_eager"]["p50_us"] / res["onnxruntime"]["p50_us"]
    res["torch_over_onnxruntime_p99"] = res["torch_eager"]["p99_us"] / res["onnxruntime"]["p99_us"]
    res["torch_over_onnxruntime_min_p99"] = (res["torch_eager_min_over_replays"]["p99_us"]
                                             / res["onnxruntime_min_over_replays"]["p99_us"])
    # what the obstacle memory and its rules cost per scan (same run, same scans)
    res["memory_over_no_memory_p50"] = res["onnxruntime"]["p50_us"] / res["onnxruntime_no_memory"]["p50_us"]
    res["memory_added_p50_us"] = res["onnxruntime"]["p50_us"] - res["onnxruntime_no_memory"]["p50_us"]
    # per-stage medians of the last scan of each block (the status timings)
    for name in policies:
        keys = stage[name][0].keys()
        res[f"{name}_stages_us"] = {k: float(np.median([s[k] for s in stage[name]])) for k in keys}
    res["contract"] = contract_summary(onnx_policy.contract)
    if COMPARE in policies:
        cmp = {"model": str(compare_checkpoint), "contract": contract_summary(policies[COMPARE].contract),
               "onnxruntime": _stats(lat[COMPARE][0]),
               "onnxruntime_min_over_replays": _stats(np.min(lat[COMPARE], axis=0)),
               "stages_us": res.pop(f"{COMPARE}_stages_us"), "fresh_process": compare_child}
        res["compare"] = {**cmp, **compare_ratios(res, cmp)}
    return res


def compare_ratios(res: dict, cmp: dict) -> dict:
    """compare / main at p50 and p99, plain and per-scan min over replays, and issue 22's target
    (p50 ratio <= ``TARGET_COMPARE_P50_RATIO``: plain, and without preemption)."""
    out = {}
    for tag, key in (("", "onnxruntime"), ("min_", "onnxruntime_min_over_replays")):
        for q in ("p50", "p99"):
            out[f"ratio_{tag}{q}"] = cmp[key][f"{q}_us"] / res[key][f"{q}_us"]
    out["target_ratio_p50"] = TARGET_COMPARE_P50_RATIO
    out["target_met"] = out["ratio_p50"] <= TARGET_COMPARE_P50_RATIO
    out["target_met_min_over_replays"] = out["ratio_min_p50"] <= TARGET_COMPARE_P50_RATIO  # without preemption
    return out


def onnx_policy_states(ctl, scans, geometry):
    """States the controller builds for these scans (to compare the two policies' actions)."""
    import numpy as np

    from tb3nav.core.state import build_state, goal_distance_heading

    return [build_state(ctl.reducer.reduce(s, geometry),
                        *(float(v) for v in goal_distance_heading(STEP_M * i, 0.0, 0.0, *ctl.goal)),
                        ctl.spec).astype(np.float32) for i, s in enumerate(scans)]


def _lds02(ctl, n: int, clock) -> list[int]:
    """LDS-02-like scans: ~385 rays, count and angle_min change every scan (tables rebuilt)."""
    import math

    import numpy as np

    from tb3nav.core.scan import ScanGeometry

    rng = np.random.default_rng(1)
    out = []
    t = 9.0e5
    for _ in range(n):
        t += 0.2
        k = int(rng.integers(375, 396))
        g = ScanGeometry(float(rng.uniform(-0.02, 0.02)), 2 * math.pi / k, k, 0.0, 100.0)
        r = rng.uniform(0.3, 6.0, k).astype(np.float32)
        r[rng.random(k) < 0.2] = np.nan
        ctl.on_odom(STEP_M * (t - 9.0e5) / 0.2, 0.0, 0.0, t, t)
        a = clock()
        ctl.on_scan(r, g, t, t)
        out.append(clock() - a)
    return out


def _message_path(ctl, scans, messages, clock) -> list[int]:
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    classes = messages.MessageClasses.from_typestore(ts)
    out = []
    t = 5.0e5
    for r in scans:
        t += 0.2
        sec = int(t)
        msg = T["sensor_msgs/msg/LaserScan"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int((t - sec) * 1e9)),
                                            frame_id="base_scan"),
            angle_min=0.0, angle_max=6.2657318, angle_increment=0.0174533, time_increment=0.0, scan_time=0.2,
            range_min=0.12, range_max=3.5, ranges=r, intensities=r)
        ctl.on_odom(STEP_M * (t - 5.0e5) / 0.2, 0.0, 0.0, t, t)
        a = clock()
        o = ctl.handle_laserscan(msg, t)
        messages.command_to_twist_stamped(o.command.linear_m_s, o.command.angular_rad_s, t, "base_footprint", classes)
        out.append(clock() - a)
    return out


def main(args: argparse.Namespace) -> int:
    from tb3nav.export.graph import ExportInputError
    from tb3nav.training.checkpoint import CheckpointError

    try:
        res = run(args)
    except (ExportInputError, CheckpointError) as exc:  # a missing or unreadable checkpoint: an input error
        print(f"tb3nav bench runtime: {exc}", file=sys.stderr)
        return 2
    o, t, m, c = res["onnxruntime"], res["torch_eager"], res["message_path_onnxruntime"], res["fresh_process"]
    l2 = res["lds02_varying_geometry_onnxruntime"]
    print(f"runtime latency, scan in -> command out (controller core, LDS-01 360 rays), {res['scans']} scans each")
    print(f"  machine: {res['cpus']} CPUs, load average {res['load_average_1min']:.2f} (latency tails grow with load)")
    print(f"  model: {res['model']}  (action agreement onnxruntime vs torch: {100 * res['action_agreement']:.1f} %)")
    print(f"  {'pipeline':<28} {'p50 us':>9} {'p99 us':>9} {'mean us':>9} {'max us':>9}")
    om, tm = res["onnxruntime_min_over_replays"], res["torch_eager_min_over_replays"]
    nm = res["onnxruntime_no_memory"]
    for name, s in (("core + onnxruntime", o), ("core + torch eager", t), ("  without obstacle memory", nm),
                    (f"  min of {res['replays']} replays", om), (f"  min of {res['replays']} replays (torch)", tm),
                    ("msg path + onnxruntime", m), ("LDS-02 varying geometry", l2)):
        print(f"  {name:<28} {s['p50_us']:9.1f} {s['p99_us']:9.1f} {s['mean_us']:9.1f} {s['max_us']:9.1f}")
    print(f"  torch / onnxruntime: p50 x{res['torch_over_onnxruntime_p50']:.2f}, p99 x{res['torch_over_onnxruntime_p99']:.2f}"
          f" (min of replays: p99 x{res['torch_over_onnxruntime_min_p99']:.2f})")
    print(f"  obstacle memory + lidar rules: +{res['memory_added_p50_us']:.1f} us at p50 "
          f"(x{res['memory_over_no_memory_p50']:.2f} of the pipeline without them)")
    for name in ("onnxruntime", "torch_eager"):
        st = res[f"{name}_stages_us"]
        print(f"  stages ({name}, median us): " + ", ".join(f"{k} {v:.1f}" for k, v in st.items()))
    print(f"  fresh process: import {c['import_s']:.3f} s + load/first scan {c['load_s']:.3f} s, "
          f"RSS {c['rss_mb']:.1f} MB (peak {c['peak_rss_mb']:.1f}), heavy modules imported: {c['heavy_modules'] or 'none'}")
    checks = {
        f"p99 <= {TARGET_P99_US:g} us (every safety rule)": o["p99_us"] <= TARGET_P99_US,
        f"p99 <= {TARGET_P99_US:g} us without preemption (min of replays)": om["p99_us"] <= TARGET_P99_US,
        f"p99 <= {TARGET_NO_MEMORY_P99_US:g} us without the obstacle memory": nm["p99_us"] <= TARGET_NO_MEMORY_P99_US,
        "no torch in the runtime process": "torch" not in c["heavy_modules"],
        f"RSS <= {TARGET_RSS_MB:g} MB": c["rss_mb"] <= TARGET_RSS_MB,
        f"import + load <= {TARGET_LOAD_S:g} s": c["import_s"] + c["load_s"] <= TARGET_LOAD_S,
    }
    if "compare" in res:
        _print_compare(res)
        cm = res["compare"]
        checks[f"compare p50 <= {cm['target_ratio_p50']:g}x main (issue 22)"] = cm["target_met"]
    print("  targets: " + "; ".join(f"{k}: {'met' if v else 'MISSED'}" for k, v in checks.items()))
    res["targets"] = checks
    results_io.save("runtime", res, args.json)
    return 0


def _print_compare(res: dict) -> None:
    cm = res["compare"]
    print("  compare, same run, same scans and blocks (core + onnxruntime, every safety rule, obstacle memory):")
    for label, model, c in (("main", res["model"], res["contract"]), ("compare", cm["model"], cm["contract"])):
        print(f"    {label:<8} {model}: contract v{c['version']}, {c['beams']} beams x {c['history_len']} scans "
              f"+ {2 + len(c['extras'])} = {c['state_dim']} inputs, {c['num_actions']} actions")
    print(f"    {'model':<28} {'p50 us':>9} {'p99 us':>9} {'mean us':>9} {'max us':>9}")
    for name, s in (("main", res["onnxruntime"]), ("compare", cm["onnxruntime"]),
                    (f"main, min of {res['replays']} replays", res["onnxruntime_min_over_replays"]),
                    (f"compare, min of {res['replays']} replays", cm["onnxruntime_min_over_replays"])):
        print(f"    {name:<28} {s['p50_us']:9.1f} {s['p99_us']:9.1f} {s['mean_us']:9.1f} {s['max_us']:9.1f}")
    print(f"    compare / main: p50 x{cm['ratio_p50']:.2f}, p99 x{cm['ratio_p99']:.2f} "
          f"(min of replays: p50 x{cm['ratio_min_p50']:.2f}, p99 x{cm['ratio_min_p99']:.2f})")
    print("    stages (compare, median us): " + ", ".join(f"{k} {v:.1f}" for k, v in cm["stages_us"].items()))
    print(f"    target (issue 22) compare p50 <= {cm['target_ratio_p50']:g}x main: "
          f"{'met' if cm['target_met'] else 'missed'} (x{cm['ratio_p50']:.2f}); without preemption (min of "
          f"replays): {'met' if cm['target_met_min_over_replays'] else 'missed'} (x{cm['ratio_min_p50']:.2f})")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
