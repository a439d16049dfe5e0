"""The exported model behaves like its checkpoint in the simulator: parity on recorded states,
and `tb3nav eval` of the .onnx gives the same numbers as of the .pt on the same scenarios."""

from __future__ import annotations

import contextlib
import io
import json

import numpy as np
import pytest

from tb3nav.cli import main
from tb3nav.export.parity import recorded_sim_states, torch_q_values
from tb3nav.core.contract import PolicyContract, StateSpec
from tb3nav.core.policy_protocol import Policy
from tb3nav.runtime.policy import OnnxPolicy
from tb3nav.training.evaluate import OnnxPolicyAdapter, TorchPolicy, load_policy
from tb3nav.training.rollout import run_set
from tb3nav.training.worldsets import stage_set

# numbers of `tb3nav eval` that must be identical for the checkpoint and its ONNX export
EVAL_KEYS = ("sets", "episodes", "seed", "config", "set_kind")


def test_export_parity_includes_simulator_states(exported):
    _, out, _, stdout = exported
    parity = json.loads(OnnxPolicy.load(out).metadata["tb3nav.parity"])
    assert parity["n_sim"] == 2000 and parity["n_random"] == 10_000
    assert "recorded from stage 1 with a random policy" in parity["sim_states"]
    assert "2000 from the sim" in stdout


@pytest.mark.parametrize("stage", [1, 4])
def test_recorded_states_follow_the_contract_and_match(exported, stage):
    _, out, net, _ = exported
    spec = StateSpec(reduction="nearest")
    x = recorded_sim_states(PolicyContract(state=spec), 600, seed=5, stage=stage)
    b = spec.num_beams
    assert x.shape == (600, spec.state_dim) and x.dtype == np.float32
    assert np.isfinite(x).all()
    assert x[:, :b].min() >= 0 and x[:, :b].max() <= spec.max_range_m
    assert 0 <= x[:, b].min() and x[:, b].max() <= spec.goal_distance_clip_m
    assert np.abs(x[:, b + 1]).max() <= np.pi + 1e-6
    assert len(np.unique(x, axis=0)) > 500  # the random policy moves: states differ
    policy = OnnxPolicy.load(out)
    q_t = torch_q_values(net, x)
    q_o, a_o = policy.run_all(x)
    assert np.abs(q_o - q_t).max() <= 1e-5
    np.testing.assert_array_equal(a_o, q_t.argmax(1))


def test_one_loader_and_the_torch_policy_acts_as_the_runtime_policy(exported):
    """``load_policy`` picks by suffix; ``TorchPolicy.act`` (the runtime bench's torch variant)
    is the greedy action of one state, equal to its batch form and to the exported model's."""
    ckpt, out, _, _ = exported
    pt, onnx = load_policy(ckpt), load_policy(out)
    assert isinstance(pt, TorchPolicy) and isinstance(onnx, OnnxPolicyAdapter)
    assert isinstance(pt, Policy) and pt.contract == onnx.contract
    x = np.random.default_rng(3).uniform(-4.0, 4.0, (300, pt.contract.state.state_dim)).astype(np.float32)
    q = pt.q_values(x)
    assert (np.sort(q, axis=1)[:, -1] - np.sort(q, axis=1)[:, -2]).min() > 1e-4  # no ties: argmax is defined
    one = np.array([pt.act(s) for s in x])
    np.testing.assert_array_equal(one, pt.act_batch(x))
    np.testing.assert_array_equal(one, onnx.act_batch(x))
    assert len(np.unique(one)) > 1  # the states ask for different actions


def test_eval_onnx_equals_checkpoint_per_episode(exported):
    ckpt, out, _, _ = exported
    pt, onnx = load_policy(ckpt), load_policy(out)
    ws = stage_set(1, 24, 3, pt.contract)
    r_pt, r_onnx = run_set(pt, ws), run_set(onnx, ws)
    assert r_onnx.episodes == r_pt.episodes
    assert r_onnx.summary == r_pt.summary


def test_tb3nav_eval_cli_gives_the_same_numbers(exported, tmp_path):
    ckpt, out, _, _ = exported
    results = {}
    for name, model in (("pt", ckpt), ("onnx", out)):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = main(["eval", str(model), "--stage", "1", "--episodes", "24", "--json", str(tmp_path / f"{name}.json")])
        assert rc == 0, buf.getvalue()
        results[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert results["onnx"]["policies"]["model"]["model_format"] == "onnx"
    assert results["pt"]["policies"]["model"]["model_format"] == "checkpoint"
    for key in EVAL_KEYS:
        assert results["onnx"][key] == results["pt"][key], key
