"""``tb3nav bench learner``: training throughput against the learner before it was made faster.

Gradient updates/s with the fused Adam kernel (``learner.fused_optimizer``, the default) against
torch's per-tensor Adam, in alternating chunks on the same replay buffer (same load), plus the
training envs' env-steps/s and the whole loop, for the ``general`` and ``fast`` presets, one torch
thread. Writes ``out/bench/learner.json`` (``--update-results``: ``benchmarks/results/learner.json``)."""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from tb3nav.benchmarks import results as results_io

CHUNK = 50  # updates per alternation


def _configs():
    from tb3nav.training.train_config import make_config

    return {"general": make_config("general"), "fast": make_config("fast", {"stage": 2})}


def env_rate(cfg, seconds: float) -> float:
    """env-steps/s of the training envs alone (uniform random actions) for ``seconds``."""
    from tb3nav.training.envs import make_train_env

    env = make_train_env(cfg)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    na = cfg.contract.actions.num_actions
    for _ in range(5):
        env.step(rng.integers(0, na, env.num_envs))
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(rng.integers(0, na, env.num_envs))
        n += env.num_envs
    return n / (time.perf_counter() - t0)


def _buffer(cfg):
    from tb3nav.training.replay import ReplayBuffer

    c = cfg.contract
    d, na = c.state.state_dim, c.actions.num_actions
    buf = ReplayBuffer(50_000, d, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(100):
        buf.add(rng.random((256, d), dtype=np.float32), rng.integers(0, na, 256), rng.random(256),
                rng.random((256, d), dtype=np.float32), np.zeros(256, bool), np.zeros(256, bool))
    return buf


def _update_rates(cfgs: dict, seconds: float) -> dict[str, float]:
    """updates/s of one Learner per config, alternating chunks of CHUNK updates for ``seconds`` each."""
    import torch

    from tb3nav.training.trainer import Learner

    first = next(iter(cfgs.values()))
    torch.set_num_threads(first.learner.torch_threads)
    c = first.contract
    buf = _buffer(first)
    learners = {k: Learner(cfg, c.state.state_dim, c.actions.num_actions) for k, cfg in cfgs.items()}
    spent = {k: 0.0 for k in cfgs}
    done = {k: 0 for k in cfgs}
    for lr in learners.values():  # warm-up
        for _ in range(20):
            lr.update(buf.sample(first.learner.batch_size))
    while min(spent.values()) < seconds:
        for k, lr in learners.items():
            t0 = time.perf_counter()
            for _ in range(CHUNK):
                lr.update(buf.sample(first.learner.batch_size))
            spent[k] += time.perf_counter() - t0
            done[k] += CHUNK
    return {k: done[k] / spent[k] for k in cfgs}


def loop_rate(cfg, seconds: float) -> tuple[float, float, dict]:
    """(env-steps/s, updates/s, the run's summary) of ``Trainer.run`` for ``seconds``, updating from the first batch on."""
    from tb3nav.training.train_config import with_changes
    from tb3nav.training.trainer import Trainer

    with tempfile.TemporaryDirectory() as tmp:
        run = with_changes(cfg, minutes=seconds / 60.0, episodes=0, train_start=cfg.learner.batch_size,
                           tensorboard=False, checkpoint_every=0)
        res = Trainer(run, Path(tmp), progress=False).run()
    c = res["counters"]
    return c["env_steps"] / c["wall_s"], c["updates"] / c["wall_s"], res


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds per measurement")
    results_io.add_json_argument(parser, "learner")


def main(args: argparse.Namespace) -> int:
    from tb3nav.training.train_config import with_changes
    from tb3nav.training.envs import train_env_count

    presets: dict[str, dict[str, float]] = {}
    for name, cfg in _configs().items():
        ups = _update_rates({"baseline_unfused_adam": with_changes(cfg, fused_optimizer=False),
                             "fused_adam": cfg}, args.seconds)
        loop_sps, loop_ups, _ = loop_rate(cfg, args.seconds)
        presets[name] = {
            "num_envs": float(train_env_count(cfg)), "batch_size": float(cfg.learner.batch_size),
            "hidden": list(cfg.hidden), "updates_per_step": float(cfg.learner.updates_per_step),
            "updates_per_s": ups, "update_ms": {k: 1e3 / v for k, v in ups.items()},
            "speedup_vs_baseline": ups["fused_adam"] / ups["baseline_unfused_adam"],
            "env_steps_per_s_envs_only": env_rate(cfg, args.seconds),
            "train_env_steps_per_s": loop_sps, "train_updates_per_s": loop_ups,
        }
        p = presets[name]
        print(f"{name}: learner {ups['fused_adam']:,.0f} updates/s ({p['update_ms']['fused_adam']:.2f} ms, batch "
              f"{cfg.learner.batch_size}) vs baseline {ups['baseline_unfused_adam']:,.0f} ({p['speedup_vs_baseline']:.2f}x); envs only "
              f"{p['env_steps_per_s_envs_only']:,.0f} env-steps/s; training loop {loop_sps:,.0f} env-steps/s, "
              f"{loop_ups:,.0f} updates/s")
    results_io.save("learner", {"seconds": args.seconds, "presets": presets}, args.json)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
