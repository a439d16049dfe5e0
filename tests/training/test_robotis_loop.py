"""The ``paper`` preset against the ROBOTIS ROS 1 loop (REFERENCE.md section 7).

Pure target/row logic of ``training/targets.py`` and the trainer's use of it on the toy env:
target synced at every episode end (never every ``target_update``), online-net targets while
ROBOTIS's global_step <= 2000, Keras MSE over all outputs with the terminal rows.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from tb3nav.training import trainer as trainer_mod
from tb3nav.training.train_config import ConfigError, flat_dict, make_config, parse_set
from tb3nav.training.network import QNetwork, lecun_uniform_
from tb3nav.training.targets import (bootstrap_from_online, keras_fit_batches, keras_rows, robotis_global_step)
from tb3nav.training.trainer import Learner, Trainer, prepare_run_folder


def test_paper_preset_is_the_robotis_loop_and_v0_is_kept():
    p = make_config("paper", {"stage": 1})
    assert (*dataclasses.astuple(p.robotis_compat),
            p.sim.max_steps) == ("episode", 2000, "all", True, True, "lecun_uniform", 501)
    v0 = make_config("paper_v0", {"stage": 1})
    assert (*dataclasses.astuple(v0.robotis_compat),
            v0.sim.max_steps, v0.learner.target_update) == ("updates", 0, "taken", False, False, "torch", 500, 2000)
    # Everything else is Table IV in both.
    same = {k.split(".")[-1] for k, v in flat_dict(v0).items() if flat_dict(p)[k] == v}
    assert {"gamma", "lr", "batch_size", "train_start", "buffer_size", "epsilon_decay", "hidden", "dropout"} <= same
    # Each deviation is a --set switch.
    back = make_config("paper", {"stage": 1}, parse_set(["target_sync=updates", "online_bootstrap_steps=0",
                                                          "loss_outputs=taken", "terminal_rows=false",
                                                          "keras_batches=false", "init=torch", "max_steps=500"]))
    assert {k: v for k, v in back.to_dict().items() if k != "preset"} == \
        {k: v for k, v in v0.to_dict().items() if k != "preset"}


@pytest.mark.parametrize("item,match", [
    ("target_sync=often", "target_sync"), ("loss_outputs=some", "loss_outputs"), ("init=xavier", "init"),
    ("online_bootstrap_steps=-1", "online_bootstrap_steps"),
])
def test_bad_switch_values_are_refused(item, match):
    with pytest.raises(ConfigError, match=match):
        make_config("paper", {"stage": 1}, parse_set([item]))


def test_terminal_rows_need_all_outputs():
    with pytest.raises(ConfigError, match="loss_outputs=all"):
        make_config("paper_v0", {"stage": 1}, parse_set(["terminal_rows=true"]))


def test_global_step_and_online_bootstrap():
    # 3 finished episodes of 10 steps each: ROBOTIS counted 9 per episode.
    assert robotis_global_step(30, 3) == 27
    assert bootstrap_from_online(0, 2000) and bootstrap_from_online(2000, 2000)
    assert not bootstrap_from_online(2001, 2000)
    assert not bootstrap_from_online(0, 0)  # 0 = off: the target net from the first step


def test_keras_rows_keep_own_predictions_and_add_terminal_rows():
    g = torch.Generator().manual_seed(0)
    obs, nxt = torch.rand(4, 3, generator=g), torch.rand(4, 3, generator=g)
    q_pred = torch.rand(4, 5, generator=g)
    act = torch.tensor([0, 4, 2, 2])
    y = torch.tensor([10.0, 20.0, 30.0, 40.0])
    rew = torch.tensor([1.0, -200.0, 3.0, 200.0])
    term = torch.tensor([0.0, 1.0, 0.0, 1.0])
    x, target = keras_rows(obs, act, y, q_pred, nxt, rew, term, terminal_rows=True)
    assert x.shape == (6, 3) and target.shape == (6, 5)
    for i in range(4):
        expect = q_pred[i].clone()
        expect[act[i]] = y[i]
        assert torch.equal(target[i], expect)
    assert torch.equal(x[4], nxt[1]) and torch.equal(target[4], torch.full((5,), -200.0))
    assert torch.equal(x[5], nxt[3]) and torch.equal(target[5], torch.full((5,), 200.0))
    x2, t2 = keras_rows(obs, act, y, q_pred, nxt, rew, term, terminal_rows=False)
    assert x2.shape == (4, 3) and torch.equal(t2, target[:4])
    # The MSE over all outputs at the (dropout-free) prediction moves only the taken output.
    pred = q_pred.clone().requires_grad_(True)
    torch.nn.functional.mse_loss(pred, t2).backward()
    grad = pred.grad
    mask = torch.zeros_like(grad, dtype=torch.bool)
    mask[torch.arange(4), act] = True
    assert torch.all(grad[~mask] == 0) and torch.all(grad[mask] != 0)
    # ... with 1/A of the taken-action-only MSE's gradient (Keras averages over the 5 outputs).
    taken = q_pred.gather(1, act[:, None]).squeeze(1).clone().requires_grad_(True)
    torch.nn.functional.mse_loss(taken, y).backward()
    assert torch.allclose(grad[mask], taken.grad / 5)


def test_keras_fit_batches_cover_every_row_once():
    parts = keras_fit_batches(70, 64, torch.Generator().manual_seed(1))
    assert [len(p) for p in parts] == [64, 6]
    assert sorted(torch.cat(parts).tolist()) == list(range(70))
    assert [len(p) for p in keras_fit_batches(64, 64)] == [64]


def test_lecun_uniform_bounds_zero_bias_and_seed():
    net = lecun_uniform_(QNetwork(26, 5), torch.Generator().manual_seed(3))
    linears = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
    for m in linears:
        limit = math.sqrt(3.0 / m.in_features)
        assert m.weight.abs().max() <= limit and m.weight.abs().max() > 0.9 * limit
        assert torch.all(m.bias == 0)
    again = lecun_uniform_(QNetwork(26, 5), torch.Generator().manual_seed(3))
    assert torch.equal(linears[0].weight, again.net[0].weight)
    other = lecun_uniform_(QNetwork(26, 5), torch.Generator().manual_seed(4))
    assert not torch.equal(linears[0].weight, other.net[0].weight)


def _batch(n: int, n_term: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    term = np.zeros(n, dtype=np.float32)
    term[:n_term] = 1.0
    return {"obs": rng.random((n, 26), dtype=np.float32), "next_obs": rng.random((n, 26), dtype=np.float32),
            "action": rng.integers(0, 5, n).astype(np.int64), "reward": rng.random(n, dtype=np.float32),
            "terminated": term}


def test_learner_keras_fit_steps_and_online_targets():
    cfg = make_config("paper", {"stage": 1})
    learner = Learner(cfg, 26, 5)
    learner.update(_batch(64, 0))
    assert learner.updates == 1  # 64 rows: one Keras batch
    learner.update(_batch(64, 6))
    assert learner.updates == 3  # 70 rows: batches of 64 and 6
    # Online targets ignore the target net entirely: a wildly wrong target net changes nothing.
    torch.manual_seed(0)
    a = Learner(cfg, 26, 5)
    with torch.no_grad():
        a.target.net[-1].bias.fill_(1e6)
    b = Learner(cfg, 26, 5)
    b.online.load_state_dict(a.online.state_dict())
    torch.manual_seed(1)
    la = a.update(_batch(64, 0), online_targets=True)
    torch.manual_seed(1)
    lb = b.update(_batch(64, 0), online_targets=True)
    assert la == pytest.approx(lb) and la < 1e3
    torch.manual_seed(1)
    assert a.update(_batch(64, 0), online_targets=False) > 1e9  # the target net is used after the first steps


def test_trainer_syncs_at_episode_ends_and_bootstraps_online_first(tmp_path, toy_env_factory, monkeypatch):
    """The real loop on the toy env: sync exactly once per finished episode, never every
    target_update; online-net targets exactly while global_step <= online_bootstrap_steps."""
    log = {"syncs": [], "updates": [], "dones": [], "steps": 0}

    def env_factory(cfg):
        env = toy_env_factory(cfg)
        step = env.step

        def counted(actions):
            out = step(actions)
            log["steps"] += 1
            if out[2][0] or out[3][0]:
                log["dones"].append(log["steps"])
            return out

        env.step = counted
        return env

    real_sync, real_update = Learner.sync_target, Learner.update

    def sync(self):
        log["syncs"].append(log["steps"])
        real_sync(self)

    def update(self, batch, online_targets=False):
        log["updates"].append((log["steps"], online_targets, len(log["dones"])))
        return real_update(self, batch, online_targets)

    monkeypatch.setattr(trainer_mod.Learner, "sync_target", sync)
    monkeypatch.setattr(trainer_mod.Learner, "update", update)
    cfg = make_config("paper", {"stage": 1, "target": "dqn"},
                      parse_set(["episodes=0", "total_steps=600", "online_bootstrap_steps=150", "target_update=50",
                                 "tensorboard=false", "hidden=16,16"]))
    out = tmp_path / "run"
    prepare_run_folder(out, resume=False, force=False)
    Trainer(cfg, out, env_factory=env_factory, progress=False).run()
    assert len(log["dones"]) >= 5
    assert log["syncs"] == log["dones"]  # once per episode end, nothing at multiples of 50 updates
    assert log["updates"] and log["updates"][0][0] == cfg.replay.train_start
    for step, online, episodes_done in log["updates"]:
        # before the step `step`: step - 1 env steps, of which the finished episodes' last ones don't count
        finished_before = sum(d < step for d in log["dones"])
        assert online == (robotis_global_step(step - 1, finished_before) <= 150)
    assert any(o for _, o, _ in log["updates"]) and not all(o for _, o, _ in log["updates"])
