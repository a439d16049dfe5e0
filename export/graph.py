"""QNetwork (torch) -> ONNX graph with inputs/outputs named by the runtime's model format.

The exported graph is ``state`` float32 ``[batch, state_dim]`` -> ``q_values`` float32
``[batch, num_actions]`` and ``action`` int64 ``[batch]`` (ArgMax over ``q_values`` inside the
graph, first index on ties like ``torch.argmax``). The network is exported in eval mode, so
Dropout is an identity and disappears from the graph.
"""

from __future__ import annotations

import contextlib
import io
import logging
import warnings

import onnx
import torch
from torch import nn

from tb3nav.runtime.policy import ACTION_OUTPUT, INPUT_NAME, Q_OUTPUT

# Opset 17 (ONNX 1.12, 2022): every onnxruntime since 1.12 runs it, including all aarch64
# wheels on PyPI (>= 1.16 support up to opset 19-21) and older distro builds; the graph
# only needs Gemm/MatMul, Add, Relu/Tanh/Elu and ArgMax (a pooled network also Gather,
# Reshape, ReduceMin), unchanged since opset 13.
DEFAULT_OPSET = 17
EXPORTERS = ("dynamo", "legacy")


class ExportError(RuntimeError):
    """Export failed (exporter error, bad graph, or parity outside tolerance): exit 1."""


class ExportInputError(ExportError):
    """A bad input to the export (checkpoint, output name, option): ``tb3nav export`` exits 2."""


class PolicyGraph(nn.Module):
    """Wraps a Q-network: ``state -> (q_values, action = argmax(q_values, dim=1))``."""

    def __init__(self, qnet: nn.Module) -> None:
        super().__init__()
        self.qnet = qnet

    def forward(self, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        q = self.qnet(state)
        return q, torch.argmax(q, dim=1)


@contextlib.contextmanager
def _quiet():
    """Silence the exporters' progress prints and warnings (errors still raise)."""
    loggers = [logging.getLogger(n) for n in ("torch.onnx", "torch.export", "torch._dynamo", "onnxscript")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    sink = io.StringIO()
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            warnings.simplefilter("ignore")
            yield sink
    finally:
        for lg, lv in zip(loggers, levels):
            lg.setLevel(lv)


def export_graph(
    qnet: nn.Module,
    state_dim: int,
    *,
    opset: int = DEFAULT_OPSET,
    exporter: str = "dynamo",
) -> onnx.ModelProto:
    """Export ``qnet`` (switched to eval mode) to an in-memory ONNX model at ``opset``.

    ``exporter``: ``dynamo`` (``torch.onnx.export(dynamo=True)``, torch's supported exporter;
    it translates at opset 18 and converts down to ``opset`` with the ONNX version converter)
    or ``legacy`` (the deprecated TorchScript exporter, emits ``opset`` directly). Both give
    the same Gemm/Relu/ArgMax graph here. Raises :class:`ExportError`.
    """
    if exporter not in EXPORTERS:
        raise ExportInputError(f"exporter: {exporter!r} is not one of {EXPORTERS}")
    qnet.eval()
    graph = PolicyGraph(qnet).eval()
    example = torch.zeros((2, int(state_dim)), dtype=torch.float32)
    names = dict(input_names=[INPUT_NAME], output_names=[Q_OUTPUT, ACTION_OUTPUT], opset_version=int(opset))
    try:
        with _quiet() as log, torch.no_grad():
            if exporter == "dynamo":
                program = torch.onnx.export(
                    graph,
                    (example,),
                    dynamo=True,
                    dynamic_shapes={"state": {0: torch.export.Dim("batch")}},
                    external_data=False,
                    optimize=True,
                    verbose=False,
                    **names,
                )
                model = program.model_proto
            else:
                buf = io.BytesIO()
                torch.onnx.export(
                    graph,
                    (example,),
                    buf,
                    dynamo=False,
                    dynamic_axes={INPUT_NAME: {0: "batch"}, Q_OUTPUT: {0: "batch"}, ACTION_OUTPUT: {0: "batch"}},
                    do_constant_folding=True,
                    **names,
                )
                model = onnx.load_from_string(buf.getvalue())
    except Exception as exc:
        raise ExportError(f"torch.onnx.export ({exporter}) failed: {type(exc).__name__}: {exc}") from exc
    got = {o.domain or "ai.onnx": o.version for o in model.opset_import}
    if got.get("ai.onnx") != int(opset):
        raise ExportError(
            f"exporter {exporter} produced opset {got.get('ai.onnx')} instead of {opset} "
            f"(version conversion failed?){' log: ' + log.getvalue()[-500:] if log.getvalue() else ''}"
        )
    ops = {n.op_type for n in model.graph.node}
    if "Dropout" in ops:
        raise ExportError("exported graph still contains Dropout (network not in eval mode)")
    return model


def graph_summary(model: onnx.ModelProto) -> dict:
    """Opset, IR version, node op types and parameter count of a model (for reports)."""
    from collections import Counter

    params = 0
    for init in model.graph.initializer:
        n = 1
        for d in init.dims:
            n *= int(d)
        params += n
    return {
        "ir_version": int(model.ir_version),
        "opset": {o.domain or "ai.onnx": int(o.version) for o in model.opset_import},
        "nodes": dict(Counter(n.op_type for n in model.graph.node)),
        "parameters": params,
    }
