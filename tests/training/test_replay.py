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


# ---- n-step fold --------------------------------------------------------------------------------
from tb3nav.training.replay import NStepFolder  # noqa: E402


def _reference_nstep(episodes_obs, n, gamma):
    """Brute force per env: every start t of every episode -> (obs_t, G, m, terminated)."""
    out = []
    for (env, _ep), (obs, rew, ends_terminated) in episodes_obs.items():
        T = len(rew)
        for t in range(T):
            m = min(n, T - t)
            g = sum(gamma ** j * rew[t + j] for j in range(m))
            term = ends_terminated and t + m == T
            out.append((env, float(obs[t]), round(g, 9), m, term))
    return sorted(out)


def test_nstep_fold_matches_the_definition_across_episode_ends():
    """Three lockstep envs with episodes of different lengths (terminated and truncated ends):
    every start becomes exactly one transition with the n-step return, gamma**m and the flag."""
    rng = np.random.default_rng(0)
    n, gamma, k, steps = 3, 0.9, 3, 40
    folder = NStepFolder(k, n, gamma, obs_dim=1)
    got, episodes, cur = [], {}, {e: ([], [], None) for e in range(k)}
    ep_id = [0] * k
    for t in range(steps):
        obs = np.array([[1000.0 * e + t] for e in range(k)], dtype=np.float32)
        rew = rng.normal(size=k)
        term = rng.random(k) < 0.15
        trunc = (rng.random(k) < 0.1) & ~term
        if t == steps - 1:
            trunc = ~term  # close every episode at the end
        label = np.full(k, t % 5 if t % 2 == 0 else -1)  # the teacher asked at even steps only
        out = folder.push(obs, np.arange(k), rew, obs + 0.5, term, trunc, label)
        for e in range(k):
            cur[e][0].append(obs[e, 0]), cur[e][1].append(rew[e])
            if term[e] or trunc[e]:
                episodes[(e, ep_id[e])] = (cur[e][0], cur[e][1], bool(term[e]))
                ep_id[e] += 1
                cur[e] = ([], [], None)
        if out is not None:
            assert out["obs"].shape[1] == 1 and np.all(out["action"] == np.floor(out["obs"][:, 0] / 1000))
            start = out["obs"][:, 0].astype(int) % 1000  # a folded transition keeps its first step's label
            assert np.array_equal(out["teacher_action"], np.where(start % 2 == 0, start % 5, -1))
            for o, g, d, te in zip(out["obs"][:, 0], out["reward"], out["discount"], out["terminated"]):
                m = int(round(np.log(d) / np.log(gamma)))
                got.append((int(o // 1000), float(o), round(float(g), 9), m, bool(te)))
    assert sorted(got) == _reference_nstep(episodes, n, gamma)
    assert any(m < n for *_, m, _ in got) and any(m == n for *_, m, _ in got)


def test_nstep_of_one_is_the_plain_transition():
    f = NStepFolder(2, 1, 0.99, obs_dim=2)
    obs = np.ones((2, 2), np.float32)
    out = f.push(obs, np.array([1, 2]), np.array([0.5, -1.0]), obs * 2, np.array([False, True]), np.zeros(2, bool))
    assert np.allclose(out["reward"], [0.5, -1.0]) and np.allclose(out["discount"], 0.99)
    assert out["terminated"].tolist() == [False, True] and np.allclose(out["next_obs"], 2)


def test_buffer_with_discount_needs_it():
    buf = ReplayBuffer(8, 3, seed=0, with_discount=True)
    with pytest.raises(ValueError, match="discount"):
        buf.add(*_batch(0, 2))
    obs, a, r, nxt, te, tr = _batch(0, 2)
    buf.add(obs, a, r, nxt, te, tr, discount=np.array([0.9, 0.81]))
    d = buf.sample(16)["discount"]
    assert np.all(np.isclose(d, 0.9) | np.isclose(d, 0.81))
