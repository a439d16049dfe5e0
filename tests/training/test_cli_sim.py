"""`tb3nav train` / `eval` / `plot` end to end on the real simulator (tiny runs)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("tb3nav.sim.env")

from tb3nav.cli import main as tb3nav  # noqa: E402
from tb3nav.training import checkpoint as ck  # noqa: E402

TINY = ["--num-envs", "4", "--set", "train_start=100", "--set", "batch_size=32", "--set", "hidden=16,16",
        "--set", "tensorboard=false", "--no-progress"]


def _train(out, *extra):
    return tb3nav(["train", "--stage", "1", "--total-steps", "300", "--out", str(out), *TINY, *extra])


def test_train_resume_eval_plot(tmp_path, capsys):
    out = tmp_path / "run"
    assert _train(out, "--set", "reduction=nearest", "--target", "dqn") == 0
    d = ck.load_checkpoint(out / "final.pt")
    assert d["counters"]["env_steps"] == 300 and d["stage"] == 1 and d["target_rule"] == "dqn"
    assert json.loads(d["config"])["sim"]["contract"]["state"]["reduction"] == "nearest"  # the alias's one home
    # the same folder again: refused without --resume/--force
    assert _train(out) == 2
    assert "holds another run" in capsys.readouterr().err
    assert tb3nav(["train", "--resume", str(out), "--total-steps", "600", "--no-progress"]) == 0
    assert ck.load_checkpoint(out / "final.pt")["counters"]["env_steps"] == 600
    # resume cannot change the recipe
    assert tb3nav(["train", "--resume", str(out), "--set", "lr=0.1", "--no-progress"]) == 2
    assert "cannot change ['learner.lr']" in capsys.readouterr().err
    assert tb3nav(["train", "--resume", str(out), "--set", "reduction=sector_min", "--no-progress"]) == 2
    assert "cannot change ['sim.contract.state.reduction']" in capsys.readouterr().err
    # the run's own value is no change (nothing left to train: the stop condition is reached)
    assert tb3nav(["train", "--resume", str(out), "--set", "contract.state.reduction=nearest", "--no-progress"]) == 0

    j, png = tmp_path / "eval.json", tmp_path / "traj.png"
    assert tb3nav(["eval", str(out / "final.pt"), "--episodes", "6", "--seed", "3",
                   "--json", str(j), "--plot", str(png), "--trajectories", "3"]) == 0
    rep = json.loads(j.read_text())
    for k in ("sets", "policies", "episodes", "seed", "set_kind", "model", "model_sha256", "git_revision", "config"):
        assert k in rep
    assert rep["episodes"] == 6 and rep["seed"] == 3 and list(rep["sets"]) == ["stage1"]  # the model's stage
    res = rep["sets"]["stage1"]["model"]["summary"]
    for k in ("success_rate", "collision_rate", "timeout_rate", "mean_time_to_goal_s", "mean_path_length_m", "spl",
              "mean_time_ratio", "min_clearance_m", "p5_clearance_m", "time_efficiency"):
        assert k in res
    assert abs(res["success_rate"] + res["collision_rate"] + res["timeout_rate"] - 1.0) < 1e-9
    # the env was built from the MODEL's contract (nearest), not the default (sector_min)
    assert rep["policies"]["model"]["contract"]["state"]["reduction"] == "nearest"
    assert png.stat().st_size > 1000
    # the same scenarios give the same numbers
    j2 = tmp_path / "eval2.json"
    assert tb3nav(["eval", str(out / "final.pt"), "--episodes", "6", "--seed", "3", "--json", str(j2)]) == 0
    r2 = json.loads(j2.read_text())
    assert r2["sets"] == rep["sets"]

    import math

    from tb3nav.training.evaluate import TorchPolicy, value_bias

    vb = value_bias(TorchPolicy(out / "final.pt"), 1, episodes=3, seed=0)
    assert vb["steps"] > 0 and all(math.isfinite(vb[k]) for k in ("mean_max_q", "mean_return", "bias"))
    assert abs(vb["bias"] - (vb["mean_max_q"] - vb["mean_return"])) < 1e-6
    assert 0 <= vb["ended_episodes"] <= 3 and math.isfinite(vb["bias_ended"]) == (vb["ended_episodes"] > 0)

    fig = tmp_path / "curves.png"
    assert tb3nav(["plot", str(out), "-o", str(fig), "--window", "5"]) == 0
    assert fig.stat().st_size > 1000


@pytest.mark.parametrize("argv,msg", [
    (["--stage", "9"], "sim.stage: must be 1-4, got 9"),
    (["--stage", "1", "--set", "gamma=2"], "gamma"),
    (["--stage", "1", "--set", "nosuch=1"], "unknown key 'nosuch'"),
    (["--stage", "1", "--set", "sim.nosuch=1"], "nosuch"),
    (["--stage", "1", "--preset", "paper", "--set", "sim.dr.beam_dropout_prob=1.5"], "beam_dropout_prob"),
])
def test_train_bad_input_is_refused_before_writing(tmp_path, capsys, argv, msg):
    out = tmp_path / "run"
    assert tb3nav(["train", "--out", str(out), *argv]) == 2
    assert msg in capsys.readouterr().err
    assert not out.exists()


def test_eval_bad_model(tmp_path, capsys):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    assert tb3nav(["eval", str(bad), "--stage", "1", "--episodes", "2"]) == 2
    assert "bad.pt" in capsys.readouterr().err
