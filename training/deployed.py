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
    """The robot's ``SafetyGuard`` per env (built as the controller builds it,
    ``SafetyGuard.for_contract``), fed each step's scan and true pose as the robot's odometry,
    and asked what the runtime would send (``SafetyGuard.step``): every rule, the obstacle memory
    included. ``interventions[i]``: steps in which a rule acted.
    The progress rule needs the goal and stays idle here (the engine's step limit ends a
    wandering episode)."""

    def __init__(self, contract: PolicyContract, num_envs: int, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        self.guards = [SafetyGuard.for_contract(self.config, contract) for _ in range(int(num_envs))]
        self.geometry = ScanGeometry.lds01()
        self.interventions = [0] * int(num_envs)

    def filter(self, ranges: np.ndarray, pose: np.ndarray, t: np.ndarray, v: np.ndarray,
               w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out_v, out_w = np.array(v, dtype=np.float64), np.array(w, dtype=np.float64)
        for i, g in enumerate(self.guards):
            step = g.step(ranges[i], self.geometry, (float(pose[i, 0]), float(pose[i, 1]), float(pose[i, 2])),
                          float(t[i]), float(v[i]), float(w[i]))
            out_v[i], out_w[i] = step.linear, step.angular
            self.interventions[i] += bool(step.names)
        return out_v, out_w


def runtime_guard(contract: PolicyContract, num_envs: int) -> RuntimeGuard:
    """The engine's guard factory for ``--guard``."""
    return RuntimeGuard(contract, num_envs)
