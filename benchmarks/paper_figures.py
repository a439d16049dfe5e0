"""The paper's comparison: DQN vs Double DQN with the ``paper`` preset, several seeds.

Runs ``tb3nav train --preset paper`` for every (stage, target, seed) into
``RUNS/stage<S>-<target>-seed<N>`` over a small pool of worker processes, resumably: a run
with ``final.pt`` is skipped, a run with ``last.pt`` (killed or stopped by ``--minutes``) is
resumed with ``--resume``. Then ``tb3nav plot`` draws, per stage, total reward per episode
(mean and min..max band across seeds, moving average; the paper's Figs. 9-10), success rate
per episode and mean max-Q per episode, into ``IMG/paper_stage<S>.png``, and writes a JSON
summary. Usage::

    python benchmarks/paper_figures.py --measure            # steps/s of the paper preset, estimate
    python benchmarks/paper_figures.py                      # run (or continue) everything, then plot
    python benchmarks/paper_figures.py --plot-only          # just the figures from what exists
    python benchmarks/paper_figures.py --deadline-min 40    # stop launching/stop runs after 40 min

Nothing heavy is imported at module level (``tb3nav bench`` builds its parser from it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--stages", default="1,2", help="comma-separated stages (default 1,2)")
    parser.add_argument("--targets", default="double,dqn", help="comma-separated target rules")
    parser.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 per (stage, target)")
    parser.add_argument("--episodes", type=int, default=2000, help="episodes per run (paper: 2000)")
    parser.add_argument("--workers", type=int, default=2, help="parallel training processes")
    parser.add_argument("--runs", type=Path, default=Path("runs/paper"), help="folder of the run folders")
    parser.add_argument("--img", type=Path, default=Path("docs/img"), help="folder of the PNGs")
    parser.add_argument("--window", type=int, default=50, help="moving-average window (episodes)")
    parser.add_argument("--plot-only", action="store_true", help="only draw figures from existing runs")
    parser.add_argument("--eval-episodes", type=int, default=200,
                        help="greedy eval of each finished run on this many seeded scenarios (0 = off; "
                             "cached as RUN/eval.json)")
    parser.add_argument("--measure", action="store_true",
                        help="measure the paper preset's env-steps/s on stage 1 and estimate the total")
    parser.add_argument("--deadline-min", type=float, default=0.0,
                        help="wall-clock budget (min) for the whole batch; running jobs are stopped "
                             "(SIGTERM -> checkpoint) at the deadline and resume on the next call")


def run_name(stage: int, target: str, seed: int) -> str:
    return f"stage{stage}-{target}-seed{seed}"


def job_list(stages: list[int], targets: list[str], seeds: int) -> list[tuple[int, str, int]]:
    """Seed-major order, so a partial batch still holds both targets for the first seeds."""
    return [(st, t, s) for s in range(seeds) for st in stages for t in targets]


def job_command(root: Path, stage: int, target: str, seed: int, episodes: int) -> list[str] | None:
    """The train command of a job: new, resume, or None when finished."""
    out = root / run_name(stage, target, seed)
    base = [sys.executable, "-m", "tb3nav", "train"]
    if (out / "final.pt").exists():
        return None
    if (out / "last.pt").exists():
        return base + ["--resume", str(out), "--episodes", str(episodes), "--no-progress"]
    return base + ["--preset", "paper", "--stage", str(stage), "--target", target, "--seed", str(seed),
                   "--episodes", str(episodes), "--out", str(out), "--no-progress"]


def _run_pool(jobs: list[tuple[int, str, int]], args: argparse.Namespace) -> None:
    import signal

    root = args.runs
    root.mkdir(parents=True, exist_ok=True)
    pending = [(j, job_command(root, *j, args.episodes)) for j in jobs]
    pending = [(j, c) for j, c in pending if c is not None]
    print(f"paper_figures: {len(jobs) - len(pending)} of {len(jobs)} runs finished; {len(pending)} to run "
          f"with {args.workers} workers", flush=True)
    running: list[tuple[tuple, subprocess.Popen, object]] = []
    t0 = time.time()
    deadline = t0 + args.deadline_min * 60 if args.deadline_min else None
    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    while pending or running:
        if deadline and time.time() >= deadline:
            for j, p, log in running:
                p.send_signal(signal.SIGTERM)
            for j, p, log in running:
                p.wait()
                log.close()
                print(f"paper_figures: stopped {run_name(*j)} at the deadline (resumable)", flush=True)
            print("paper_figures: deadline reached; run the same command again to continue", flush=True)
            return
        while pending and len(running) < args.workers and not (deadline and time.time() >= deadline):
            j, cmd = pending.pop(0)
            out = root / run_name(*j)
            out.mkdir(parents=True, exist_ok=True)
            log = open(out / "train.log", "a")
            print(f"paper_figures: start {' '.join(cmd[2:])}", flush=True)
            running.append((j, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env), log))
        time.sleep(1.0)
        still = []
        for j, p, log in running:
            if p.poll() is None:
                still.append((j, p, log))
            else:
                log.close()
                print(f"paper_figures: {run_name(*j)} exited {p.returncode} after "
                      f"{(time.time() - t0) / 60:.1f} min", flush=True)
        running = still


def _measure(args: argparse.Namespace) -> int:
    """Steps/s of the paper preset (1 env, 1 update/step), and the implied batch time."""
    import tempfile

    from tb3nav.training.config import make_config, parse_set
    from tb3nav.training.trainer import Trainer, prepare_run_folder

    rates = {}
    for target in ("double", "dqn"):
        with tempfile.TemporaryDirectory() as d:
            cfg = make_config("paper", {"stage": 1, "target": target},
                              parse_set(["episodes=0", "total_steps=4000", "tensorboard=false"]))
            prepare_run_folder(Path(d) / "r", False, False)
            t = time.perf_counter()
            res = Trainer(cfg, Path(d) / "r", progress=False).run()
            dt = time.perf_counter() - t
            rates[target] = res["counters"]["env_steps"] / dt
            print(f"paper preset, stage 1, target {target}: {rates[target]:.0f} env-steps/s "
                  f"(4000 steps incl. start-up, 1 env, 1 update per step)")
    jobs = len(job_list([int(s) for s in args.stages.split(",")], args.targets.split(","), args.seeds))
    for steps_per_ep in (100, 250, 500):
        total = jobs * args.episodes * steps_per_ep
        hours = total / (min(rates.values()) * args.workers) / 3600
        print(f"  estimate: {jobs} runs x {args.episodes} episodes x {steps_per_ep} steps/episode = {total:,} "
              f"steps -> {hours:.1f} h on {args.workers} workers")
    return 0


def _eval_run(run: Path, episodes: int) -> dict | None:
    """Greedy eval of a finished run's final.pt (cached in RUN/eval.json)."""
    if episodes <= 0 or not (run / "final.pt").exists():
        return None
    cache = run / "eval.json"
    if cache.exists():
        d = json.loads(cache.read_text())
        if d.get("episodes") == episodes:
            return d
    cmd = [sys.executable, "-m", "tb3nav", "eval", str(run / "final.pt"), "--episodes", str(episodes),
           "--seed", "0", "--json", str(cache)]
    if subprocess.run(cmd, capture_output=True, text=True).returncode != 0:
        return None
    return json.loads(cache.read_text())


