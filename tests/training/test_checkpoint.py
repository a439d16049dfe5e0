"""Checkpoint save/load: layout, atomicity, corrupt files, disk-full faults."""

from __future__ import annotations

import errno
import json

import pytest
import torch

from tb3nav.core.contract import PolicyContract, StateSpec
from tb3nav.training import checkpoint as ck
from tb3nav.training.network import NetworkConfig, QNetwork


def _ckpt(contract: PolicyContract | None = None, hidden=(16, 16)) -> dict:
    contract = contract or PolicyContract()
    cfg = NetworkConfig(hidden=hidden, dropout=0.0)
    net = QNetwork(contract.state.state_dim, contract.actions.num_actions, cfg)
    return {
        "format": ck.CKPT_FORMAT,
        "model": net.state_dict(),
        "target_model": net.state_dict(),
        "network": cfg.to_dict(),
        "state_dim": contract.state.state_dim,
        "num_actions": contract.actions.num_actions,
        "contract": contract.to_json(),
        "config": json.dumps({"stage": 1}),
        "stage": 1,
        "counters": {"global_step": 7, "episodes": 2, "epsilon": 0.5},
        "rng": {"torch": torch.get_rng_state()},
    }


def test_roundtrip_and_load_qnetwork(tmp_path):
    contract = PolicyContract(state=StateSpec(reduction="nearest"))
    d = _ckpt(contract)
    p = tmp_path / "a.pt"
    ck.save_checkpoint(p, d)
    # The raw file loads with weights_only=True (the exporter's requirement).
    raw = torch.load(p, weights_only=True)
    assert raw["format"] == "tb3nav-ckpt-v1"
    net, c, loaded = ck.load_qnetwork(p)
    assert c == contract
    assert not net.training
    assert loaded["counters"]["global_step"] == 7
    x = torch.randn(3, contract.state.state_dim)
    ref = QNetwork(26, 5, NetworkConfig(hidden=(16, 16), dropout=0.0))
    ref.load_state_dict(d["model"])
    ref.eval()
    assert torch.allclose(net(x), ref(x))
    assert [f.name for f in tmp_path.iterdir()] == ["a.pt"]  # no temp files left


def test_corrupt_and_wrong_files_name_the_file(tmp_path):
    p = tmp_path / "torn.pt"
    ck.save_checkpoint(p, _ckpt())
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ck.CheckpointError, match="torn.pt"):
        ck.load_checkpoint(p)
    with pytest.raises(ck.CheckpointError, match="no such file"):
        ck.load_checkpoint(tmp_path / "missing.pt")
    q = tmp_path / "other.pt"
    torch.save({"format": "something-else"}, q)
    with pytest.raises(ck.CheckpointError, match="other.pt.*format"):
        ck.load_checkpoint(q)
    bad = _ckpt()
    bad["state_dim"] = 30
    ck.save_checkpoint(tmp_path / "dim.pt", bad)
    with pytest.raises(ck.CheckpointError, match="state_dim"):
        ck.load_qnetwork(tmp_path / "dim.pt")


def test_disk_full_keeps_previous_checkpoint(tmp_path, monkeypatch):
    p = tmp_path / "last.pt"
    ck.save_checkpoint(p, _ckpt())
    before = p.read_bytes()

    def full(obj, f):
        f.write(b"partial bytes")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(ck.torch, "save", full)
    with pytest.raises(ck.CheckpointWriteError, match="last.pt.*No space left") as info:
        ck.save_checkpoint(p, _ckpt())
    assert info.value.errno == errno.ENOSPC
    assert p.read_bytes() == before
    assert sorted(f.name for f in tmp_path.iterdir()) == ["last.pt"]


def test_average_checkpoints_is_the_weight_mean_and_checks_compatibility(tmp_path):
    torch.manual_seed(0)
    paths = []
    for i in range(3):
        p = tmp_path / f"c{i}.pt"
        ck.save_checkpoint(p, _ckpt())
        paths.append(p)
    avg = ck.average_checkpoints(paths)
    parts = [ck.load_checkpoint(p)["model"] for p in paths]
    for k, v in avg["model"].items():
        assert torch.allclose(v, sum(m[k] for m in parts) / 3, atol=1e-7)
    assert avg["averaged_from"] == ["c0.pt", "c1.pt", "c2.pt"] and "optimizer" not in avg
    out = tmp_path / "avg.pt"
    ck.save_checkpoint(out, avg)
    net, contract, _ = ck.load_qnetwork(out)  # loads like any checkpoint
    assert contract == PolicyContract()
    other = tmp_path / "wide.pt"
    ck.save_checkpoint(other, _ckpt(hidden=(8, 8)))
    with pytest.raises(ck.CheckpointError, match="different"):
        ck.average_checkpoints([paths[0], other])
    with pytest.raises(ck.CheckpointError, match="no checkpoints"):
        ck.average_checkpoints([])
