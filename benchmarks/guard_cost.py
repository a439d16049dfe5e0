"""``tb3nav bench guard``: what training as deployed costs — env-steps/s of the ``general``
preset's training envs alone and of its whole training loop (``Trainer.run``: acting, the
envs, storing, 4 TD updates per step), without and with ``guard=true`` (the runtime's
``SafetyGuard`` per env between every action and the motion, ``training/deployed.py``), each
for ``--seconds``, alternating off/on ``--rounds`` times in one process. Also the share of
env steps in which a safety rule changed the command (the loop starts at epsilon 1, so these
are mostly random actions). One torch thread, as the preset trains. Writes
``out/bench/guard.json`` (``--update-results``: ``benchmarks/results/guard.json``, quoted in
docs/training.md).
"""

from __future__ import annotations

import argparse

from tb3nav.benchmarks import results as results_io


def measure(seconds: float, env_seconds: float, rounds: int) -> dict:
    """Alternating off/on measurements of the general preset (see the module docstring)."""
    import torch

    from tb3nav.benchmarks.learner_speed import env_rate, loop_rate
    from tb3nav.training.train_config import make_config, with_changes
    from tb3nav.training.envs import train_env_count

    base = make_config("general")
    torch.set_num_threads(base.learner.torch_threads)
    rates: dict[str, dict[str, list[float]]] = {k: {"envs_only": [], "train_loop": [], "train_updates": []}
                                               for k in ("off", "on")}
    acted = {"steps": 0, "acted": 0}
    for _ in range(rounds):
        for key, cfg in (("off", base), ("on", with_changes(base, guard=True))):
            rates[key]["envs_only"].append(env_rate(cfg, env_seconds))
            sps, ups, summary = loop_rate(cfg, seconds)
            rates[key]["train_loop"].append(sps)
            rates[key]["train_updates"].append(ups)
            if key == "on":  # the run's own count (infos["guard_acted"]: env steps a rule acted on)
                steps = int(summary["counters"]["env_steps"])
                acted["acted"] += summary.get("guard_acted_share", 0.0) * steps
                acted["steps"] += steps
    mean = {k: {m: sum(v) / len(v) for m, v in r.items()} for k, r in rates.items()}
    return {"seconds": seconds, "env_seconds": env_seconds, "rounds": rounds,
            "num_envs": train_env_count(base), "updates_per_step": base.learner.updates_per_step,
            "runs": rates, "mean": mean,
            "train_loop_cost": mean["off"]["train_loop"] / mean["on"]["train_loop"],
            "envs_only_cost": mean["off"]["envs_only"] / mean["on"]["envs_only"],
            "acted_share": acted["acted"] / max(acted["steps"], 1)}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=60.0, help="seconds of each training-loop measurement")
    parser.add_argument("--env-seconds", type=float, default=20.0, help="seconds of each envs-only measurement")
    parser.add_argument("--rounds", type=int, default=1, help="off/on alternations")
    results_io.add_json_argument(parser, "guard")


def main(args: argparse.Namespace) -> int:
    if args.seconds <= 0 or args.env_seconds <= 0 or args.rounds < 1:
        print("tb3nav bench guard: --seconds and --env-seconds must be > 0, --rounds >= 1")
        return 2
    r = measure(args.seconds, args.env_seconds, args.rounds)
    m = r["mean"]
    print(f"general ({r['num_envs']} envs): training loop {m['off']['train_loop']:,.0f} env-steps/s without the "
          f"guard, {m['on']['train_loop']:,.0f} with it ({r['train_loop_cost']:.2f}x slower); envs only "
          f"{m['off']['envs_only']:,.0f} vs {m['on']['envs_only']:,.0f} ({r['envs_only_cost']:.2f}x); a rule acted "
          f"in {100 * r['acted_share']:.1f} % of the guarded loop's env steps")
    results_io.save("guard", r, args.json)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
