"""The run recorder on its own: rows, checkpoints and counters, without drawing random numbers."""

from __future__ import annotations

import csv
import random

import numpy as np
import torch

from tb3nav.training import checkpoint as ck
from tb3nav.training.train_config import make_config, parse_set
from tb3nav.training.run_recorder import CSV_FIELDS, RunRecorder, prepare_run_folder
from tb3nav.training.replay import ReplayBuffer
from tb3nav.training.trainer import Learner


def _states(np_rng, buffer):
    return (random.getstate(), np.random.get_state()[1].tobytes(), torch.get_rng_state().numpy().tobytes(),
            np_rng.bit_generator.state, buffer.rng.bit_generator.state)


def test_recorder_writes_rows_and_checkpoints_and_draws_no_random_numbers(tmp_path):
    cfg = make_config("fast", {"stage": 1}, parse_set(["total_steps=6", "minutes=0", "hidden=8", "tensorboard=true",
                                                       "checkpoint_every=1"]))
    c = cfg.contract
    learner = Learner(cfg, c.state.state_dim, c.actions.num_actions)
    buffer, np_rng = ReplayBuffer(16, c.state.state_dim, seed=1), np.random.default_rng(0)
    out = tmp_path / "run"
    prepare_run_folder(out, resume=False, force=False)
    before = _states(np_rng, buffer)
    rec = RunRecorder(cfg, out, c, resume=False, progress=True, command="test", git_revision="abc")
    counters = rec.open(learner, np_rng, buffer)
    rec.start(2)
    q = np.array([[1.0, 2.0, 0, 0, 0], [0.5, 0, 0, 0, 0]])
    steps = 0
    while not rec.should_stop():
        done = np.array([steps == 1, steps == 2])
        outcome = np.where(done, [1, 2], 0)
        rec.record_step(0.5, q, np.array([1.0, -1.0]), outcome, done, {"path_length": np.array([0.3, 0.4])})
        rec.record_loss(0.25)
        rec.tick(0.5)
        steps += 1
    rec.close()
    res = rec.finish()
    assert _states(np_rng, buffer) == before
    assert res["stop_reason"] == "total_steps" and not res["interrupted"] and steps == 3
    assert counters["env_steps"] == 6 and counters["vector_steps"] == 3 and counters["episodes"] == 2
    assert counters["goals"] == 1 and res["success_rate_100"] == 0.5
    with (out / "episodes.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == CSV_FIELDS
    assert [(r["env"], r["outcome"], r["steps"], r["total_reward"]) for r in rows] == [
        ("0", "goal", "2", "2.0"), ("1", "collision", "3", "-3.0")]
    assert float(rows[0]["mean_max_q"]) == 2.0 / cfg.learner.reward_scale and rows[1]["path_length_m"] == "0.4"
    final = ck.load_checkpoint(out / "final.pt")
    assert final["counters"]["episodes"] == 2 and final["git_revision"] == "abc" and final["command"] == "test"
    assert any((out / "tb").iterdir())
