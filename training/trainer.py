"""The DDQN training loop over a gymnasium vector env (SAME_STEP autoreset).

K envs step together; each vector step stores K transitions and runs ``learner.updates_per_step``
updates (``paper``: K = 1, as ROBOTIS); the target rules differ only in :mod:`targets`. The
teacher's pieces (DQfD, :mod:`tb3nav.training.dqfd`), prioritised replay and the device are
switched by the config. :meth:`Trainer.run` is the algorithm top to bottom (CleanRL's dqn.py
layout): act epsilon-greedy, step, store, TD updates, target sync; everything around it is the
:class:`tb3nav.training.run_recorder.RunRecorder`'s, which draws no random numbers. The run
folder, resume and the transition rules: docs/training.md ("Run folder", "Module notes")."""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F

from tb3nav.training.train_config import ConfigError, TrainConfig
from tb3nav.training.network import QNetwork, lecun_uniform_
from tb3nav.provenance import git_revision
from tb3nav.training.run_recorder import (CSV_FIELDS, OUTCOME_GOAL, OUTCOME_NAMES, RUN_FILES,  # noqa: F401 (re-exported)
                                      RunFolderError, RunRecorder, prepare_run_folder)
from tb3nav.training.dqfd import collect_demonstrations, l2_penalty, large_margin_loss, pretrain, teacher_masks
from tb3nav.training.priority import PrioritizedReplay, beta_at
from tb3nav.training.replay import NO_TEACHER, MixedReplay, ReplayBuffer, TransitionStore, make_transition
from tb3nav.training.targets import (bootstrap_from_online, keras_fit_batches, keras_rows, robotis_global_step,
                                     td_target)


def epsilon_at(cfg: TrainConfig, episodes: int, env_steps: int) -> float:
    """Exploration rate: per-episode decay (paper) or linear in env steps (fast)."""
    if cfg.exploration.epsilon_schedule == "episode":
        ex = cfg.exploration
        return max(ex.epsilon_min, ex.epsilon_start * ex.epsilon_decay ** episodes)
    frac = min(1.0, env_steps / cfg.exploration.epsilon_decay_steps)
    return cfg.exploration.epsilon_start + frac * (cfg.exploration.epsilon_min - cfg.exploration.epsilon_start)


def build_optimizer(cfg: TrainConfig, params) -> torch.optim.Optimizer:
    if cfg.learner.optimizer == "rmsprop":
        return torch.optim.RMSprop(params, lr=cfg.learner.lr, alpha=cfg.learner.rms_alpha, eps=cfg.learner.opt_eps)
    # fused: one kernel for the whole Adam step instead of ~10 small ops per tensor
    ln = cfg.learner
    return torch.optim.Adam(params, lr=ln.lr, eps=ln.opt_eps, fused=ln.fused_optimizer or None)


class DeviceError(RuntimeError):
    """The configured learner device does not exist on this machine."""


