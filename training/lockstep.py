"""N independent training runs of the one-env presets (``paper``, ``paper_v0``) in lockstep.

Each run is exactly the run :class:`tb3nav.training.trainer.Trainer` makes alone (its seed, RNG
streams, env, replay, schedules, target rule and sync, run folder and resume); what is shared is
the arithmetic: one :class:`tb3nav.sim.multi.LockstepEnvs` step for all envs, and the N networks
as stacked weights (one ``baddbmm`` per layer, a written-out backward and RMSprop that round as
the separate runs do). :func:`group_key` / :func:`check_group`: what a group must share. How the
bit-identity is kept: docs/training.md, "Module notes"; ``tests/training/test_lockstep.py``."""

from __future__ import annotations

import os
import random
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from tb3nav.provenance import git_revision
from tb3nav.training.train_config import ConfigError, TrainConfig, flat_dict
from tb3nav.training.run_recorder import OUTCOME_GOAL, RunRecorder
from tb3nav.training.replay import ReplayBuffer
from tb3nav.training.targets import (bootstrap_from_online, double_dqn_target, dqn_target, keras_fit_batches,
                                     keras_rows, robotis_global_step)
from tb3nav.training.trainer import Learner, epsilon_at

# Keys each run of a group keeps for itself (a sub-config's name: all its keys); every other
# TrainConfig key must be equal.
PER_RUN_FIELDS = frozenset({
    "preset", "seed", "target", "episodes", "minutes", "total_steps", "init_from", "sim.max_steps",
    "learner.target_update", "learner.reward_scale", "learner.goal_is_terminal", "replay.train_start",
    "robotis_compat", "exploration", "bookkeeping",
})


def _per_run(key: str) -> bool:
    return any(key == k or key.startswith(k + ".") for k in PER_RUN_FIELDS)


def _shared(cfg: TrainConfig) -> dict:
    """The keys of ``cfg`` that every run of a lockstep group must share (dotted -> value)."""
    return {k: v for k, v in flat_dict(cfg).items() if not _per_run(k)}


def _value(cfg: TrainConfig, key: str):
    return cfg.uses_teacher if key == "uses_teacher" else cfg.get(key)


class LockstepError(ConfigError):
    """A run or a group that the lockstep trainer cannot batch (the message names the field)."""


def check_supported(cfg: TrainConfig) -> None:
    """LockstepError naming the setting if ``cfg`` is not a one-env run the lockstep trainer batches."""
    from tb3nav.sim.multi import check_lockstep_sim

    rules = {"num_envs": (cfg.num_envs == 1, "must be 1 (lockstep batches one-env runs: paper, paper_v0)"),
             "worlds": (cfg.worlds == "stage", "must be 'stage'"),
             "learner.optimizer": (cfg.learner.optimizer == "rmsprop", "must be 'rmsprop' (the paper presets' optimiser)"),
             "learner.loss": (cfg.learner.loss == "mse", "must be 'mse'"),
             "activation": (cfg.activation == "relu", "must be 'relu'"),
             "learner.n_step": (cfg.learner.n_step == 1, "must be 1"),
             "learner.tau": (cfg.learner.tau == 1.0, "must be 1 (hard target copies)"),
             "learner.grad_clip": (cfg.learner.grad_clip == 0.0, "must be 0"),
             "sim.on_goal": (cfg.sim.on_goal == "reset", "must be 'reset'"),
             "guard": (not cfg.guard, "must be false (the lockstep envs step without the safety rules)"),
             "pool_from": (cfg.pool_from is None, "must be off (the batched backward is the plain MLP's)"),
             "dueling": (not cfg.dueling, "must be false (the batched backward is the plain MLP's)"),
             "conv_channels": (not cfg.conv_channels, "must be empty (the batched backward is the plain MLP's)"),
             "replay.prioritized": (not cfg.replay.prioritized, "must be false (lockstep replays are uniform)"),
             "uses_teacher": (not cfg.uses_teacher, "must be false (the lockstep envs have no teacher)")}
    for name, (ok, why) in rules.items():
        if not ok:
            raise LockstepError(f"lockstep run seed {cfg.seed} ({cfg.preset}): {name} {_value(cfg, name)!r} {why}")
    try:
        check_lockstep_sim(cfg.sim)
    except ValueError as exc:
        raise LockstepError(f"lockstep run seed {cfg.seed} ({cfg.preset}): {exc}") from None


