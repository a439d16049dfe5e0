"""OnnxPolicy: loading, validation errors and inference, on small models built with onnx.helper.

No torch here: the models are a single Gemm (Q = state @ W + b) and an ArgMax, with the tb3nav
metadata written by hand, so every refusal case can be built precisely.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from tb3nav.core.contract import PolicyContract, StateSpec
from tb3nav.runtime.policy import (
    CONTRACT_KEY,
    FORMAT_KEY,
    FORMAT_VERSION,
    OnnxPolicy,
    PolicyLoadError,
)
from tb3nav.core.policy_protocol import Policy

CONTRACT = PolicyContract()
D = CONTRACT.state.state_dim
A = CONTRACT.actions.num_actions
RNG = np.random.default_rng(7)
W = RNG.normal(size=(D, A)).astype(np.float32)
B = RNG.normal(size=(A,)).astype(np.float32)


def make_model(
    path: Path,
    *,
    meta: dict[str, str] | None = None,
    input_name: str = "state",
    input_dtype: int = TensorProto.FLOAT,
    state_dim: int = D,
    num_actions: int = A,
    batch: str | int = "batch",
    q_name: str = "q_values",
    action_name: str = "action",
    action_float: bool = False,
) -> Path:
    """Write a Gemm+ArgMax policy model; ``meta`` None -> valid tb3nav metadata."""
    np_dtype = helper.tensor_dtype_to_np_dtype(input_dtype)
    w = RNG.normal(size=(state_dim, num_actions)).astype(np_dtype) if (state_dim, num_actions) != (D, A) else W.astype(np_dtype)
    b = B[:num_actions].astype(np_dtype) if num_actions <= A else np.zeros(num_actions, np_dtype)
    nodes = [helper.make_node("Gemm", [input_name, "W", "B"], [q_name])]
    if action_float:
        nodes += [
            helper.make_node("ArgMax", [q_name], ["idx"], axis=1, keepdims=0),
            helper.make_node("Cast", ["idx"], [action_name], to=TensorProto.FLOAT),
        ]
        action_type = TensorProto.FLOAT
    else:
        nodes.append(helper.make_node("ArgMax", [q_name], [action_name], axis=1, keepdims=0))
        action_type = TensorProto.INT64
    graph = helper.make_graph(
        nodes,
        "policy",
        [helper.make_tensor_value_info(input_name, input_dtype, [batch, state_dim])],
        [
            helper.make_tensor_value_info(q_name, input_dtype, [batch, num_actions]),
            helper.make_tensor_value_info(action_name, action_type, [batch]),
        ],
        initializer=[numpy_helper.from_array(w, "W"), numpy_helper.from_array(b, "B")],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    if meta is None:
        meta = {FORMAT_KEY: FORMAT_VERSION, CONTRACT_KEY: CONTRACT.to_json(), "tb3nav.stage": "1"}
    helper.set_model_props(model, meta)
    onnx.checker.check_model(model, full_check=True)
    onnx.save(model, str(path))
    return path


@pytest.fixture(scope="module")
def model_path(tmp_path_factory) -> Path:
    return make_model(tmp_path_factory.mktemp("policy") / "good.onnx")


@pytest.fixture(scope="module")
def policy(model_path) -> OnnxPolicy:
    return OnnxPolicy.load(model_path)


def states(n: int) -> np.ndarray:
    s = CONTRACT.state
    x = np.empty((n, D), dtype=np.float32)
    x[:, : s.num_beams] = RNG.uniform(0, s.max_range_m, size=(n, s.num_beams))
    x[:, s.num_beams] = RNG.uniform(0, s.goal_distance_clip_m, size=n)
    x[:, s.num_beams + 1] = RNG.uniform(-np.pi, np.pi, size=n)
    return x


# ---- a valid model ----------------------------------------------------------------------
def test_load_reads_contract_and_metadata(policy, model_path):
    assert policy.contract == CONTRACT
    assert policy.path == model_path
    assert policy.metadata[FORMAT_KEY] == FORMAT_VERSION
    assert policy.metadata["tb3nav.stage"] == "1"
    assert (policy.state_dim, policy.num_actions) == (D, A)
    assert isinstance(policy, Policy)  # the runtime's one-state protocol (the controller's)
    assert "good.onnx" in repr(policy)


def test_q_values_and_actions_match_numpy(policy):
    x = states(257)
    q_ref = x.astype(np.float64) @ W.astype(np.float64) + B
    q = policy.q_values(x)
    assert q.shape == (257, A) and q.dtype == np.float32
    np.testing.assert_allclose(q, q_ref, atol=1e-4)
    a = policy.act_batch(x)
    assert a.shape == (257,) and a.dtype == np.int64
    np.testing.assert_array_equal(a, np.argmax(q, axis=1))
    singles = [policy.act(row) for row in x]
    assert all(isinstance(v, int) for v in singles)
    np.testing.assert_array_equal(singles, a)


def test_act_accepts_float64_and_lists_and_reuses_its_buffer(policy):
    x = states(1)[0]
    buf = policy._buf
    assert policy.act(x.astype(np.float64)) == policy.act(x) == policy.act(x.tolist())
    assert policy._buf is buf


def test_empty_batch(policy):
    assert policy.q_values(np.zeros((0, D), np.float32)).shape == (0, A)
    assert policy.act_batch(np.zeros((0, D), np.float32)).shape == (0,)


@pytest.mark.parametrize("bad", [np.zeros(D - 1), np.zeros((1, D)), np.zeros(D + 1)])
def test_act_rejects_wrong_shape(policy, bad):
    with pytest.raises(ValueError, match="state: expected shape"):
        policy.act(bad)


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf])
def test_act_rejects_non_finite_state(policy, value):
    x = states(1)[0]
    x[3] = value
    with pytest.raises(ValueError, match="non-finite"):
        policy.act(x)
    with pytest.raises(ValueError, match="non-finite"):
        policy.act_batch(x[None, :])


def test_batch_rejects_wrong_shape(policy):
    with pytest.raises(ValueError, match=r"states: expected shape \(B, 26\)"):
        policy.q_values(np.zeros((4, D - 2), np.float32))
    with pytest.raises(ValueError, match="states: expected shape"):
        policy.act_batch(np.zeros(D, np.float32))


def test_intra_op_threads_must_be_positive(model_path):
    with pytest.raises(ValueError, match="intra_op_threads"):
        OnnxPolicy.load(model_path, intra_op_threads=0)
    assert OnnxPolicy.load(model_path, intra_op_threads=2).act(states(1)[0]) in range(A)


def test_runtime_import_pulls_no_torch_or_onnx(model_path):
    code = (
        "import sys; from tb3nav.runtime.policy import OnnxPolicy; "
        f"p = OnnxPolicy.load({str(model_path)!r}); "
        "print(sorted(m for m in ('torch', 'onnx', 'gymnasium', 'numba', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# ---- refusals ---------------------------------------------------------------------------
def _refused(path: Path, match: str) -> None:
    with pytest.raises(PolicyLoadError, match=match) as info:
        OnnxPolicy.load(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    _refused(tmp_path / "nope.onnx", "no such file")


def test_directory_is_refused(tmp_path):
    _refused(tmp_path, "not a regular file")


def test_empty_file(tmp_path):
    p = tmp_path / "empty.onnx"
    p.write_bytes(b"")
    _refused(p, "empty")


def test_truncated_file(tmp_path, model_path):
    data = model_path.read_bytes()
    p = tmp_path / "truncated.onnx"
    p.write_bytes(data[: len(data) // 2])
    _refused(p, "corrupt or truncated ONNX file")


def test_corrupt_bytes(tmp_path, model_path):
    data = bytearray(model_path.read_bytes())
    data[10:200] = b"\xff" * 190
    p = tmp_path / "corrupt.onnx"
    p.write_bytes(bytes(data))
    _refused(p, "corrupt or truncated ONNX file")


def test_non_onnx_text_file(tmp_path):
    p = tmp_path / "notes.onnx"
    p.write_text("this is not a model\n")
    _refused(p, "not an ONNX model")


def test_torch_checkpoint_zip_is_named(tmp_path):
    p = tmp_path / "stage1.pt"
    p.write_bytes(b"PK\x03\x04" + b"\x00" * 64)
    _refused(p, "zip archive, e.g. a torch checkpoint")


def test_missing_metadata(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", meta={}), "no tb3nav metadata")


def test_missing_contract(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", meta={FORMAT_KEY: FORMAT_VERSION}), "'tb3nav.contract' missing")


def test_unknown_format(tmp_path):
    meta = {FORMAT_KEY: "tb3nav-onnx-v99", CONTRACT_KEY: CONTRACT.to_json()}
    _refused(make_model(tmp_path / "m.onnx", meta=meta), "tb3nav-onnx-v99.*not supported")


def test_unknown_contract_version(tmp_path):
    d = CONTRACT.to_dict()
    d["version"] = 99
    meta = {FORMAT_KEY: FORMAT_VERSION, CONTRACT_KEY: json.dumps(d)}
    _refused(make_model(tmp_path / "m.onnx", meta=meta), "contract version 99 is not supported")


def test_contract_not_json(tmp_path):
    meta = {FORMAT_KEY: FORMAT_VERSION, CONTRACT_KEY: "{not json"}
    _refused(make_model(tmp_path / "m.onnx", meta=meta), "cannot honour its contract.*not valid JSON")


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("reduction", "mean", "StateSpec.reduction"),
        ("cleaning", "median_filter_v2", "StateSpec.cleaning"),
        ("order", ["goal_distance", "ranges", "goal_heading"], "StateSpec.order"),
    ],
)
def test_state_spec_the_runtime_does_not_implement(tmp_path, field, value, match):
    d = CONTRACT.to_dict()
    d["state"][field] = value
    meta = {FORMAT_KEY: FORMAT_VERSION, CONTRACT_KEY: json.dumps(d)}
    _refused(make_model(tmp_path / "m.onnx", meta=meta), f"cannot honour its contract.*{match}")


def test_wrong_input_name(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", input_name="obs"), r"inputs \['obs'\] are not the single input 'state'")


def test_wrong_input_dtype(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", input_dtype=TensorProto.DOUBLE), r"input 'state' has type tensor\(double\)")


def test_wrong_input_width(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", state_dim=D - 2), rf"input 'state' has shape \['batch', {D - 2}\]")


def test_input_width_must_match_contract(tmp_path):
    # a contract with 12 beams needs a 14-wide input; the 26-wide graph is refused
    c = PolicyContract(state=StateSpec(beam_angles_deg=tuple(30.0 * i for i in range(12))))
    meta = {FORMAT_KEY: FORMAT_VERSION, CONTRACT_KEY: c.to_json()}
    _refused(make_model(tmp_path / "m.onnx", meta=meta), r"expected \[batch, 14\]")


def test_fixed_batch_other_than_one(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", batch=8), "fixed batch size 8")
    assert OnnxPolicy.load(make_model(tmp_path / "one.onnx", batch=1)).act(states(1)[0]) in range(A)


def test_wrong_output_names(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", q_name="q"), r"output\(s\) \['q_values'\] missing")
    _refused(make_model(tmp_path / "m2.onnx", action_name="argmax"), r"output\(s\) \['action'\] missing")


def test_wrong_q_width(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", num_actions=A + 2), rf"output 'q_values' .* expected tensor\(float\) \[batch, {A}\]")


def test_wrong_action_dtype(tmp_path):
    _refused(make_model(tmp_path / "m.onnx", action_float=True), r"output 'action' is tensor\(float\)")
