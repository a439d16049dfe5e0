"""Robustness conditions: the LDS-02 observation mode, the shift table, and the eval_table report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tb3nav.benchmarks import eval_table as ET
from tb3nav.core.contract import PolicyContract
from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.batch_sim import LDS02_RANGE_M, LDS02_RAY_COUNT, BatchSim
from tb3nav.sim.worlds import stage_world

C = PolicyContract()


def sim_at(lidar_model: str, x: float, n: int = 1, **kw) -> BatchSim:
    sim = BatchSim(stage_world(1), n, config=SimConfig(lidar_noise_sigma_m=0.0, lidar_model=lidar_model, **kw),
                   seed=0)
    sim.x[:], sim.y[:], sim.yaw[:] = x, 0.0, 0.0
    return sim


def test_lds02_scans_vary_and_use_nan():
    sim = sim_at("lds02", 0.0, n=3)
    counts = set()
    for _ in range(8):
        r, g = sim.scan_lds02()
        assert r.shape == (3, g.num_ranges) and r.dtype == np.float32
        lo, hi = LDS02_RAY_COUNT
        assert lo <= g.num_ranges <= hi
        assert (g.range_min, g.range_max) == (0.0, 100.0)
        assert abs(g.angle_min) < 0.03
        counts.add(g.num_ranges)
        assert not (r == 0.0).any()  # no return is NaN, never 0.0
    assert len(counts) > 1
    # with dropout the missing rays are NaN
    r, _ = sim_at("lds02", 0.0, dr={"beam_dropout_prob": 0.3}).scan_lds02()
    assert 0.2 < np.isnan(r).mean() < 0.4


def test_lds02_observation_matches_lds01_in_the_open_and_is_blind_up_close():
    a = sim_at("lds01", 0.0).observe()
    b = sim_at("lds02", 0.0).observe()
    assert a.shape == b.shape == (1, C.state.state_dim)
    assert np.allclose(a[0, 24:], b[0, 24:])
    assert np.abs(a[0, :24] - b[0, :24]).max() < 0.05  # walls 1.85 m away, angles jittered
    # the wall 0.14 m ahead of the lidar: valid for an LDS-01 (>= 0.12 m), NaN -> no return
    # (max range) for an LDS-02 (< 0.16 m)
    x = 1.85 - 0.14 - C.robot["lidar_x_m"]  # lidar_x_m < 0: the lidar sits behind the centre
    assert 0.14 < LDS02_RANGE_M[0]
    near01 = sim_at("lds01", x).observe()[0, 0]
    near02 = sim_at("lds02", x).observe()[0, 0]
    assert near01 == pytest.approx(0.14, abs=1e-3)
    assert near02 == pytest.approx(C.state.max_range_m)
    # observe_rows (used after autoreset) takes the same path
    rows = sim_at("lds02", x, n=2).observe_rows(np.array([1]))
    assert rows[0, 0] == pytest.approx(C.state.max_range_m)


def test_lds02_env_is_deterministic_and_bad_model_refused():
    from tb3nav.sim.env import Tb3NavVectorEnv

    outs = []
    for _ in range(2):
        env = Tb3NavVectorEnv(4, config=SimConfig(stage=2, lidar_model="lds02"))
        obs, _ = env.reset(seed=5)
        for _ in range(3):
            obs, *_ = env.step(np.full(4, 2))
        outs.append(obs)
    assert np.array_equal(outs[0], outs[1]) and np.isfinite(outs[0]).all()
    with pytest.raises(ValueError, match="lidar_model"):
        SimConfig(lidar_model="lds03")
    d = SimConfig(lidar_model="lds02").to_dict()
    assert SimConfig.from_dict(json.loads(json.dumps(d))).lidar_model == "lds02"


@pytest.mark.parametrize("name", list(ET.CONDITIONS))
def test_every_condition_builds_a_valid_sim_config(name):
    from tb3nav.training.envs import make_sim_config

    _, over, period, max_steps = ET.CONDITIONS[name]
    cfg = make_sim_config(1, C, max_steps=max_steps, overrides=json.loads(json.dumps(over)))
    assert cfg.contract == C
    if "lidar_noise_sigma_m" in over:
        assert cfg.lidar_noise_sigma_m == over["lidar_noise_sigma_m"]
    for k, v in over.get("dr", {}).items():
        assert getattr(cfg.dr, k) == v
    assert period is None or period < C.control_period_s


def test_dropout_condition_changes_the_observation():
    from tb3nav.core.contract import StateSpec

    nearest = PolicyContract(state=StateSpec(reduction="nearest"))

    def beams(contract, **kw):
        sim = BatchSim(stage_world(1), 64, SimConfig(contract=contract, **kw), seed=0)
        sim.x[:], sim.y[:] = 0.0, 0.0
        return sim.observe()[:, :24]

    top = C.state.max_range_m
    assert (beams(nearest) == top).mean() < 0.01
    # one ray per beam: 30 % of the beams read "no return" (0.0 -> max range)
    assert 0.2 < (beams(nearest, dr={"beam_dropout_prob": 0.3}) == top).mean() < 0.4
    # sector_min: a beam is lost only when all rays of its sector drop out
    assert (beams(C, dr={"beam_dropout_prob": 0.3}) == top).mean() < 0.01


def test_retimed_policy_and_condition_run():
    from tb3nav.training.baselines import make_baseline

    pol = make_baseline("dwa", C)
    res = ET.run_condition(pol, 1, "period0.1", episodes=3, seed=0)
    base = ET.run_condition(pol, 1, "nominal", episodes=3, seed=0)
    assert pol.contract.control_period_s == C.control_period_s  # the policy's own contract is untouched
    for e, b in zip(res.episodes, base.episodes):  # half the period: twice the steps, the same time limit
        assert abs(e["max_steps"] - 2 * b["max_steps"]) <= 1
        if e["outcome"] == "goal" and b["outcome"] == "goal":
            assert e["time_s"] == pytest.approx(e["steps"] * 0.1)
    res2 = ET.run_condition(make_baseline("astar", C), 1, "lds02", episodes=3, seed=0)
    assert res2.summary["episodes"] == 3
    with pytest.raises(ValueError, match="condition"):
        ET.run_condition(pol, 1, "fog", episodes=1, seed=0)


def _random_checkpoint(path: Path, stage: int) -> None:
    import torch

    from tb3nav.training.checkpoint import save_checkpoint
    from tb3nav.training.network import NetworkConfig, QNetwork

    torch.manual_seed(0)
    net = QNetwork(C.state.state_dim, C.actions.num_actions, NetworkConfig())
    save_checkpoint(path, {
        "model": net.state_dict(), "target_model": net.state_dict(), "network": NetworkConfig().to_dict(),
        "state_dim": C.state.state_dim, "num_actions": C.actions.num_actions, "contract": C.to_json(),
        "config": json.dumps({"stage": stage}), "stage": stage, "command": "tb3nav train --stage 1 (test)",
        "counters": {"env_steps": 1, "wall_s": 0.1},
    })


def test_eval_table_writes_the_report(tmp_path, capsys):
    import argparse

    models = tmp_path / "models"
    models.mkdir()
    _random_checkpoint(models / "stage1.pt", 1)
    _random_checkpoint(models / "stage1_dr.pt", 1)
    parser = argparse.ArgumentParser()
    ET.add_arguments(parser)
    out = tmp_path / "docs" / "evaluation.md"
    args = parser.parse_args(["--stages", "1", "--episodes", "4", "--models", str(models),
                              "--out", str(out), "--img", str(tmp_path / "img"), "--json", str(tmp_path / "r.json"),
                              "--conditions", "nominal,drop0.3,noise0.03"])
    assert ET.main(args) == 0
    text = out.read_text()
    for needle in ("### Stage 1", "| stage1 |", "| stage1_dr |", "| dwa |", "| dwa@0.22 |", "| apf |",
                   "| astar |", "`drop0.3`", "## Goal check", "python benchmarks/eval_table.py"):
        assert needle in text, needle
    assert (tmp_path / "img" / "eval_trajectories_stage1.png").stat().st_size > 1000
    assert (tmp_path / "img" / "eval_robustness.png").stat().st_size > 1000
    rep = json.loads((tmp_path / "r.json").read_text())
    nominal = rep["nominal"]["1"]
    assert set(nominal) == {"stage1", "stage1_dr", "dwa", "dwa@0.22", "apf", "astar"}
    for row in nominal.values():
        assert row["success"] + row["collision"] + row["timeout"] == pytest.approx(1.0)
    assert rep["robust"]["1"]["dwa"]["nominal"] == nominal["dwa"]
    assert len(rep["goal_lines"]) == 2  # one per model
    # --render-json re-writes the same report from the numbers of that run
    again = tmp_path / "again.md"
    assert ET.main(parser.parse_args(["--render-json", str(tmp_path / "r.json"), "--out", str(again)])) == 0
    assert again.read_text() == text
    assert ET.stage_block(text) == ET.markdown_text(ET.load_report(tmp_path / "r.json"))


def test_eval_table_bad_arguments(capsys):
    import argparse

    parser = argparse.ArgumentParser()
    ET.add_arguments(parser)
    assert ET.main(parser.parse_args(["--stages", "5"])) == 2
    assert ET.main(parser.parse_args(["--conditions", "fog"])) == 2
    assert "fog" in capsys.readouterr().err
