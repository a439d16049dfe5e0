"""The general preset end to end at toy size: mixture of worlds + contract v2 -> checkpoint ->
ONNX (v2 layout in the metadata) -> the runtime's OnnxPolicy; and world-set evaluation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tb3nav.training.train_config import ConfigError, make_config, parse_set
from tb3nav.training.trainer import Trainer, prepare_run_folder

TINY = ["total_steps=600", "minutes=0", "train_start=64", "batch_size=32", "hidden=32,32",
        "updates_per_step=1", "tensorboard=false", "checkpoint_every=0",
        'mixture={"stages": [2], "procedural_slots": 1, "envs_per_slot": 3, "regenerate_steps": 50}']


def test_general_preset_contract_v2():
    cfg = make_config("general")
    c = cfg.contract
    assert c.version == 2 and c.state.history_len == 3 and c.state.extras == ("prev_linear", "prev_angular")
    assert c.actions.command(5) == (0.0, 0.0) and max(c.actions.linears) == 0.15
    assert cfg.worlds == "mixture" and cfg.sim.reward == "progress"


def test_general_trains_exports_and_runs(tmp_path):
    from tb3nav.export.exporter import export_checkpoint
    from tb3nav.runtime.policy import OnnxPolicy

    cfg = make_config("general", parse_set(TINY))
    out = tmp_path / "run"
    prepare_run_folder(out, resume=False, force=False)
    res = Trainer(cfg, out, progress=False).run()
    assert res["counters"]["env_steps"] >= 600 and res["counters"]["updates"] > 0
    onnx_path = tmp_path / "g.onnx"
    export_checkpoint(out / "final.pt", onnx_path)
    pol = OnnxPolicy(onnx_path)
    assert pol.contract == cfg.contract and pol.state_dim == 76 and pol.num_actions == 8
    layout = json.loads(pol.metadata["tb3nav.state_layout"])
    assert [p["name"] for p in layout][:3] == ["ranges", "ranges_t-1", "ranges_t-2"]
    assert 0 <= pol.act(np.zeros(76, dtype=np.float32)) < 8


def test_run_set_metrics():
    from tb3nav.training.baselines import make_baseline
    from tb3nav.training.rollout import run_set
    from tb3nav.training.worldsets import procedural_set, stage_set

    for ws in (stage_set(2, 6, seed=11), procedural_set(3, moving=True)):
        s = run_set(make_baseline("dwa"), ws).summary
        assert s["episodes"] == ws.episodes == sum(map(len, ws.scenarios))
        assert math.isclose(s["success_rate"] + s["collision_rate"] + s["timeout_rate"], 1.0)
        assert s["min_clearance_m"] <= s["p5_clearance_m"]
    # A* + pure pursuit binds one planner per world (a copy of the policy each)
    pol = make_baseline("astar")
    s = run_set(pol, procedural_set(2, moving=False)).summary
    assert s["episodes"] == 2 and s["worlds"] == 2 and pol.plans == 1


def test_mixture_key_refused():
    with pytest.raises(ConfigError, match=r"unknown key 'mixture.slots' \(did you mean mixture"):
        make_config("general", parse_set(['mixture={"slots": 3}']))