def resolve_device(name: str) -> torch.device:
    """``auto`` -> cuda when torch sees a GPU, else cpu; ``cuda`` without one: DeviceError."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise DeviceError("device=cuda: torch sees no CUDA GPU here (torch.cuda.is_available() is False; torch "
                          f"{torch.__version__}); use device=auto or device=cpu")
    if name not in ("cpu", "cuda"):
        raise DeviceError(f"device: {name!r} is not auto, cpu or cuda")
    return torch.device(name)


class Learner:
    """Online/target networks, optimizer and the TD update (on ``cfg.learner.device``)."""

    def __init__(self, cfg: TrainConfig, state_dim: int, num_actions: int) -> None:
        self.cfg = cfg
        self.device = resolve_device(cfg.learner.device)
        self.net_cfg = cfg.network_config()
        self.online = QNetwork(state_dim, num_actions, self.net_cfg)
        if cfg.robotis_compat.init == "lecun_uniform":  # drawn from the run's seed (torch init: the process RNG)
            lecun_uniform_(self.online, torch.Generator().manual_seed(cfg.seed))
        self.target = QNetwork(state_dim, num_actions, self.net_cfg)
        self.target.load_state_dict(self.online.state_dict())
        self.online.to(self.device)
        self.target.to(self.device)
        self.target.eval()
        self.optimizer = build_optimizer(cfg, self.online.parameters())
        self.updates = 0
        self.last_td_abs: np.ndarray | None = None  # (B,) |TD error| of the last importance-weighted update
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
            x = torch.from_numpy(np.asarray(obs, dtype=np.float32)).to(self.device)
            return self.online(x).cpu().numpy()

    def _tensor(self, x) -> torch.Tensor:
        return (torch.from_numpy(x) if isinstance(x, np.ndarray) else x).to(self.device)

    def td_targets(self, batch: dict, online_targets: bool = False) -> torch.Tensor:
        """(B,) TD targets of a batch: ``r + discount (1 - terminated) Q'(s')`` by the target
        rule; ``discount`` per sample (n-step: gamma**m) when the batch has it, else gamma."""
        cfg = self.cfg
        # n-step transitions carry their own bootstrap discount gamma**m
        gamma = self._tensor(batch["discount"]) if "discount" in batch else cfg.learner.gamma
        self._dropout(False)  # no dropout when evaluating s' (as Keras predict)
        return td_target(cfg.target, self._tensor(batch["reward"]), self._tensor(batch["terminated"]),
                         self._tensor(batch["next_obs"]), self.online,
                         self.online if online_targets else self.target, gamma)

    def update(self, batch: dict, online_targets: bool = False) -> float:
        """One TD update (+ the margin loss on the rows with a teacher action and the L2 penalty when
        their weights are > 0); ``online_targets``: bootstrap from the online net (ROBOTIS's
        first steps)."""
        cfg = self.cfg
        y = self.td_targets(batch, online_targets)
        obs, act = self._tensor(batch["obs"]), self._tensor(batch["action"])
        if cfg.robotis_compat.loss_outputs == "all":
            return self._fit_all_outputs(obs, act, y, self._tensor(batch["next_obs"]), self._tensor(batch["reward"]),
                                         self._tensor(batch["terminated"]))
        self._dropout(True)
        q_all = self.online(obs)
        q = q_all.gather(1, act.unsqueeze(1)).squeeze(1)
        if "weight" in batch:  # prioritised replay: importance-weighted loss, |TD error| for the priorities
            loss = (self.td_loss(q, y, reduction="none") * self._tensor(batch["weight"])).mean()
            self.last_td_abs = (q - y).detach().abs().cpu().numpy()
        else:
            loss = self.td_loss(q, y)
        if cfg.teacher.margin_weight > 0 and (margin := self.margin_term(q_all, batch)) is not None:
            loss = loss + cfg.teacher.margin_weight * margin
        if cfg.learner.l2_weight > 0:
            loss = loss + cfg.learner.l2_weight * l2_penalty(self.online)
        self._step(loss)
        return float(loss.item())

    def margin_term(self, q_all: torch.Tensor, batch: dict) -> torch.Tensor | None:
        """The mean large-margin loss (margin ``cfg.teacher.margin``, unweighted) of ``q_all`` (B, A) over
        the batch's rows with a teacher action; None when none has one."""
        if "teacher_action" not in batch:
            return None
        a_e = self._tensor(batch["teacher_action"]).to(torch.int64)
        asked = a_e >= 0  # NO_TEACHER rows have no teacher action
        if not bool(asked.any()):
            return None
        return large_margin_loss(q_all[asked], a_e[asked], self.cfg.teacher.margin).mean()

    def td_loss(self, pred: torch.Tensor, target: torch.Tensor, reduction: str = "mean") -> torch.Tensor:
        """The TD regression loss (``learner.loss``: mse, or Huber with ``huber_delta``) of Q(s, a) to its targets."""
        if self.cfg.learner.loss == "mse":
            return F.mse_loss(pred, target, reduction=reduction)  # mean: over all elements (= Keras 'mse')
        return F.smooth_l1_loss(pred, target, beta=self.cfg.learner.huber_delta, reduction=reduction)

    def _fit_all_outputs(self, obs, act, y, nxt, rew, term) -> float:
        """ROBOTIS's Keras fit: rows from :func:`targets.keras_rows`, the loss over all outputs,
        in shuffled batches of ``batch_size`` when ``keras_batches`` (else one step on all rows)."""
        cfg = self.cfg
        with torch.no_grad():
            q_pred = self.online(obs)  # dropout is off here (model.predict)
        x, target = keras_rows(obs, act, y, q_pred, nxt, rew, term, cfg.robotis_compat.terminal_rows)
        parts = (keras_fit_batches(len(x), cfg.learner.batch_size) if cfg.robotis_compat.keras_batches
                 else [torch.arange(len(x))])
        self._dropout(True)
        total = 0.0
        for idx in parts:
            loss = self.td_loss(self.online(x[idx]), target[idx])
            self._step(loss)
            total += float(loss.item()) * len(idx)
        return total / len(x)

    def _step(self, loss: torch.Tensor) -> None:
        """One optimizer step, then the Polyak / every-``target_update`` hard sync."""
        cfg = self.cfg
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.learner.grad_clip > 0:
            torch.nn.utils.clip_grad_norm_(self.online.parameters(), cfg.learner.grad_clip)
        self.optimizer.step()
        self.updates += 1
        if cfg.learner.tau < 1.0:
            with torch.no_grad():
                for p_t, p in zip(self.target.parameters(), self.online.parameters()):
                    p_t.mul_(1.0 - cfg.learner.tau).add_(p, alpha=cfg.learner.tau)
        elif cfg.robotis_compat.target_sync == "updates" and self.updates % cfg.learner.target_update == 0:
            self.sync_target()

    def sync_target(self) -> None:
        """Hard copy online -> target (ROBOTIS ``updateTargetModel``)."""
        self.target.load_state_dict(self.online.state_dict())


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
        refill_replay: bool = False,
    ) -> None:
        self.cfg = cfg
        self.refill_replay = refill_replay  # exact_resume: resume even without the saved replay (refilled)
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
        torch.set_num_threads(cfg.learner.torch_threads)
        contract = cfg.contract
        state_dim, num_actions = contract.state.state_dim, contract.actions.num_actions
        learner = Learner(cfg, state_dim, num_actions)  # torch init before the seeding below (kept as trained)
        device = None if learner.device.type == "cpu" else learner.device  # replay storage on the GPU
        buffer = ReplayBuffer(cfg.replay.buffer_size, state_dim, seed=cfg.seed + 1, with_discount=cfg.learner.n_step > 1,
                              device=device)
        np_rng = np.random.default_rng(cfg.seed)
        random.seed(cfg.seed)
        np.random.seed(cfg.seed % (2**32))
        torch.manual_seed(cfg.seed)
        rec = RunRecorder(cfg, self.out, contract, resume=self.resume, progress=self.progress,
                          command=self.command, git_revision=self._git_rev, log_every_s=self.log_every_s,
                          refill_replay=self.refill_replay)
        counters = rec.open(learner, np_rng, buffer)  # resume: weights, counters, RNG states (exact: replay)
        env = self.env_factory(cfg)
        k = int(env.num_envs)
        store = TransitionStore(buffer, k, cfg.learner.n_step, cfg.learner.gamma)
        teacher = None
        if cfg.uses_teacher:
            from tb3nav.training.envs import make_teacher

            teacher = make_teacher(cfg, env)
        obs, _ = env.reset(seed=cfg.seed + 7919 * int(counters["resumes"]))
        if cfg.bookkeeping.exact_resume:  # checkpoints read the env's state and obs; an exact resume puts them back
            if not callable(getattr(env, "get_state", None)) or not callable(getattr(env, "set_state", None)):
                raise ConfigError(f"exact_resume: the training env ({type(env).__name__}) cannot save its state "
                                  "(no get_state/set_state); set exact_resume=false")
            saved = rec.attach_live(lambda: obs, env.get_state, env.set_state)
            obs = obs if saved is None else saved
        rec.start(k)
        sampler: ReplayBuffer | MixedReplay | PrioritizedReplay = buffer
        if cfg.replay.prioritized:
            sampler = PrioritizedReplay(buffer, cfg.replay.per_alpha, beta_at(cfg, int(counters["env_steps"])),
                                        seed=cfg.seed + 4)
        try:
            if cfg.teacher.demo_steps:  # teacher demonstrations (not saved: a resumed run collects them again)
                demo = ReplayBuffer(cfg.teacher.demo_steps + cfg.learner.n_step * k, state_dim, seed=cfg.seed + 2,
                                    with_discount=cfg.learner.n_step > 1, device=device)
                ln = cfg.learner
                obs, stats = collect_demonstrations(env, teacher, obs, TransitionStore(demo, k, ln.n_step, ln.gamma),
                                                    cfg.teacher.demo_steps, ln.reward_scale, ln.goal_is_terminal)
                print(f"tb3nav train: {stats['env_steps']} teacher demonstration steps ({stats['goals']} goals, "
                      f"{stats['collisions']} collisions)", file=sys.stderr, flush=True)
                if cfg.teacher.pretrain_updates and learner.updates == 0:
                    pretrain(learner, demo, cfg.teacher.pretrain_updates, cfg.learner.batch_size, rec.record_loss)
                    counters["updates"] = learner.updates
                if cfg.teacher.demo_share > 0:
                    sampler = MixedReplay(buffer, demo, cfg.teacher.demo_share, seed=cfg.seed + 3)
            while not rec.should_stop():
                # act: epsilon-greedy on the online net (dropout off)
                eps = epsilon_at(cfg, int(counters["episodes"]), int(counters["env_steps"]))
                online_targets = bootstrap_from_online(
                    robotis_global_step(counters["env_steps"], counters["episodes"]), cfg.robotis_compat.online_bootstrap_steps)
                q = learner.q_values(obs)
                explore = np_rng.random(k) < eps
                actions = np.where(explore, np_rng.integers(0, num_actions, size=k), q.argmax(axis=1))
                teacher_action = None  # the teacher takes a decaying share of the actions, and labels a share
                if teacher is not None:  # (no draws for a part that is off: E's runs replay exactly)
                    acts, asked = teacher_masks(cfg, int(counters["env_steps"]), k, np_rng, teacher)
                    if asked.any():  # only those searched
                        teacher_action = np.where(asked, teacher.act(asked), NO_TEACHER)
                        actions = np.where(acts, teacher_action, actions)
                # step the K envs
                next_obs, reward, terminated, truncated, info = env.step(actions)
                reward = np.asarray(reward, dtype=np.float64)
                terminated = np.asarray(terminated, dtype=bool)
                truncated = np.asarray(truncated, dtype=bool)
                outcome = np.asarray(info.get("outcome", np.zeros(k, dtype=np.int64)))
                # store (s, a, r * scale, s', terminated, truncated); a goal ends bootstrapping when goal_is_terminal
                store.add(make_transition(obs, actions, reward, next_obs, terminated, truncated, info,
                                          reward_scale=cfg.learner.reward_scale, goal_is_terminal=cfg.learner.goal_is_terminal,
                                          goal_outcome=OUTCOME_GOAL), teacher_action)
                obs = next_obs
                done = terminated | truncated
                rec.record_step(eps, q, reward, outcome, done, info)
                # TD updates
                if len(buffer) >= max(cfg.replay.train_start, cfg.learner.batch_size):
                    if cfg.replay.prioritized:
                        sampler.beta = beta_at(cfg, int(counters["env_steps"]))
                    for _ in range(cfg.learner.updates_per_step):
                        batch = sampler.sample(cfg.learner.batch_size)
                        rec.record_loss(learner.update(batch, online_targets))
                        if cfg.replay.prioritized:
                            sampler.update_priorities(batch["index"], learner.last_td_abs)
                    counters["updates"] = learner.updates
                # target sync (the every-target_update / Polyak rules run inside learner.update)
                if cfg.robotis_compat.target_sync == "episode" and np.any(done):
                    learner.sync_target()  # after this step's update, as ROBOTIS (inside `if done:`)
                rec.tick(eps)
        finally:
            rec.close()  # always a consistent last.pt
            try:
                env.close()
            except Exception:
                pass
        return rec.finish()
