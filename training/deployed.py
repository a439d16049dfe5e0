"""The deployed stack as a sim guard: the robot's own safety rules between policy and sim.

:func:`runtime_guard` is the ONE adapter from the runtime's rule objects to the simulator's
:class:`tb3nav.sim.actuation.CommandFilter` (one per BatchSim; one rule object per env, as the
controller builds it): every ``--guard`` evaluation and ``guard=true`` training run uses it.
:data:`DEPLOYED_SIM` is what the deployed condition changes in the simulator: a rotating lidar
(each ray from the pose of its own time, stamped at the revolution's start) and odometry 50 ms
late (20 Hz), as on the robot."""

from __future__ import annotations

from collections import Counter
from typing import Sequence

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.runtime.rules.progress import STUCK
from tb3nav.runtime.safety import Proposal, SafetyConfig, SafetyGuard
from tb3nav.core.scan import ScanGeometry, read_scan

# The simulator of the deployed condition (SimConfig overrides): a spinning LDS-01 (5 Hz) and
# odometry 50 ms behind the truth (what a TurtleBot3's turtlebot3_node + LDS driver give).
DEPLOYED_SIM = {"lidar_rotating": True, "odom_lag_s": 0.05}


class DeployedSafety:
    """The robot's ``SafetyGuard`` per env, built (``SafetyGuard.for_contract``) and fed as the
    controller feeds it: the received (lagged 20 Hz) odometry through ``on_odom``, then each step's scan
    and proposed command through ``step``. :meth:`reset` per episode (clock from 0), :meth:`new_goal`
    per goal. After each :meth:`filter`: ``acted`` (N,) bool, ``held`` (N,) str (an input rule's STOP
    state, "" none), ``dropped`` (N,) bool (``stuck``); ``rule_steps[i]`` (steps each rule acted in
    this episode) and ``interventions[i]`` (steps in which a rule acted, all episodes)."""

    def __init__(self, contract: PolicyContract, num_envs: int, config: SafetyConfig | None = None) -> None:
        n = int(num_envs)
        self.config = config or SafetyConfig()
        self.contract = contract
        self.guards = [SafetyGuard.for_contract(self.config, contract) for _ in range(n)]
        self.geometry = ScanGeometry.lds01()
        self.interventions = [0] * n
        self.rule_steps: list[Counter] = [Counter() for _ in range(n)]
        self.acted = np.zeros(n, dtype=bool)
        self.dropped = np.zeros(n, dtype=bool)
        self.held = np.full(n, "", dtype=object)

    def filter(self, ranges: np.ndarray | Sequence[np.ndarray], pose: np.ndarray, t: np.ndarray, v: np.ndarray,
               w: np.ndarray, geometry: ScanGeometry | Sequence[ScanGeometry] | None = None,
               stamp: np.ndarray | None = None, odom: tuple[np.ndarray, np.ndarray] | None = None,
               active: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The runtime's commands (m/s, rad/s) for the proposed (v, w) of every (``active``) env
        (see :class:`~tb3nav.sim.actuation.CommandFilter`; ``geometry`` None: LDS-01; ``odom``
        None: every ray at ``pose``, as for an instantaneous lidar)."""
        out_v, out_w = np.array(v, dtype=np.float64), np.array(w, dtype=np.float64)
        geoms = geometry if isinstance(geometry, (list, tuple)) else [geometry or self.geometry] * len(self.guards)
        for i, g in enumerate(self.guards):
            if active is not None and not active[i]:
                continue
            now = float(t[i])
            if odom is not None:  # every odometry message received since the last step, then the newest
                for s, p in zip(odom[0][i], odom[1][i]):
                    g.odom.add(float(s), float(p[0]), float(p[1]), float(p[2]))  # older stamps are ignored
            if g.odom.latest is not None:
                g.on_odom(g.odom.latest[1], g.odom.latest[0], now, record=False)
            else:  # no odometry stream: the pose now, and every ray at it (an instantaneous lidar)
                g.on_odom((float(pose[i, 0]), float(pose[i, 1]), float(pose[i, 2])), now, now, record=False)
            proposal = Proposal(float(v[i]), float(w[i]))
            step = g.step(read_scan(ranges[i], geoms[i], g.max_range_m), now if stamp is None else float(stamp[i]),
                          now, propose=lambda p=proposal: p)
            out_v[i], out_w[i] = step.linear, step.angular
            self.acted[i] = bool(step.names)
            self.held[i] = step.state
            self.dropped[i] = step.state == STUCK
            self.interventions[i] += int(self.acted[i])
            self.rule_steps[i].update(set(step.names))
        return out_v, out_w

    def reset(self, idx: np.ndarray) -> None:
        """New episodes in envs ``idx``: new guards (odometry history, memory, stamps and rule
        state from scratch), the episode's rule counts from 0."""
        for i in np.asarray(idx, dtype=np.int64).reshape(-1):
            self.guards[i] = SafetyGuard.for_contract(self.config, self.contract)
            self.rule_steps[i] = Counter()
            self.acted[i] = self.dropped[i] = False
            self.held[i] = ""

    def new_goal(self, idx: np.ndarray) -> None:
        """New goals in envs ``idx`` (the episodes go on): ``SafetyGuard.reset``, as the controller's
        ``on_goal`` (per-goal rule state restarts, the progress checker's too; the obstacle memory
        is kept)."""
        for i in np.asarray(idx, dtype=np.int64).reshape(-1):
            self.guards[i].reset()
            self.dropped[i] = False


def runtime_guard(contract: PolicyContract, num_envs: int) -> DeployedSafety:
    """The guard factory of ``tb3nav eval --guard`` and of training with ``guard=true``."""
    return DeployedSafety(contract, num_envs)


def guard_factory(deployed: bool):
    """The guard factory for a run or an evaluation as deployed (:func:`runtime_guard`), or None
    alone: the one switch behind ``eval --guard``, ``general_select --guard``, the general
    table's ``deployed`` condition and ``TrainConfig.guard``."""
    return runtime_guard if deployed else None
