"""tb3nav export: graph, metadata, parity (and its failure), atomic output, eval embedding."""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import stat
from datetime import datetime
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from tb3nav.cli import main
from tb3nav.export import graph as graph_mod
from tb3nav.export.exporter import ExportError, export_checkpoint
from tb3nav.export.parity import MAX_ABS_DQ, compare, q_tolerance, random_states, torch_q_values
from tb3nav.core.contract import ActionSpec, PolicyContract, StateSpec
from tb3nav.runtime.policy import OnnxPolicy
from tb3nav.training.network import NetworkConfig


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


# ---- the graph --------------------------------------------------------------------------
def test_model_passes_full_check_with_named_io_and_dynamic_batch(exported):
    _, out, _, stdout = exported
    model = onnx.load(str(out))
    onnx.checker.check_model(model, full_check=True)
    assert {o.domain or "ai.onnx": o.version for o in model.opset_import}["ai.onnx"] == graph_mod.DEFAULT_OPSET
    (inp,) = model.graph.input
    assert inp.name == "state"
    assert inp.type.tensor_type.elem_type == onnx.TensorProto.FLOAT
    dims = inp.type.tensor_type.shape.dim
    assert dims[0].dim_param and not dims[0].dim_value  # dynamic batch
    assert dims[1].dim_value == 26
    outs = {o.name: o.type.tensor_type for o in model.graph.output}
    assert set(outs) == {"q_values", "action"}
    assert outs["q_values"].elem_type == onnx.TensorProto.FLOAT
    assert outs["q_values"].shape.dim[1].dim_value == 5
    assert outs["action"].elem_type == onnx.TensorProto.INT64
    ops = [n.op_type for n in model.graph.node]
    assert "ArgMax" in ops and "Dropout" not in ops
    assert not model.graph.initializer or all(not t.external_data for t in model.graph.initializer)
    assert "parity over" in stdout and "PASS" in stdout
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert leftovers(out.parent) == []


def test_onnx_matches_torch_for_any_batch(exported):
    _, out, net, _ = exported
    policy = OnnxPolicy.load(out)
    rng = np.random.default_rng(11)
    for n in (1, 2, 7, 1000):
        x = random_states(policy.contract.state, n, rng)
        q_t = torch_q_values(net, x)
        np.testing.assert_allclose(policy.q_values(x), q_t, atol=q_tolerance(q_t), rtol=0)
        np.testing.assert_array_equal(policy.act_batch(x), np.argmax(q_t, axis=1))
        assert [policy.act(r) for r in x[:50]] == np.argmax(q_t[:50], axis=1).tolist()


def test_dropout_is_removed(tmp_path, make_ckpt):
    net = make_ckpt(tmp_path / "d.pt", network=NetworkConfig(hidden=(32, 16), dropout=0.5, activation="tanh"))
    report = export_checkpoint(tmp_path / "d.pt", tmp_path / "d.onnx", n_sim=0, log=lambda *a: None)
    assert "Dropout" not in report.graph["nodes"]
    policy = OnnxPolicy.load(tmp_path / "d.onnx")
    x = random_states(policy.contract.state, 64, np.random.default_rng(0))
    q1, q2 = policy.q_values(x), policy.q_values(x)
    np.testing.assert_array_equal(q1, q2)  # deterministic: no dropout at inference
    net.train()  # even a net left in train mode by the caller is exported in eval mode
    q_t = torch_q_values(net, x)
    np.testing.assert_allclose(q1, q_t, atol=q_tolerance(q_t), rtol=0)  # relative to the Q scale


def test_legacy_exporter_gives_the_same_model_outputs(exported, tmp_path):
    ckpt, out, _, _ = exported
    rc, stdout, err = run_cli("export", str(ckpt), "-o", str(tmp_path / "legacy.onnx"), "--exporter", "legacy",
                              "--sim-states", "0")
    assert rc == 0, err
    x = random_states(PolicyContract().state, 500, np.random.default_rng(1))
    a, b = OnnxPolicy.load(out), OnnxPolicy.load(tmp_path / "legacy.onnx")
    np.testing.assert_allclose(a.q_values(x), b.q_values(x), atol=q_tolerance(a.q_values(x)), rtol=0)
    assert "legacy" in b.metadata["tb3nav.exporter"]


def test_contract_dims_drive_the_graph(tmp_path, make_ckpt):
    c = PolicyContract(state=StateSpec(beam_angles_deg=tuple(30.0 * i for i in range(12)), reduction="nearest"),
                       actions=ActionSpec(omegas_rad_s=(-1.0, 0.0, 1.0)))
    make_ckpt(tmp_path / "c.pt", contract=c)
    export_checkpoint(tmp_path / "c.pt", tmp_path / "c.onnx", n_sim=0, log=lambda *a: None)
    policy = OnnxPolicy.load(tmp_path / "c.onnx")
    assert policy.contract == c and (policy.state_dim, policy.num_actions) == (14, 3)
    assert policy.q_values(np.zeros((3, 14), np.float32)).shape == (3, 3)


