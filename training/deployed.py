"""The deployed stack as a rollout guard: the robot's own safety rules between policy and sim.

:func:`runtime_guard` is the ONE adapter from the runtime's rule objects to the engine's
:class:`tb3nav.training.rollout.CommandGuard` (one per world of a set, one rule object per
env, exactly as ``tb3nav.runtime.controller.Controller`` builds it): rewire the runtime's rules
here and every ``--guard`` evaluation follows.
"""

from __future__ import annotations

import numpy as np

from tb3nav.runtime.contract import PolicyContract
from tb3nav.runtime.safety import SafetyConfig, SafetyGuard
from tb3nav.runtime.scan import ScanGeometry


class RuntimeGuard:
    """``tb3nav.runtime.safety.SafetyGuard`` per env (default ``SafetyConfig``, the contract's robot)."""

    def __init__(self, contract: PolicyContract, num_envs: int, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        turns = tuple(float(w) for w in contract.actions.omegas_rad_s)
        self.guards = [SafetyGuard(self.config, contract.robot, contract.state.max_range_m, turn_rates_rad_s=turns)
                       for _ in range(int(num_envs))]
        self.geometry = ScanGeometry.lds01()
        self.interventions = [0] * int(num_envs)

    def filter(self, ranges: np.ndarray, pose: np.ndarray, t: np.ndarray, v: np.ndarray,
               w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out_v, out_w = np.array(v, dtype=np.float64), np.array(w, dtype=np.float64)
        for i, g in enumerate(self.guards):
            notes: list[str] = []
            out_v[i], out_w[i] = g.apply(float(v[i]), float(w[i]), ranges[i], self.geometry, notes)
            self.interventions[i] += bool(notes)
        return out_v, out_w


def runtime_guard(contract: PolicyContract, num_envs: int) -> RuntimeGuard:
    """The engine's guard factory for ``--guard``."""
    return RuntimeGuard(contract, num_envs)
