"""The policy protocols every planner in tb3nav implements: one state -> one action index under a
contract (the controller's), and the batched form (evaluation). ``OnnxPolicy`` (runtime),
training's ``TorchPolicy`` and the classical baselines are policies."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from tb3nav.core.contract import PolicyContract


@runtime_checkable
class Policy(Protocol):
    """Anything that maps a state to a discrete action under a contract (e.g. ``OnnxPolicy``)."""

    contract: PolicyContract

    def act(self, state: np.ndarray) -> int:
        """Action index for one state of shape ``(contract.state.state_dim,)``, float32."""
        ...


class BatchPolicy(Protocol):
    """The batched form (evaluation): ``contract`` and ``act_batch(states (B, state_dim) float32)
    -> (B,) int`` actions (``OnnxPolicy``, training's ``TorchPolicy``, the baselines)."""

    contract: PolicyContract

    def act_batch(self, states: np.ndarray) -> np.ndarray: ...
