"""The policy's proposal for a scan that passed the input rules (pure numpy, no I/O).

Arrival, the goal (or a path's lookahead point) in the robot frame, the control-period
decimation, the state and the policy's action; the safety layer then checks the command.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

from tb3nav.core.policy_protocol import Policy
from tb3nav.core.state import goal_distance_heading
from tb3nav.runtime.goal_state import GoalState
from tb3nav.runtime.policy_input import PolicyInput
from tb3nav.runtime.safety import Proposal
from tb3nav.runtime.status import GOAL_DISTANCE_CLIPPED, StatusBoard


class Pending(NamedTuple):
    """What a proposal decided besides its command: the state ("driving", "idle", "reached"),
    status fields, interventions of its own, and the stage clock (ns; None: the held command
    re-checked on a decimated scan)."""

    state: str
    fields: dict[str, Any]
    interventions: tuple[str, ...] = ()
    times: tuple[int, int, int] | None = None


class Proposer:
    """Runs the policy on a scan toward the goal; remembers its last command (m/s, rad/s)."""

    def __init__(self, policy: Policy, goals: GoalState, board: StatusBoard, goal_tolerance_m: float) -> None:
        self.policy, self.contract, self.goals, self.board = policy, policy.contract, goals, board
        self.goal_tolerance_m = goal_tolerance_m
        self.input = PolicyInput(self.contract)  # the state, its v2 history and the control period
        self.policy_cmd: tuple[float, float] = (0.0, 0.0)  # its command before the safety layer

    def propose(self, beams: Any, stamp: float, pose: tuple[float, float, float],
                driving: bool) -> tuple[Proposal | None, Pending | None]:
        """The command to propose (None: send nothing) and what else the output is; ``driving``:
        the last status was "driving" (a decimated scan re-checks the held command only then)."""
        goals, counters = self.goals, self.board.counters
        if goals.point is None:
            if goals.idle_sent:
                return None, None
            goals.idle_sent = True
            return Proposal(0.0, 0.0, progress=False, rules=False), Pending("idle", {"message": "no goal"})
        if goals.reached:
            return None, None
        t1 = time.perf_counter_ns()
        x, y, yaw = pose
        gx, gy = goals.point
        dist, head = goal_distance_heading(x, y, yaw, gx, gy)
        dist, head = float(dist), float(head)
        if dist <= self.goal_tolerance_m:
            goals.reached = True
            counters["reached"] += 1
            self.board.log.info(f"tb3nav: goal ({gx:.3f}, {gy:.3f}) reached (distance {dist:.3f} m)")
            fields = {"distance": dist, "heading": head, "message": "goal reached"}
            return Proposal(0.0, 0.0, progress=False, rules=False), Pending("reached", fields)
        goal_dist, goal_head = dist, head  # the status reports the final goal
        if goals.path is not None:  # path following: the policy's goal is the lookahead point
            dist, head = (float(v) for v in goal_distance_heading(x, y, yaw, *goals.path.target(x, y)))
        if self.input.decimated(stamp):
            counters["decimated"] += 1
            if self.policy_cmd[0] <= 0.0 or not driving:
                return None, None  # nothing to guard (no forward motion wanted, or stopped for another reason)
            return (Proposal(*self.policy_cmd, progress=False),
                    Pending("driving", {"message": "held command re-checked between control periods"}))
        clipped = dist > self.contract.state.goal_distance_clip_m
        if clipped:
            counters["goal_clips"] += 1
        gap = self.input.build(beams, dist, head, stamp)
        if gap:
            self.board.warn(gap, key="history_gap")
        t2 = time.perf_counter_ns()
        action = int(self.policy.act(self.input.state))
        t3 = time.perf_counter_ns()
        v, w = self.contract.actions.command(action)
        self.input.acted_stamp, self.policy_cmd = stamp, (float(v), float(w))
        return Proposal(float(v), float(w)), Pending(
            "driving", {"distance": goal_dist, "heading": goal_head, "action": action},
            (GOAL_DISTANCE_CLIPPED,) if clipped else (), (t1, t2, t3))
