"""The shipped models: every models/stage<N>.pt has an up-to-date models/stage<N>.onnx that the
runtime accepts, with passing parity, and that evaluates exactly like its checkpoint."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
import torch

from tb3nav.core.contract import PolicyContract
from tb3nav.runtime.policy import OnnxPolicy
from tb3nav.training.evaluate import load_policy
from tb3nav.training.rollout import run_set
from tb3nav.training.worldsets import stage_set

MODELS = Path(__file__).resolve().parents[2] / "models"
SHIPPED = sorted(MODELS.glob("stage*.pt"))


def test_models_are_shipped():
    assert SHIPPED, f"no models/stage<N>.pt in {MODELS}"


@pytest.mark.parametrize("pt", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_onnx_is_exported_from_the_shipped_checkpoint(pt):
    onnx_path = pt.with_suffix(".onnx")
    assert onnx_path.is_file(), f"{onnx_path} missing: run `tb3nav export {pt} -o {onnx_path}`"
    policy = OnnxPolicy.load(onnx_path)
    meta = policy.metadata
    assert meta["tb3nav.checkpoint_sha256"] == hashlib.sha256(pt.read_bytes()).hexdigest(), (
        f"{onnx_path} is stale: re-export it from {pt}")
    ckpt = torch.load(pt, map_location="cpu", weights_only=True)
    assert policy.contract == PolicyContract.from_json(ckpt["contract"])
    assert meta["tb3nav.stage"] == str(ckpt["stage"])
    assert pt.stem.removeprefix("stage").startswith(str(ckpt["stage"]))  # stage<N>[_variant].pt
    parity = json.loads(meta["tb3nav.parity"])
    assert parity["passed"] and parity["n_random"] >= 10_000 and parity["n_sim"] > 0
    assert parity["max_abs_dq"] <= 1e-5 and parity["argmax_agreement"] == 1.0


@pytest.mark.parametrize("pt", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_onnx_evaluates_like_its_checkpoint(pt):
    stage = int(torch.load(pt, map_location="cpu", weights_only=True)["stage"])
    p_pt, p_onnx = load_policy(pt), load_policy(pt.with_suffix(".onnx"))
    ws = stage_set(stage, 16, 11, p_pt.contract)
    r_pt, r_onnx = run_set(p_pt, ws), run_set(p_onnx, ws)
    assert r_onnx.episodes == r_pt.episodes
    assert r_onnx.summary == r_pt.summary
