"""Uniform experience replay in preallocated numpy arrays (a ring buffer).

Stores ``obs, action, reward, next_obs, terminated`` and, separately, ``truncated`` (kept for
analysis; truncated transitions bootstrap, so the learner only reads ``terminated``). Memory:
``capacity * (2 * obs_dim * 4 + 1 + 4 + 2)`` bytes, about 216 MB for 1,000,000 x 26 floats.
"""

from __future__ import annotations

import numpy as np


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions with uniform sampling."""

    def __init__(self, capacity: int, obs_dim: int, seed: int | None = None) -> None:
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
    ) -> None:
        """Add a batch of K transitions (arrays with leading dimension K)."""
        obs = np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim)
        k = obs.shape[0]
        next_obs = np.asarray(next_obs, dtype=np.float32).reshape(k, self.obs_dim)
        action = np.asarray(action).reshape(k)
        reward = np.asarray(reward, dtype=np.float32).reshape(k)
        terminated = np.asarray(terminated).reshape(k)
        truncated = np.zeros(k, dtype=bool) if truncated is None else np.asarray(truncated).reshape(k)
        if k > self.capacity:  # keep only the newest
            obs, next_obs, action, reward = obs[-self.capacity:], next_obs[-self.capacity:], action[-self.capacity:], reward[-self.capacity:]
            terminated, truncated = terminated[-self.capacity:], truncated[-self.capacity:]
            k = self.capacity
        idx = (self.pos + np.arange(k)) % self.capacity
        self.obs[idx] = obs
        self.next_obs[idx] = next_obs
        self.action[idx] = action
        self.reward[idx] = reward
        self.terminated[idx] = terminated
        self.truncated[idx] = truncated
        self.pos = int((self.pos + k) % self.capacity)
        self.size = int(min(self.size + k, self.capacity))

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        """A uniform sample (with replacement) of ``batch_size`` transitions."""
        if self.size == 0:
            raise ValueError("replay: cannot sample from an empty buffer")
        idx = self.rng.integers(0, self.size, size=int(batch_size))
        return {
            "obs": self.obs[idx],
            "action": self.action[idx],
            "reward": self.reward[idx],
            "next_obs": self.next_obs[idx],
            "terminated": self.terminated[idx],
            "truncated": self.truncated[idx],
        }
