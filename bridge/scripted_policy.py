"""A scripted (not learned) heading-follower policy written as a tb3nav ONNX model.

For bridge tests and benchmarks that need a real ``OnnxPolicy`` running through
onnxruntime before (or without) a trained model: ``q_a = -|omega_a - gain * heading|``, so
the greedy action turns toward the goal. It sees no obstacles; it is a baseline, not a
planner. The file carries the same metadata keys ``tb3nav export`` writes
(``tb3nav.format``, ``tb3nav.contract``) and the same I/O (``state`` -> ``q_values``,
``action``), so the runtime loads it like any exported model.
"""

from __future__ import annotations

import os
from pathlib import Path


def write_heading_policy(path: str | os.PathLike, contract=None, gain: float = 2.0) -> Path:
    """Write the model to ``path`` (needs the ``onnx`` package); returns the path."""
    import numpy as np
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from tb3nav.core.contract import PolicyContract
    from tb3nav.runtime.policy import ACTION_OUTPUT, CONTRACT_KEY, FORMAT_KEY, FORMAT_VERSION, INPUT_NAME, Q_OUTPUT

    contract = contract or PolicyContract()
    d = contract.state.state_dim
    omegas = np.asarray(contract.actions.omegas_rad_s, dtype=np.float32).reshape(1, -1)
    inits = [
        numpy_helper.from_array(np.array([d - 1], np.int64), "h_start"),
        numpy_helper.from_array(np.array([d], np.int64), "h_end"),
        numpy_helper.from_array(np.array([1], np.int64), "h_axis"),
        numpy_helper.from_array(np.array([[gain]], np.float32), "gain"),
        numpy_helper.from_array(omegas, "omegas"),
    ]
    nodes = [
        helper.make_node("Slice", [INPUT_NAME, "h_start", "h_end", "h_axis"], ["heading"]),
        helper.make_node("Mul", ["heading", "gain"], ["target"]),
        helper.make_node("Sub", ["omegas", "target"], ["diff"]),
        helper.make_node("Abs", ["diff"], ["adiff"]),
        helper.make_node("Neg", ["adiff"], [Q_OUTPUT]),
        helper.make_node("ArgMax", [Q_OUTPUT], [ACTION_OUTPUT], axis=1, keepdims=0),
    ]
    graph = helper.make_graph(
        nodes, "tb3nav_heading_follower",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", d])],
        [helper.make_tensor_value_info(Q_OUTPUT, TensorProto.FLOAT, ["batch", len(contract.actions.omegas_rad_s)]),
         helper.make_tensor_value_info(ACTION_OUTPUT, TensorProto.INT64, ["batch"])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for k, v in {FORMAT_KEY: FORMAT_VERSION, CONTRACT_KEY: contract.to_json(),
                 "tb3nav.policy": "scripted heading follower (bridge tests/benchmarks)"}.items():
        model.metadata_props.append(onnx.StringStringEntryProto(key=k, value=v))
    onnx.checker.check_model(model)
    path = Path(path)
    onnx.save(model, path)
    return path
