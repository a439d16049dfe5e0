"""Evaluation on Nav2 maps with scenario files and on any world: the same engine and metrics."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tb3nav.sim.nav2map import OFFICE_MAP, load_nav2_map
from tb3nav.sim.scenarios import Scenario
from tb3nav.training.rollout import RolloutConfig, run_set
from tb3nav.training.worldsets import WorldSet, optimal_length, optimal_planner, seeded_scenarios, write_scenario_file

ROOT = Path(__file__).resolve().parents[2]


def test_seeded_scenarios_are_deterministic_and_far_enough() -> None:
    w = load_nav2_map(OFFICE_MAP)
    a = seeded_scenarios(w, 4, seed=7, min_distance_m=5.0)
    assert a == seeded_scenarios(w, 4, seed=7, min_distance_m=5.0)
    assert all(np.hypot(s.goal_x - s.start_x, s.goal_y - s.start_y) >= 5.0 for s in a)


def test_any_world_plugs_in_with_path_guidance() -> None:
    """A geometric world (no grid: rasterised for the planner) as a ``path`` set."""
    from tb3nav.sim.worlds import stage_world
    from tb3nav.training.baselines import make_baseline

    w = stage_world(2)
    scen = (Scenario(-1.2, -1.2, 0.0, 1.2, 1.2), Scenario(1.2, -1.2, 3.0, -1.2, 1.0))
    opt = optimal_planner(w, 0.105)
    ws = WorldSet("stage2-path", "worlds", (w,), (scen,), (tuple(optimal_length(opt, s) for s in scen),), "path")
    for name in ("dwa", "astar"):
        r = run_set(make_baseline(name), ws, RolloutConfig(record=2))
        s = r.summary
        assert s["episodes"] == 2 and s["success_rate"] == 1.0, (name, s)
        assert 0 < s["p5_clearance_m"] and s["min_clearance_m"] <= s["p5_clearance_m"]
        straight = np.mean([np.hypot(x.goal_x - x.start_x, x.goal_y - x.start_y) for x in scen])
        assert s["mean_path_length_m"] >= straight - 0.2  # driven until within the goal tolerance
        assert s["mean_optimal_path_m"] >= straight
        assert len(r.trajectories) == 2 and len(r.paths) == (2 if name == "dwa" else 0)


def test_eval_cli_on_a_nav2_map_with_a_scenario_file(tmp_path) -> None:
    model = ROOT / "models" / "general.onnx"
    f = write_scenario_file(tmp_path / "s.yaml", [Scenario(1.0, 5.0, 0.0, 6.5, 5.0), Scenario(5.0, 3.0, 1.57, 6.5, 7.0)])
    out = tmp_path / "r.json"
    p = subprocess.run([sys.executable, "-m", "tb3nav", "eval", str(model), "--map", str(OFFICE_MAP), "--scenarios",
                        str(f), "--compare", "model,dwa,apf,astar", "--json", str(out), "--plot",
                        str(tmp_path / "r.png")], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(out.read_text())
    res = d["sets"]["office:s.yaml"]
    assert set(res) == {"model", "dwa", "apf", "astar"} and d["guidance"] == "path"
    for r in res.values():
        s = r["summary"]
        for k in ("success_rate", "collision_rate", "timeout_rate", "mean_time_to_goal_s", "mean_path_length_m",
                  "mean_time_ratio", "spl", "min_clearance_m", "p5_clearance_m", "time_efficiency"):
            assert k in s
        assert len(r["episodes"]) == 2
    assert res["astar"]["summary"]["success_rate"] == 1.0
    assert d["policies"]["dwa"]["action_set"] == "8 actions (a stop, turns in place)"
    assert (tmp_path / "r.png").stat().st_size > 10_000
    bad = tmp_path / "bad.csv"
    bad.write_text("start_x,start_y,goal_x,goal_y\n1,5,6.5,5\n1,5,40,5\n")
    p = subprocess.run([sys.executable, "-m", "tb3nav", "eval", "--policy", "dwa", "--map", str(OFFICE_MAP),
                        "--scenarios", str(bad)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "bad.csv:3: goal (40.0, 5.0) is outside the map" in p.stderr
