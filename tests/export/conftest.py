"""Shared helpers for the export tests: a checkpoint in the training layout, and one export."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from tb3nav.core.contract import PolicyContract
from tb3nav.training.checkpoint import save_checkpoint
from tb3nav.training.network import NetworkConfig, QNetwork


def make_checkpoint(path: Path, *, seed: int = 0, contract: PolicyContract | None = None,
                    network: NetworkConfig | None = None, stage: int = 1, scale: float = 1.0) -> QNetwork:
    """Save a tb3nav-ckpt-v1 checkpoint of a random QNetwork; returns the network (eval)."""
    contract = contract or PolicyContract()
    network = network or NetworkConfig()
    torch.manual_seed(seed)
    net = QNetwork(contract.state.state_dim, contract.actions.num_actions, network)
    with torch.no_grad():  # trained nets have larger Q-values than a fresh init
        for p in net.parameters():
            p.mul_(scale)
    save_checkpoint(path, {
        "model": net.state_dict(),
        "target_model": net.state_dict(),
        "network": network.to_dict(),
        "state_dim": contract.state.state_dim,
        "num_actions": contract.actions.num_actions,
        "contract": contract.to_json(),
        "config": json.dumps({"preset": "test", "seed": seed, "stage": stage}),
        "stage": stage,
        "counters": {"global_step": 1234, "episodes": 56, "epsilon": 0.05},
    })
    return net.eval()


@pytest.fixture(scope="session")
def exported(tmp_path_factory):
    """(checkpoint path, onnx path, torch net, CLI stdout) of one export through the CLI."""
    import contextlib
    import io

    from tb3nav.cli import main

    folder = tmp_path_factory.mktemp("export")
    ckpt = folder / "stage1.pt"
    net = make_checkpoint(ckpt, seed=3, scale=4.0)
    (folder / "stage1.eval.json").write_text(json.dumps({"success_rate": 0.99, "stage": 1, "episodes": 200}))
    out = folder / "stage1.onnx"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["export", str(ckpt), "-o", str(out)])
    assert rc == 0, buf.getvalue()
    return ckpt, out, net, buf.getvalue()


@pytest.fixture(scope="session")
def make_ckpt():
    """The :func:`make_checkpoint` helper (conftest is not importable under importlib mode)."""
    return make_checkpoint
