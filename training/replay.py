"""Uniform experience replay in preallocated arrays (a ring buffer), the n-step fold, what a
step stores, and the mix of teacher and own data.

Stores ``obs, action, reward, next_obs, terminated``, ``truncated`` (analysis only),
``teacher_action`` (-1 where the teacher was not asked) and, ``with_discount``, each row's
bootstrap discount; about 233 MB for 1,000,000 x 26 floats. With ``device`` the arrays are torch
tensors there. :func:`make_transition` (what a vector-env step stores), :class:`TransitionStore`
(a buffer behind an optional :class:`NStepFolder`), :class:`MixedReplay` (a share of each batch
from the demonstrations); docs/training.md, "Module notes"."""

from __future__ import annotations

from typing import Any

import numpy as np


# The arrays every ReplayBuffer stores (see the module docstring), in :meth:`ReplayBuffer.arrays` order.
ARRAY_FIELDS = ("obs", "next_obs", "action", "reward", "terminated", "truncated", "teacher_action")
NO_TEACHER = -1  # teacher_action of a row the teacher was not asked about


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions with uniform sampling."""

    def __init__(self, capacity: int, obs_dim: int, seed: int | None = None, with_discount: bool = False,
                 device: Any = None) -> None:
        if int(capacity) < 1:
            raise ValueError(f"replay capacity: must be >= 1, got {capacity}")
        if int(obs_dim) < 1:
            raise ValueError(f"replay obs_dim: must be >= 1, got {obs_dim}")
        self.capacity = int(capacity)
        self.obs_dim = int(obs_dim)
        self.device = device
        c, d = self.capacity, self.obs_dim
        self.obs = self._zeros((c, d), np.float32)
        self.next_obs = self._zeros((c, d), np.float32)
        self.action = self._zeros(c, np.int64)
        self.reward = self._zeros(c, np.float32)
        self.terminated = self._zeros(c, np.float32)
        self.truncated = self._zeros(c, np.bool_)
        self.teacher_action = self._full(c, NO_TEACHER, np.int64)
        self.discount = self._zeros(c, np.float32) if with_discount else None
        self.pos = 0
        self.size = 0
        self.added = 0  # transitions written since creation (or restore), overwritten ones included
        self.rng = np.random.default_rng(seed)

    def _zeros(self, shape, dtype):
        if self.device is None:
            return np.zeros(shape, dtype=dtype)
        import torch

        return torch.zeros(shape, dtype=getattr(torch, np.dtype(dtype).name if dtype is not np.bool_ else "bool"),
                           device=self.device)

    def _full(self, shape, value, dtype):
        a = self._zeros(shape, dtype)
        a[:] = value
        return a

    def _put(self, arr, idx: np.ndarray, values: np.ndarray) -> None:
        if self.device is None:
            arr[idx] = values
        else:
            import torch

            arr[torch.as_tensor(idx, device=self.device)] = torch.as_tensor(values, device=self.device).to(arr.dtype)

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
        teacher_action: np.ndarray | None = None,
    ) -> None:
        """Add a batch of K transitions (arrays with leading dimension K); ``discount`` (K,) is
        required exactly when the buffer was made ``with_discount``; ``teacher_action`` (K,)
        int, the teacher's action at each s (default :data:`NO_TEACHER`, none)."""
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
        teacher_action = np.full(k, NO_TEACHER, dtype=np.int64) if teacher_action is None else \
            np.asarray(teacher_action, dtype=np.int64).reshape(k)
        if k > self.capacity:  # keep only the newest
            obs, next_obs, action, reward = obs[-self.capacity:], next_obs[-self.capacity:], action[-self.capacity:], reward[-self.capacity:]
            terminated, truncated = terminated[-self.capacity:], truncated[-self.capacity:]
            disc = None if disc is None else disc[-self.capacity:]
            teacher_action = teacher_action[-self.capacity:]
            k = self.capacity
        idx = (self.pos + np.arange(k)) % self.capacity
        for arr, val in ((self.obs, obs), (self.next_obs, next_obs), (self.action, action), (self.reward, reward),
                         (self.terminated, terminated), (self.truncated, truncated),
                         (self.teacher_action, teacher_action)):
            self._put(arr, idx, val)
        if disc is not None:
            self._put(self.discount, idx, disc)
        self.pos = int((self.pos + k) % self.capacity)
        self.size = int(min(self.size + k, self.capacity))
        self.added += k

    def add_one(self, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, terminated: bool,
                truncated: bool = False) -> None:
        """:meth:`add` of a single transition (the same casts on assignment, none of the batch
        reshaping; for a buffer made without ``with_discount``)."""
        i = self.pos
        self.obs[i], self.next_obs[i], self.action[i] = obs, next_obs, action
        self.reward[i], self.terminated[i], self.truncated[i] = reward, terminated, truncated
        self.teacher_action[i] = NO_TEACHER
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        self.added += 1

    def fields(self) -> tuple[str, ...]:
        """The names of the stored arrays (``discount`` only when made ``with_discount``)."""
        return ARRAY_FIELDS + (("discount",) if self.discount is not None else ())

    def arrays(self) -> dict[str, np.ndarray]:
        """The filled rows ``[:size]`` of every stored array, as numpy (views on the CPU,
        copies from a device); with :attr:`pos` and :attr:`size` the buffer's whole content."""
        out = {}
        for name in self.fields():
            a = getattr(self, name)[: self.size]
            out[name] = a if self.device is None else a.cpu().numpy()
        return out

    def restore(self, arrays: dict[str, np.ndarray], pos: int, size: int) -> None:
        """Refill from :meth:`arrays` of a buffer of the same capacity and obs_dim (rows past
        ``size`` are zeroed); ValueError naming the field on a shape or dtype mismatch."""
        size, pos = int(size), int(pos)
        if not (0 <= size <= self.capacity and 0 <= pos < self.capacity and (size == self.capacity or pos == size)):
            raise ValueError(f"replay: pos {pos} / size {size} do not fit capacity {self.capacity}")
        if set(arrays) != set(self.fields()):
            raise ValueError(f"replay: arrays {sorted(arrays)}, this buffer stores {sorted(self.fields())}")
        for name in self.fields():
            cur, new = getattr(self, name), np.asarray(arrays[name])
            want = (size,) + tuple(cur.shape[1:])
            dtype = cur.dtype if self.device is None else np.dtype(str(cur.dtype).removeprefix("torch."))
            if new.shape != want or new.dtype != dtype:
                raise ValueError(f"replay: {name} is {new.dtype} {new.shape}, expected {dtype} {want}")
            empty = NO_TEACHER if name == "teacher_action" else 0  # what a row never written holds
            if self.device is None:
                cur[:size] = new
                cur[size:] = empty
            else:
                import torch

                cur.fill_(empty)
                cur[:size] = torch.as_tensor(new, device=self.device)
        self.pos, self.size, self.added = pos, size, size

    def sample(self, batch_size: int) -> dict[str, Any]:
        """A uniform sample (with replacement) of ``batch_size`` transitions (numpy arrays, or
        tensors on ``device``)."""
        if self.size == 0:
            raise ValueError("replay: cannot sample from an empty buffer")
        return self.take(self.rng.integers(0, self.size, size=int(batch_size)))

    def take(self, idx: np.ndarray) -> dict[str, Any]:
        """The transitions in slots ``idx`` (numpy int array) as a batch (as :meth:`sample`)."""
        if self.device is not None:
            import torch

            idx = torch.as_tensor(idx, device=self.device)
        batch = {
            "obs": self.obs[idx],
            "action": self.action[idx],
            "reward": self.reward[idx],
            "next_obs": self.next_obs[idx],
            "terminated": self.terminated[idx],
            "truncated": self.truncated[idx],
            "teacher_action": self.teacher_action[idx],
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
        self.teacher_action = np.full((self.n, self.k), NO_TEACHER, dtype=np.int64)
        self.count = np.zeros(self.k, dtype=np.int64)  # pending starts per env (<= n)
        self.t = 0

    def push(self, obs, action, reward, next_obs, terminated, truncated,
             teacher_action=None) -> dict[str, np.ndarray] | None:
        """Add one vector step (arrays (K, ...)); the complete n-step transitions, or None.
        ``teacher_action`` (K,) the teacher's action at s (default none); a folded transition
        keeps its first step's."""
        n, slot = self.n, self.t % self.n
        self.obs[slot], self.action[slot], self.reward[slot] = obs, action, reward
        self.teacher_action[slot] = NO_TEACHER if teacher_action is None else teacher_action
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
            "teacher_action": self.teacher_action[starts, i],
        }


