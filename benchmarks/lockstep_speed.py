"""``tb3nav bench lockstep``: env-steps/s summed over N ``paper`` runs (stage 1) trained in lockstep
in one process (``training/lockstep.py``) against the same N runs as separate processes, in the
same invocation. Every run trains ``--seconds`` of its own wall clock, seeds 0..N-1, alternating
Double DQN and DQN; separate runs go one process per core, as ``tb3nav sweep`` runs them. Writes
``benchmarks/results/lockstep.json`` (docs/results.md quotes it; details under "Module notes")."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tb3nav.benchmarks import results as results_io

TARGET_SPEEDUP_40 = 10.0


def _config(seed: int, seconds: float, stage: int):
    from tb3nav.training.train_config import make_config

    return make_config("paper", {"stage": stage, "seed": seed, "target": ("double", "dqn")[seed % 2],
                                 "episodes": 0, "minutes": seconds / 60.0, "tensorboard": False,
                                 "checkpoint_every": 0})


def _lockstep(n: int, seconds: float, stage: int) -> dict[str, float]:
    from tb3nav.training.lockstep import LockstepTrainer
    from tb3nav.training.trainer import prepare_run_folder

    with tempfile.TemporaryDirectory() as tmp:
        runs = []
        for s in range(n):
            out = Path(tmp) / f"r{s}"
            prepare_run_folder(out, False, False)
            runs.append((_config(s, seconds, stage), out))
        t0 = time.perf_counter()
        res = LockstepTrainer(runs).run()
        wall = time.perf_counter() - t0
    steps = sum(r["counters"]["env_steps"] for r in res)
    trained = max(r["counters"]["wall_s"] for r in res)
    return {"num_runs": n, "env_steps": steps, "train_s": trained, "wall_s_incl_setup": wall,
            "env_steps_per_s": steps / trained, "updates": sum(r["counters"]["updates"] for r in res)}


def _child(seed: int, seconds: float, stage: int, ready: Path, go: Path) -> int:
    """One separate run (a process of its own): build, signal ready, wait for go, train."""
    from tb3nav.training.trainer import Trainer, prepare_run_folder

    cfg = _config(seed, seconds, stage)
    with tempfile.TemporaryDirectory() as tmp:
        prepare_run_folder(Path(tmp) / "r", False, False)
        ready.touch()
        while not go.exists():
            time.sleep(0.01)
        res = Trainer(cfg, Path(tmp) / "r", progress=False).run()
    c = res["counters"]
    print(json.dumps({"env_steps": c["env_steps"], "train_s": c["wall_s"], "updates": c["updates"]}))
    return 0


def _separate(n: int, seconds: float, stage: int) -> dict[str, float]:
    procs_n = min(n, os.cpu_count() or 1)
    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as tmp:
        go = Path(tmp) / "go"
        readies = [Path(tmp) / f"ready{s}" for s in range(procs_n)]
        procs = [subprocess.Popen([sys.executable, "-m", "tb3nav.benchmarks.lockstep_speed", "--child", str(s),
                                   "--seconds", str(seconds), "--stage", str(stage), "--ready", str(readies[s]),
                                   "--go", str(go)], stdout=subprocess.PIPE, env=env, text=True)
                 for s in range(procs_n)]
        while not all(r.exists() for r in readies):
            if any(p.poll() not in (None, 0) for p in procs):
                raise RuntimeError("bench lockstep: a separate run failed to start")
            time.sleep(0.05)
        go.touch()
        outs = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
    steps = sum(o["env_steps"] for o in outs)
    trained = max(o["train_s"] for o in outs)
    return {"num_runs": n, "processes": procs_n, "env_steps": steps, "train_s": trained,
            "env_steps_per_s": steps / trained, "per_process_env_steps_per_s": [o["env_steps"] / o["train_s"]
                                                                                for o in outs]}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--runs", default="1,10,40", help="group sizes N, comma-separated (default 1,10,40)")
    parser.add_argument("--seconds", type=float, default=10.0, help="training seconds per measurement")
    parser.add_argument("--stage", type=int, default=1, help="stage of the runs (default 1)")
    parser.add_argument("--child", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--ready", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--go", type=Path, help=argparse.SUPPRESS)
    results_io.add_json_argument(parser, "lockstep")


def main(args: argparse.Namespace) -> int:
    if args.child is not None:
        return _child(args.child, args.seconds, args.stage, args.ready, args.go)
    sizes = [int(x) for x in str(args.runs).split(",") if x.strip()]
    rows = []
    for n in sizes:
        sep = _separate(n, args.seconds, args.stage)
        lock = _lockstep(n, args.seconds, args.stage)
        ratio = lock["env_steps_per_s"] / sep["env_steps_per_s"]
        rows.append({"num_runs": n, "lockstep": lock, "separate": sep, "speedup": ratio})
        print(f"N={n}: lockstep {lock['env_steps_per_s']:,.0f} env-steps/s (one process) vs separate "
              f"{sep['env_steps_per_s']:,.0f} ({sep['processes']} processes at once): {ratio:.1f}x", flush=True)
    big = max(rows, key=lambda r: r["num_runs"])
    results_io.save("lockstep", {"preset": "paper", "stage": args.stage, "seconds": args.seconds,
                                 "cores": os.cpu_count(), "rows": rows, "target_speedup_40": TARGET_SPEEDUP_40,
                                 "largest": big["num_runs"]}, args.json)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
