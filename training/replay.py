"""Uniform experience replay in preallocated numpy arrays (a ring buffer), and the n-step fold.

Stores ``obs, action, reward, next_obs, terminated`` and, separately, ``truncated`` (kept for
analysis; truncated transitions bootstrap, so the learner only reads ``terminated``); with
``with_discount`` also each transition's bootstrap discount (gamma**m of an m-step return).
Memory: ``capacity * (2 * obs_dim * 4 + 1 + 4 + 2)`` bytes, about 216 MB for 1,000,000 x 26 floats.
"""

from __future__ import annotations

import numpy as np


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions with uniform sampling."""

    def __init__(self, capacity: int, obs_dim: int, seed: int | None = None, with_discount: bool = False) -> None:
        if int(capacity) < 1:
            raise ValueError(f"replay capacity: must be >= 1, got {capacity}")
        if int(obs_dim) < 1:
            raise ValueError(f"replay obs_dim: must be >= 1, got {obs_dim}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.obs = np.zeros((self.capacity, self.obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((self.capacity, self.obs_dim), dtype=np.float32)
        self.action = np.zeros(self.capacity, dtype=np.int64)
        self.reward = np.zeros(self.capacity, dtype=np.float32)
        self.terminated = np.zeros(self.capacity, dtype=np.float32)
        self.truncated = np.zeros(self.capacity, dtype=bool)
        self.discount = np.zeros(self.capacity, dtype=np.float32) if with_discount else None
        self.pos = 0
        self.size = 0
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray | None = None,
        discount: np.ndarray | None = None,
    ) -> None:
        """Add a batch of K transitions (arrays with leading dimension K); ``discount`` (K,) is
        required exactly when the buffer was made ``with_discount``."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        k = obs.shape[0]
        next_obs = np.asarray(next_obs, dtype=np.float32).reshape(k, self.obs_dim)
        action = np.asarray(action).reshape(k)
        reward = np.asarray(reward, dtype=np.float32).reshape(k)
        terminated = np.asarray(terminated).reshape(k)
        truncated = np.zeros(k, dtype=bool) if truncated is None else np.asarray(truncated).reshape(k)
        if (discount is None) != (self.discount is None):
            raise ValueError("replay: pass discount exactly when the buffer was made with_discount")
        disc = None if discount is None else np.asarray(discount, dtype=np.float32).reshape(k)
        if k > self.capacity:  # keep only the newest
            obs, next_obs, action, reward = obs[-self.capacity:], next_obs[-self.capacity:], action[-self.capacity:], reward[-self.capacity:]
            terminated, truncated = terminated[-self.capacity:], truncated[-self.capacity:]
            disc = None if disc is None else disc[-self.capacity:]
            k = self.capacity
        idx = (self.pos + np.arange(k)) % self.capacity
        self.obs[idx] = obs
        self.next_obs[idx] = next_obs
        self.action[idx] = action
        self.reward[idx] = reward
        self.terminated[idx] = terminated
        self.truncated[idx] = truncated
        if disc is not None:
            self.discount[idx] = disc
        self.pos = int((self.pos + k) % self.capacity)
        self.size = int(min(self.size + k, self.capacity))

    def add_one(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool,
                truncated: bool = False) -> None:
        """:meth:`add` of a single transition (the same casts on assignment, none of the batch
        reshaping; for a buffer made without ``with_discount``)."""
        i = self.pos
        self.obs[i], self.next_obs[i], self.action[i] = obs, next_obs, action
        self.reward[i], self.terminated[i], self.truncated[i] = reward, terminated, truncated
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        """A uniform sample (with replacement) of ``batch_size`` transitions."""
        if self.size == 0:
            raise ValueError("replay: cannot sample from an empty buffer")
        idx = self.rng.integers(0, self.size, size=int(batch_size))
        batch = {
            "obs": self.obs[idx],
            "action": self.action[idx],
            "reward": self.reward[idx],
            "next_obs": self.next_obs[idx],
            "terminated": self.terminated[idx],
            "truncated": self.truncated[idx],
        }
        if self.discount is not None:
            batch["discount"] = self.discount[idx]
        return batch


class NStepFolder:
    """Folds the one-step transitions of K lockstep envs into n-step ones (Sutton & Barto 7.1).

    Each pushed step returns the transitions that are complete now: ``(s_t, a_t,
    G = sum_{j<m} gamma**j r_{t+j}, s_{t+m}, terminated, gamma**m)`` with m = n while an episode
    runs, and every pending start (m = 1..n) of an env whose episode ends this step (terminated:
    no bootstrap; truncated: bootstrap from the final obs with gamma**m). The learner's target is
    then ``G + (1 - terminated) * discount * Q(s_{t+m})``.
    """

    def __init__(self, num_envs: int, n: int, gamma: float, obs_dim: int) -> None:
        if int(n) < 1:
            raise ValueError(f"n-step: n must be >= 1, got {n}")
        self.k, self.n, self.gamma = int(num_envs), int(n), float(gamma)
        self.obs = np.zeros((self.n, self.k, int(obs_dim)), dtype=np.float32)
        self.action = np.zeros((self.n, self.k), dtype=np.int64)
        self.reward = np.zeros((self.n, self.k), dtype=np.float64)
        self.count = np.zeros(self.k, dtype=np.int64)  # pending starts per env (<= n)
        self.t = 0

    def push(self, obs, action, reward, next_obs, terminated, truncated) -> dict[str, np.ndarray] | None:
        """Add one vector step (arrays (K, ...)); the complete n-step transitions, or None."""
        n, slot = self.n, self.t % self.n
        self.obs[slot], self.action[slot], self.reward[slot] = obs, action, reward
        self.count = np.minimum(self.count + 1, n)
        done = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        rows, ages, returns = [], [], []
        g = np.zeros(self.k)
        for age in range(n):  # G[age] = r_{t-age} + gamma * G[age-1]: the return of the start age steps ago
            g = self.reward[(self.t - age) % n] + self.gamma * g if age else self.reward[slot].copy()
            emit = (self.count > age) & (done | (age == n - 1))
            if emit.any():
                i = np.nonzero(emit)[0]
                rows.append(i), ages.append(np.full(i.size, age)), returns.append(g[i])
        self.count[done] = 0
        self.t += 1
        if not rows:
            return None
        i, age = np.concatenate(rows), np.concatenate(ages)
        starts = (self.t - 1 - age) % n
        return {
            "obs": self.obs[starts, i], "action": self.action[starts, i], "reward": np.concatenate(returns),
            "next_obs": np.asarray(next_obs)[i], "terminated": np.asarray(terminated, dtype=bool)[i],
            "truncated": np.asarray(truncated, dtype=bool)[i], "discount": self.gamma ** (age + 1.0),
        }