def next_obs_of(next_obs: np.ndarray, info: dict) -> np.ndarray:
    """The transitions' s': ``next_obs`` with the ``final_obs`` of the envs that just ended
    (SAME_STEP autoreset returns the next episode's first obs there)."""
    if "_final_obs" not in info or not np.any(info["_final_obs"]):
        return next_obs
    real_next = np.array(next_obs, dtype=np.float32, copy=True)
    m = np.asarray(info["_final_obs"], dtype=bool)
    real_next[m] = np.stack([np.asarray(info["final_obs"][i], dtype=np.float32) for i in np.nonzero(m)[0]])
    return real_next


def make_transition(obs, actions, reward, next_obs, terminated, truncated, info: dict, *, reward_scale: float,
                    goal_is_terminal: bool, goal_outcome: int) -> dict[str, np.ndarray]:
    """What one vector-env step stores (K rows): ``(s, a, r * reward_scale, s', terminated,
    truncated)``. s' is the true final obs on done steps; ``terminated`` stops bootstrapping
    (the env's termination, and a goal, ``info["outcome"] == goal_outcome``, when
    ``goal_is_terminal``); a timeout stays ``truncated`` and bootstraps."""
    k = len(actions)
    terminated = np.asarray(terminated, dtype=bool)
    truncated = np.asarray(truncated, dtype=bool)
    outcome = np.asarray(info.get("outcome", np.zeros(k, dtype=np.int64)))
    term = terminated | (outcome == goal_outcome) if goal_is_terminal else terminated.copy()
    return {"obs": obs, "action": actions, "reward": np.asarray(reward, dtype=np.float64) * reward_scale,
            "next_obs": next_obs_of(next_obs, info), "terminated": term, "truncated": truncated & ~term}