# ---- metadata ---------------------------------------------------------------------------
def test_metadata_carries_contract_and_provenance(exported):
    ckpt, out, _, _ = exported
    meta = OnnxPolicy.load(out).metadata
    stored = torch.load(ckpt, weights_only=True)
    assert meta["tb3nav.format"] == "tb3nav-onnx-v1"
    assert PolicyContract.from_json(meta["tb3nav.contract"]) == PolicyContract.from_json(stored["contract"])
    assert json.loads(meta["tb3nav.contract"])["state"]["reduction"] == "sector_min"
    assert meta["tb3nav.stage"] == "1" and json.loads(meta["tb3nav.stages"]) == [1]
    assert json.loads(meta["tb3nav.training_config"]) == json.loads(stored["config"])
    assert json.loads(meta["tb3nav.network"]) == stored["network"]
    assert json.loads(meta["tb3nav.counters"])["episodes"] == 56
    assert meta["tb3nav.checkpoint"] == "stage1.pt"
    assert meta["tb3nav.checkpoint_sha256"] == hashlib.sha256(ckpt.read_bytes()).hexdigest()
    assert meta["tb3nav.opset"] == str(graph_mod.DEFAULT_OPSET)
    assert meta["tb3nav.version"] == "0.1.0"
    rev = meta["tb3nav.git_revision"]
    assert rev == "unknown" or (len(rev) == 40 and int(rev, 16) >= 0)
    assert datetime.fromisoformat(meta["tb3nav.export_time"]).tzinfo is not None
    assert "dynamo" in meta["tb3nav.exporter"] and torch.__version__ in meta["tb3nav.exporter"]
    parity = json.loads(meta["tb3nav.parity"])
    assert parity["passed"] is True and parity["n_states"] >= 10_000
    assert parity["max_abs_dq"] <= MAX_ABS_DQ * parity["q_scale"] and parity["argmax_agreement"] == 1.0
    assert parity["n_states"] == parity["n_random"] + parity["n_sim"]
    # the eval summary beside the checkpoint (stage1.eval.json) is embedded
    assert json.loads(meta["tb3nav.eval"])["success_rate"] == 0.99
    assert meta["tb3nav.eval_source"] == "stage1.eval.json" and meta["tb3nav.eval_matches"] == "unknown"


def test_eval_json_matching_and_stale(tmp_path, make_ckpt):
    make_ckpt(tmp_path / "stage2.pt", stage=2)
    sha = hashlib.sha256((tmp_path / "stage2.pt").read_bytes()).hexdigest()
    ev = tmp_path / "stage2.pt.eval.json"
    ev.write_text(json.dumps({"success_rate": 0.9, "model_sha256": sha}))
    r = export_checkpoint(tmp_path / "stage2.pt", tmp_path / "a.onnx", n_sim=0, log=lambda *a: None)
    assert r.metadata["tb3nav.eval_matches"] == "true" and r.metadata["tb3nav.eval_source"] == ev.name
    ev.write_text(json.dumps({"success_rate": 0.9, "model_sha256": "0" * 64}))
    r = export_checkpoint(tmp_path / "stage2.pt", tmp_path / "b.onnx", n_sim=0, log=lambda *a: None)
    assert r.metadata["tb3nav.eval_matches"] == "false"
    ev.unlink()
    r = export_checkpoint(tmp_path / "stage2.pt", tmp_path / "c.onnx", n_sim=0, log=lambda *a: None)
    assert "tb3nav.eval" not in r.metadata


def test_bad_eval_json_fails_cleanly(tmp_path, make_ckpt):
    make_ckpt(tmp_path / "m.pt")
    (tmp_path / "m.eval.json").write_text("{broken")
    rc, _, err = run_cli("export", str(tmp_path / "m.pt"), "--sim-states", "0")
    assert rc == 2 and "m.eval.json" in err and "not readable JSON" in err
    assert not (tmp_path / "m.onnx").exists() and leftovers(tmp_path) == []


# ---- parity -----------------------------------------------------------------------------
def test_random_states_stay_in_the_valid_ranges():
    spec = StateSpec()
    x = random_states(spec, 20_000, np.random.default_rng(0))
    b = spec.num_beams
    assert x.shape == (20_000, spec.state_dim) and x.dtype == np.float32
    assert x[:, :b].min() >= 0 and x[:, :b].max() <= spec.max_range_m
    assert x[:, b].min() >= 0 and x[:, b].max() <= spec.goal_distance_clip_m
    assert x[:, b + 1].min() > -np.pi and x[:, b + 1].max() <= np.float32(np.pi)
    assert x[:, :b].max() > 0.99 * spec.max_range_m and x[:, b + 1].min() < -3.1  # covers the range


def test_compare_flags_q_error_and_argmax_mismatch():
    q = np.array([[0.0, 1.0], [2.0, 1.0]], np.float32)
    ok = compare(q, q.copy(), np.array([1, 0]), n_random=2, n_sim=0)
    assert ok.passed and ok.max_abs_dq == 0 and ok.argmax_agreement == 1.0
    off = compare(q, q + 1e-3, np.array([1, 0]), n_random=2, n_sim=0)
    assert not off.passed and off.max_abs_dq == pytest.approx(1e-3, rel=1e-2)
    flipped = compare(q, q, np.array([1, 1]), n_random=2, n_sim=0)
    assert not flipped.passed and flipped.argmax_mismatches == 1 and flipped.argmax_agreement == 0.5


