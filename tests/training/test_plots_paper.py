"""Learning-curve grouping/plots and the paper benchmark's resumable job logic (no training)."""

from __future__ import annotations

import csv
import importlib.util
import json
from pathlib import Path

import numpy as np

from tb3nav.training.plots import group_curves, load_run, moving_average, plot_runs, summarize

ROOT = Path(__file__).resolve().parents[2]


def _fake_run(folder: Path, stage: int, target: str, seed: int, rewards: list[float]) -> Path:
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps({"stage": stage, "target": target, "seed": seed, "preset": "paper"}))
    with (folder / "episodes.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["episode", "env", "total_reward", "steps", "outcome", "goals", "epsilon", "mean_max_q",
                    "path_length_m", "env_steps", "wall_s"])
        for i, r in enumerate(rewards):
            w.writerow([i + 1, 0, r, 10, "goal" if r > 0 else "collision", int(r > 0), 0.5, r / 2, 1.0, 10 * i, i])
    return folder


def test_moving_average():
    assert np.allclose(moving_average(np.array([1.0, 2, 3, 4]), 2), [1.0, 1.5, 2.5, 3.5])


def test_group_and_plot(tmp_path):
    runs = [load_run(_fake_run(tmp_path / f"s1-double-{s}", 1, "double", s, [1.0 + s, -1.0, 3.0])) for s in range(2)]
    runs.append(load_run(_fake_run(tmp_path / "s1-dqn-0", 1, "dqn", 0, [-5.0, -5.0])))
    g = group_curves(runs, "total_reward", window=1)
    assert g[(1, "double")]["n_seeds"] == 2 and g[(1, "double")]["episodes"] == 3
    assert np.allclose(g[(1, "double")]["mean"], [1.5, -1.0, 3.0])
    assert np.allclose(g[(1, "double")]["lo"], [1.0, -1.0, 3.0])
    rows = {r["target"]: r for r in summarize(runs)}
    assert rows["double"]["success_last"][0] == 2 / 3 and rows["dqn"]["success_last"][0] == 0.0
    png = plot_runs(runs, tmp_path / "fig.png", window=2, title="t")
    assert png.stat().st_size > 1000


def _paper_module():
    spec = importlib.util.spec_from_file_location("paper_figures", ROOT / "benchmarks" / "paper_figures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_paper_figures_builds_the_sweep_grid(tmp_path):
    import argparse

    pf = _paper_module()
    parser = argparse.ArgumentParser()
    pf.add_arguments(parser)
    args = parser.parse_args(["--stages", "1,2", "--seeds", "0-4", "--episodes", "300", "--runs", str(tmp_path)])
    spec = pf.build_spec(args)
    jobs = spec.jobs()
    assert len(jobs) == 20 and [j.name for j in jobs[:4]] == [
        "stage1-double-seed0", "stage1-dqn-seed0", "stage2-double-seed0", "stage2-dqn-seed0"]
    cfg = jobs[0].config()
    assert cfg.preset == "paper" and cfg.episodes == 300 and cfg.robotis_compat.target_sync == "episode"
    from tb3nav.training.sweep import plan

    assert {state for _, state in plan(spec, tmp_path)} == {"new"}