class TransitionStore:
    """A replay buffer behind an optional n-step fold (``n_step`` > 1) of K lockstep envs."""

    def __init__(self, buffer: ReplayBuffer, num_envs: int, n_step: int, gamma: float) -> None:
        self.buffer = buffer
        self.folder = NStepFolder(num_envs, n_step, gamma, buffer.obs_dim) if n_step > 1 else None

    def add(self, t: dict[str, np.ndarray], teacher_action: np.ndarray | None = None) -> None:
        """Store one step's transitions (:func:`make_transition`); ``teacher_action`` (K,) int,
        :data:`NO_TEACHER` where the teacher was not asked."""
        if self.folder is None:
            self.buffer.add(t["obs"], t["action"], t["reward"], t["next_obs"], t["terminated"], t["truncated"],
                            teacher_action=teacher_action)
        elif (folded := self.folder.push(t["obs"], t["action"], t["reward"], t["next_obs"], t["terminated"],
                                         t["truncated"], teacher_action)) is not None:
            self.buffer.add(**folded)


class MixedReplay:
    """Batches with a share of demonstrations: each batch of B draws ``round_stochastic(share x
    B)`` transitions from ``demo`` and the rest from ``own`` (DQfD's replay with teacher data
    kept in it; the demonstrations carry their teacher actions from the store,
    :func:`tb3nav.training.dqfd.collect_demonstrations`); the demo count per batch is
    floor(share B) or one more, so its mean over batches is exactly share x B."""

    def __init__(self, own: ReplayBuffer, demo: ReplayBuffer, share: float, seed: int | None = None) -> None:
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"demo share: must be in [0, 1], got {share}")
        self.own, self.demo, self.share = own, demo, float(share)
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.own)

    def demo_count(self, batch_size: int) -> int:
        x = self.share * batch_size
        lo = int(np.floor(x))
        return lo + int(self.rng.random() < x - lo)

    def sample(self, batch_size: int) -> dict[str, Any]:
        m = self.demo_count(int(batch_size))
        parts = [b.sample(c) for b, c in ((self.demo, m), (self.own, batch_size - m)) if c > 0]
        if len(parts) == 1:
            return parts[0]
        if self.own.device is None:
            return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        import torch

        return {k: torch.cat([p[k] for p in parts]) for k in parts[0]}
