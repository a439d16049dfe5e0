"""The tb3nav keys written into an ONNX model's ``metadata_props`` (all values are strings).

``tb3nav.format`` (``tb3nav-onnx-v1``; the runtime refuses others), ``tb3nav.contract`` (the full
PolicyContract JSON), the training provenance (``stage(s)``, ``training_config``, ``network``,
``counters``, ``version``, ``git_revision``, ``checkpoint`` and its ``sha256``, ``export_time``,
``exporter``, ``opset``), the shapes (``state_dim``, ``state_layout``, ``num_actions``), ``parity``
and the eval (``eval``, ``eval_source``, ``eval_matches``). The table: docs/export.md, "Metadata"."""

from __future__ import annotations

import json
import os
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import onnx

from tb3nav.provenance import git_revision
from tb3nav.core.contract import PolicyContract
from tb3nav.runtime.policy import CONTRACT_KEY, FORMAT_KEY, FORMAT_VERSION

KEY_PREFIX = "tb3nav."
# keys whose values are JSON (pretty-printed by `tb3nav inspect`)
JSON_KEYS = (
    CONTRACT_KEY, "tb3nav.stages", "tb3nav.state_layout", "tb3nav.training_config", "tb3nav.network", "tb3nav.counters",
    "tb3nav.parity", "tb3nav.eval",
)


def find_eval_file(checkpoint: str | os.PathLike, stage: int | None) -> Path | None:
    """The eval summary beside a checkpoint: ``<ckpt>.eval.json``, ``<stem>.eval.json`` or
    ``stage<N>.eval.json`` (first that exists), else None."""
    ckpt = Path(checkpoint)
    candidates = [ckpt.with_name(ckpt.name + ".eval.json"), ckpt.with_suffix(".eval.json")]
    if stage is not None and ckpt.name.startswith("stage"):  # a stage model's report, not a general one's
        candidates.append(ckpt.with_name(f"stage{int(stage)}.eval.json"))
    for c in candidates:
        if c.is_file():
            return c
    return None


def load_eval_summary(path: Path, checkpoint_sha256: str) -> tuple[str, str]:
    """(compact JSON text, matches) for an eval file; ValueError naming the file if bad."""
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"eval summary {path}: not readable JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"eval summary {path}: expected a JSON object")
    sha = None
    for key in ("model_sha256", "checkpoint_sha256", "sha256"):
        if isinstance(data.get(key), str):
            sha = data[key]
            break
    matches = "unknown" if sha is None else ("true" if sha == checkpoint_sha256 else "false")
    return json.dumps(data, sort_keys=True, separators=(",", ":")), matches


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def _jsonable(value: Any) -> Any:
    """Drop what is not plain JSON (tensors, ...) from a counters-like dict."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items() if _is_plain(v)}
    return value


def _is_plain(v: Any) -> bool:
    if isinstance(v, (str, int, float, bool)) or v is None:
        return True
    if isinstance(v, (list, tuple)):
        return all(_is_plain(x) for x in v)
    if isinstance(v, dict):
        return all(_is_plain(x) for x in v.values())
    return False


def build_metadata(
    *,
    contract_json: str,
    checkpoint_path: str | os.PathLike,
    checkpoint: dict[str, Any],
    checkpoint_sha256: str,
    opset: int,
    exporter: str,
    parity: dict[str, Any] | None,
    eval_file: Path | None,
) -> dict[str, str]:
    """All tb3nav metadata for a model exported from ``checkpoint`` (str -> str)."""
    import torch

    from tb3nav import __version__

    stage = checkpoint.get("stage")
    stages = checkpoint.get("stages", [stage] if stage is not None else [])
    config = checkpoint.get("config")
    meta: dict[str, str] = {
        FORMAT_KEY: FORMAT_VERSION,
        CONTRACT_KEY: contract_json,
        "tb3nav.stage": "" if stage is None else str(stage),
        "tb3nav.stages": _json(list(stages) if isinstance(stages, (list, tuple)) else [stages]),
        "tb3nav.training_config": config if isinstance(config, str) else _json(config),
        "tb3nav.network": _json(checkpoint.get("network")),
        "tb3nav.state_dim": str(int(checkpoint["state_dim"])),
        "tb3nav.state_layout": _json(PolicyContract.from_json(contract_json).state.layout()),
        "tb3nav.num_actions": str(int(checkpoint["num_actions"])),
        "tb3nav.counters": _json(_jsonable(checkpoint.get("counters", {}))),
        "tb3nav.version": __version__,
        "tb3nav.git_revision": git_revision() or "unknown",
        "tb3nav.checkpoint": Path(checkpoint_path).name,
        "tb3nav.checkpoint_sha256": checkpoint_sha256,
        "tb3nav.export_time": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "tb3nav.exporter": f"torch.onnx.export ({exporter}), torch {torch.__version__}, onnx {onnx.__version__}",
        "tb3nav.opset": str(int(opset)),
    }
    if parity is not None:
        meta["tb3nav.parity"] = _json(parity)
    if eval_file is not None:
        text, matches = load_eval_summary(eval_file, checkpoint_sha256)
        meta["tb3nav.eval"] = text
        meta["tb3nav.eval_source"] = eval_file.name
        meta["tb3nav.eval_matches"] = matches
    return meta


def set_metadata(model: onnx.ModelProto, meta: dict[str, str]) -> None:
    """Replace the tb3nav keys of ``model.metadata_props`` with ``meta`` (others are kept)."""
    keep = [(p.key, p.value) for p in model.metadata_props if not p.key.startswith(KEY_PREFIX)]
    del model.metadata_props[:]
    for k, v in keep + sorted(meta.items()):
        if not isinstance(v, str):
            raise TypeError(f"metadata {k}: value must be a str, got {type(v).__name__}")
        p = model.metadata_props.add()
        p.key, p.value = k, v