def test_parity_failure_fails_loudly_and_keeps_the_old_model(exported, tmp_path, monkeypatch):
    """A graph that differs from the checkpoint (perturbed weights) must not be written."""
    ckpt, good, _, _ = exported
    out = tmp_path / "model.onnx"
    out.write_bytes(good.read_bytes())  # a previous export at the output path
    before = out.read_bytes()
    real_export = graph_mod.export_graph

    def perturbed_export(qnet, state_dim, **kw):
        import copy

        other = copy.deepcopy(qnet)
        with torch.no_grad():
            other.net[-1].bias.add_(1e-2)  # shifts every Q-value by 1e-2 > tolerance
        return real_export(other, state_dim, **kw)

    monkeypatch.setattr(graph_mod, "export_graph", perturbed_export)
    rc, stdout, err = run_cli("export", str(ckpt), "-o", str(out), "--sim-states", "0")
    assert rc == 1
    assert "parity check failed" in err and "FAIL" in stdout and "was not written" in err
    assert out.read_bytes() == before
    assert leftovers(tmp_path) == []
    with pytest.raises(ExportError, match="parity"):
        export_checkpoint(ckpt, tmp_path / "new.onnx", n_sim=0, log=lambda *a: None)
    assert not (tmp_path / "new.onnx").exists()


@pytest.mark.parametrize("content", [b"", b"not a checkpoint", b"PK\x03\x04garbage"])
def test_bad_checkpoint_gives_clear_error(tmp_path, content):
    p = tmp_path / "bad.pt"
    p.write_bytes(content)
    rc, _, err = run_cli("export", str(p), "-o", str(tmp_path / "bad.onnx"))
    assert rc == 2 and "bad.pt" in err and "cannot be read" in err
    assert not (tmp_path / "bad.onnx").exists()


def test_missing_checkpoint_and_bad_output_name(tmp_path, make_ckpt):
    rc, _, err = run_cli("export", str(tmp_path / "none.pt"), "-o", str(tmp_path / "x.onnx"))
    assert rc == 2 and "no such file" in err
    make_ckpt(tmp_path / "m.pt")
    rc, _, err = run_cli("export", str(tmp_path / "m.pt"), "-o", str(tmp_path / "x.bin"))
    assert rc == 2 and "must end in .onnx" in err


def test_json_report(exported, tmp_path):
    ckpt, _, _, _ = exported
    rc, stdout, _ = run_cli("export", str(ckpt), "-o", str(tmp_path / "j.onnx"), "--json", "--sim-states", "0")
    assert rc == 0
    report = json.loads(stdout)
    assert report["parity"]["passed"] and report["parity"]["n_states"] == 10_000
    assert "tb3nav.contract" in report["metadata_keys"]


# ---- inspect ----------------------------------------------------------------------------
def test_inspect_text_and_json(exported):
    _, out, _, _ = exported
    rc, text, _ = run_cli("inspect", str(out))
    assert rc == 0
    for needle in ("runtime accepts the model", "reduction sector_min", "tb3nav.checkpoint_sha256",
                   "tb3nav.parity", "omegas", "ArgMax", "success_rate"):
        assert needle in text, needle
    rc, js, _ = run_cli("inspect", str(out), "--json")
    info = json.loads(js)
    assert rc == 0 and info["runtime_check"] == "ok"
    assert info["parsed"]["tb3nav.contract"] == PolicyContract().to_dict()
    assert info["metadata"]["tb3nav.format"] == "tb3nav-onnx-v1"
    assert [o["name"] for o in info["outputs"]] == ["q_values", "action"]


def test_inspect_refused_and_unreadable(exported, tmp_path):
    _, out, _, _ = exported
    model = onnx.load(str(out))
    del model.metadata_props[:]
    onnx.save(model, str(tmp_path / "plain.onnx"))
    rc, text, _ = run_cli("inspect", str(tmp_path / "plain.onnx"))
    assert rc == 2 and "REFUSES" in text and "no tb3nav metadata" in text
    (tmp_path / "junk.onnx").write_text("junk")
    rc, _, err = run_cli("inspect", str(tmp_path / "junk.onnx"))
    assert rc == 2 and "not an ONNX model" in err


def test_compare_counts_the_single_state_path():
    q = np.array([[0.0, 1.0], [2.0, 1.0]], np.float32)
    r = compare(q, q, np.array([1, 0]), n_random=2, n_sim=0, q_onnx_batch1=q + 2e-5, a_onnx_batch1=np.array([0, 0]))
    assert not r.passed
    assert r.max_abs_dq == pytest.approx(2e-5, rel=1e-2) and r.max_abs_dq_batch1 == r.max_abs_dq
    assert r.argmax_mismatches == r.argmax_mismatches_batch1 == 1 and r.argmax_agreement == 0.75
    assert r.min_top2_gap == pytest.approx(1.0)
