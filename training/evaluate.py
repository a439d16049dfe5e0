"""Learned policies for evaluation, and the value-overestimation check.

A policy is a ``tb3nav.core.policy_protocol.BatchPolicy`` (``.contract``, ``.act_batch(states (B,
state_dim) float32) -> (B,) int``): :class:`TorchPolicy` (a checkpoint; also the runtime's
one-state ``Policy``) or the runtime's ``OnnxPolicy`` (an exported model,
:class:`OnnxPolicyAdapter`); :func:`load_policy` picks by suffix. Evaluation runs them with the
one engine, :func:`tb3nav.training.rollout.run_set`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np



class TorchPolicy:
    """Greedy policy of a training checkpoint's online network."""

    def __init__(self, path: str | os.PathLike) -> None:
        import torch

        from tb3nav.training.checkpoint import load_qnetwork

        self._torch = torch
        self.path = Path(path)
        self.net, self.contract, self.checkpoint = load_qnetwork(path)
        cfg = self.checkpoint.get("config")
        self.train_config: dict[str, Any] = json.loads(cfg) if isinstance(cfg, str) and cfg else {}
        self.stage = self.checkpoint.get("stage")

    def q_values(self, states: np.ndarray) -> np.ndarray:
        with self._torch.no_grad():
            x = self._torch.from_numpy(np.ascontiguousarray(states, dtype=np.float32))
            return self.net(x).numpy()

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        return self.q_values(states).argmax(axis=1)

    def act(self, state: np.ndarray) -> int:
        """Greedy action for one float32 state ``(state_dim,)`` (the runtime's ``Policy``)."""
        with self._torch.no_grad():
            q = self.net(self._torch.from_numpy(state).unsqueeze(0))
        return int(q.argmax(dim=1)[0])


class OnnxPolicyAdapter:
    """Wraps ``tb3nav.runtime.policy.OnnxPolicy`` (contract + training config from metadata)."""

    def __init__(self, path: str | os.PathLike) -> None:
        from tb3nav.runtime.policy import OnnxPolicy

        self.path = Path(path)
        self.policy = OnnxPolicy.load(path)
        self.contract = self.policy.contract
        text = self.policy.metadata.get("tb3nav.training_config", "")
        try:
            self.train_config = json.loads(text) if text else {}
            if isinstance(self.train_config, str):
                self.train_config = json.loads(self.train_config)
        except json.JSONDecodeError:
            self.train_config = {}
        st = self.policy.metadata.get("tb3nav.stage", "")
        self.stage = int(st) if st.strip().isdigit() else None

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        return np.asarray(self.policy.act_batch(states))


def load_policy(path: str | os.PathLike) -> TorchPolicy | OnnxPolicyAdapter:
    """The one model loader: a :class:`TorchPolicy` for a checkpoint, the runtime's
    ``OnnxPolicy.load`` (wrapped, :class:`OnnxPolicyAdapter`) for ``.onnx``."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"model {p}: no such file")
    if p.suffix.lower() == ".onnx":
        return OnnxPolicyAdapter(p)
    return TorchPolicy(p)


def value_bias(
    policy, stage: int, episodes: int = 100, seed: int = 0, gamma: float = 0.99, variant: str = "ros1",
) -> dict[str, float]:
    """Overestimation check: mean of ``max_a Q(s_t, a) - G_t`` along greedy episodes.

    ``G_t`` is the discounted return actually collected from step t (the env's raw rewards; no
    bootstrap at the end: terminal steps end the sum, and timeouts are counted as ends too, an
    underestimate of G near the end of a timed-out episode). ``bias_ended`` is the same mean over
    the episodes that ended in a goal or a collision only (free of that truncation; NaN if none;
    ``ended_episodes`` counts them). Needs ``policy.q_values``; the seeded scenarios are those of
    ``tb3nav eval --stage``.
    """
    from tb3nav.sim.scenarios import make_scenarios
    from tb3nav.training.envs import make_sim_config, make_vector_env

    sim_cfg = make_sim_config(stage=stage, contract=policy.contract, variant=variant, on_goal="reset",
                              random_start=False)
    scenarios = make_scenarios(sim_cfg, episodes, seed)
    env = make_vector_env(sim_cfg, episodes)
    obs, _ = env.reset(seed=seed, options={"scenarios": scenarios})
    done = np.zeros(episodes, dtype=bool)
    ended = np.zeros(episodes, dtype=bool)  # terminated (goal / collision), not timed out
    qs: list[np.ndarray] = []
    rs: list[np.ndarray] = []
    alive: list[np.ndarray] = []
    while not done.all():
        q = policy.q_values(obs)
        obs, r, term, trunc, _ = env.step(q.argmax(axis=1))
        qs.append(q.max(axis=1))
        rs.append(np.where(done, 0.0, r))
        alive.append(~done)
        ended |= ~done & np.asarray(term)
        done |= np.asarray(term) | np.asarray(trunc)
    env.close()
    q, r, m = np.array(qs), np.array(rs), np.array(alive)
    g = np.zeros_like(r)
    acc = np.zeros(episodes)
    for t in range(len(r) - 1, -1, -1):
        acc = np.where(m[t], r[t] + gamma * acc, 0.0)
        g[t] = acc
    diff = (q - g)[m]
    me = m & ended[None, :]
    return {"mean_max_q": float(q[m].mean()), "mean_return": float(g[m].mean()),
            "bias": float(diff.mean()), "q0_minus_g0": float((q[0] - g[0]).mean()), "steps": int(m.sum()),
            "bias_ended": float((q - g)[me].mean()) if me.any() else float("nan"),
            "ended_episodes": int(ended.sum())}
