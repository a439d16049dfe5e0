"""Checkpoint -> ONNX model with the contract in its metadata, verified by parity, atomically.

Steps (:func:`export_checkpoint`): load the checkpoint (``load_qnetwork``: eval mode, its
contract), export the graph, attach the metadata, ``onnx.checker.check_model(full_check=True)``,
load it with the runtime's :class:`OnnxPolicy` (so the robot's loader accepts it) and compare
it with torch on random valid states plus simulator-recorded ones. Only when parity passes is
the temp file (beside the output) renamed onto the output path; on any failure the temp file
is removed and an existing output file is left untouched.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import onnx

from tb3nav import __version__
from tb3nav.export import graph as graph_mod
from tb3nav.export.graph import DEFAULT_OPSET, ExportError, ExportInputError, graph_summary
from tb3nav.export.metadata import build_metadata, find_eval_file, set_metadata
from tb3nav.export.parity import (
    MAX_ABS_DQ,
    ParityResult,
    check_parity,
    random_states,
    recorded_sim_states,
    sim_available,
)
from tb3nav.provenance import commit, sha256_file, temp_beside
from tb3nav.runtime.policy import OnnxPolicy, PolicyLoadError

DEFAULT_RANDOM_STATES = 10_000
DEFAULT_SIM_STATES = 2_000


@dataclass
class ExportReport:
    """What an export did: output path, parity, metadata and timings (s)."""

    output: Path
    parity: ParityResult
    metadata: dict[str, str]
    graph: dict
    sim_note: str = ""
    timings: dict[str, float] = field(default_factory=dict)


def _save(model: onnx.ModelProto, path: Path) -> None:
    data = model.SerializeToString()
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def export_checkpoint(
    checkpoint: str | os.PathLike,
    output: str | os.PathLike,
    *,
    opset: int = DEFAULT_OPSET,
    exporter: str = "dynamo",
    n_random: int = DEFAULT_RANDOM_STATES,
    n_sim: int = DEFAULT_SIM_STATES,
    seed: int = 0,
    eval_file: str | os.PathLike | None = None,
    tolerance: float = MAX_ABS_DQ,
    log=print,
) -> ExportReport:
    """Export ``checkpoint`` to ``output`` (see module docstring). Raises :class:`ExportError`.

    ``n_sim`` states are recorded from the simulator (stage of the checkpoint, the model's
    contract, random policy) when ``tb3nav.sim`` is importable; ``n_sim=0`` skips them.
    """
    from tb3nav.training.checkpoint import CheckpointError, load_qnetwork

    t0 = time.perf_counter()
    checkpoint = Path(checkpoint)
    output = Path(output)
    if output.suffix != ".onnx":
        raise ExportInputError(f"output {output}: the model file name must end in .onnx")
    if n_random < 1:
        raise ExportInputError(f"n_random: parity needs random states, got {n_random}")
    if n_random + n_sim < 10_000:
        log(f"note: parity on {n_random + n_sim} states (fewer than the default 10,000)")
    try:
        qnet, contract, ckpt = load_qnetwork(checkpoint)
    except (CheckpointError, OSError) as exc:
        raise ExportInputError(str(exc)) from None
    ckpt_sha = sha256_file(checkpoint)
    stage = ckpt.get("stage")
    if eval_file is None:
        eval_path = find_eval_file(checkpoint, stage if isinstance(stage, int) else None)
    else:
        eval_path = Path(eval_file)
        if not eval_path.is_file():
            raise ExportInputError(f"eval summary {eval_path}: no such file")
    timings: dict[str, float] = {"load": time.perf_counter() - t0}

    t = time.perf_counter()
    model = graph_mod.export_graph(qnet, contract.state.state_dim, opset=opset, exporter=exporter)
    model.producer_name = "tb3nav"
    model.producer_version = __version__
    model.doc_string = (
        f"tb3nav Q-network policy: input 'state' float32 [batch, {contract.state.state_dim}] "
        f"(ranges m, goal distance m, goal heading rad); outputs 'q_values' float32 [batch, "
        f"{contract.actions.num_actions}] and 'action' int64 [batch] (argmax). The contract is in "
        f"metadata 'tb3nav.contract'."
    )
    timings["export"] = time.perf_counter() - t

    rng = np.random.default_rng(seed)
    rand = random_states(contract.state, int(n_random), rng)
    sim_states = None
    sim_note = ""
    if n_sim > 0:
        if sim_available():
            t = time.perf_counter()
            try:
                sim_stage = stage if isinstance(stage, int) and 1 <= stage <= 4 else 1
                sim_states = recorded_sim_states(contract, int(n_sim), seed=seed, stage=sim_stage)
            except Exception as exc:
                raise ExportError(f"recording simulator states failed: {type(exc).__name__}: {exc}") from exc
            timings["sim_states"] = time.perf_counter() - t
            sim_note = f"{len(sim_states)} states recorded from stage {sim_stage} with a random policy"
        else:
            sim_note = "tb3nav.sim is not installed: parity on random states only"
            log(f"warning: {sim_note}")

    tmp_paths: list[Path] = []

    def tmp() -> Path:
        tmp_paths.append(temp_beside(output))
        return tmp_paths[-1]

    try:
        # 1) graph + metadata without parity numbers -> check -> runtime load -> parity
        base_meta = build_metadata(
            contract_json=contract.to_json(), checkpoint_path=checkpoint, checkpoint=ckpt,
            checkpoint_sha256=ckpt_sha, opset=opset, exporter=exporter, parity=None, eval_file=eval_path,
        )
        set_metadata(model, base_meta)
        first = tmp()
        _save(model, first)
        t = time.perf_counter()
        try:
            onnx.checker.check_model(str(first), full_check=True)
        except Exception as exc:
            raise ExportError(f"onnx.checker.check_model(full_check=True) failed: {exc}") from exc
        timings["check"] = time.perf_counter() - t
        try:
            policy = OnnxPolicy.load(first)
        except PolicyLoadError as exc:
            raise ExportError(f"the runtime refuses the exported model: {exc}") from exc
        t = time.perf_counter()
        result, q1, a1 = check_parity(qnet, policy, rand, sim_states, tolerance=tolerance)
        timings["parity"] = time.perf_counter() - t
        log(result.line())
        if not result.passed:
            raise ExportError(f"parity check failed, no model written: {result.line()}")

        # 2) final file with the parity numbers; it must reproduce the checked outputs exactly
        parity = result.to_dict()
        parity["sim_states"] = sim_note or "not requested"
        parity["seed"] = int(seed)
        meta = dict(base_meta)
        meta["tb3nav.parity"] = json.dumps(parity, sort_keys=True, separators=(",", ":"))
        set_metadata(model, meta)
        final = tmp()
        _save(model, final)
        onnx.checker.check_model(str(final), full_check=True)
        final_policy = OnnxPolicy.load(final)
        states = rand if sim_states is None else np.concatenate([rand, sim_states])
        q2, a2 = final_policy.run_all(states)
        if not (np.array_equal(q1, q2) and np.array_equal(a1, a2)):
            raise ExportError("the final model file does not reproduce the parity-checked outputs")
        commit(final, output)  # 0644: a model is meant to be copied and read
        tmp_paths.remove(final)
    finally:
        for p in tmp_paths:
            try:
                p.unlink()
            except FileNotFoundError:
                pass
    timings["total"] = time.perf_counter() - t0
    return ExportReport(output=output, parity=result, metadata=meta, graph=graph_summary(model),
                        sim_note=sim_note, timings=timings)