def group_key(cfg: TrainConfig) -> str:
    """What runs of one lockstep group must share (JSON of every field not in PER_RUN_FIELDS)."""
    import json

    return json.dumps(_shared(cfg), sort_keys=True)


def check_group(cfgs: Sequence[TrainConfig], outs: Sequence[Path]) -> None:
    """LockstepError for an empty group, an unsupported run, shared fields that differ (named),
    or two runs writing one folder."""
    if not cfgs:
        raise LockstepError("lockstep group: no runs")
    if len(cfgs) != len(outs):
        raise LockstepError("lockstep group: one output folder per run")
    for c in cfgs:
        check_supported(c)
    d0 = _shared(cfgs[0])
    for c in cfgs[1:]:
        d = _shared(c)
        diff = sorted(k for k in set(d0) | set(d) if d0.get(k) != d.get(k))
        if diff:
            raise LockstepError(f"lockstep group: runs differ in {diff} (seed {cfgs[0].seed} vs seed {c.seed}); "
                                f"only {sorted(PER_RUN_FIELDS)} may differ inside a group")
    resolved = [str(Path(o).resolve()) for o in outs]
    if len(set(resolved)) != len(resolved):
        raise LockstepError("lockstep group: two runs share one output folder")


# ---- stacked networks ----------------------------------------------------------------------
# torch's bmm takes its own small-matrix loop below this many multiply-adds per matrix, which
# rounds differently from the BLAS call nn.Linear makes; such products run per run instead.
_SMALL_BMM = 400


