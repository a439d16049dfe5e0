"""Replay buffer: preallocated ring, uniform sampling, terminated separate from truncated."""

from __future__ import annotations

import numpy as np
import pytest

from tb3nav.training.replay import ReplayBuffer


def _batch(start: int, k: int, dim: int = 3):
    obs = np.arange(start, start + k, dtype=np.float32)[:, None].repeat(dim, 1)
    return obs, np.arange(k) % 5, obs[:, 0] * 10, obs + 0.5, (np.arange(k) % 2).astype(bool), (np.arange(k) % 3 == 0)


def test_add_sample_and_wrap():
    buf = ReplayBuffer(10, 3, seed=0)
    assert buf.obs.shape == (10, 3) and buf.obs.dtype == np.float32
    buf.add(*_batch(0, 6))
    assert len(buf) == 6
    buf.add(*_batch(6, 7))  # wraps: keeps the newest 10 (3..12)
    assert len(buf) == 10 and buf.pos == 3
    assert sorted(buf.obs[:, 0].tolist()) == list(range(3, 13))
    s = buf.sample(64)
    assert s["obs"].shape == (64, 3) and s["action"].dtype == np.int64
    # each sampled transition is internally consistent
    assert np.allclose(s["next_obs"], s["obs"] + 0.5)
    assert np.allclose(s["reward"], s["obs"][:, 0] * 10)
    assert set(np.unique(s["terminated"]).tolist()) <= {0.0, 1.0}


def test_terminated_and_truncated_are_stored_separately():
    buf = ReplayBuffer(4, 3)
    obs, a, r, nxt, term, trunc = _batch(0, 4)
    buf.add(obs, a, r, nxt, term, trunc)
    assert buf.terminated.tolist() == [0.0, 1.0, 0.0, 1.0]
    assert buf.truncated.tolist() == [True, False, False, True]


def test_uniform_sampling():
    buf = ReplayBuffer(100, 1, seed=1)
    buf.add(np.arange(100, dtype=np.float32)[:, None], np.zeros(100), np.zeros(100),
            np.zeros((100, 1)), np.zeros(100))
    counts = np.bincount(buf.sample(100_000)["obs"][:, 0].astype(int), minlength=100)
    assert counts.min() > 800 and counts.max() < 1200  # expected 1000 each


def test_bad_args():
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(0, 3)
    with pytest.raises(ValueError, match="empty"):
        ReplayBuffer(3, 3).sample(1)
