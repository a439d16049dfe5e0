"""Greedy evaluation on a fixed, seeded scenario set per stage (same for every model).

A *policy* here is anything with ``.contract`` (PolicyContract) and
``.act_batch(states (B, state_dim) float32) -> (B,) int`` actions: :class:`TorchPolicy`
(a checkpoint) or the runtime's ``OnnxPolicy`` (an exported model). The env is built from the
POLICY's contract, never from defaults. Each of the ``episodes`` scenarios from
``tb3nav.sim.scenarios.make_scenarios(config, episodes, seed)`` is run once, all in one
batched vector env in ``reset`` mode (an episode ends at its goal, a collision or the step
limit).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from tb3nav.runtime.contract import PolicyContract


class Policy(Protocol):
    contract: PolicyContract

    def act_batch(self, states: np.ndarray) -> np.ndarray: ...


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


class OnnxPolicyAdapter:
    """Wraps ``tb3nav.runtime.policy.OnnxPolicy`` (contract + training config from metadata)."""

    def __init__(self, path: str | os.PathLike) -> None:
        from tb3nav.runtime.policy import OnnxPolicy

        self.path = Path(path)
        self.policy = OnnxPolicy(path)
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


def load_policy(path: str | os.PathLike):
    """A :class:`TorchPolicy` for ``.pt`` files, the ONNX runtime policy for ``.onnx``."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"model {p}: no such file")
    if p.suffix.lower() == ".onnx":
        return OnnxPolicyAdapter(p)
    return TorchPolicy(p)


@dataclass
class EvalResult:
    summary: dict[str, Any]
    per_episode: list[dict[str, Any]]
    trajectories: list[np.ndarray]  # (T, 2) xy per recorded episode
    scenarios: list[Any]
    world: Any


def evaluate(
    policy: Policy,
    stage: int,
    episodes: int = 200,
    seed: int = 0,
    variant: str = "ros1",
    max_steps: int | None = None,
    sim_overrides: dict | None = None,
    record: int = 12,
    batch: int | None = None,
) -> EvalResult:
    """Run each seeded scenario once with the greedy policy; rates and means over episodes."""
    from tb3nav.sim.env import OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_TIMEOUT
    from tb3nav.sim.scenarios import make_scenarios
    from tb3nav.training.envs import make_sim_config, make_vector_env

    if episodes < 1:
        raise ValueError(f"episodes: must be >= 1, got {episodes}")
    sim_cfg = make_sim_config(stage=stage, contract=policy.contract, variant=variant, on_goal="reset",
                              max_steps=max_steps, random_start=False, overrides=sim_overrides or {})
    scenarios = make_scenarios(sim_cfg, episodes, seed)
    batch = min(episodes, batch or episodes)
    per: list[dict[str, Any]] = []
    trajectories: list[np.ndarray] = []
    world = None
    for start in range(0, episodes, batch):
        chunk = scenarios[start:start + batch]
        n = len(chunk)
        env = make_vector_env(sim_cfg, n)
        world = getattr(env, "world", None) or getattr(getattr(env, "sim", None), "world", None)
        obs, _ = env.reset(seed=seed + start, options={"scenarios": chunk})
        getattr(policy, "bind", lambda _env: None)(env)  # map-aware policies (training/baselines.py)
        done = np.zeros(n, dtype=bool)
        outcome = np.zeros(n, dtype=np.int64)
        steps = np.zeros(n, dtype=np.int64)
        path = np.full(n, np.nan)
        rec = [i for i in range(n) if start + i < record]
        traj = {i: [] for i in rec}
        sim = getattr(env, "sim", None)
        while not done.all():
            if sim is not None:
                for i in rec:
                    if not done[i]:
                        traj[i].append((float(sim.x[i]), float(sim.y[i])))
            actions = np.asarray(policy.act_batch(obs), dtype=np.int64)
            obs, _, term, trunc, info = env.step(actions)
            fin = (np.asarray(term) | np.asarray(trunc)) & ~done
            steps[~done] += 1
            if fin.any():
                oc = np.asarray(info["outcome"])
                outcome[fin] = oc[fin]
                if "path_length" in info:
                    path[fin] = np.asarray(info["path_length"])[fin]
                if "episode_length" in info:
                    steps[fin] = np.asarray(info["episode_length"])[fin]
                if sim is not None and "final_obs" in info:
                    pass
                done |= fin
        env.close()
        for i in range(n):
            per.append({"scenario": start + i, "outcome": int(outcome[i]), "steps": int(steps[i]),
                        "path_length_m": float(path[i])})
        trajectories += [np.asarray(traj[i]) for i in rec]
    oc = np.array([p["outcome"] for p in per])
    st = np.array([p["steps"] for p in per])
    pl = np.array([p["path_length_m"] for p in per])
    goal = oc == OUTCOME_GOAL
    summary = {
        "stage": int(stage),
        "variant": variant,
        "episodes": int(episodes),
        "seed": int(seed),
        "success_rate": float(goal.mean()),
        "collision_rate": float((oc == OUTCOME_COLLISION).mean()),
        "timeout_rate": float((oc == OUTCOME_TIMEOUT).mean()),
        "mean_steps_to_goal": float(st[goal].mean()) if goal.any() else math.nan,
        "mean_path_length_m": float(np.nanmean(pl[goal])) if goal.any() and np.isfinite(pl[goal]).any() else math.nan,
        "mean_steps": float(st.mean()),
        "contract": policy.contract.to_dict(),
    }
    return EvalResult(summary, per, trajectories, scenarios, world)


def plot_trajectories(result: EvalResult, out: str | os.PathLike, title: str | None = None) -> Path:
    """PNG of the recorded trajectories over the map (:func:`tb3nav.sim.render.draw_trajectories`)."""
    from tb3nav.sim.render import render_trajectories
    from tb3nav.training.plots import save_figure

    n = len(result.trajectories)
    scen = result.scenarios[:n]
    s = result.summary
    fig = render_trajectories(
        result.world, result.trajectories, outcomes=[result.per_episode[k]["outcome"] for k in range(n)],
        starts=[(c.start_x, c.start_y) for c in scen], goals=[(c.goal_x, c.goal_y) for c in scen],
        title=title or f"stage {s['stage']}: success {s['success_rate']:.3f}, collision "
                       f"{s['collision_rate']:.3f}, timeout {s['timeout_rate']:.3f} (n={s['episodes']})")
    return save_figure(fig, out)


def value_bias(
    policy, stage: int, episodes: int = 100, seed: int = 0, gamma: float = 0.99, variant: str = "ros1",
) -> dict[str, float]:
    """Overestimation check: mean of ``max_a Q(s_t, a) - G_t`` along greedy episodes.

    ``G_t`` is the discounted return actually collected from step t (the env's raw rewards; no
    bootstrap at the end: terminal steps end the sum, and timeouts are counted as ends too, an
    underestimate of G near the end of a timed-out episode). ``bias_ended`` is the same mean over
    the episodes that ended in a goal or a collision only (free of that truncation; NaN if none;
    ``ended_episodes`` counts them). Needs ``policy.q_values``; the seeded scenarios are those of
    :func:`evaluate`.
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
