"""The run recorder: everything of a training run around the DQN algorithm.

:class:`RunRecorder` owns the run folder (``config.json``, ``contract.json``, ``episodes.csv``,
``last.pt``, ``final.pt``, ``tb/``), the counters, per-episode statistics, TensorBoard, the progress
bar or log line, checkpoints, resume and SIGINT/SIGTERM (stop after the step, a consistent
``last.pt``). It draws no random numbers. With ``bookkeeping.exact_resume`` ``last.pt`` also holds
the env's state, the episodes in flight and the replay file's ``meta``, so a resume continues
exactly (docs/training.md, "Module notes")."""

from __future__ import annotations

import csv
import io
import json
import math
import random
import signal
import sys
import time
from collections import deque
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tb3nav.provenance import atomic_write_text
from tb3nav.core.contract import PolicyContract
from tb3nav.sim.outcomes import OUTCOME_GOAL, OUTCOME_NAMES
from tb3nav.training import checkpoint as ckpt_io
from tb3nav.training.train_config import TrainConfig
from tb3nav.training.replay import ReplayBuffer
from tb3nav.training.replay_io import REPLAY_TMP_GLOB, load_replay, remove_stale_replays, save_replay

CSV_FIELDS = ["episode", "env", "total_reward", "steps", "outcome", "goals", "epsilon",
              "mean_max_q", "path_length_m", "env_steps", "wall_s"]
RUN_FILES = ("config.json", "contract.json", "episodes.csv", "last.pt", "final.pt")


def _state_text(contract: PolicyContract) -> str:
    """``72 beams x 8 scans`` (reduction, extras) for messages."""
    st = contract.state
    return (f"{st.num_beams} beams x {st.history_len} scans ({st.reduction}, extras {list(st.extras)}, "
            f"first beam {st.beam_angles_deg[0]:g} deg)")


class RunFolderError(ValueError):
    """The output folder holds another run (or no run to resume)."""


def prepare_run_folder(out: Path, resume: bool, force: bool) -> None:
    """Create ``out``; refuse to overwrite another run unless ``force``; check resumability."""
    has_run = out.exists() and any((out / f).exists() for f in RUN_FILES)
    if resume:
        if not (out / "last.pt").exists():
            raise RunFolderError(f"--resume {out}: no checkpoint last.pt to resume from")
        for stale in [*out.glob(".*.pt.*.tmp"), *out.glob(REPLAY_TMP_GLOB)]:  # writes killed mid-way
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
        remove_stale_replays(out, keep=None)
        import shutil

        shutil.rmtree(out / "tb", ignore_errors=True)
        shutil.rmtree(out / "checkpoints", ignore_errors=True)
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


