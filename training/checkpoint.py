"""Checkpoints: atomic save, validated load, and a Q-network loader for export/eval.

A checkpoint is a plain dict saved with ``torch.save`` that loads with ``weights_only=True``
(tensors, numbers, strings, lists, dicts): ``format`` (``CKPT_FORMAT``), ``model`` /
``target_model`` (state_dicts), ``network``, ``state_dim``, ``num_actions``, ``contract`` (JSON),
``config`` (the TrainConfig JSON), ``stage``, ``counters``, optional ``optimizer``, ``rng`` and
``resume`` (the layout: docs/training.md, "Module notes"). Saving is atomic
(:func:`tb3nav.provenance.atomic_write_bytes`): a crash or a failed write leaves the old file."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch

from tb3nav.provenance import AtomicWriteError, atomic_write_bytes
from tb3nav.core.contract import ContractError, PolicyContract
from tb3nav.training.network import NetworkConfig, QNetwork

CKPT_FORMAT = "tb3nav-ckpt-v1"
REQUIRED_KEYS = ("format", "model", "network", "state_dim", "num_actions", "contract")


class CheckpointError(ValueError):
    """A checkpoint file that cannot be read or does not hold a valid tb3nav checkpoint."""


class CheckpointWriteError(AtomicWriteError):
    """Writing a checkpoint failed (e.g. no space left); the previous file is intact."""


def save_checkpoint(path: str | os.PathLike, ckpt: dict[str, Any]) -> None:
    """Atomically save a checkpoint dict (see module docstring for the layout)."""
    if not isinstance(ckpt, dict):
        raise TypeError(f"checkpoint: expected a dict, got {type(ckpt).__name__}")
    ckpt = dict(ckpt)
    ckpt.setdefault("format", CKPT_FORMAT)
    atomic_write_bytes(path, lambda f: torch.save(ckpt, f), what="checkpoint", error=CheckpointWriteError)


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Load and validate a checkpoint; :class:`CheckpointError` naming the file if it is bad."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path}: no such file")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for torn/corrupt files
        raise CheckpointError(
            f"checkpoint {path}: cannot be read (corrupt, truncated or not a torch file: "
            f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    if not isinstance(ckpt, dict):
        raise CheckpointError(f"checkpoint {path}: expected a dict, got {type(ckpt).__name__}")
    if ckpt.get("format") != CKPT_FORMAT:
        raise CheckpointError(
            f"checkpoint {path}: format {ckpt.get('format')!r} is not {CKPT_FORMAT!r}"
        )
    missing = [k for k in REQUIRED_KEYS if k not in ckpt]
    if missing:
        raise CheckpointError(f"checkpoint {path}: missing key(s) {missing}")
    return ckpt


def network_config_from_dict(d: dict[str, Any]) -> NetworkConfig:
    """A :class:`NetworkConfig` from its ``to_dict()``; ValueError on unknown keys."""
    known = set(NetworkConfig.__dataclass_fields__)
    unknown = set(d) - known
    if unknown:
        raise ValueError(f"network config: unknown field(s) {sorted(unknown)}")
    d = dict(d)
    for key in ("hidden", "conv_channels", "scan_shape"):
        if key in d:
            d[key] = tuple(int(h) for h in d[key])
    return NetworkConfig(**d)


def contract_of(ckpt: dict[str, Any], path: str | os.PathLike = "<checkpoint>") -> PolicyContract:
    """The :class:`PolicyContract` stored in a checkpoint dict."""
    try:
        c = ckpt["contract"]
        return PolicyContract.from_dict(c) if isinstance(c, dict) else PolicyContract.from_json(c)
    except ContractError as exc:
        raise CheckpointError(f"checkpoint {path}: bad contract ({exc})") from None


def build_qnetwork(ckpt: dict[str, Any], key: str = "model", path: str | os.PathLike = "<checkpoint>") -> QNetwork:
    """A QNetwork with the weights ``ckpt[key]`` (not switched to eval mode)."""
    try:
        net = QNetwork(int(ckpt["state_dim"]), int(ckpt["num_actions"]), network_config_from_dict(ckpt["network"]))
        net.load_state_dict(ckpt[key])
    except (RuntimeError, ValueError, TypeError, KeyError) as exc:
        raise CheckpointError(f"checkpoint {path}: weights do not match the network ({exc})") from None
    return net


def load_qnetwork(path: str | os.PathLike) -> tuple[QNetwork, PolicyContract, dict[str, Any]]:
    """Load a checkpoint's online network (eval mode, CPU), its contract and the dict."""
    ckpt = load_checkpoint(path)
    contract = contract_of(ckpt, path)
    if int(ckpt["state_dim"]) != contract.state.state_dim:
        raise CheckpointError(
            f"checkpoint {path}: state_dim {ckpt['state_dim']} != contract state_dim {contract.state.state_dim}"
        )
    if int(ckpt["num_actions"]) != contract.actions.num_actions:
        raise CheckpointError(
            f"checkpoint {path}: num_actions {ckpt['num_actions']} != contract num_actions "
            f"{contract.actions.num_actions}"
        )
    net = build_qnetwork(ckpt, "model", path)
    net.eval()
    return net, contract, ckpt


def average_checkpoints(paths: list[str | os.PathLike]) -> dict[str, Any]:
    """A checkpoint whose online weights are the mean of ``paths``' (stochastic weight averaging
    over snapshots of ONE run, Izmailov et al. 2018); the rest (contract, config, counters) is
    the last file's, plus ``averaged_from`` (the file names). Contracts and networks must match."""
    if not paths:
        raise CheckpointError("average_checkpoints: no checkpoints given")
    cks = [load_checkpoint(p) for p in paths]
    contracts = {contract_of(c, p).to_json() for c, p in zip(cks, paths)}
    if len(contracts) != 1 or len({json.dumps(c["network"], sort_keys=True) for c in cks}) != 1:
        raise CheckpointError("average_checkpoints: the checkpoints have different contracts or networks")
    out = dict(cks[-1])
    out["model"] = {k: sum(c["model"][k].double() for c in cks).div(len(cks)).to(cks[-1]["model"][k].dtype)
                    for k in cks[-1]["model"]}
    out["target_model"] = out["model"]
    out.pop("optimizer", None)
    out["averaged_from"] = [Path(p).name for p in paths]
    return out
