"""Proportional prioritised replay (Schaul et al., 2016, "Prioritized Experience Replay").

``P(i) = p_i^alpha / sum_k p_k^alpha`` with ``p_i = |delta_i| + PRIORITY_EPS`` (the TD error of its
last update, in reward x ``reward_scale``; new transitions get the largest priority seen), and
importance weights ``w_i = (N P(i))^-beta / max_batch w``, beta annealed from ``per_beta_start``
to 1 over ``per_beta_steps`` env steps (:func:`beta_at`). :class:`SumTree`: the partial sums
(numba kernels), O(log N); :class:`PrioritizedReplay`: the sampler over a ``ReplayBuffer``."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

PRIORITY_EPS = 1e-6  # added to |TD error| (Q units) so that no stored transition has probability 0


class SumTree:
    """Non-negative values of ``capacity`` leaves and their partial sums (``tree[1]`` = total)."""

    def __init__(self, capacity: int) -> None:
        if int(capacity) < 1:
            raise ValueError(f"SumTree capacity: must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.leaves = 1 << (self.capacity - 1).bit_length()  # a power of two >= capacity
        self.tree = np.zeros(2 * self.leaves, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    def get(self, idx: np.ndarray) -> np.ndarray:
        """The values of leaves ``idx``."""
        return self.tree[np.asarray(idx, dtype=np.int64) + self.leaves]

    def set(self, idx: np.ndarray, values: np.ndarray) -> None:
        """Leaves ``idx`` := ``values`` (>= 0, finite), then their ancestors' sums (recomputed from
        the children, so no rounding drift accumulates). A repeated index keeps its last value."""
        idx = np.ascontiguousarray(idx, dtype=np.int64).reshape(-1)
        values = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
        if idx.size == 0:
            return
        if idx.shape != values.shape:
            raise ValueError(f"SumTree.set: {idx.size} indices, {values.size} values")
        if idx.min() < 0 or idx.max() >= self.capacity:
            raise IndexError(f"SumTree.set: index outside [0, {self.capacity})")
        if not (np.isfinite(values).all() and (values >= 0).all()):
            raise ValueError("SumTree.set: values must be finite and >= 0")
        _set_leaves(self.tree, self.leaves, idx, values)

    def find(self, mass: np.ndarray) -> np.ndarray:
        """The leaf of each prefix mass in [0, total): the smallest i with sum(values[:i + 1]) >
        mass; never a leaf of value 0 (a rounding step that would land in an empty subtree
        goes to its non-empty sibling)."""
        mass = np.ascontiguousarray(mass, dtype=np.float64).reshape(-1)
        out = np.empty(mass.size, dtype=np.int64)
        _find_leaves(self.tree, self.leaves, mass, out)
        return out


@njit(cache=True)
def _set_leaves(tree, leaves, idx, values):
    """Each leaf, then its ancestors up to the root (node 1), each the sum of its two children."""
    for j in range(idx.shape[0]):
        node = idx[j] + leaves
        tree[node] = values[j]
        node >>= 1
        while node >= 1:
            tree[node] = tree[2 * node] + tree[2 * node + 1]
            node >>= 1


@njit(cache=True)
def _find_leaves(tree, leaves, mass, out):
    """Descend from the root: right when the mass is past the left sum and the right is not empty."""
    for j in range(mass.shape[0]):
        node = 1
        m = mass[j]
        while node < leaves:
            left = 2 * node
            if m >= tree[left] and tree[left + 1] > 0:
                m -= tree[left]
                node = left + 1
            else:
                node = left
        out[j] = node - leaves


def beta_at(cfg: Any, env_steps: int) -> float:
    """``per_beta_start`` annealed linearly to 1 over ``per_beta_steps`` env steps."""
    frac = min(1.0, max(0, int(env_steps)) / cfg.replay.per_beta_steps)
    return float(cfg.replay.per_beta_start + frac * (1.0 - cfg.replay.per_beta_start))


class PrioritizedReplay:
    """Prioritised batches from ``buffer`` (see the module docstring). Call :meth:`sample`, then
    :meth:`update_priorities` with the batch's ``index`` and its absolute TD errors."""

    def __init__(self, buffer: Any, alpha: float, beta: float, seed: int | None = None) -> None:
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"prioritised replay alpha: must be in [0, 1], got {alpha}")
        self.buffer, self.alpha, self.beta = buffer, float(alpha), float(beta)
        self.tree = SumTree(buffer.capacity)
        self.max_priority = 1.0  # the largest |TD error| + eps seen (new transitions get it)
        self._written = int(buffer.added) - len(buffer)  # what the buffer holds already is admitted too
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.buffer)

    def _admit_new(self) -> None:
        """Give every transition written to the buffer since the last call the max priority."""
        b = self.buffer
        new = min(int(b.added) - self._written, b.capacity)
        if new > 0:
            idx = (b.pos - np.arange(new, 0, -1)) % b.capacity
            self.tree.set(idx, np.full(new, self.max_priority ** self.alpha))
        self._written = int(b.added)

    def sample(self, batch_size: int) -> dict[str, Any]:
        """A batch of ``batch_size`` (one draw per equal slice of the total priority mass) with
        ``index`` (numpy, buffer slots) and ``weight`` (float32 importance weights, max 1; a
        tensor on the buffer's device if it has one)."""
        self._admit_new()
        b = int(batch_size)
        if len(self.buffer) == 0:
            raise ValueError("replay: cannot sample from an empty buffer")
        total = self.tree.total
        mass = (np.arange(b) + self.rng.random(b)) * (total / b)
        idx = self.tree.find(mass)  # a mass rounded up to the total still finds a non-empty leaf
        prob = self.tree.get(idx) / total
        w = (len(self.buffer) * prob) ** (-self.beta)
        w = (w / w.max()).astype(np.float32)
        batch = self.buffer.take(idx)
        batch["index"] = idx
        if self.buffer.device is None:
            batch["weight"] = w
        else:
            import torch

            batch["weight"] = torch.as_tensor(w, device=self.buffer.device)
        return batch

    def update_priorities(self, index: np.ndarray, td_abs: np.ndarray) -> None:
        """Priorities of slots ``index`` := ``|TD error| + PRIORITY_EPS`` (Q units)."""
        p = np.abs(np.asarray(td_abs, dtype=np.float64).reshape(-1)) + PRIORITY_EPS
        if not np.isfinite(p).all():
            raise ValueError("prioritised replay: a TD error is not finite")
        self.max_priority = max(self.max_priority, float(p.max()))
        self.tree.set(index, p ** self.alpha)
