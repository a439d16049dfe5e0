"""The ONNX policy on the robot: load a tb3nav model, check its contract, pick actions.

numpy + onnxruntime only (no torch, no ``onnx``; metadata from ``get_modelmeta()``). A model is
accepted only with the tb3nav metadata (a known ``tb3nav.format``, a ``tb3nav.contract`` this
runtime implements), one float32 input ``state`` ``[batch, state_dim]`` and the outputs
``q_values`` float32 ``[batch, num_actions]`` and ``action`` int64 ``[batch]`` of the contract's
sizes; else :class:`PolicyLoadError` names the file and the problem. :meth:`OnnxPolicy.act` runs
only ``action`` on a preallocated buffer (docs/export.md, "Runtime loader")."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from tb3nav.core.contract import ContractError, PolicyContract
from tb3nav.core.policy_protocol import BatchPolicy, Policy  # noqa: F401  (re-exported: their old home)

# ---- the model format shared with tb3nav.export (the writer) ---------------------------
FORMAT_KEY = "tb3nav.format"
FORMAT_VERSION = "tb3nav-onnx-v1"
SUPPORTED_FORMATS = (FORMAT_VERSION,)
CONTRACT_KEY = "tb3nav.contract"
INPUT_NAME = "state"
Q_OUTPUT = "q_values"
ACTION_OUTPUT = "action"

_ONNX_FLOAT = "tensor(float)"
_ONNX_INT64 = "tensor(int64)"


class PolicyLoadError(Exception):
    """A model file the runtime refuses: missing, corrupt, not a tb3nav model, or a mismatch."""


def session_options(intra_op_threads: int = 1) -> ort.SessionOptions:
    """Session options for a small CPU (Raspberry Pi): few threads, sequential, all graph opts."""
    if int(intra_op_threads) < 1:
        raise ValueError(f"intra_op_threads: must be >= 1, got {intra_op_threads}")
    so = ort.SessionOptions()
    so.intra_op_num_threads = int(intra_op_threads)
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3  # errors only; load problems surface as PolicyLoadError
    return so


def open_session(path: Path, options: ort.SessionOptions) -> ort.InferenceSession:
    """An InferenceSession for ``path`` (no tb3nav checks); :class:`PolicyLoadError` if the file
    is missing, empty, not ONNX, or corrupt/truncated."""
    if not path.exists():
        raise PolicyLoadError(f"policy model {path}: no such file")
    if not path.is_file():
        raise PolicyLoadError(f"policy model {path}: not a regular file")
    try:
        with path.open("rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise PolicyLoadError(f"policy model {path}: cannot be read ({exc.strerror or exc})") from None
    if not head:
        raise PolicyLoadError(f"policy model {path}: file is empty")
    if head.startswith(b"PK\x03\x04"):
        raise PolicyLoadError(
            f"policy model {path}: not an ONNX model (it is a zip archive, e.g. a torch "
            f"checkpoint; convert it with `tb3nav export {path} -o model.onnx`)"
        )
    # onnx writes ModelProto fields in number order; field 1 (ir_version, varint) -> 0x08.
    if head[0] != 0x08:
        raise PolicyLoadError(
            f"policy model {path}: not an ONNX model (starts with {head[:8]!r}, an ONNX "
            f"ModelProto starts with b'\\x08')"
        )
    try:
        return ort.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own pybind exception types
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise PolicyLoadError(
            f"policy model {path}: corrupt or truncated ONNX file, onnxruntime cannot load it ({first})"
        ) from None


def _check_io(path: Path, session: ort.InferenceSession, contract: PolicyContract) -> None:
    state_dim = contract.state.state_dim
    num_actions = contract.actions.num_actions
    inputs = session.get_inputs()
    if len(inputs) != 1 or inputs[0].name != INPUT_NAME:
        raise PolicyLoadError(
            f"policy model {path}: inputs {[i.name for i in inputs]} are not the single input "
            f"{INPUT_NAME!r}"
        )
    inp = inputs[0]
    if inp.type != _ONNX_FLOAT:
        raise PolicyLoadError(f"policy model {path}: input {INPUT_NAME!r} has type {inp.type}, expected {_ONNX_FLOAT}")
    shape = list(inp.shape)
    if len(shape) != 2 or shape[1] != state_dim:
        raise PolicyLoadError(
            f"policy model {path}: input {INPUT_NAME!r} has shape {shape}, expected "
            f"[batch, {state_dim}] (state_dim of the contract)"
        )
    if isinstance(shape[0], int) and shape[0] != 1:
        raise PolicyLoadError(
            f"policy model {path}: input {INPUT_NAME!r} has a fixed batch size {shape[0]}; "
            f"a dynamic batch (or 1) is required"
        )
    outputs = {o.name: o for o in session.get_outputs()}
    missing = [n for n in (Q_OUTPUT, ACTION_OUTPUT) if n not in outputs]
    if missing:
        raise PolicyLoadError(
            f"policy model {path}: output(s) {missing} missing (has {sorted(outputs)}; expected "
            f"{Q_OUTPUT!r} and {ACTION_OUTPUT!r})"
        )
    q, a = outputs[Q_OUTPUT], outputs[ACTION_OUTPUT]
    if q.type != _ONNX_FLOAT or len(q.shape) != 2 or q.shape[1] != num_actions:
        raise PolicyLoadError(
            f"policy model {path}: output {Q_OUTPUT!r} is {q.type} {list(q.shape)}, expected "
            f"{_ONNX_FLOAT} [batch, {num_actions}] (num_actions of the contract)"
        )
    if a.type != _ONNX_INT64 or len(a.shape) != 1:
        raise PolicyLoadError(
            f"policy model {path}: output {ACTION_OUTPUT!r} is {a.type} {list(a.shape)}, expected "
            f"{_ONNX_INT64} [batch]"
        )


class OnnxPolicy:
    """A greedy policy backed by an ONNX model exported by ``tb3nav export``.

    Attributes:
        path: the model file.
        contract: the :class:`PolicyContract` stored in the model.
        metadata: all ``metadata_props`` of the model (str -> str).
        state_dim, num_actions: from the contract (checked against the graph).
    """

    def __init__(self, path: str | os.PathLike, *, intra_op_threads: int = 1) -> None:
        self.path = Path(path)
        self._session = open_session(self.path, session_options(intra_op_threads))
        try:
            meta = dict(self._session.get_modelmeta().custom_metadata_map)
        except Exception as exc:  # pragma: no cover - defensive, ORT parsed the file already
            raise PolicyLoadError(f"policy model {self.path}: cannot read metadata ({exc})") from None
        self.metadata: dict[str, str] = meta
        fmt = meta.get(FORMAT_KEY)
        if fmt is None:
            raise PolicyLoadError(
                f"policy model {self.path}: no tb3nav metadata ({FORMAT_KEY!r} missing); "
                f"export the model with `tb3nav export`"
            )
        if fmt not in SUPPORTED_FORMATS:
            raise PolicyLoadError(
                f"policy model {self.path}: {FORMAT_KEY} {fmt!r} is not supported (this runtime "
                f"reads {', '.join(SUPPORTED_FORMATS)})"
            )
        text = meta.get(CONTRACT_KEY)
        if text is None:
            raise PolicyLoadError(f"policy model {self.path}: metadata {CONTRACT_KEY!r} missing")
        try:
            self.contract: PolicyContract = PolicyContract.from_json(text)
        except ContractError as exc:
            raise PolicyLoadError(f"policy model {self.path}: the runtime cannot honour its contract: {exc}") from None
        _check_io(self.path, self._session, self.contract)
        self.state_dim = self.contract.state.state_dim
        self.num_actions = self.contract.actions.num_actions
        # Hot-path state: one preallocated input row and a prebuilt feed / output list.
        self._buf = np.zeros((1, self.state_dim), dtype=np.float32)
        self._feed = {INPUT_NAME: self._buf}
        self._row_shape = (self.state_dim,)
        self._action_out = [ACTION_OUTPUT]
        self._q_out = [Q_OUTPUT]

    @classmethod
    def load(cls, path: str | os.PathLike, *, intra_op_threads: int = 1) -> "OnnxPolicy":
        """Load and validate a model; :class:`PolicyLoadError` if the runtime refuses it."""
        return cls(path, intra_op_threads=intra_op_threads)

    def __repr__(self) -> str:
        return (
            f"OnnxPolicy({str(self.path)!r}, state_dim={self.state_dim}, num_actions={self.num_actions}, "
            f"stage={self.metadata.get('tb3nav.stage', '?')})"
        )

    # ---- inference ---------------------------------------------------------------------
    @property
    def session(self) -> ort.InferenceSession:
        """The onnxruntime session (read-only use: benchmarks, inspection)."""
        return self._session

    def act(self, state: np.ndarray) -> int:
        """Greedy action index for one state ``(state_dim,)`` (float32 preferred).

        Raises ValueError for a wrong shape or non-finite values (a NaN state must never
        silently become an action).
        """
        if getattr(state, "shape", None) != self._row_shape and np.shape(state) != self._row_shape:
            raise ValueError(f"state: expected shape ({self.state_dim},), got {np.shape(state)}")
        buf = self._buf
        try:
            buf[0] = state  # copies and casts into the preallocated float32 row
        except (ValueError, TypeError) as exc:
            raise ValueError(f"state: cannot be read as float32 ({exc})") from None
        if not math.isfinite(float(buf.sum())):
            raise ValueError(f"state: non-finite values {buf[0].tolist()}")
        return int(self._session.run(self._action_out, self._feed)[0][0])

    def _batch(self, states: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(states, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.state_dim:
            raise ValueError(f"states: expected shape (B, {self.state_dim}), got {np.shape(states)}")
        if not np.isfinite(x).all():
            raise ValueError("states: non-finite values")
        return x

    def q_values(self, states: np.ndarray) -> np.ndarray:
        """Q-values ``(B, num_actions)`` float32 for states ``(B, state_dim)``."""
        x = self._batch(states)
        if x.shape[0] == 0:
            return np.zeros((0, self.num_actions), dtype=np.float32)
        return self._session.run(self._q_out, {INPUT_NAME: x})[0]

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        """Greedy actions ``(B,)`` int64 for states ``(B, state_dim)`` (the graph's argmax)."""
        x = self._batch(states)
        if x.shape[0] == 0:
            return np.zeros((0,), dtype=np.int64)
        return self._session.run(self._action_out, {INPUT_NAME: x})[0]

    def run_all(self, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both outputs ``(q_values (B, num_actions), action (B,))`` from one run."""
        x = self._batch(states)
        q, a = self._session.run([Q_OUTPUT, ACTION_OUTPUT], {INPUT_NAME: x})
        return q, a

    def summary(self) -> dict[str, Any]:
        """A short description (path, stage, dims, format) for logs."""
        return {
            "path": str(self.path),
            "format": self.metadata.get(FORMAT_KEY),
            "stage": self.metadata.get("tb3nav.stage"),
            "state_dim": self.state_dim,
            "num_actions": self.num_actions,
            "robot_model": self.contract.robot_model,
        }

