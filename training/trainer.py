"""The DDQN training loop over a gymnasium vector env (SAME_STEP autoreset).

One loop serves both presets: K envs step together; each vector step adds K transitions to
the replay buffer and runs ``updates_per_step`` gradient updates (``paper``: K = 1, one update
per env step, as ROBOTIS). The two target rules differ only in :func:`targets.td_target`.

Transitions: on a done step the env returns the next episode's first obs; the transition's
``next_obs`` is taken from ``infos["final_obs"]``. ``terminated`` (collision, goal in reset
mode, and goal in new_goal mode when ``goal_is_terminal``) stops bootstrapping; a timeout is
stored as truncated and bootstraps.

:meth:`Trainer.run` is the algorithm, readable top to bottom (CleanRL's dqn.py layout): act
epsilon-greedy, step the envs, store, TD updates, target sync. Everything around it (files,
counters, CSV/TensorBoard/progress, checkpoints, resume, signals) is the
:class:`tb3nav.training.recorder.RunRecorder`'s, which draws no random numbers.

Run folder (``out``): ``config.json``, ``contract.json``, ``episodes.csv`` (one row per
finished episode), ``last.pt`` (latest checkpoint, atomic), ``final.pt`` (at the end),
``tb/`` (TensorBoard). Resume restores weights, optimizer, counters and RNG states from
``last.pt``; the replay buffer is not saved (it refills before updates resume, see
docs/training.md), and episodes in flight at the kill are dropped (rows after the checkpoint
are removed from ``episodes.csv``).
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F

from tb3nav.training.config import TrainConfig
from tb3nav.training.network import QNetwork, lecun_uniform_
from tb3nav.provenance import git_revision
from tb3nav.training.recorder import (CSV_FIELDS, OUTCOME_GOAL, OUTCOME_NAMES, RUN_FILES,  # noqa: F401 (re-exported)
                                      RunFolderError, RunRecorder, prepare_run_folder)
from tb3nav.training.replay import NStepFolder, ReplayBuffer
from tb3nav.training.targets import (bootstrap_from_online, keras_fit_batches, keras_rows, robotis_global_step,
                                     td_target)


def epsilon_at(cfg: TrainConfig, episodes: int, env_steps: int) -> float:
    """Exploration rate: per-episode decay (paper) or linear in env steps (fast)."""
    if cfg.epsilon_schedule == "episode":
        return max(cfg.epsilon_min, cfg.epsilon_start * cfg.epsilon_decay ** episodes)
    frac = min(1.0, env_steps / cfg.epsilon_decay_steps)
    return cfg.epsilon_start + frac * (cfg.epsilon_min - cfg.epsilon_start)


def build_optimizer(cfg: TrainConfig, params) -> torch.optim.Optimizer:
    if cfg.optimizer == "rmsprop":
        return torch.optim.RMSprop(params, lr=cfg.lr, alpha=cfg.rms_alpha, eps=cfg.opt_eps)
    # fused: one kernel for the whole Adam step instead of ~10 small ops per tensor
    return torch.optim.Adam(params, lr=cfg.lr, eps=cfg.opt_eps, fused=cfg.fused_optimizer or None)


class Learner:
    """Online/target networks, optimizer and the TD update."""

    def __init__(self, cfg: TrainConfig, state_dim: int, num_actions: int) -> None:
        self.cfg = cfg
        self.net_cfg = cfg.network_config()
        self.online = QNetwork(state_dim, num_actions, self.net_cfg)
        if cfg.init == "lecun_uniform":  # drawn from the run's seed (torch init: the process RNG)
            lecun_uniform_(self.online, torch.Generator().manual_seed(cfg.seed))
        self.target = QNetwork(state_dim, num_actions, self.net_cfg)
        self.target.load_state_dict(self.online.state_dict())
        self.target.eval()
        self.optimizer = build_optimizer(cfg, self.online.parameters())
        self.updates = 0
        # Only dropout depends on train/eval mode: flip just those modules (Module.train()
        # recurses over every submodule and costs ~10% of a paper-preset step).
        self._dropouts = [m for m in self.online.modules() if isinstance(m, torch.nn.Dropout)]
        self.online.train()

    def _dropout(self, on: bool) -> None:
        for m in self._dropouts:
            m.training = on

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        self._dropout(False)
        with torch.no_grad():
            return self.online(torch.from_numpy(np.asarray(obs, dtype=np.float32))).numpy()

    def update(self, batch: dict[str, np.ndarray], online_targets: bool = False) -> float:
        """One TD update; ``online_targets``: bootstrap from the online net (ROBOTIS's first steps)."""
        cfg = self.cfg
        obs = torch.from_numpy(batch["obs"])
        nxt = torch.from_numpy(batch["next_obs"])
        act = torch.from_numpy(batch["action"])
        rew = torch.from_numpy(batch["reward"])
        term = torch.from_numpy(batch["terminated"])
        # n-step transitions carry their own bootstrap discount gamma**m
        gamma = torch.from_numpy(batch["discount"]) if "discount" in batch else cfg.gamma
        self._dropout(False)  # no dropout when evaluating s' (as Keras predict)
        y = td_target(cfg.target, rew, term, nxt, self.online, self.online if online_targets else self.target,
                      gamma)
        if cfg.loss_outputs == "all":
            return self._fit_all_outputs(obs, act, y, nxt, rew, term)
        self._dropout(True)
        q = self.online(obs).gather(1, act.unsqueeze(1)).squeeze(1)
        loss = self._loss(q, y)
        self._step(loss)
        return float(loss.item())

    def _loss(self, pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        if self.cfg.loss == "mse":
            return F.mse_loss(pred, target)  # mean over all elements (= Keras 'mse' for 2-D rows)
        return F.smooth_l1_loss(pred, target, beta=self.cfg.huber_delta)

    def _fit_all_outputs(self, obs, act, y, nxt, rew, term) -> float:
        """ROBOTIS's Keras fit: rows from :func:`targets.keras_rows`, the loss over all outputs,
        in shuffled batches of ``batch_size`` when ``keras_batches`` (else one step on all rows)."""
        cfg = self.cfg
        with torch.no_grad():
            q_pred = self.online(obs)  # dropout is off here (model.predict)
        x, target = keras_rows(obs, act, y, q_pred, nxt, rew, term, cfg.terminal_rows)
        parts = keras_fit_batches(len(x), cfg.batch_size) if cfg.keras_batches else [torch.arange(len(x))]
        self._dropout(True)
        total = 0.0
        for idx in parts:
            loss = self._loss(self.online(x[idx]), target[idx])
            self._step(loss)
            total += float(loss.item()) * len(idx)
        return total / len(x)

    def _step(self, loss: torch.Tensor) -> None:
        """One optimizer step, then the Polyak / every-``target_update`` hard sync."""
        cfg = self.cfg
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.online.parameters(), cfg.grad_clip)
        self.optimizer.step()
        self.updates += 1
        if cfg.tau < 1.0:
            with torch.no_grad():
                for p_t, p in zip(self.target.parameters(), self.online.parameters()):
                    p_t.mul_(1.0 - cfg.tau).add_(p, alpha=cfg.tau)
        elif cfg.target_sync == "updates" and self.updates % cfg.target_update == 0:
            self.sync_target()

    def sync_target(self) -> None:
        """Hard copy online -> target (ROBOTIS ``updateTargetModel``)."""
        self.target.load_state_dict(self.online.state_dict())


def _next_obs(next_obs: np.ndarray, info: dict) -> np.ndarray:
    """The transitions' s': ``next_obs`` with the ``final_obs`` of the envs that just ended
    (SAME_STEP autoreset returns the next episode's first obs there)."""
    if "_final_obs" not in info or not np.any(info["_final_obs"]):
        return next_obs
    real_next = np.array(next_obs, dtype=np.float32, copy=True)
    m = np.asarray(info["_final_obs"], dtype=bool)
    real_next[m] = np.stack([np.asarray(info["final_obs"][i], dtype=np.float32) for i in np.nonzero(m)[0]])
    return real_next


class Trainer:
    """Runs one training run into a run folder (see module docstring): :meth:`run` is the DQN
    algorithm; files, logs, checkpoints, resume and signals are the :class:`RunRecorder`'s."""

    def __init__(
        self,
        cfg: TrainConfig,
        out: str | os.PathLike,
        env_factory: Callable[[TrainConfig], Any] | None = None,
        resume: bool = False,
        progress: bool = True,
        command: str | None = None,
    ) -> None:
        self.cfg = cfg
        self.out = Path(out)
        self.resume = resume
        self.progress = progress
        self.command = command
        if env_factory is None:
            from tb3nav.training.envs import make_train_env

            env_factory = make_train_env
        self.env_factory = env_factory
        self._git_rev = git_revision()
        self.log_every_s = 30.0  # a log line this often when there is no progress bar

    def run(self) -> dict[str, Any]:
        """Train until a stop condition or a signal; returns the recorder's summary."""
        cfg = self.cfg
        torch.set_num_threads(cfg.torch_threads)
        contract = cfg.contract
        state_dim, num_actions = contract.state.state_dim, contract.actions.num_actions
        learner = Learner(cfg, state_dim, num_actions)  # torch init before the seeding below (kept as trained)
        buffer = ReplayBuffer(cfg.buffer_size, state_dim, seed=cfg.seed + 1, with_discount=cfg.n_step > 1)
        np_rng = np.random.default_rng(cfg.seed)
        random.seed(cfg.seed)
        np.random.seed(cfg.seed % (2**32))
        torch.manual_seed(cfg.seed)
        rec = RunRecorder(cfg, self.out, contract, resume=self.resume, progress=self.progress,
                          command=self.command, git_revision=self._git_rev, log_every_s=self.log_every_s)
        counters = rec.open(learner, np_rng, buffer)  # resume: weights, counters and RNG states
        env = self.env_factory(cfg)
        k = int(env.num_envs)
        folder = NStepFolder(k, cfg.n_step, cfg.gamma, state_dim) if cfg.n_step > 1 else None
        obs, _ = env.reset(seed=cfg.seed + 7919 * int(counters["resumes"]))
        rec.start(k)
        try:
            while not rec.should_stop():
                # act: epsilon-greedy on the online net (dropout off)
                eps = epsilon_at(cfg, int(counters["episodes"]), int(counters["env_steps"]))
                online_targets = bootstrap_from_online(
                    robotis_global_step(counters["env_steps"], counters["episodes"]), cfg.online_bootstrap_steps)
                q = learner.q_values(obs)
                explore = np_rng.random(k) < eps
                actions = np.where(explore, np_rng.integers(0, num_actions, size=k), q.argmax(axis=1))
                # step the K envs
                next_obs, reward, terminated, truncated, info = env.step(actions)
                reward = np.asarray(reward, dtype=np.float64)
                terminated = np.asarray(terminated, dtype=bool)
                truncated = np.asarray(truncated, dtype=bool)
                outcome = np.asarray(info.get("outcome", np.zeros(k, dtype=np.int64)))
                # store (s, a, r * scale, s', terminated, truncated); a goal ends bootstrapping when goal_is_terminal
                learn_term = terminated | (outcome == OUTCOME_GOAL) if cfg.goal_is_terminal else terminated.copy()
                transition = (obs, actions, reward * cfg.reward_scale, _next_obs(next_obs, info), learn_term,
                              truncated & ~learn_term)
                if folder is None:
                    buffer.add(*transition)
                elif (folded := folder.push(*transition)) is not None:  # n-step returns
                    buffer.add(**folded)
                obs = next_obs
                done = terminated | truncated
                rec.record_step(eps, q, reward, outcome, done, info)
                # TD updates
                if len(buffer) >= max(cfg.train_start, cfg.batch_size):
                    for _ in range(cfg.updates_per_step):
                        rec.record_loss(learner.update(buffer.sample(cfg.batch_size), online_targets))
                    counters["updates"] = learner.updates
                # target sync (the every-target_update / Polyak rules run inside learner.update)
                if cfg.target_sync == "episode" and np.any(done):
                    learner.sync_target()  # after this step's update, as ROBOTIS (inside `if done:`)
                rec.tick(eps)
        finally:
            rec.close()  # always a consistent last.pt
            try:
                env.close()
            except Exception:
                pass
        return rec.finish()
