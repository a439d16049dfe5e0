"""Evaluation on a Nav2 map with a scenario file: every policy on the same scenarios."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tb3nav.sim.nav2map import OFFICE_MAP, load_nav2_map
from tb3nav.training.map_eval import (MapEvalConfig, WorldSet, evaluate_sets, seeded_world_set, time_efficiency,
                                      write_scenario_file)

ROOT = Path(__file__).resolve().parents[2]


def test_time_efficiency_formula() -> None:
    s = time_efficiency(np.array([True, True, True, False]), np.array([10.0, 30.0, 100.0, 10.0]),
                        np.array([10.0, 10.0, 10.0, 10.0]))
    np.testing.assert_allclose(s, [0.5, 1 / 3, 1 / 8, 0.0])


def test_seeded_world_set_is_deterministic_and_far_enough() -> None:
    w = load_nav2_map(OFFICE_MAP)
    a = seeded_world_set(w, 4, seed=7, min_distance_m=5.0)
    assert a.scenarios == seeded_world_set(w, 4, seed=7, min_distance_m=5.0).scenarios
    assert all(np.hypot(s.goal_x - s.start_x, s.goal_y - s.start_y) >= 5.0 for s in a.scenarios)


def test_any_world_plugs_in_with_the_same_metrics() -> None:
    """A geometric world (no grid: rasterised for the planner) as a (world, scenarios) pair."""
    from tb3nav.sim.scenarios import Scenario
    from tb3nav.sim.worlds import stage_world
    from tb3nav.training.baselines import make_baseline

    scen = [Scenario(-1.2, -1.2, 0.0, 1.2, 1.2), Scenario(1.2, -1.2, 3.0, -1.2, 1.0)]
    pols = {"dwa": make_baseline("dwa"), "astar": make_baseline("astar")}
    res = evaluate_sets(pols, [(stage_world(2), scen)], MapEvalConfig(record=2))
    for name, r in res["stage2"].items():
        s = r.summary
        assert s["episodes"] == 2 and s["success_rate"] == 1.0, (name, s)
        assert 0 < s["p5_clearance_m"] and s["min_clearance_m"] <= s["p5_clearance_m"]
        assert 0 < s["time_efficiency"] <= 0.5
        straight = np.mean([np.hypot(x.goal_x - x.start_x, x.goal_y - x.start_y) for x in scen])
        assert s["mean_path_length_m"] >= straight - 0.2  # driven until within the goal tolerance
        assert s["mean_optimal_path_m"] >= straight
        assert len(r.trajectories) == 2


def test_eval_cli_on_a_nav2_map_with_a_scenario_file(tmp_path) -> None:
    model = ROOT / "models" / "stage2.onnx"
    if not model.is_file():
        pytest.skip("models/stage2.onnx not shipped in this checkout")
    from tb3nav.sim.scenarios import Scenario

    f = write_scenario_file(tmp_path / "s.yaml", [Scenario(1.0, 5.0, 0.0, 6.5, 5.0), Scenario(5.0, 3.0, 1.57, 6.5, 7.0)])
    out = tmp_path / "r.json"
    p = subprocess.run([sys.executable, "-m", "tb3nav", "eval", str(model), "--map", str(OFFICE_MAP), "--scenarios",
                        str(f), "--compare", "model,dwa,apf,astar", "--json", str(out), "--plot",
                        str(tmp_path / "r.png")], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(out.read_text())
    res = d["sets"]["office:s.yaml"]
    assert set(res) == {"model", "dwa", "apf", "astar"}
    for r in res.values():
        s = r["summary"]
        for k in ("success_rate", "collision_rate", "timeout_rate", "mean_time_to_goal_s", "mean_path_length_m",
                  "min_clearance_m", "p5_clearance_m", "time_efficiency"):
            assert k in s
        assert len(r["episodes"]) == 2
    assert res["astar"]["summary"]["success_rate"] == 1.0
    assert (tmp_path / "r.png").stat().st_size > 10_000
    bad = tmp_path / "bad.csv"
    bad.write_text("start_x,start_y,goal_x,goal_y\n1,5,6.5,5\n1,5,40,5\n")
    p = subprocess.run([sys.executable, "-m", "tb3nav", "eval", "--policy", "dwa", "--map", str(OFFICE_MAP),
                        "--scenarios", str(bad)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "bad.csv:3: goal (40.0, 5.0) is outside the map" in p.stderr
