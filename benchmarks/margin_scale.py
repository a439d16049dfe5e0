"""How large DQfD's margin loss is against the TD loss, on a model's own transitions.

A model (``--model``, default ``models/general.pt``) drives the phase-3 mixture greedily
(``--explore`` random actions) while the privileged teacher labels every state; on batches of
those transitions (3-step Double DQN targets) it prints the mean TD loss (learning units), the
mean margin loss, their ratio and how often the greedy action is the teacher's. Usage::

    python benchmarks/margin_scale.py --steps 300 --out benchmarks/results/margin_scale.json"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import shlex
import sys
from pathlib import Path

import numpy as np

RECIPE = ["n_step=3", "sim.progress.reversal_penalty=0.5", 'mixture={"stages":[1,2,2,3,4,4],"procedural_slots":8}']


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="models/general.pt")
    p.add_argument("--steps", type=int, default=300, help="vector steps of the mixture (112 envs each)")
    p.add_argument("--explore", type=float, default=0.03, help="share of random actions")
    p.add_argument("--margin", type=float, default=0.05, help="the margin (learning units)")
    p.add_argument("--batches", type=int, default=20)
    p.add_argument("--seed", type=int, default=5)
    p.add_argument("--out", default="")
    args = p.parse_args(argv)
    import torch

    import tb3nav.training.checkpoint as ck
    from tb3nav.provenance import atomic_write_text, git_revision
    from tb3nav.sim.outcomes import OUTCOME_GOAL
    from tb3nav.training.train_config import make_config, parse_set
    from tb3nav.training.envs import make_teacher, make_train_env
    from tb3nav.training.replay import ReplayBuffer, TransitionStore, make_transition
    from tb3nav.training.trainer import Learner

    torch.set_num_threads(1)
    cfg = make_config("general", parse_set(RECIPE + [f"margin={args.margin}"]))
    net, contract, _ = ck.load_qnetwork(args.model)
    learner = Learner(cfg, contract.state.state_dim, contract.actions.num_actions)
    learner.online.load_state_dict(net.state_dict())
    learner.target.load_state_dict(net.state_dict())
    env = make_train_env(cfg)
    k = int(env.num_envs)
    teacher = make_teacher(cfg, env)
    buf = ReplayBuffer(args.steps * k + 3 * k, contract.state.state_dim, seed=args.seed, with_discount=True)
    store = TransitionStore(buf, k, cfg.learner.n_step, cfg.learner.gamma)
    rng = np.random.default_rng(args.seed)
    obs, _ = env.reset(seed=args.seed)
    for _ in range(args.steps):
        a = learner.q_values(obs).argmax(axis=1)
        a = np.where(rng.random(k) < args.explore, rng.integers(0, contract.actions.num_actions, k), a)
        label = teacher.act().copy()
        nxt, r, term, trunc, info = env.step(a)
        store.add(make_transition(obs, a, r, nxt, term, trunc, info, reward_scale=cfg.learner.reward_scale,
                                  goal_is_terminal=cfg.learner.goal_is_terminal, goal_outcome=OUTCOME_GOAL), label)
        obs = nxt
    td, margin, agree = [], [], []
    for _ in range(args.batches):  # the learner's own loss terms, as its update computes them
        b = buf.sample(cfg.learner.batch_size)
        y = learner.td_targets(b)
        with torch.no_grad():
            q_all = learner.online(torch.from_numpy(b["obs"]))
            q = q_all.gather(1, torch.from_numpy(b["action"]).unsqueeze(1)).squeeze(1)
            td.append(learner.td_loss(q, y).item())
            margin.append(learner.margin_term(q_all, b).item())
            agree.append((q_all.argmax(1) == torch.from_numpy(b["teacher_action"])).float().mean().item())
    res = {"model": args.model, "transitions": len(buf), "td_loss": float(np.mean(td)),
           "margin_loss": float(np.mean(margin)), "margin_over_td": float(np.mean(margin) / np.mean(td)),
           "greedy_is_teacher": float(np.mean(agree)), "margin": args.margin, "reward_scale": cfg.learner.reward_scale,
           "provenance": {"command": "python benchmarks/margin_scale.py " + " ".join(shlex.quote(x) for x in
                                                                                   (argv or sys.argv[1:])),
                          "measured_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                          "git_revision": git_revision()}}
    print(json.dumps(res, indent=2))
    if args.out:
        atomic_write_text(Path(args.out), json.dumps(res, indent=2, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
