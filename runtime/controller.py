"""The controller core: scans, odometry and goals in; the command to publish and a status out.

Pure (numpy, no ROS, no I/O besides a logger); :mod:`tb3nav.runtime.loop` drives it for both
transports. Every method returns a :class:`ControlOutput` ``(command, status)`` to publish, or None,
and none raises on bad input (a zero command, a status saying why, one log line). ``now``: the
adapter's clock (receive times); ``stamp``: header stamps. Odom frame (m, rad). The per-scan
pipeline: docs/architecture.md, "The robot loop"."""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.core.policy_protocol import Policy
from tb3nav.core.scan import ScanGeometry, ScanReducer
from tb3nav.runtime.goal_state import GoalState
from tb3nav.runtime.message_inputs import MessageInputs
from tb3nav.runtime.params import ControllerConfig, check_robot_model, parse_goal_arg  # noqa: F401 - re-exported
from tb3nav.runtime.path_follow import PathFollower
from tb3nav.runtime.proposer import Pending, Proposer
from tb3nav.runtime.rules.base import Verdict
from tb3nav.runtime.safety import REJECTED, SILENT, STOPPED, Proposal, SafetyGuard
from tb3nav.runtime.status import (  # noqa: F401 - re-exported: the controller's vocabulary
    BAD_ODOM, BAD_SCAN, FAULT_STATES, GOAL_DISTANCE_CLIPPED, GOAL_REFUSED, INTERNAL_ERROR, ODOM_STAMP_BACKWARDS,
    ODOM_STAMP_SKEW, PATH_REFUSED, SCAN_STAMP_BACKWARDS, SCAN_STAMP_SKEW, STATES, ZERO, Command, ControlOutput, Status,
    StatusBoard,
)
from tb3nav.core.state import check_pose


