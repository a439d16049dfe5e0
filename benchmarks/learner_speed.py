"""``tb3nav bench learner``: training throughput — env-steps/s of the training envs, gradient
updates/s of the learner, and the whole loop — for the ``fast`` preset (baseline, stage 2) and
the ``general`` preset (mixture of worlds, contract v2), measured in the same run.

Prints one line per measurement with the ratio general / fast and writes the numbers as JSON
(``--json``, default ``benchmarks/results/learner.json``).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np


def _configs():
    from tb3nav.training.config import make_config

    return {"fast": make_config("fast", {"stage": 2}), "general": make_config("general")}


def _env_rate(cfg, seconds: float) -> float:
    from tb3nav.training.envs import make_train_env

    env = make_train_env(cfg)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    na = cfg.policy_contract().actions.num_actions
    for _ in range(5):
        env.step(rng.integers(0, na, env.num_envs))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(rng.integers(0, na, env.num_envs))
        n += env.num_envs
    return n / (time.perf_counter() - t0)


def _update_rate(cfg, seconds: float) -> float:
    import torch

    from tb3nav.training.replay import ReplayBuffer
    from tb3nav.training.trainer import Learner

    torch.set_num_threads(cfg.torch_threads)
    c = cfg.policy_contract()
    d = c.state.state_dim
    learner = Learner(cfg, d, c.actions.num_actions)
    buf = ReplayBuffer(20_000, d, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(40):
        buf.add(rng.random((256, d), dtype=np.float32), rng.integers(0, c.actions.num_actions, 256),
                rng.random(256), rng.random((256, d), dtype=np.float32), np.zeros(256, bool), np.zeros(256, bool))
    for _ in range(20):
        learner.update(buf.sample(cfg.batch_size))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        learner.update(buf.sample(cfg.batch_size))
        n += 1
    return n / (time.perf_counter() - t0)


def _loop_rate(cfg, seconds: float) -> tuple[float, float]:
    from tb3nav.training.config import with_changes
    from tb3nav.training.trainer import Trainer

    with tempfile.TemporaryDirectory() as tmp:
        run = with_changes(cfg, minutes=seconds / 60.0, episodes=0, train_start=cfg.batch_size,
                           tensorboard=False, checkpoint_every=0)
        res = Trainer(run, Path(tmp), progress=False).run()
    c = res["counters"]
    return c["env_steps"] / c["wall_s"], c["updates"] / c["wall_s"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds per measurement")
    parser.add_argument("--json", default="benchmarks/results/learner.json", help="where to write the numbers")


def main(args: argparse.Namespace) -> int:
    results: dict[str, dict[str, float]] = {}
    for name, cfg in _configs().items():
        env_sps = _env_rate(cfg, args.seconds)
        ups = _update_rate(cfg, args.seconds)
        loop_sps, loop_ups = _loop_rate(cfg, args.seconds)
        results[name] = {"num_envs": float(cfg.num_envs if cfg.worlds == "stage" else 0),
                         "env_steps_per_s_envs_only": env_sps, "updates_per_s_learner_only": ups,
                         "update_ms": 1e3 / ups, "train_env_steps_per_s": loop_sps,
                         "train_updates_per_s": loop_ups, "batch_size": float(cfg.batch_size),
                         "updates_per_step": float(cfg.updates_per_step)}
    f, g = results["fast"], results["general"]
    print("learner/training throughput (fast = stage 2 baseline, general = mixture + contract v2)")
    for key in ("env_steps_per_s_envs_only", "updates_per_s_learner_only", "update_ms",
                "train_env_steps_per_s", "train_updates_per_s"):
        print(f"  {key:28s} fast {f[key]:>10,.1f}   general {g[key]:>10,.1f}   general/fast {g[key] / f[key]:.2f}x")
    out = Path(args.json)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"seconds": args.seconds, "results": results}, indent=2, sort_keys=True) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__)
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