def _value_bias(run: Path, stage: int, episodes: int = 100) -> dict | None:
    """max-Q minus the realised discounted return on greedy episodes (cached in RUN/qbias.json)."""
    cache = run / "qbias.json"
    if cache.exists():
        return json.loads(cache.read_text())
    if not (run / "final.pt").exists():
        return None
    from tb3nav.training.evaluate import TorchPolicy, value_bias

    policy = TorchPolicy(run / "final.pt")
    d = value_bias(policy, stage, episodes=episodes, seed=0, gamma=float(policy.train_config.get("gamma", 0.99)))
    cache.write_text(json.dumps(d, indent=2) + "\n")
    return d


def _plot(args: argparse.Namespace, stages: list[int]) -> None:
    from tb3nav.training.plots import load_run, plot_runs, summarize

    args.img.mkdir(parents=True, exist_ok=True)
    summary = {}
    for st in stages:
        runs, partial = [], []
        for d in sorted(args.runs.glob(f"stage{st}-*-seed*")):
            try:
                r = load_run(d)
            except (ValueError, OSError, KeyError):
                continue
            # Only finished runs are compared: a partial run would cut every curve to its length.
            if (d / "final.pt").exists() and r.episodes:
                runs.append(r)
            elif r.episodes:
                partial.append(f"{d.name} ({r.episodes} episodes)")
        if not runs:
            print(f"paper_figures: no runs for stage {st} yet")
            continue
        out = plot_runs(runs, args.img / f"paper_stage{st}.png", ("reward", "success", "maxq"),
                        window=args.window,
                        title=f"Stage {st}, paper preset: DQN vs Double DQN (mean and min-max over seeds)")
        rows = summarize(runs)
        for row in rows:
            row["finished"] = [
                (args.runs / run_name(st, row["target"], s) / "final.pt").exists() for s in row["seeds"]
            ]
            evals = [_eval_run(args.runs / run_name(st, row["target"], s), args.eval_episodes)
                     for s, done in zip(row["seeds"], row["finished"]) if done]
            evals = [e for e in evals if e is not None]
            if evals:
                v = [e["success_rate"] for e in evals]
                row["greedy_eval_success"] = {"per_seed": v, "mean": sum(v) / len(v),
                                              "episodes": args.eval_episodes, "scenario_seed": 0}
            biases = [_value_bias(args.runs / run_name(st, row["target"], s), st)
                      for s, done in zip(row["seeds"], row["finished"]) if done]
            biases = [b for b in biases if b is not None]
            if biases:
                row["value_bias"] = {k: [b[k] for b in biases] for k in ("mean_max_q", "mean_return", "bias")}
                row["value_bias"]["mean_bias"] = sum(b["bias"] for b in biases) / len(biases)
        summary[f"stage{st}"] = rows
        summary[f"stage{st}_unfinished_runs_not_plotted"] = partial
        if partial:
            print(f"paper_figures: stage {st}: not plotted (unfinished): {', '.join(partial)}")
        for row in rows:
            print(f"stage {st} {row['target']:6s} seeds {row['seeds']} episodes {row['episodes']} "
                  f"finished {row['finished']}: reward(last 200) {row['reward_last'][0]:.1f} +- "
                  f"{row['reward_last'][1]:.1f}, success(last 200) {row['success_last'][0]:.3f}, "
                  f"max-Q(last 200) {row['maxq_last'][0]:.1f}, greedy eval success "
                  f"{row.get('greedy_eval_success', {}).get('per_seed', '-')}, max-Q minus return "
                  f"{[round(b, 1) for b in row.get('value_bias', {}).get('bias', [])]}")
        print(f"paper_figures: wrote {out}")
    (args.img / "paper_summary.json").write_text(json.dumps(summary, indent=2) + "\n")


def main(args: argparse.Namespace) -> int:
    stages = [int(s) for s in args.stages.split(",") if s.strip()]
    targets = [t.strip() for t in args.targets.split(",") if t.strip()]
    if args.measure:
        return _measure(args)
    if not args.plot_only:
        _run_pool(job_list(stages, targets, args.seeds), args)
    _plot(args, stages)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