def _to_torch(tree: Any) -> Any:
    """numpy arrays (and scalars) in nested dicts/lists as tensors (python numbers), so that
    ``torch.load(weights_only=True)`` reads them."""
    if isinstance(tree, dict):
        return {k: _to_torch(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return [_to_torch(v) for v in tree]
    if isinstance(tree, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(tree).copy())
    if isinstance(tree, np.generic):
        return tree.item()
    return tree


def _to_numpy(tree: Any) -> Any:
    """:func:`_to_torch` undone: tensors back to numpy arrays."""
    if isinstance(tree, dict):
        return {k: _to_numpy(v) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_to_numpy(v) for v in tree]
    if isinstance(tree, torch.Tensor):
        return tree.numpy()
    return tree


def _rng_state(np_rng: np.random.Generator, buffer: ReplayBuffer) -> dict[str, Any]:
    return {
        "python": random.getstate(),
        "numpy_global": _np_global_state(),
        "numpy": np_rng.bit_generator.state,
        "replay": buffer.rng.bit_generator.state,
        "torch": torch.get_rng_state(),
        # device=cuda: the CUDA generators (dropout masks on the GPU)
        **({"torch_cuda": torch.cuda.get_rng_state_all()} if torch.cuda.is_initialized() else {}),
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
    if "torch_cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["torch_cuda"])


class RunRecorder:
    """Run files, counters, episode rows, TensorBoard, progress, checkpoints, resume and signals
    of one training run (see the module docstring). Call order: :meth:`open` (before the env
    is built), :meth:`start`, then per vector step :meth:`should_stop`, :meth:`record_step`,
    :meth:`record_loss` (per update), :meth:`tick`; :meth:`close` (always), :meth:`finish`.
    """

    def __init__(self, cfg: TrainConfig, out: Path, contract: PolicyContract, *, resume: bool,
                 progress: bool, command: str | None, git_revision: str, log_every_s: float = 30.0,
                 refill_replay: bool = False) -> None:
        self.cfg, self.out, self.contract = cfg, Path(out), contract
        self.resume, self.progress, self.command = resume, progress, command
        self.refill_replay = refill_replay  # exact_resume: resume without the saved replay (refilled)
        self._live: tuple | None = None  # exact_resume: (get_obs, get_env_state), see attach_live
        self._resumed: dict[str, Any] | None = None  # exact_resume: last.pt's "resume" on a resume
        self.git_revision = git_revision
        self.log_every_s = log_every_s  # a log line this often when there is no progress bar
        self.stop_reason: str | None = None
        self.csv_path = self.out / "episodes.csv"
        self.counters: dict[str, Any] = {"env_steps": 0, "vector_steps": 0, "episodes": 0, "updates": 0, "goals": 0,
                                         "wall_s": 0.0, "resumes": 0, "epsilon": cfg.exploration.epsilon_start}
        self.recent: deque = deque(maxlen=100)  # 1 = goal, 0 = collision/timeout, per goal attempt
        self.recent_returns: deque = deque(maxlen=100)

    # ---- start ----------------------------------------------------------------------------
    def open(self, learner, np_rng: np.random.Generator, buffer: ReplayBuffer) -> dict[str, Any]:
        """Resume (weights, optimizer, counters, RNG states from last.pt; CSV rows after it
        dropped) or start the run files (``init_from`` weights, config.json, contract.json, the
        CSV header). Returns the counters (shared with the caller)."""
        cfg, contract, counters = self.cfg, self.contract, self.counters
        self.learner, self.np_rng, self.buffer = learner, np_rng, buffer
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
            if cfg.bookkeeping.exact_resume:
                self._open_exact(ck.get("resume"), buffer)
            _truncate_csv(self.csv_path, int(counters["episodes"]))
            return counters
        if cfg.init_from:
            self._init_from(learner)
        (self.out / "config.json").write_text(cfg.to_json() + "\n")
        (self.out / "contract.json").write_text(json.dumps(contract.to_dict(), indent=2, sort_keys=True) + "\n")
        with self.csv_path.open("w", newline="") as f:
            csv.writer(f).writerow(CSV_FIELDS)
        return counters

    def _init_from(self, learner) -> None:
        """``init_from``'s weights into both networks: the same contract and network, the same
        network without the dueling heads (its Q kept, :meth:`QNetwork.dueling_from`), or (a warm
        start, ``pool_from``) a plain network of the narrower contract this run pools to: its
        weights on the pooled view, zeros on the whole state. Anything else: CheckpointError."""
        cfg, path = self.cfg, self.cfg.init_from
        init = ckpt_io.load_checkpoint(path)
        init_contract = ckpt_io.contract_of(init, path)
        src = ckpt_io.build_qnetwork(init, "model", path)
        narrow = cfg.pooled_contract()
        if narrow is not None and src.config.pool_groups == ():  # warm start: narrow -> pooled
            if init_contract != narrow:
                raise ckpt_io.CheckpointError(
                    f"init_from {path}: its contract is not the one pool_from describes (this run's pooled "
                    f"to {_state_text(narrow)}; the checkpoint's: {_state_text(init_contract)}"
                    + ("" if init_contract.actions == narrow.actions else ", and its actions differ") + ")")
            plain = replace(learner.net_cfg, pool_groups=())
            if src.config != plain:
                raise ckpt_io.CheckpointError(
                    f"init_from {path}: network {src.config} differs from this run's {plain} (before pooling)")
            learner.online.warm_start_from(src)
            learner.target.load_state_dict(learner.online.state_dict())
            return
        if init_contract != self.contract:
            hint = ("" if narrow is not None else
                    "; to start a wider state from a narrower one's weights set pool_from (docs/training.md)")
            raise ckpt_io.CheckpointError(
                f"init_from {path}: its contract differs from this run's contract{hint}")
        if learner.net_cfg.dueling and src.config == replace(learner.net_cfg, dueling=False):
            learner.online.dueling_from(src)  # a plain network's Q as the dueling heads' start
            learner.target.load_state_dict(learner.online.state_dict())
            return
        if src.config != learner.net_cfg:
            raise ckpt_io.CheckpointError(
                f"init_from {path}: network {src.config} differs from this run's {learner.net_cfg}")
        learner.online.load_state_dict(src.state_dict())
        learner.target.load_state_dict(src.state_dict())

    def _open_exact(self, state: dict[str, Any] | None, buffer: ReplayBuffer) -> None:
        """exact_resume: the replay buffer from its file, last.pt's live state kept for
        :meth:`attach_live` / :meth:`start`; a missing or mismatched file is a CheckpointError
        unless ``refill_replay``."""
        try:
            if state is None:
                raise ckpt_io.CheckpointError(f"checkpoint {self.out / 'last.pt'}: holds no resume state (saved "
                                              "with exact_resume off or by an older tb3nav)")
            load_replay(self.out, buffer, state["replay"])
        except ckpt_io.CheckpointError as exc:
            if not self.refill_replay:
                raise ckpt_io.CheckpointError(
                    f"exact resume of {self.out}: {exc}; resume with --refill-replay to continue with an empty "
                    "replay buffer (refilled from here: no longer bit-identical to an uninterrupted run)") from None
            print(f"tb3nav train: warning: {exc}; continuing with an empty replay buffer (--refill-replay): "
                  "the run is no longer bit-identical to an uninterrupted one", file=sys.stderr, flush=True)
        self._resumed = state

    def attach_live(self, get_obs, get_env_state, set_env_state) -> np.ndarray | None:
        """exact_resume: how a checkpoint reads the run's live state (``get_obs()``: the obs the
        agent acts on next; ``get_env_state()``: the env's ``get_state()``). Call after the env
        is built and reset, before :meth:`start`. On an exact resume the env gets its saved state
        (``set_env_state``) and the saved obs is returned (else None)."""
        if not self.cfg.bookkeeping.exact_resume:
            return None
        self._live = (get_obs, get_env_state)
        if self._resumed is None:
            return None
        set_env_state(_to_numpy(self._resumed["env"]))
        return self._resumed["obs"].numpy()

    def start(self, num_envs: int) -> None:
        """TensorBoard, signal handlers, the CSV file, the progress bar and the clocks."""
        cfg, counters = self.cfg, self.counters
        self.writer = None
        if cfg.bookkeeping.tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.writer = SummaryWriter(str(self.out / "tb"), purge_step=int(counters["episodes"]) + 1)
            except Exception as exc:  # tensorboard missing or broken: keep training
                print(f"tb3nav train: TensorBoard disabled ({exc})", file=sys.stderr)
        k = int(num_envs)
        self.ep_ret = np.zeros(k)
        self.ep_len = np.zeros(k, dtype=np.int64)
        self.ep_q = np.zeros(k)
        self.ep_goals = np.zeros(k, dtype=np.int64)
        self._old_handlers = self._install_signals()
        self.csv_file = self.csv_path.open("a", newline="")
        self.csv_w = csv.writer(self.csv_file)
        self.bar = None
        if self.progress:
            from tqdm import tqdm

            self.bar = tqdm(total=cfg.episodes or None, initial=int(counters["episodes"]), unit="ep",
                            dynamic_ncols=True, mininterval=1.0, file=sys.stderr)
        self.t0 = time.perf_counter()
        self.wall0 = float(counters["wall_s"])
        self.last_ckpt_ep = int(counters["episodes"])
        if self._resumed is not None and self._live is not None:  # exact_resume: the episodes in flight
            st = self._resumed
            for name in ("ep_ret", "ep_len", "ep_q", "ep_goals"):
                getattr(self, name)[...] = st["episode"][name].numpy()
            self.recent.extend(int(v) for v in st["recent"])
            self.recent_returns.extend(float(v) for v in st["recent_returns"])
            self.last_ckpt_ep = int(st["last_ckpt_ep"])
        self.rate_t, self.rate_steps, self.sps = self.t0, int(counters["env_steps"]), 0.0
        self.last_log = self.t0
        self.loss_sum, self.loss_n = 0.0, 0
        # guard=true: env steps in which a safety rule acted (info "guard_acted"), this session
        # and since the last TensorBoard point
        self.guard_acted = self.guard_steps = self.guard_acted_tb = self.guard_steps_tb = 0

    def wall(self) -> float:
        """Wall-clock seconds of the run, over all resumes."""
        return self.wall0 + time.perf_counter() - self.t0

    # ---- signals --------------------------------------------------------------------------
    def _on_signal(self, signum, frame) -> None:  # noqa: ARG002
        self.stop_reason = signal.Signals(signum).name

    def _install_signals(self) -> dict:
        old = {}
        if hasattr(signal, "SIGTERM"):
            try:
                for s in (signal.SIGINT, signal.SIGTERM):
                    old[s] = signal.signal(s, self._on_signal)
            except ValueError:  # not the main thread
                pass
        return old

    # ---- per step -------------------------------------------------------------------------
    def should_stop(self) -> bool:
        """A stop condition (episodes, minutes, total_steps) is reached or a signal came."""
        cfg, counters, wall = self.cfg, self.counters, self.wall()
        if cfg.episodes and counters["episodes"] >= cfg.episodes:
            self.stop_reason = self.stop_reason or "episodes"
        if cfg.minutes and wall >= cfg.minutes * 60.0:
            self.stop_reason = self.stop_reason or "minutes"
        if cfg.total_steps and counters["env_steps"] >= cfg.total_steps:
            self.stop_reason = self.stop_reason or "total_steps"
        return bool(self.stop_reason)

    def record_step(self, eps: float, q: np.ndarray, reward: np.ndarray, outcome: np.ndarray,
                    done: np.ndarray, info: dict) -> None:
        """Count one vector step (``reward`` unscaled, ``q`` the acting Q-values); a CSV row and
        TensorBoard scalars per finished episode."""
        cfg, counters, k = self.cfg, self.counters, len(reward)
        counters["epsilon"] = eps
        counters["vector_steps"] += 1
        counters["env_steps"] += k
        self.ep_ret += reward
        self.ep_len += 1
        self.ep_q += q.max(axis=1) / cfg.learner.reward_scale
        goal_now = outcome == OUTCOME_GOAL
        self.ep_goals += goal_now
        acted = info.get("guard_acted")
        if acted is not None:
            n = int(np.count_nonzero(acted))
            self.guard_acted, self.guard_steps = self.guard_acted + n, self.guard_steps + k
            self.guard_acted_tb, self.guard_steps_tb = self.guard_acted_tb + n, self.guard_steps_tb + k
        for _ in range(int(goal_now.sum())):
            self.recent.append(1)
        counters["goals"] += int(goal_now.sum())
        if not np.any(done):
            return
        wall = self.wall()
        path_len = info.get("path_length")
        for i in np.nonzero(done)[0]:
            oc = int(outcome[i])
            if oc != OUTCOME_GOAL:
                self.recent.append(0)
            counters["episodes"] += 1
            mean_max_q = round(float(self.ep_q[i] / max(1, self.ep_len[i])), 4)
            self.csv_w.writerow([
                int(counters["episodes"]), int(i), round(float(self.ep_ret[i]), 3), int(self.ep_len[i]),
                OUTCOME_NAMES.get(oc, str(oc)), int(self.ep_goals[i]), round(eps, 5), mean_max_q,
                round(float(path_len[i]), 3) if path_len is not None else "", int(counters["env_steps"]),
                round(wall, 2)])
            self.recent_returns.append(float(self.ep_ret[i]))
            if self.writer is not None:
                e = int(counters["episodes"])
                self.writer.add_scalar("episode/total_reward", self.ep_ret[i], e)
                self.writer.add_scalar("episode/steps", self.ep_len[i], e)
                self.writer.add_scalar("episode/mean_max_q", mean_max_q, e)
                self.writer.add_scalar("episode/epsilon", eps, e)
                self.writer.add_scalar("episode/success_rate_100", np.mean(self.recent) if self.recent else 0.0, e)
            self.ep_ret[i] = 0.0
            self.ep_len[i] = 0
            self.ep_q[i] = 0.0
            self.ep_goals[i] = 0
        self.csv_file.flush()
        if self.bar is not None:
            self.bar.update(int(done.sum()))

    def record_loss(self, loss: float) -> None:
        self.loss_sum += loss
        self.loss_n += 1

    def tick(self, eps: float) -> None:
        """After a step's updates: every 2 s the rate, bar or log line and TensorBoard loss;
        a checkpoint every ``checkpoint_every`` episodes."""
        cfg, counters = self.cfg, self.counters
        now = time.perf_counter()
        if now - self.rate_t >= 2.0:
            self.sps = (counters["env_steps"] - self.rate_steps) / (now - self.rate_t)
            self.rate_t, self.rate_steps = now, int(counters["env_steps"])
            self._report(now, eps)
            if self.writer is not None and self.loss_n:
                self.writer.add_scalar("train/loss", self.loss_sum / self.loss_n, counters["updates"])
                self.writer.add_scalar("train/env_steps_per_s", self.sps, counters["env_steps"])
            if self.writer is not None and self.guard_steps_tb:
                self.writer.add_scalar("train/guard_acted_share", self.guard_acted_tb / self.guard_steps_tb,
                                       counters["env_steps"])
                self.guard_acted_tb = self.guard_steps_tb = 0
            self.loss_sum, self.loss_n = 0.0, 0
        if cfg.bookkeeping.checkpoint_every and counters["episodes"] - self.last_ckpt_ep >= cfg.bookkeeping.checkpoint_every:
            counters["wall_s"] = self.wall()
            self.last_ckpt_ep = int(counters["episodes"])
            ckpt = self._save_last()
            if cfg.bookkeeping.keep_checkpoints:  # weights only, for `tb3nav average` / model choice
                ckpt.pop("optimizer", None)
                (self.out / "checkpoints").mkdir(exist_ok=True)
                ckpt_io.save_checkpoint(
                    self.out / "checkpoints" / f"ep{int(counters['episodes']):09d}.pt", ckpt)

    def _report(self, now: float, eps: float) -> None:
        counters, recent, returns = self.counters, self.recent, self.recent_returns
        minutes = (self.wall0 + now - self.t0) / 60
        if self.bar is not None:
            self.bar.set_postfix(steps_s=f"{self.sps:,.0f}", eps=f"{eps:.3f}",
                                 succ100=f"{np.mean(recent):.2f}" if recent else "-",
                                 ret100=f"{np.mean(returns):.0f}" if returns else "-", refresh=False)
            if not self.cfg.episodes:
                self.bar.set_description(f"{minutes:.1f} min", refresh=False)
        elif now - self.last_log >= self.log_every_s:
            self.last_log = now
            print(f"[{minutes:.1f} min] episodes {counters['episodes']}, env steps {counters['env_steps']}, "
                  f"{self.sps:,.0f} steps/s, eps {eps:.3f}, success100 "
                  f"{np.mean(recent) if recent else float('nan'):.3f}, return100 "
                  f"{np.mean(returns) if returns else float('nan'):.1f}"
                  + (f", guard acted {100 * self.guard_acted / self.guard_steps:.1f} %" if self.guard_steps else ""),
                  file=sys.stderr, flush=True)

    # ---- end ------------------------------------------------------------------------------
    def _save_last(self) -> dict:
        """Write last.pt (exact_resume: the replay file first, then last.pt with its meta and the
        live state, then older replay files removed); returns the checkpoint without the live state."""
        ckpt = self._checkpoint()
        if self._live is None:
            ckpt_io.save_checkpoint(self.out / "last.pt", ckpt)
            return ckpt
        get_obs, get_env_state = self._live
        live = {
            "obs": np.asarray(get_obs(), dtype=np.float32), "env": get_env_state(),
            "episode": {name: getattr(self, name) for name in ("ep_ret", "ep_len", "ep_q", "ep_goals")},
            "recent": list(self.recent), "recent_returns": list(self.recent_returns),
            "last_ckpt_ep": int(self.last_ckpt_ep),
            "replay": save_replay(self.out, self.buffer, self.counters),
        }
        ckpt_io.save_checkpoint(self.out / "last.pt", {**ckpt, "resume": _to_torch(live)})
        remove_stale_replays(self.out, keep=live["replay"]["file"])
        return ckpt

    def _checkpoint(self, with_optimizer: bool = True) -> dict:
        learner, contract, cfg = self.learner, self.contract, self.cfg
        d = {
            "format": ckpt_io.CKPT_FORMAT,
            "model": learner.online.state_dict(),
            "target_model": learner.target.state_dict(),
            "network": learner.net_cfg.to_dict(),
            "state_dim": contract.state.state_dim,
            "num_actions": contract.actions.num_actions,
            "contract": contract.to_json(),
            "config": cfg.to_json(),
            "stage": cfg.sim.stage,
            "target_rule": cfg.target,
            "counters": dict(self.counters),
            "rng": _rng_state(self.np_rng, self.buffer),
            "command": self.command or "",
            "git_revision": self.git_revision,
        }
        if with_optimizer:
            d["optimizer"] = learner.optimizer.state_dict()
        return d

    def close(self) -> None:
        """Restore the signal handlers, close the CSV, bar and TensorBoard and always leave a
        consistent last.pt (also on errors and signals)."""
        for s, h in self._old_handlers.items():
            signal.signal(s, h)
        self.csv_file.close()
        if self.bar is not None:
            self.bar.close()
        self.counters["wall_s"] = self.wall()
        self._save_last()
        if self.writer is not None:
            self.writer.close()

    def finish(self) -> dict[str, Any]:
        """final.pt unless a signal stopped the run; the run's summary."""
        interrupted = self.stop_reason in ("SIGINT", "SIGTERM")
        if not interrupted:
            ckpt_io.save_checkpoint(self.out / "final.pt", self._checkpoint())
        summary = {
            "stop_reason": self.stop_reason,
            "interrupted": interrupted,
            "counters": dict(self.counters),
            "success_rate_100": float(np.mean(self.recent)) if self.recent else math.nan,
            "mean_return_100": float(np.mean(self.recent_returns)) if self.recent_returns else math.nan,
        }
        if self.guard_steps:  # guard=true: the share of this session's agent env steps a safety rule acted on
            summary["guard_acted_share"] = self.guard_acted / self.guard_steps
        return summary