class Controller(MessageInputs):
    """Runs a :class:`Policy` (``.contract``, ``.act(state) -> int``) on scans and odometry toward
    a goal, behind the safety layer; ``logger``: anything with ``info/warning/error(str)`` (rclpy's)."""

    def __init__(self, policy: Policy, config: ControllerConfig | None = None, logger: Any = None) -> None:
        self.policy = policy
        self.contract: PolicyContract = policy.contract
        self.config = config or ControllerConfig()
        self.log = logger if logger is not None else logging.getLogger("tb3nav.runtime")
        self.robot_model = self.config.robot_model or self.contract.robot_model
        check_robot_model(self.contract.robot_model, self.robot_model, self.config.allow_robot_model_mismatch,
                          self.log)
        self.spec = self.contract.state
        self.reducer = ScanReducer(self.spec)
        self.guard = SafetyGuard.for_contract(self.config.safety, self.contract, self.robot_model)
        self.goals = GoalState(self.config.odom_frame, self.config.path)
        self.board = StatusBoard(self.log, self.robot_model)
        self.counters = self.board.counters
        self.proposer = Proposer(policy, self.goals, self.board,
                                 self.config.goal_tolerance_m or self.contract.goal_tolerance_m)
        self.input = self.proposer.input  # the state, its v2 history and the control period
        self.stopped = False  # after stop(): later inputs are ignored
        self._pending: Pending | None = None  # the current scan's proposal, besides its command
        self._last_cmd: Command = ZERO
        self.status = self.board.status("idle", None, None, message="no goal")

    # ---- goals ----------------------------------------------------------------------
    @property
    def goal(self) -> tuple[float, float] | None:
        return self.goals.point

    @property
    def path(self) -> PathFollower | None:
        """The path being followed (its lookahead point is the policy's goal), or None."""
        return self.goals.path

    def set_goal(self, x: float, y: float, frame_id: str = "", now: float | None = None) -> ControlOutput | None:
        """Drive to (x, y) in the odom frame; replaces any current goal. Refused (current goal
        cancelled, zero command, status says why) when x/y are not finite or ``frame_id`` is not
        the odom frame (there is no tf here). Accepted -> None."""
        try:
            point = self.goals.check(x, y, frame_id)
        except (TypeError, ValueError) as exc:
            return self.refuse_goal(str(exc), now)
        if not self.goals.accept(point):
            return None  # the same goal re-sent (RViz, a retrying sender): nothing changes, no log
        self.guard.reset()
        self.counters["goals"] += 1
        self.log.info(f"tb3nav: new goal ({x:.3f}, {y:.3f}) m in the odom frame")
        self.status = self._status("driving", now, message="goal accepted", command=ZERO)
        return None

    def set_path(self, points: Any, frame_id: str = "", stamp: float | None = None,
                 now: float | None = None) -> ControlOutput | None:
        """Follow a path ((K, 2) points, odom frame, m): the policy drives toward a lookahead
        point on it (:mod:`tb3nav.runtime.path_follow`), the last pose is the goal. Replaces any
        goal or path. Empty / NaN / unknown-frame / stale paths (``stamp``, s, against the last
        odometry stamp; None: no age check) are refused like goals. Accepted -> None."""
        try:
            follower = self.goals.follower(points, frame_id, stamp, self.guard.odom_stamps.last)
        except (TypeError, ValueError) as exc:
            return self.refuse_goal(f"path refused: {exc}", now, PATH_REFUSED)
        out = self.set_goal(*follower.goal, frame_id, now)
        if out is None:
            self.goals.path = follower
            self.log.info(f"tb3nav: following a path of {len(follower.points)} poses, {follower.length_m:.2f} m")
        return out

    def clear_goal(self, now: float | None = None, message: str = "goal cleared") -> ControlOutput:
        """Cancel the goal; returns a zero command (state idle)."""
        self.goals.drop()
        return self._zero("idle", now, message=message)

    def refuse_goal(self, reason: str, now: float | None, event: str = GOAL_REFUSED) -> ControlOutput:
        """Refuse a goal (``event`` names why in the status): the current goal is cancelled, zero command."""
        self.counters["refused_goals"] += 1
        self.board.warn(f"tb3nav: goal refused: {reason}; current goal cancelled, stopping", key=event)
        self.goals.drop()
        return self._zero("idle", now, interventions=[event], message=f"goal refused: {reason}")

    # ---- odometry -------------------------------------------------------------------
    def on_odom(self, x: float, y: float, yaw: float, stamp: float, now: float | None = None,
                frame_id: str = "") -> ControlOutput | None:
        """Store the robot pose (odom frame, m/rad). Bad or backwards -> rejected, zero command."""
        if self.stopped:
            return None
        now = stamp if now is None else now
        self.counters["odoms"] += 1
        try:
            check_pose(float(x), float(y), float(yaw))
            stamp = float(stamp)
        except (TypeError, ValueError) as exc:
            return self.reject("odom", BAD_ODOM, str(exc), now)
        step = self.guard.on_odom((float(x), float(y), float(yaw)), stamp, now, driving=self.goals.active)
        self.board.logs(step.logs)
        if step.outcome == REJECTED:
            return self.reject("odom", step.event, step.message, now, record=False)
        if step.frozen:
            self.counters["frozen"] += 1
            return self._stop_for(step.verdicts, now, record=False) if step.verdicts else None
        self.goals.add_odom_frame(frame_id)
        return None

    # ---- scans (the hot path) -----------------------------------------------------------
    def on_scan(self, ranges: np.ndarray, geometry: ScanGeometry, stamp: float,
                now: float | None = None) -> ControlOutput | None:
        """One control step for a scan (ranges m, laser-frame geometry, header stamp s): what to
        publish, or None (idle/reached: already stopped). Any error gives a zero and ``error``."""
        if self.stopped:
            return None
        now = stamp if now is None else now
        try:
            return self._on_scan(ranges, geometry, float(stamp), float(now))
        except Exception as exc:  # noqa: BLE001 - the node must survive and stop the robot
            state, fields = self.board.fault(exc)
            return self._zero(state, now, **fields)

    def _propose(self, beams: np.ndarray, stamp: float) -> Proposal | None:
        proposal, self._pending = self.proposer.propose(beams, stamp, self.guard.ctx.pose,
                                                        self.status.state == "driving")
        return proposal

    def _on_scan(self, ranges: np.ndarray, geometry: ScanGeometry, stamp: float, now: float) -> ControlOutput | None:
        t0 = time.perf_counter_ns()
        self.counters["scans"] += 1
        scan = self.reducer.read(ranges, geometry)  # read once: the beams, and every rule uses it
        t_read = time.perf_counter_ns()
        self._pending = None  # what the proposal decided besides its command
        step = self.guard.step(scan, stamp, now, propose=lambda: self._propose(scan.beams, stamp),
                               driving=self.goals.active, on_new=lambda reset: self.input.new_scan(stamp, reset))
        self.board.logs(step.logs)
        if step.frozen:
            self.counters["frozen"] += 1
        if step.outcome == REJECTED:
            return self.reject("scan", step.event, step.message, now, record=False)
        if step.outcome == STOPPED:
            return self._stop_for(step.verdicts, now, record=False)
        p = self._pending
        if step.outcome == SILENT or p is None:
            return None
        if p.state != "driving":  # arrival or no goal: the zero the proposal asked for
            return self._zero(p.state, now, record=False, **p.fields)
        interventions = [*p.interventions, *step.names]
        if interventions:
            self.board.count_interventions(interventions)
        command = Command(step.linear, step.angular)
        fields = dict(p.fields)
        if p.times is None:  # a decimated scan: the held command re-checked; publish only a change
            if command == self._last_cmd:
                return None
        else:
            self.input.prev_cmd[:] = step.linear, step.angular
            t1, t2, t3 = p.times
            fields["timings"] = {"reduce": (t_read - t0) / 1e3, "rules": (t1 - t_read) / 1e3, "state": (t2 - t1) / 1e3,
                                 "policy": (t3 - t2) / 1e3, "total": (time.perf_counter_ns() - t0) / 1e3}
        self._last_cmd = command
        self.counters["commands"] += 1
        self.status = self._status("driving", now, command=command, interventions=interventions,
                                   rule=interventions[0] if interventions else "", **fields)
        return ControlOutput(command, self.status)

    # ---- watchdog / shutdown --------------------------------------------------------
    def tick(self, now: float) -> ControlOutput | None:
        """Watchdog: zeros while a goal is active and an input rule STOPs (stale, frozen, failed
        input), and while the controller is in a fault state (``FAULT_STATES``). Silence only
        when idle, reached or stopped. Call on a timer (e.g. 20 Hz) with the adapter clock."""
        if self.stopped:
            return None
        if self.goals.active:
            stops = self.guard.check(now)
            if stops:
                return self._stop_for(stops, now)
        if self.status.state in FAULT_STATES:  # e.g. stuck: the goal was dropped, keep it stopped
            s = self.status
            return self._zero(s.state, now, interventions=list(s.interventions), message=s.message, rule=s.rule)
        return None

    def stop(self, reason: str = "shutdown", now: float | None = None) -> ControlOutput:
        """Final zero command (state ``stopped``); later inputs are ignored."""
        self.stopped = True
        self.log.info(f"tb3nav: stopping ({reason}): zero command")
        return self._zero("stopped", now, message=reason)

    @property
    def pose(self) -> tuple[float, float, float] | None:
        """The last accepted odometry pose (x, y, yaw; odom frame, m/rad), or None."""
        return self.guard.ctx.pose

    # ---- the zero command -------------------------------------------------------------
    def _status(self, state: str, now: float | None, **kw: Any) -> Status:
        return self.board.status(state, now, self.goals.point, **kw)

    def _zero(self, state: str, now: float | None, record: bool = True, **kw: Any) -> ControlOutput:
        """A zero command and its status; ``record``: tell the guard it was sent (False: the guard
        decided it, and knows)."""
        self.counters["zero_commands"] += 1
        if record and now is not None:
            self.guard.observe_command(0.0, 0.0, now)
        self.input.reset()
        self._last_cmd = ZERO
        self.status = self._status(state, now, **kw)
        return ControlOutput(ZERO, self.status)

    def _stop_for(self, stops: list[Verdict], now: float, record: bool = True) -> ControlOutput:
        """A zero command for the input rules' STOPs (a rule may drop the goal)."""
        state, fields = self.board.stopped_by(stops)
        if any(v.drop_goal for v in stops):
            self.goals.drop()
        return self._zero(state, now, record, **fields)

    def reject(self, kind: str, event: str, reason: str, now: float | None, record: bool = True) -> ControlOutput:
        """A zero command for a rejected ``kind`` ("scan" | "odom") input."""
        state, fields = self.board.rejected(kind, event, reason)
        return self._zero(state, now, record, **fields)
