"""Dueling heads (``dueling``): Q = V + A - mean(A); a warm start from a plain network keeps
its Q; a dueling checkpoint exports to ONNX and runs in the runtime; lockstep refuses it."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import tb3nav.training.checkpoint as ck
from tb3nav.training.train_config import make_config, parse_set
from tb3nav.training.network import NetworkConfig, QNetwork
from tb3nav.training.trainer import Trainer, prepare_run_folder

TINY = ["num_envs=4", "minutes=0", "episodes=0", "batch_size=32", "hidden=32,32", "tensorboard=false",
        "checkpoint_every=0", "on_goal=reset"]


def _cfg(*extra: str):
    return make_config("fast", {"stage": 1}, parse_set(TINY + list(extra)))


def test_the_heads_are_value_plus_centred_advantage():
    torch.manual_seed(0)
    net = QNetwork(6, 5, NetworkConfig(hidden=(16, 8), dropout=0.0, dueling=True))
    x = torch.randn(10, 6)
    with torch.no_grad():
        h = net.net[:-1](x)
        a, v = net.net[-1](h), net.value(h)
        q = net(x)
    assert torch.allclose(q, v + a - a.mean(dim=1, keepdim=True), atol=1e-6)
    assert torch.allclose(q.mean(dim=1, keepdim=True), v, atol=1e-6)  # V is the mean of Q over actions
    # a plain network has no value head and the same output as its Sequential
    plain = QNetwork(6, 5, NetworkConfig(hidden=(16, 8), dropout=0.0))
    assert plain.value is None and torch.equal(plain(x), plain.net(x))


@pytest.mark.parametrize("pool", [(), ((0, 1), (2, 3), (4, 5))])
def test_dueling_from_a_plain_network_keeps_its_q(pool):
    torch.manual_seed(1)
    cfg = NetworkConfig(hidden=(16, 16), dropout=0.0, pool_groups=pool)
    plain = QNetwork(6, 5, cfg)
    for p in plain.parameters():
        torch.nn.init.normal_(p)  # the pooled net's whole-state layer too: nothing at zero
    duel = QNetwork(6, 5, NetworkConfig(hidden=(16, 16), dropout=0.0, pool_groups=pool, dueling=True))
    duel.dueling_from(plain)
    x = torch.randn(64, 6)
    with torch.no_grad():
        want, got = plain(x), duel(x)
    assert torch.allclose(got, want, atol=1e-5 * float(want.abs().max()), rtol=0)
    assert not torch.allclose(duel.value.weight, torch.zeros_like(duel.value.weight))
    with pytest.raises(ValueError, match="dueling_from"):
        duel.dueling_from(QNetwork(6, 5, NetworkConfig(hidden=(8, 8), dropout=0.0, pool_groups=pool)))


def test_init_from_a_plain_run_starts_dueling_with_its_q_and_exports(tmp_path, toy_env_factory):
    from tb3nav.export.exporter import export_checkpoint
    from tb3nav.runtime.policy import OnnxPolicy

    src = tmp_path / "plain"
    prepare_run_folder(src, resume=False, force=False)
    Trainer(_cfg("total_steps=400", "train_start=100"), src, env_factory=toy_env_factory, progress=False).run()
    out = tmp_path / "duel"
    prepare_run_folder(out, resume=False, force=False)
    # train_start above the run: no update, so final.pt holds the warm start itself
    Trainer(_cfg("dueling=true", f"init_from={src / 'final.pt'}", "total_steps=40", "train_start=100000"), out,
            env_factory=toy_env_factory, progress=False).run()
    plain, contract, _ = ck.load_qnetwork(src / "final.pt")
    duel, _, ckpt = ck.load_qnetwork(out / "final.pt")
    assert ckpt["network"]["dueling"] is True and duel.value is not None
    x = torch.rand(50, contract.state.state_dim)
    with torch.no_grad():
        want, got = plain(x), duel(x)
    assert torch.allclose(got, want, atol=1e-5 * float(want.abs().max()), rtol=0)
    export_checkpoint(out / "final.pt", tmp_path / "duel.onnx", n_sim=0, log=lambda *a: None)
    q = OnnxPolicy.load(tmp_path / "duel.onnx").q_values(x.numpy())
    np.testing.assert_allclose(q, got.numpy(), atol=1e-5 * float(got.abs().max()), rtol=0)


def test_lockstep_refuses_dueling(tmp_path):
    from tb3nav.training.lockstep import LockstepError, check_group

    with pytest.raises(LockstepError, match="dueling"):
        check_group([make_config("paper", parse_set(["dueling=true"]))], [tmp_path / "a"])
