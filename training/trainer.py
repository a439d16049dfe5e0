"""The DDQN training loop over a gymnasium vector env (SAME_STEP autoreset).

One loop serves both presets: K envs step together; each vector step adds K transitions to
the replay buffer and runs ``updates_per_step`` gradient updates (``paper``: K = 1, one update
per env step, as ROBOTIS). The two target rules differ only in :func:`targets.td_target`.

Transitions: on a done step the env returns the next episode's first obs; the transition's
``next_obs`` is taken from ``infos["final_obs"]``. ``terminated`` (collision, goal in reset
mode, and goal in new_goal mode when ``goal_is_terminal``) stops bootstrapping; a timeout is
stored as truncated and bootstraps.

Run folder (``out``): ``config.json``, ``contract.json``, ``episodes.csv`` (one row per
finished episode), ``last.pt`` (latest checkpoint, atomic), ``final.pt`` (at the end),
``tb/`` (TensorBoard). Resume restores weights, optimizer, counters and RNG states from
``last.pt``; the replay buffer is not saved (it refills before updates resume, see
docs/training.md), and episodes in flight at the kill are dropped (rows after the checkpoint
are removed from ``episodes.csv``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import random
import signal
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F

from tb3nav.provenance import atomic_write_text, git_revision
from tb3nav.training import checkpoint as ckpt_io
from tb3nav.training.config import TrainConfig
from tb3nav.training.network import QNetwork, lecun_uniform_
from tb3nav.training.replay import NStepFolder, ReplayBuffer
from tb3nav.training.targets import (bootstrap_from_online, keras_fit_batches, keras_rows, robotis_global_step,
                                     td_target)

OUTCOME_NAMES = {0: "none", 1: "goal", 2: "collision", 3: "timeout"}
CSV_FIELDS = ["episode", "env", "total_reward", "steps", "outcome", "goals", "epsilon",
              "mean_max_q", "path_length_m", "env_steps", "wall_s"]
RUN_FILES = ("config.json", "contract.json", "episodes.csv", "last.pt", "final.pt")


class RunFolderError(ValueError):
    """The output folder holds another run (or no run to resume)."""


def epsilon_at(cfg: TrainConfig, episodes: int, env_steps: int) -> float:
    """Exploration rate: per-episode decay (paper) or linear in env steps (fast)."""
    if cfg.epsilon_schedule == "episode":
        return max(cfg.epsilon_min, cfg.epsilon_start * cfg.epsilon_decay ** episodes)
    frac = min(1.0, env_steps / cfg.epsilon_decay_steps)
    return cfg.epsilon_start + frac * (cfg.epsilon_min - cfg.epsilon_start)


def build_optimizer(cfg: TrainConfig, params) -> torch.optim.Optimizer:
    if cfg.optimizer == "rmsprop":
        return torch.optim.RMSprop(params, lr=cfg.lr, alpha=cfg.rms_alpha, eps=cfg.opt_eps)
    return torch.optim.Adam(params, lr=cfg.lr, eps=cfg.opt_eps)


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


def _rng_state(np_rng: np.random.Generator, buffer: ReplayBuffer) -> dict[str, Any]:
    return {
        "python": random.getstate(),
        "numpy_global": _np_global_state(),
        "numpy": np_rng.bit_generator.state,
        "replay": buffer.rng.bit_generator.state,
        "torch": torch.get_rng_state(),
    }


def _np_global_state() -> dict[str, Any]:
    name, keys, pos, has_gauss, gauss = np.random.get_state()
    return {"name": name, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
            "has_gauss": int(has_gauss), "gauss": float(gauss)}


def _restore_rng(state: dict[str, Any], np_rng: np.random.Generator, buffer: ReplayBuffer) -> None:
    if "python" in state:
        v, internal, g = state["python"]
        random.setstate((v, tuple(internal), g))
    if "numpy_global" in state:
        s = state["numpy_global"]
        np.random.set_state((s["name"], s["keys"].numpy().astype(np.uint32), s["pos"], s["has_gauss"], s["gauss"]))
    if "numpy" in state:
        np_rng.bit_generator.state = state["numpy"]
    if "replay" in state:
        buffer.rng.bit_generator.state = state["replay"]
    if "torch" in state:
        torch.set_rng_state(state["torch"])


def prepare_run_folder(out: Path, resume: bool, force: bool) -> None:
    """Create ``out``; refuse to overwrite another run unless ``force``; check resumability."""
    has_run = out.exists() and any((out / f).exists() for f in RUN_FILES)
    if resume:
        if not (out / "last.pt").exists():
            raise RunFolderError(f"--resume {out}: no checkpoint last.pt to resume from")
        for stale in out.glob(".*.pt.*.tmp"):  # temp files of a write killed mid-way
            stale.unlink(missing_ok=True)
        return
    if has_run:
        if not force:
            raise RunFolderError(
                f"--out {out}: holds another run (config.json/last.pt); use --resume to continue it "
                f"or --force to replace it"
            )
        for f in RUN_FILES:
            (out / f).unlink(missing_ok=True)
        import shutil

        shutil.rmtree(out / "tb", ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)


def _truncate_csv(path: Path, max_episode: int) -> None:
    """Keep the header and rows with episode <= max_episode (drop rows after a checkpoint)."""
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return
    kept = [rows[0]] + [r for r in rows[1:] if r and r[0].isdigit() and int(r[0]) <= max_episode]
    text = io.StringIO(newline="")
    csv.writer(text).writerows(kept)
    atomic_write_text(path, text.getvalue())


class Trainer:
    """Runs one training run into a run folder (see module docstring)."""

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
        self._stop_reason: str | None = None
        self._git_rev = git_revision()
        self.log_every_s = 30.0  # a log line this often when there is no progress bar

    # ---- signals ------------------------------------------------------------------------
    def _on_signal(self, signum, frame) -> None:  # noqa: ARG002
        self._stop_reason = signal.Signals(signum).name

    def _install_signals(self) -> dict:
        old = {}
        if hasattr(signal, "SIGTERM"):
            try:
                for s in (signal.SIGINT, signal.SIGTERM):
                    old[s] = signal.signal(s, self._on_signal)
            except ValueError:  # not the main thread
                pass
        return old

    # ---- checkpoint ---------------------------------------------------------------------
    def _checkpoint(self, learner: Learner, counters: dict, np_rng, buffer, contract, with_optimizer=True) -> dict:
        d = {
            "format": ckpt_io.CKPT_FORMAT,
            "model": learner.online.state_dict(),
            "target_model": learner.target.state_dict(),
            "network": learner.net_cfg.to_dict(),
            "state_dim": contract.state.state_dim,
            "num_actions": contract.actions.num_actions,
            "contract": contract.to_json(),
            "config": self.cfg.to_json(),
            "stage": self.cfg.stage,
            "target_rule": self.cfg.target,
            "counters": dict(counters),
            "rng": _rng_state(np_rng, buffer),
            "command": self.command or "",
            "git_revision": self._git_rev,
        }
        if with_optimizer:
            d["optimizer"] = learner.optimizer.state_dict()
        return d

    # ---- the loop -----------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        cfg = self.cfg
        torch.set_num_threads(cfg.torch_threads)
        contract = cfg.policy_contract()
        state_dim, num_actions = contract.state.state_dim, contract.actions.num_actions
        learner = Learner(cfg, state_dim, num_actions)
        buffer = ReplayBuffer(cfg.buffer_size, state_dim, seed=cfg.seed + 1, with_discount=cfg.n_step > 1)
        np_rng = np.random.default_rng(cfg.seed)
        random.seed(cfg.seed)
        np.random.seed(cfg.seed % (2**32))
        torch.manual_seed(cfg.seed)
        counters = {"env_steps": 0, "vector_steps": 0, "episodes": 0, "updates": 0, "goals": 0, "wall_s": 0.0, "resumes": 0, "epsilon": cfg.epsilon_start}
        csv_path = self.out / "episodes.csv"
        if self.resume:
            ck = ckpt_io.load_checkpoint(self.out / "last.pt")
            learner.online.load_state_dict(ck["model"])
            learner.target.load_state_dict(ck["target_model"])
            if "optimizer" in ck:
                learner.optimizer.load_state_dict(ck["optimizer"])
            counters.update(ck.get("counters", {}))
            counters["resumes"] = int(counters.get("resumes", 0)) + 1
            learner.updates = int(counters["updates"])
            _restore_rng(ck.get("rng", {}), np_rng, buffer)
            _truncate_csv(csv_path, int(counters["episodes"]))
        else:
            if cfg.init_from:
                init = ckpt_io.load_checkpoint(cfg.init_from)
                if ckpt_io.contract_of(init, cfg.init_from) != contract:
                    raise ckpt_io.CheckpointError(
                        f"init_from {cfg.init_from}: its contract differs from this run's contract")
                src = ckpt_io.build_qnetwork(init, "model", cfg.init_from)
                if src.config != learner.net_cfg:
                    raise ckpt_io.CheckpointError(
                        f"init_from {cfg.init_from}: network {src.config} differs from this run's {learner.net_cfg}")
                learner.online.load_state_dict(src.state_dict())
                learner.target.load_state_dict(src.state_dict())
            (self.out / "config.json").write_text(cfg.to_json() + "\n")
            (self.out / "contract.json").write_text(json.dumps(contract.to_dict(), indent=2, sort_keys=True) + "\n")
            with csv_path.open("w", newline="") as f:
                csv.writer(f).writerow(CSV_FIELDS)

        env = self.env_factory(cfg)
        k = int(env.num_envs)
        folder = NStepFolder(k, cfg.n_step, cfg.gamma, state_dim) if cfg.n_step > 1 else None
        writer = None
        if cfg.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                writer = SummaryWriter(str(self.out / "tb"), purge_step=int(counters["episodes"]) + 1)
            except Exception as exc:  # tensorboard missing or broken: keep training
                print(f"tb3nav train: TensorBoard disabled ({exc})", file=sys.stderr)
        reset_seed = cfg.seed + 7919 * int(counters["resumes"])
        obs, _ = env.reset(seed=reset_seed)
        ep_ret = np.zeros(k)
        ep_len = np.zeros(k, dtype=np.int64)
        ep_q = np.zeros(k)
        ep_goals = np.zeros(k, dtype=np.int64)
        recent = deque(maxlen=100)  # 1 = goal, 0 = collision/timeout, per goal attempt
        recent_returns = deque(maxlen=100)
        old_handlers = self._install_signals()
        csv_file = csv_path.open("a", newline="")
        csv_w = csv.writer(csv_file)
        bar = None
        if self.progress:
            from tqdm import tqdm

            bar = tqdm(total=cfg.episodes or None, initial=int(counters["episodes"]), unit="ep",
                       dynamic_ncols=True, mininterval=1.0, file=sys.stderr)
        t0 = time.perf_counter()
        wall0 = float(counters["wall_s"])
        last_ckpt_ep = int(counters["episodes"])
        rate_t, rate_steps, sps = t0, int(counters["env_steps"]), 0.0
        last_log = t0
        loss_sum, loss_n = 0.0, 0
        outcome_goal = 1
        try:
            while True:
                wall = wall0 + time.perf_counter() - t0
                if cfg.episodes and counters["episodes"] >= cfg.episodes:
                    self._stop_reason = self._stop_reason or "episodes"
                if cfg.minutes and wall >= cfg.minutes * 60.0:
                    self._stop_reason = self._stop_reason or "minutes"
                if cfg.total_steps and counters["env_steps"] >= cfg.total_steps:
                    self._stop_reason = self._stop_reason or "total_steps"
                if self._stop_reason:
                    break
                eps = epsilon_at(cfg, int(counters["episodes"]), int(counters["env_steps"]))
                online_targets = bootstrap_from_online(
                    robotis_global_step(counters["env_steps"], counters["episodes"]), cfg.online_bootstrap_steps)
                counters["epsilon"] = eps
                q = learner.q_values(obs)
                greedy = q.argmax(axis=1)
                explore = np_rng.random(k) < eps
                actions = np.where(explore, np_rng.integers(0, num_actions, size=k), greedy)
                next_obs, reward, terminated, truncated, info = env.step(actions)
                reward = np.asarray(reward, dtype=np.float64)
                terminated = np.asarray(terminated, dtype=bool)
                truncated = np.asarray(truncated, dtype=bool)
                outcome = np.asarray(info.get("outcome", np.zeros(k, dtype=np.int64)))
                real_next = next_obs
                if "_final_obs" in info and np.any(info["_final_obs"]):
                    real_next = np.array(next_obs, dtype=np.float32, copy=True)
                    m = np.asarray(info["_final_obs"], dtype=bool)
                    real_next[m] = np.stack([np.asarray(info["final_obs"][i], dtype=np.float32) for i in np.nonzero(m)[0]])
                learn_term = terminated.copy()
                if cfg.goal_is_terminal:
                    learn_term |= outcome == outcome_goal
                if folder is None:
                    buffer.add(obs, actions, reward * cfg.reward_scale, real_next, learn_term, truncated & ~learn_term)
                elif (folded := folder.push(obs, actions, reward * cfg.reward_scale, real_next, learn_term,
                                            truncated & ~learn_term)) is not None:
                    buffer.add(**folded)
                obs = next_obs
                counters["vector_steps"] += 1
                counters["env_steps"] += k
                ep_ret += reward
                ep_len += 1
                ep_q += q.max(axis=1) / cfg.reward_scale
                goal_now = outcome == outcome_goal
                ep_goals += goal_now
                for _ in range(int(goal_now.sum())):
                    recent.append(1)
                counters["goals"] += int(goal_now.sum())
                done = terminated | truncated
                if np.any(done):
                    wall = wall0 + time.perf_counter() - t0
                    path_len = info.get("path_length")
                    for i in np.nonzero(done)[0]:
                        oc = int(outcome[i])
                        if oc != outcome_goal:
                            recent.append(0)
                        counters["episodes"] += 1
                        row = [int(counters["episodes"]), int(i), round(float(ep_ret[i]), 3), int(ep_len[i]),
                               OUTCOME_NAMES.get(oc, str(oc)), int(ep_goals[i]), round(eps, 5),
                               round(float(ep_q[i] / max(1, ep_len[i])), 4),
                               round(float(path_len[i]), 3) if path_len is not None else "",
                               int(counters["env_steps"]), round(wall, 2)]
                        csv_w.writerow(row)
                        recent_returns.append(float(ep_ret[i]))
                        if writer is not None:
                            e = int(counters["episodes"])
                            writer.add_scalar("episode/total_reward", ep_ret[i], e)
                            writer.add_scalar("episode/steps", ep_len[i], e)
                            writer.add_scalar("episode/mean_max_q", row[7], e)
                            writer.add_scalar("episode/epsilon", eps, e)
                            writer.add_scalar("episode/success_rate_100", np.mean(recent) if recent else 0.0, e)
                        ep_ret[i] = 0.0
                        ep_len[i] = 0
                        ep_q[i] = 0.0
                        ep_goals[i] = 0
                    csv_file.flush()
                    if bar is not None:
                        bar.update(int(done.sum()))
                if len(buffer) >= max(cfg.train_start, cfg.batch_size):
                    for _ in range(cfg.updates_per_step):
                        loss_sum += learner.update(buffer.sample(cfg.batch_size), online_targets)
                        loss_n += 1
                    counters["updates"] = learner.updates
                if cfg.target_sync == "episode" and np.any(done):
                    learner.sync_target()  # after this step's update, as ROBOTIS (inside `if done:`)
                now = time.perf_counter()
                if now - rate_t >= 2.0:
                    sps = (counters["env_steps"] - rate_steps) / (now - rate_t)
                    rate_t, rate_steps = now, int(counters["env_steps"])
                    if bar is not None:
                        bar.set_postfix(steps_s=f"{sps:,.0f}", eps=f"{eps:.3f}",
                                        succ100=f"{np.mean(recent):.2f}" if recent else "-",
                                        ret100=f"{np.mean(recent_returns):.0f}" if recent_returns else "-",
                                        refresh=False)
                        if not cfg.episodes:
                            bar.set_description(f"{(wall0 + now - t0) / 60:.1f} min", refresh=False)
                    elif now - last_log >= self.log_every_s:
                        last_log = now
                        print(f"[{(wall0 + now - t0) / 60:.1f} min] episodes {counters['episodes']}, env steps "
                              f"{counters['env_steps']}, {sps:,.0f} steps/s, eps {eps:.3f}, success100 "
                              f"{np.mean(recent) if recent else float('nan'):.3f}, return100 "
                              f"{np.mean(recent_returns) if recent_returns else float('nan'):.1f}",
                              file=sys.stderr, flush=True)
                    if writer is not None and loss_n:
                        writer.add_scalar("train/loss", loss_sum / loss_n, counters["updates"])
                        writer.add_scalar("train/env_steps_per_s", sps, counters["env_steps"])
                    loss_sum, loss_n = 0.0, 0
                if cfg.checkpoint_every and counters["episodes"] - last_ckpt_ep >= cfg.checkpoint_every:
                    counters["wall_s"] = wall0 + time.perf_counter() - t0
                    ckpt_io.save_checkpoint(self.out / "last.pt",
                                            self._checkpoint(learner, counters, np_rng, buffer, contract))
                    last_ckpt_ep = int(counters["episodes"])
        finally:
            for s, h in old_handlers.items():
                signal.signal(s, h)
            csv_file.close()
            if bar is not None:
                bar.close()
            counters["wall_s"] = wall0 + time.perf_counter() - t0
            # Always leave a consistent last.pt (also on errors and signals).
            ckpt_io.save_checkpoint(self.out / "last.pt", self._checkpoint(learner, counters, np_rng, buffer, contract))
            if writer is not None:
                writer.close()
            try:
                env.close()
            except Exception:
                pass
        interrupted = self._stop_reason in ("SIGINT", "SIGTERM")
        if not interrupted:
            ckpt_io.save_checkpoint(self.out / "final.pt", self._checkpoint(learner, counters, np_rng, buffer, contract))
        return {
            "stop_reason": self._stop_reason,
            "interrupted": interrupted,
            "counters": dict(counters),
            "success_rate_100": float(np.mean(recent)) if recent else math.nan,
            "mean_return_100": float(np.mean(recent_returns)) if recent_returns else math.nan,
        }
