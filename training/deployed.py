"""The deployed stack as a sim guard: the robot's own safety rules between policy and sim.

:func:`runtime_guard` is the ONE adapter from the runtime's rule objects to the simulator's
:class:`tb3nav.sim.actuation.CommandGuard` (one per BatchSim: per world of an evaluation set,
per training env or mixture slot; one rule object per env, exactly as
``tb3nav.runtime.controller.Controller`` builds it): rewire the runtime's rules here and every
``--guard`` evaluation and every ``guard=true`` training run follows.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from tb3nav.runtime.contract import PolicyContract
from tb3nav.runtime.safety import SafetyConfig, SafetyGuard
from tb3nav.runtime.scan import ScanGeometry


class RuntimeGuard:
    """The robot's ``SafetyGuard`` per env (built as the controller builds it,
    ``SafetyGuard.for_contract``), fed each step's scan and true pose as the robot's odometry,
    and asked what the runtime would send (``SafetyGuard.step``): every rule, the obstacle memory
    included. An episode's guard is new (:meth:`reset`: as the engine's per-episode guards, its
    clock from 0); a new goal resets the rules' per-goal state as the controller does
    (:meth:`new_goal`). ``interventions[i]``: steps in which a rule acted (all of env i's
    episodes); ``acted`` (N,) bool: whether one acted in the last :meth:`filter`.
    The progress rule needs the goal and stays idle here (the engine's step limit ends a
    wandering episode)."""

    def __init__(self, contract: PolicyContract, num_envs: int, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        self.contract = contract
        self.guards = [SafetyGuard.for_contract(self.config, contract) for _ in range(int(num_envs))]
        self.geometry = ScanGeometry.lds01()
        self.interventions = [0] * int(num_envs)
        self.acted = np.zeros(int(num_envs), dtype=bool)

    def filter(self, ranges: np.ndarray | Sequence[np.ndarray], pose: np.ndarray, t: np.ndarray, v: np.ndarray,
               w: np.ndarray, geometry: ScanGeometry | Sequence[ScanGeometry] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """The runtime's commands (m/s, rad/s) for the proposed (v, w) of every env (see
        :class:`~tb3nav.sim.actuation.CommandGuard`; ``geometry`` None: LDS-01)."""
        out_v, out_w = np.array(v, dtype=np.float64), np.array(w, dtype=np.float64)
        geoms = geometry if isinstance(geometry, (list, tuple)) else [geometry or self.geometry] * len(self.guards)
        for i, g in enumerate(self.guards):
            step = g.step(ranges[i], geoms[i], (float(pose[i, 0]), float(pose[i, 1]), float(pose[i, 2])),
                          float(t[i]), float(v[i]), float(w[i]))
            out_v[i], out_w[i] = step.linear, step.angular
            self.acted[i] = bool(step.names)
            self.interventions[i] += int(self.acted[i])
        return out_v, out_w

    def reset(self, idx: np.ndarray) -> None:
        """New episodes in envs ``idx``: new guards (memory, stamps and rule state from scratch)."""
        for i in np.asarray(idx, dtype=np.int64).reshape(-1):
            self.guards[i] = SafetyGuard.for_contract(self.config, self.contract)

    def new_goal(self, idx: np.ndarray) -> None:
        """New goals in envs ``idx`` (the episodes go on): ``SafetyGuard.reset``, as the controller's
        ``on_goal`` (per-goal rule state restarts; the obstacle memory is kept)."""
        for i in np.asarray(idx, dtype=np.int64).reshape(-1):
            self.guards[i].reset()


def runtime_guard(contract: PolicyContract, num_envs: int) -> RuntimeGuard:
    """The guard factory of ``tb3nav eval --guard`` and of training with ``guard=true``."""
    return RuntimeGuard(contract, num_envs)


def guard_factory(deployed: bool):
    """The guard factory for a run or an evaluation as deployed (:func:`runtime_guard`), or None
    alone: the one switch behind ``eval --guard``, ``general_select --guard``, the general
    table's ``deployed`` condition and ``TrainConfig.guard``."""
    return runtime_guard if deployed else None