def _bmm(a: torch.Tensor, b: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
    """``bias (N, O) + a (N, M, K) @ b (N, K, O)``, rounded as the per-run ``addmm``/``mm``."""
    if a.shape[1] * a.shape[2] * b.shape[2] < _SMALL_BMM:
        if bias is None:
            return torch.stack([a[k].mm(b[k]) for k in range(a.shape[0])])
        return torch.stack([torch.addmm(bias[k], a[k], b[k]) for k in range(a.shape[0])])
    return torch.bmm(a, b) if bias is None else torch.baddbmm(bias.unsqueeze(1), a, b)


def _linears(net: torch.nn.Module) -> list[torch.nn.Linear]:
    return [m for m in net.modules() if isinstance(m, torch.nn.Linear)]


def _forward(params: list[torch.Tensor], x: torch.Tensor, noise: torch.Tensor | None = None,
             keep: list | None = None) -> torch.Tensor:
    """Stacked MLP ``params`` = [W0 (N, out, in), b0 (N, out), W1, b1, ...]: x (N, B, in) ->
    (N, B, A); ReLU after every hidden layer, ``noise`` (the dropout mask, already divided by
    1 - p) after the last one; ``keep`` collects the activations for :func:`_backward`."""
    ws, bs = params[0::2], params[1::2]
    h = x
    for i in range(len(ws) - 1):
        h = torch.relu(_bmm(h, ws[i].transpose(1, 2), bs[i]))
        if keep is not None:
            keep.append(h)
    if noise is not None:
        h = h * noise
    if keep is not None:
        keep.append(h)
    return _bmm(h, ws[-1].transpose(1, 2), bs[-1])


def _backward(ws: list[torch.Tensor], x: torch.Tensor, acts: list[torch.Tensor], noise: torch.Tensor | None,
              grad_out: torch.Tensor) -> list[torch.Tensor]:
    """Gradients [dW0, db0, dW1, db1, ...] of the stacked MLP, in autograd's operand order for
    ``nn.Linear`` (dW = g^T @ h, db = g.sum(rows), dh = g @ W), so they equal the per-run ones."""
    n_hidden = len(ws) - 1
    grads: list[torch.Tensor] = [None] * (2 * len(ws))  # type: ignore[list-item]
    g = grad_out
    for i in range(len(ws) - 1, -1, -1):
        inp = x if i == 0 else acts[i - 1] if i < n_hidden else acts[n_hidden]
        grads[2 * i] = _bmm(g.transpose(1, 2), inp)
        grads[2 * i + 1] = g.sum(1)
        if i == 0:
            break
        g = _bmm(g, ws[i])
        if i == n_hidden:  # through the dropout mask onto the last hidden activation
            if noise is not None:
                g = g * noise
            pre = acts[n_hidden - 1]
        else:
            pre = acts[i - 1]
        g = torch.ops.aten.threshold_backward(g, pre, 0)  # ReLU's backward, as autograd runs it
    return grads


@dataclass
class _Run:
    """One run of the group: its config, learner (init weights, checkpoint I/O), buffer, RNGs, recorder."""

    cfg: TrainConfig
    out: Path
    learner: Learner
    buffer: ReplayBuffer
    np_rng: np.random.Generator
    gen: torch.Generator  # the run's torch stream (the trainer's seeded global torch RNG)
    py_state: Any
    np_state: Any
    rec: RunRecorder
    counters: dict
    env: Any = None  # its Tb3NavVectorEnv in the LockstepEnvs
    obs: Any = None  # (1, D): the obs it acts on next (what an exact_resume checkpoint saves)

    @property
    def keras(self) -> bool:
        return self.cfg.robotis_compat.loss_outputs == "all"


class LockstepTrainer:
    """Trains a group of one-env runs together (see the module docstring).

    ``runs``: (config, run folder) pairs, folders prepared as for :class:`Trainer`
    (``prepare_run_folder``); ``resume``: per run (or one bool) whether to continue from its
    ``last.pt``. :meth:`run` returns each run's :meth:`RunRecorder.finish` summary, in order.
    """

    def __init__(self, runs: Sequence[tuple[TrainConfig, str | os.PathLike]], resume: bool | Sequence[bool] = False,
                 commands: Sequence[str | None] | None = None, log_every_s: float = 60.0) -> None:
        self.cfgs = [c for c, _ in runs]
        self.outs = [Path(o) for _, o in runs]
        check_group(self.cfgs, self.outs)
        n = len(self.cfgs)
        self.resume = [bool(resume)] * n if isinstance(resume, bool) else [bool(r) for r in resume]
        if len(self.resume) != n:
            raise LockstepError("lockstep group: one resume flag per run")
        self.commands = list(commands) if commands is not None else [None] * n
        self.log_every_s = log_every_s
        self._git_rev = git_revision()

    # ---- setup ------------------------------------------------------------------------------
    def _make_run(self, k: int, torch_state: torch.Tensor) -> _Run:
        cfg, out = self.cfgs[k], self.outs[k]
        contract = cfg.contract
        state_dim, num_actions = contract.state.state_dim, contract.actions.num_actions
        torch.set_rng_state(torch_state)  # init=torch draws from the process RNG, as a run alone at this point
        learner = Learner(cfg, state_dim, num_actions)
        buffer = ReplayBuffer(cfg.replay.buffer_size, state_dim, seed=cfg.seed + 1)
        np_rng = np.random.default_rng(cfg.seed)
        random.seed(cfg.seed)
        np.random.seed(cfg.seed % (2**32))
        torch.manual_seed(cfg.seed)
        rec = RunRecorder(cfg, out, contract, resume=self.resume[k], progress=False, command=self.commands[k],
                          git_revision=self._git_rev, log_every_s=self.log_every_s)
        counters = rec.open(learner, np_rng, buffer)  # resume: weights, counters and RNG states
        gen = torch.Generator()
        gen.set_state(torch.get_rng_state())
        return _Run(cfg, out, learner, buffer, np_rng, gen, random.getstate(), np.random.get_state(), rec, counters)

    def _stack(self, runs: list[_Run]) -> None:
        """Stacked weights, target weights and RMSprop square averages from the runs' learners."""
        def stack(get) -> list[torch.Tensor]:
            return [torch.stack([get(r)[i].detach() for r in runs]).contiguous() for i in range(self._n_params)]

        self._n_params = 2 * len(_linears(runs[0].learner.online))
        self.on = stack(lambda r: _flat(r.learner.online))
        self.tg = stack(lambda r: _flat(r.learner.target))
        self.sq = stack(lambda r: _square_avgs(r.learner))

    def _export(self, k: int, r: _Run) -> None:
        """Run k's current weights, optimiser state and RNG states into its learner and the
        process RNGs, so that its recorder writes the checkpoint the run alone would."""
        with torch.no_grad():
            for p, src in zip(_flat(r.learner.online), (t[k] for t in self.on)):
                p.copy_(src)
            for p, src in zip(_flat(r.learner.target), (t[k] for t in self.tg)):
                p.copy_(src)
        opt = r.learner.optimizer
        if r.learner.updates:
            for p, sq in zip(_flat(r.learner.online), (t[k] for t in self.sq)):
                opt.state[p] = {"step": torch.tensor(float(r.learner.updates)), "square_avg": sq.clone()}
        torch.set_rng_state(r.gen.get_state())
        random.setstate(r.py_state)
        np.random.set_state(r.np_state)

    # ---- the loop ---------------------------------------------------------------------------
    def run(self) -> list[dict[str, Any]]:
        """Train every run until its stop condition (or a signal); the runs' summaries."""
        from tb3nav.sim.multi import LockstepEnvs

        cfg0 = self.cfgs[0]
        torch.set_num_threads(cfg0.learner.torch_threads)
        entry = torch.get_rng_state()
        original = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        runs = [self._make_run(k, entry) for k in range(len(self.cfgs))]
        results: list[dict[str, Any] | None] = [None] * len(runs)
        order = list(range(len(runs)))  # active position -> run index
        self._stack(runs)
        envs = LockstepEnvs([r.cfg.sim for r in runs])
        obs = envs.reset([r.cfg.seed + 7919 * int(r.counters["resumes"]) for r in runs])
        for k, r in enumerate(runs):  # exact_resume: each run's env state and obs (put back on a resume)
            r.env, r.obs = envs.envs[k], obs[k:k + 1]
            saved = r.rec.attach_live(lambda r=r: r.obs, r.env.get_state, lambda s, k=k: envs.set_state(k, s))
            if saved is not None:
                obs[k] = saved[0]
                r.obs = obs[k:k + 1]
        for r in runs:
            r.rec.start(1)
        old = self._install_signals(runs)
        self._na = cfg0.contract.actions.num_actions
        self._dropout = float(cfg0.dropout)
        try:
            while order:
                stopped = [p for p, i in enumerate(order) if runs[i].rec.should_stop()]
                if stopped:
                    for p in stopped:
                        i = order[p]
                        self._export(p, runs[i])
                        runs[i].rec.close()
                        results[i] = runs[i].rec.finish()
                    keep = [p for p in range(len(order)) if p not in stopped]
                    order = [order[p] for p in keep]
                    if not order:
                        break
                    self._keep(keep)
                    envs.keep(keep)
                    obs = obs[keep]
                obs = self._step(runs, order, envs, obs)
        finally:
            for p, i in enumerate(order):  # an error: leave a consistent last.pt in every open run
                if results[i] is None:
                    self._export(p, runs[i])
                    runs[i].rec.close()
            if old:  # the recorders restored each other's handlers: put back the ones from before
                for s, h in original.items():
                    signal.signal(s, h)
        return results  # type: ignore[return-value]

    def _install_signals(self, runs: list[_Run]) -> dict:
        def on_signal(signum, frame) -> None:  # noqa: ARG001
            for r in runs:
                r.rec.stop_reason = signal.Signals(signum).name

        old = {}
        try:
            for s in (signal.SIGINT, signal.SIGTERM):
                old[s] = signal.signal(s, on_signal)
        except ValueError:  # not the main thread
            pass
        return old

    def _keep(self, keep: list[int]) -> None:
        idx = torch.tensor(keep, dtype=torch.long)
        self.on = [t.index_select(0, idx).contiguous() for t in self.on]
        self.tg = [t.index_select(0, idx).contiguous() for t in self.tg]
        self.sq = [t.index_select(0, idx).contiguous() for t in self.sq]

    def _step(self, runs: list[_Run], order: list[int], envs, obs: np.ndarray) -> np.ndarray:
        """One env step of every active run, its TD updates and target syncs (Trainer.run's body)."""
        act_runs = [runs[i] for i in order]
        n = len(act_runs)
        eps = [epsilon_at(r.cfg, int(r.counters["episodes"]), int(r.counters["env_steps"])) for r in act_runs]
        online_targets = [bootstrap_from_online(robotis_global_step(r.counters["env_steps"], r.counters["episodes"]),
                                                r.cfg.robotis_compat.online_bootstrap_steps) for r in act_runs]
        with torch.no_grad():
            q = _forward(self.on, torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32)).unsqueeze(1)).squeeze(1).numpy()
        actions = np.empty(n, dtype=np.int64)
        for p, r in enumerate(act_runs):
            explore = r.np_rng.random(1) < eps[p]
            actions[p] = np.where(explore, r.np_rng.integers(0, self._na, size=1), q[p:p + 1].argmax(axis=1))[0]
        next_obs, reward, terminated, truncated, outcome, final, path = envs.step(actions)
        done = terminated | truncated
        for p, r in enumerate(act_runs):
            cfg = r.cfg
            goal_ends = cfg.learner.goal_is_terminal and outcome[p] == OUTCOME_GOAL
            lt = bool(terminated[p] or goal_ends)
            r.buffer.add_one(obs[p], actions[p], reward[p] * cfg.learner.reward_scale, final[p] if done[p] else next_obs[p],
                             lt, bool(truncated[p]) and not lt)
            r.obs = next_obs[p:p + 1]
            info = {"path_length": path[p:p + 1]} if done[p] else {}
            r.rec.record_step(eps[p], q[p:p + 1], reward[p:p + 1], outcome[p:p + 1], done[p:p + 1], info)
        ready = [p for p, r in enumerate(act_runs)
                 if len(r.buffer) >= max(r.cfg.replay.train_start, r.cfg.learner.batch_size)]
        if ready:
            for _ in range(self.cfgs[0].learner.updates_per_step):
                self._update(act_runs, ready, online_targets)
            for p in ready:
                act_runs[p].counters["updates"] = act_runs[p].learner.updates
        sync = [p for p, r in enumerate(act_runs) if r.cfg.robotis_compat.target_sync == "episode" and done[p]]
        if sync:
            self._sync(sync)
        for p, r in enumerate(act_runs):
            cfg = r.cfg
            every = cfg.bookkeeping.checkpoint_every
            if every and r.counters["episodes"] - r.rec.last_ckpt_ep >= every:
                self._export(p, r)  # tick writes last.pt now
            r.rec.tick(eps[p])
        return next_obs

    def _sync(self, pos: list[int]) -> None:
        idx = torch.tensor(pos, dtype=torch.long)
        for t_on, t_tg in zip(self.on, self.tg):
            t_tg.index_copy_(0, idx, t_on.index_select(0, idx))

    # ---- the TD update ----------------------------------------------------------------------
    def _update(self, act_runs: list[_Run], ready: list[int], online_targets: list[bool]) -> None:
        """One TD update of every run in ``ready`` (positions), as ``Learner.update``: the TD
        target from s', then the run's rows (taken action, or ROBOTIS's Keras rows) fitted in
        its batches; batches of equal size of different runs are one stacked step."""
        cfg0 = self.cfgs[0]
        bsz, gamma = cfg0.learner.batch_size, cfg0.learner.gamma
        runs = [act_runs[p] for p in ready]
        m = len(runs)
        sd = runs[0].buffer.obs_dim
        obs = np.empty((m, bsz, sd), dtype=np.float32)
        nxt = np.empty((m, bsz, sd), dtype=np.float32)
        act = np.empty((m, bsz), dtype=np.int64)
        rew = np.empty((m, bsz), dtype=np.float32)
        term = np.empty((m, bsz), dtype=np.float32)
        for j, r in enumerate(runs):  # each run's own sampler
            b = r.buffer.sample(bsz)
            obs[j], nxt[j], act[j], rew[j], term[j] = b["obs"], b["next_obs"], b["action"], b["reward"], b["terminated"]
        sel = torch.tensor(ready, dtype=torch.long)
        full = m == len(act_runs)
        on = self.on if full else [t.index_select(0, sel) for t in self.on]
        tg = self.tg if full else [t.index_select(0, sel) for t in self.tg]
        o_t, n_t, a_t = torch.from_numpy(obs), torch.from_numpy(nxt), torch.from_numpy(act)
        r_t, d_t = torch.from_numpy(rew), torch.from_numpy(term)
        keras = any(r.keras for r in runs)
        with torch.no_grad():  # the TD target (targets.td_target), dropout off
            if keras:  # the online net on s' and (Keras's predict) on s in one pass: rows are independent
                both = _forward(on, torch.cat([n_t, o_t], dim=1))
                q_on, q_pred = both[:, :bsz], both[:, bsz:]
            else:
                q_on, q_pred = _forward(on, n_t), None
            q_tg = _forward(tg, n_t)
            boot = torch.tensor([online_targets[p] for p in ready]).view(m, 1, 1)
            q_t = torch.where(boot, q_on, q_tg)
            is_dbl = torch.tensor([r.cfg.target == "double" for r in runs]).view(m, 1)
            y = torch.where(is_dbl, double_dqn_target(r_t, d_t, q_on, q_t, gamma), dqn_target(r_t, d_t, q_t, gamma))
        # each run's rows and their batches (the learner's keras_rows / keras_fit_batches)
        rows: list[tuple[torch.Tensor, torch.Tensor | None, list[torch.Tensor | None]]] = []
        for j, r in enumerate(runs):
            if not r.keras:
                rows.append((o_t[j], None, [None]))
                continue
            x, tgt = keras_rows(o_t[j], a_t[j], y[j], q_pred[j], n_t[j], r_t[j], d_t[j], r.cfg.robotis_compat.terminal_rows)
            parts = (keras_fit_batches(len(x), bsz, r.gen) if r.cfg.robotis_compat.keras_batches
                     else [torch.arange(len(x))])
            rows.append((x, tgt, list(parts)))
        # the fits: part i of every run that has one, stacked by batch size
        for i in range(max(len(p) for _, _, p in rows)):
            by_size: dict[int, list[int]] = {}
            for j, (x, _, parts) in enumerate(rows):
                if i < len(parts):
                    size = len(x) if parts[i] is None else len(parts[i])
                    by_size.setdefault(size, []).append(j)
            for size, js in by_size.items():
                self._fit([ready[j] for j in js], [runs[j] for j in js], [rows[j] for j in js], i, size,
                          a_t, y, js, len(act_runs))

    def _fit(self, pos: list[int], runs: list[_Run], rows, part: int, size: int, a_t, y, js, n_active: int) -> None:
        """One optimiser step of the runs at ``pos`` on their ``part``-th batch (``size`` rows each)."""
        c = len(pos)
        full = c == n_active
        sel = torch.tensor(pos, dtype=torch.long)
        on = self.on if full else [t.index_select(0, sel) for t in self.on]
        xs = []
        for (x, tgt, parts) in rows:
            idx = parts[part]
            xs.append(x if idx is None else x[idx])
        x_b = torch.stack(xs)
        noise = None
        if self._dropout > 0:  # the mask nn.Dropout draws (bernoulli(1 - p) / (1 - p)), per run stream
            hw = on[-2].shape[2]  # the last hidden width
            noise = torch.empty((c, size, hw))
            for k, r in enumerate(runs):
                noise[k].bernoulli_(1.0 - self._dropout, generator=r.gen)
            noise.div_(1.0 - self._dropout)
        acts: list[torch.Tensor] = []
        with torch.no_grad():
            out = _forward(on, x_b, noise, acts)
            is_keras = [tgt is not None for _, tgt, _ in rows]
            grad = None
            if any(is_keras):  # Keras MSE over all outputs: 2 / (rows * A) * (out - Y)
                t_b = torch.stack([(tgt if parts[part] is None else tgt[parts[part]]) if tgt is not None else out[k]
                                   for k, (_, tgt, parts) in enumerate(rows)])
                grad = (2.0 / (size * out.shape[2])) * (out - t_b)
            if not all(is_keras):  # MSE on Q(s, a): 2 / B * (q - y) at the taken actions (gather's backward)
                jt = torch.tensor(js, dtype=torch.long)
                a_sel = a_t.index_select(0, jt).unsqueeze(2)
                qa = out.gather(2, a_sel).squeeze(2)
                g_t = torch.zeros_like(out).scatter_add_(2, a_sel, ((2.0 / size) * (qa - y.index_select(0, jt))).unsqueeze(2))
                grad = g_t if grad is None else torch.where(torch.tensor(is_keras).view(-1, 1, 1), grad, g_t)
            grads = _backward(on[0::2], x_b, acts, noise, grad)
            cfg0 = self.cfgs[0]
            sq = self.sq if full else [t.index_select(0, sel) for t in self.sq]
            for p_, s_, g_ in zip(on, sq, grads):  # torch.optim.RMSprop (single-tensor, no momentum)
                s_.mul_(cfg0.learner.rms_alpha).addcmul_(g_, g_, value=1 - cfg0.learner.rms_alpha)
                avg = s_.sqrt().add_(cfg0.learner.opt_eps)
                p_.addcdiv_(g_, avg, value=-cfg0.learner.lr)
            if not full:
                for t, src in zip(self.on, on):
                    t.index_copy_(0, sel, src)
                for t, src in zip(self.sq, sq):
                    t.index_copy_(0, sel, src)
        sync = []
        for k, r in enumerate(runs):
            r.learner.updates += 1
            if r.cfg.robotis_compat.target_sync == "updates" and r.learner.updates % r.cfg.learner.target_update == 0:
                sync.append(pos[k])
        if sync:
            self._sync(sync)


def _flat(net: torch.nn.Module) -> list[torch.Tensor]:
    """[W0, b0, W1, b1, ...] of a QNetwork (its parameters() order)."""
    out: list[torch.Tensor] = []
    for m in _linears(net):
        out += [m.weight, m.bias]
    return out


def _square_avgs(learner: Learner) -> list[torch.Tensor]:
    """The RMSprop square averages of a learner's parameters (zeros before its first step)."""
    st = learner.optimizer.state
    return [st[p]["square_avg"] if p in st and "square_avg" in st[p] else torch.zeros_like(p)
            for p in _flat(learner.online)]
