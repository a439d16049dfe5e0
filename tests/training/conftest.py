"""A tiny native gymnasium VectorEnv with the simulator's conventions, for trainer tests.

Task: the state is [24 ranges, goal distance, heading]; the action turns the heading by the
contract's omega table; driving with |heading| small brings the goal closer. Collision when
|heading| grows past 2.5 rad, goal when distance < 0.2, timeout after max_steps. SAME_STEP
autoreset with ``final_obs``/``_final_obs`` and the ``outcome`` codes of tb3nav.sim.env.
"""

from __future__ import annotations

import csv
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from tb3nav.core.contract import PolicyContract

NONE, GOAL, COLLISION, TIMEOUT = 0, 1, 2, 3


class ToyVectorEnv(gym.vector.VectorEnv):
    metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int, contract: PolicyContract | None = None, max_steps: int = 40) -> None:
        self.contract = contract or PolicyContract()
        self.num_envs = num_envs
        self.max_steps = max_steps
        d = self.contract.state.state_dim
        self.single_observation_space = gym.spaces.Box(-10, 10, (d,), np.float32)
        self.single_action_space = gym.spaces.Discrete(self.contract.actions.num_actions)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)
        self.omegas = np.asarray(self.contract.actions.omegas_rad_s)
        self.rng = np.random.default_rng(0)
        self.dist = np.zeros(num_envs)
        self.head = np.zeros(num_envs)
        self.t = np.zeros(num_envs, dtype=np.int64)
        self.ret = np.zeros(num_envs)

    def _reset_idx(self, idx) -> None:
        n = len(idx)
        self.dist[idx] = self.rng.uniform(0.5, 1.0, n)
        self.head[idx] = self.rng.uniform(-1.5, 1.5, n)
        self.t[idx] = 0
        self.ret[idx] = 0

    def _obs(self) -> np.ndarray:
        o = np.full((self.num_envs, self.contract.state.state_dim), 1.0, dtype=np.float32)
        o[:, -2] = self.dist
        o[:, -1] = self.head
        return o

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._reset_idx(np.arange(self.num_envs))
        return self._obs(), {"outcome": np.zeros(self.num_envs, dtype=np.int64)}

    def get_state(self) -> dict:
        """Everything the next step depends on (the trainer's exact_resume)."""
        return {"rng": self.rng.bit_generator.state, "dist": self.dist.copy(), "head": self.head.copy(),
                "t": self.t.copy(), "ret": self.ret.copy()}

    def set_state(self, state: dict) -> None:
        self.rng = np.random.default_rng(0)
        self.rng.bit_generator.state = state["rng"]
        for name in ("dist", "head", "t", "ret"):
            setattr(self, name, np.array(state[name]))

    def step(self, actions):
        a = np.asarray(actions, dtype=np.int64)
        self.head = self.head - 0.2 * self.omegas[a]  # turning left (omega>0) reduces a left heading
        self.dist = self.dist - 0.05 * np.cos(self.head)
        self.t += 1
        reward = np.cos(self.head) - 0.1
        outcome = np.zeros(self.num_envs, dtype=np.int64)
        goal = self.dist < 0.2
        coll = np.abs(self.head) > 2.5
        reward = np.where(goal, 10.0, np.where(coll, -10.0, reward))
        terminated = goal | coll
        truncated = ~terminated & (self.t >= self.max_steps)
        outcome[goal] = GOAL
        outcome[coll & ~goal] = COLLISION
        outcome[truncated] = TIMEOUT
        self.ret += reward
        info = {"outcome": outcome}
        done = terminated | truncated
        obs = self._obs()
        if done.any():
            info["final_obs"] = np.array([obs[i] if done[i] else None for i in range(self.num_envs)], dtype=object)
            info["_final_obs"] = done.copy()
            info["episode_return"] = np.where(done, self.ret, 0.0)
            info["episode_length"] = np.where(done, self.t, 0)
            info["path_length"] = np.where(done, 0.05 * self.t, 0.0)
            self._reset_idx(np.nonzero(done)[0])
            obs = self._obs()
        return obs, reward.astype(np.float32), terminated, truncated, info


@pytest.fixture
def toy_env_factory():
    def factory(cfg):
        return ToyVectorEnv(cfg.num_envs, cfg.contract)

    return factory


class RunFiles:
    """Two run folders compared: ``episodes.csv`` rows (every column but ``wall_s``) and
    checkpoints bit for bit (``torch.equal``), the paths in ``ignore`` aside."""

    IGNORE = ("/counters/wall_s", "/command")  # wall clock and the command line

    @staticmethod
    def rows(out: Path) -> list[list[str]]:
        with (Path(out) / "episodes.csv").open(newline="") as f:
            return [r[:-1] for r in csv.reader(f)]  # wall_s is wall clock

    def assert_same(self, a, b, ignore: tuple[str, ...] = IGNORE, path: str = "") -> None:
        if path in ignore:
            return
        if isinstance(a, torch.Tensor):
            assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), path
        elif isinstance(a, dict):
            assert set(a) == set(b), path
            for k in a:
                self.assert_same(a[k], b[k], ignore, f"{path}/{k}")
        elif isinstance(a, (list, tuple)):
            assert len(a) == len(b), path
            for i, (x, y) in enumerate(zip(a, b)):
                self.assert_same(x, y, ignore, f"{path}[{i}]")
        else:
            assert a == b, path

    def assert_run_equal(self, ref: Path, got: Path, ignore: tuple[str, ...] = IGNORE) -> None:
        """The same CSV rows, final.pt and last.pt."""
        from tb3nav.training import checkpoint as ck

        assert self.rows(ref) == self.rows(got)
        for f in ("final.pt", "last.pt"):
            self.assert_same(ck.load_checkpoint(Path(ref) / f), ck.load_checkpoint(Path(got) / f), ignore)


@pytest.fixture
def run_files() -> RunFiles:
    return RunFiles()
