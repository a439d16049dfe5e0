"""The controller core: scans, odometry and goals in; the command to publish and a status out.

Transport-agnostic and pure (numpy, no ROS, no I/O besides a logger); the control loop
(:mod:`tb3nav.runtime.loop`) drives one :class:`Controller` for both transports. Every method
returns a :class:`ControlOutput` ``(command, status)`` to publish, or None for silence, and none
raises on bad input (a zero command, a status saying why, one log line). ``now``: the adapter's
clock (receive times; staleness); ``stamp``: header stamps (judged by the guard). Poses and goals
are in the odom frame (m, rad). The per-scan pipeline: docs/architecture.md, "The robot loop".
"""

from __future__ import annotations

import logging
import time
from typing import Any, NamedTuple

import numpy as np

from tb3nav.runtime import messages
from tb3nav.core.contract import PolicyContract
from tb3nav.runtime.params import ControllerConfig, check_robot_model, parse_goal_arg  # noqa: F401 - re-exported
from tb3nav.runtime.path_follow import PathFollower, check_path
from tb3nav.core.policy_protocol import Policy
from tb3nav.runtime.rules.base import Verdict
from tb3nav.runtime.policy_input import PolicyInput
from tb3nav.runtime.safety import REJECTED, SILENT, STOPPED, Proposal, SafetyGuard
from tb3nav.core.scan import ScanGeometry, ScanReducer
from tb3nav.runtime.status import (  # noqa: F401 - re-exported: the controller's vocabulary
    BAD_ODOM, BAD_SCAN, FAULT_STATES, GOAL_DISTANCE_CLIPPED, GOAL_REFUSED, INTERNAL_ERROR, ODOM_STAMP_BACKWARDS,
    ODOM_STAMP_SKEW, PATH_REFUSED, SCAN_STAMP_BACKWARDS, SCAN_STAMP_SKEW, STATES, ZERO, Command, ControlOutput, Status,
    StatusBoard,
)
from tb3nav.core.state import check_goal, check_pose, goal_distance_heading


class _Pending(NamedTuple):
    """What a scan's proposal decided besides its command: the state ("driving", "idle",
    "reached"), status fields, interventions of its own, and the policy's stage clock (ns; None:
    the held command re-checked on a decimated scan)."""

    state: str
    fields: dict[str, Any]
    interventions: tuple[str, ...] = ()
    times: tuple[int, int, int] | None = None


class Controller:
    """Runs a :class:`Policy` on scans/odometry toward a goal, behind the safety layer.

    Args:
        policy: any object with ``.contract`` and ``.act(state) -> int``.
        config: controller parameters.
        logger: ``logging.Logger`` or anything with ``info/warning/error(str)`` (rclpy's logger).
    """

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
        self.goal_tolerance_m = self.config.goal_tolerance_m or self.contract.goal_tolerance_m
        self.input = PolicyInput(self.contract)  # the state, its v2 history and the control period
        self._goal: tuple[float, float] | None = None
        self.path: PathFollower | None = None  # set_path: the goal is a lookahead point on it
        self._reached = False
        self._idle_sent = False
        self._stopped = False
        self._odom_frames: set[str] = set()
        self._policy_cmd: tuple[float, float] = (0.0, 0.0)  # its command before the guard
        self._pending: _Pending | None = None  # the current scan's proposal, besides its command
        self._last_cmd: Command = ZERO
        self.board = StatusBoard(self.log, self.robot_model)
        self.counters = self.board.counters
        self.status = self.board.status("idle", None, None, message="no goal")

    # ---- goals ----------------------------------------------------------------------
    @property
    def goal(self) -> tuple[float, float] | None:
        return self._goal

    def set_goal(self, x: float, y: float, frame_id: str = "", now: float | None = None) -> ControlOutput | None:
        """Drive to (x, y) in the odom frame; replaces any current goal.

        Refused (current goal cancelled, zero command, status says why) when x/y are not
        finite or ``frame_id`` is not the odom frame (there is no tf here). Accepted -> None.
        """
        frame = messages.normalize_frame(str(frame_id or ""))
        try:
            check_goal(float(x), float(y))
            if frame and frame != self.config.odom_frame and frame not in self._odom_frames:
                known = sorted({self.config.odom_frame} | self._odom_frames)
                raise ValueError(
                    f"goal frame {frame_id!r} is not the odom frame {known} (tb3nav does no tf: "
                    f"send goals in the odom frame)"
                )
        except (TypeError, ValueError) as exc:
            return self.refuse_goal(str(exc), now)
        if self._goal == (float(x), float(y)):
            return None  # the same goal re-sent (RViz, a retrying sender): nothing changes, no log
        self.path = None
        self._goal = (float(x), float(y))
        self._reached = False
        self._idle_sent = False
        self.guard.reset()
        self.counters["goals"] += 1
        self.log.info(f"tb3nav: new goal ({x:.3f}, {y:.3f}) m in the odom frame")
        self.status = self._status("driving", now, message="goal accepted", command=ZERO)
        return None

    def set_path(self, points: Any, frame_id: str = "", stamp: float | None = None,
                 now: float | None = None) -> ControlOutput | None:
        """Follow a path ((K, 2) points, odom frame, m): the policy drives toward a lookahead
        point on it (:mod:`tb3nav.runtime.path_follow`), the last pose is the goal. Replaces any
        goal or path. Empty / NaN / unknown-frame / stale paths are refused (current goal
        cancelled, zero command, status says why). Accepted -> None. ``stamp`` (header, s) is
        judged against the last odometry stamp (the robot's clock, sim or wall); None: no age
        check (a path planned here)."""
        frames = {self.config.odom_frame} | self._odom_frames
        try:
            pts = check_path(points, str(frame_id or ""), stamp, self.guard.odom_stamps.last, frames, self.config.path)
        except (TypeError, ValueError) as exc:
            return self.refuse_goal(f"path refused: {exc}", now, PATH_REFUSED)
        follower = PathFollower(pts, self.config.path)
        out = self.set_goal(*follower.goal, frame_id, now)
        if out is None:
            self.path = follower
            self.log.info(f"tb3nav: following a path of {len(pts)} poses, {follower.length_m:.2f} m")
        return out

    def clear_goal(self, now: float | None = None, message: str = "goal cleared") -> ControlOutput:
        """Cancel the goal; returns a zero command (state idle)."""
        self._drop_goal()
        return self._zero("idle", now, message=message)

    def _drop_goal(self) -> None:
        self._goal, self.path, self._reached, self._idle_sent = None, None, False, True

    def refuse_goal(self, reason: str, now: float | None, event: str = GOAL_REFUSED) -> ControlOutput:
        """Refuse a goal (``event`` names why in the status): the current goal is cancelled, zero command."""
        self.counters["refused_goals"] += 1
        self.board.warn(f"tb3nav: goal refused: {reason}; current goal cancelled, stopping", key=event)
        self._drop_goal()
        return self._zero("idle", now, interventions=[event], message=f"goal refused: {reason}")

    # ---- odometry -------------------------------------------------------------------
    def on_odom(
        self, x: float, y: float, yaw: float, stamp: float, now: float | None = None, frame_id: str = ""
    ) -> ControlOutput | None:
        """Store the robot pose (odom frame, m/rad). Bad or backwards -> rejected, zero command."""
        if self._stopped:
            return None
        now = stamp if now is None else now
        self.counters["odoms"] += 1
        try:
            check_pose(float(x), float(y), float(yaw))
            stamp = float(stamp)
        except (TypeError, ValueError) as exc:
            return self._reject("odom", BAD_ODOM, str(exc), now)
        pose = (float(x), float(y), float(yaw))
        step = self.guard.on_odom(pose, stamp, now, driving=self._goal is not None and not self._reached)
        self.board.logs(step.logs)
        if step.outcome == REJECTED:
            return self._reject("odom", step.event, step.message, now, record=False)
        if step.frozen:
            self.counters["frozen"] += 1
            return self._stop_for(step.verdicts, now, record=False) if step.verdicts else None
        if frame_id:
            self._odom_frames.add(messages.normalize_frame(frame_id))
        return None

    # ---- scans (the hot path) -----------------------------------------------------------
    def on_scan(
        self, ranges: np.ndarray, geometry: ScanGeometry, stamp: float, now: float | None = None
    ) -> ControlOutput | None:
        """Run one control step for a scan (ranges in m, laser frame geometry, header stamp s).

        Returns the command and status to publish, or None (idle/reached: already stopped).
        Never raises: any error gives a zero command and an ``error`` status.
        """
        if self._stopped:
            return None
        now = stamp if now is None else now
        try:
            return self._on_scan(ranges, geometry, float(stamp), float(now))
        except Exception as exc:  # noqa: BLE001 - the node must survive and stop the robot
            return self._fault(exc, now)

    def _on_scan(self, ranges: np.ndarray, geometry: ScanGeometry, stamp: float, now: float) -> ControlOutput | None:
        t0 = time.perf_counter_ns()
        self.counters["scans"] += 1
        scan = self.reducer.read(ranges, geometry)  # read once: the beams, and every rule uses it
        t_read = time.perf_counter_ns()
        self._pending = None  # what the proposal decided besides its command
        step = self.guard.step(scan, stamp, now, propose=lambda: self._propose(scan, stamp),
                               driving=self._goal is not None and not self._reached,
                               on_new=lambda reset: self.input.new_scan(stamp, reset))
        self.board.logs(step.logs)
        if step.frozen:
            self.counters["frozen"] += 1
        if step.outcome == REJECTED:
            return self._reject("scan", step.event, step.message, now, record=False)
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

    def _propose(self, scan: Any, stamp: float) -> Proposal | None:
        """The command to propose for a new scan that passed the input rules (None: send nothing);
        ``self._pending`` says what else the output is."""
        if self._goal is None:
            if self._idle_sent:
                return None
            self._idle_sent = True
            self._pending = _Pending("idle", {"message": "no goal"})
            return Proposal(0.0, 0.0, progress=False, rules=False)
        if self._reached:
            return None
        t1 = time.perf_counter_ns()
        x, y, yaw = self.guard.ctx.pose  # type: ignore[misc]  (not stale -> odom seen)
        gx, gy = self._goal
        dist, head = goal_distance_heading(x, y, yaw, gx, gy)
        dist, head = float(dist), float(head)
        if dist <= self.goal_tolerance_m:
            self._reached = True
            self.counters["reached"] += 1
            self.log.info(f"tb3nav: goal ({gx:.3f}, {gy:.3f}) reached (distance {dist:.3f} m)")
            self._pending = _Pending("reached", {"distance": dist, "heading": head, "message": "goal reached"})
            return Proposal(0.0, 0.0, progress=False, rules=False)
        goal_dist, goal_head = dist, head  # the status reports the final goal
        if self.path is not None:  # path following: the policy's goal is the lookahead point
            dist, head = (float(v) for v in goal_distance_heading(x, y, yaw, *self.path.target(x, y)))
        if self.input.decimated(stamp):
            self.counters["decimated"] += 1
            if self._policy_cmd[0] <= 0.0 or self.status.state != "driving":
                return None  # nothing to guard (no forward motion wanted, or stopped for another reason)
            self._pending = _Pending("driving", {"message": "held command re-checked between control periods"})
            return Proposal(*self._policy_cmd, progress=False)
        clipped = dist > self.spec.goal_distance_clip_m
        if clipped:
            self.counters["goal_clips"] += 1
        gap = self.input.build(scan.beams, dist, head, stamp)
        if gap:
            self.board.warn(gap, key="history_gap")
        t2 = time.perf_counter_ns()
        action = int(self.policy.act(self.input.state))
        t3 = time.perf_counter_ns()
        v, w = self.contract.actions.command(action)
        self.input.acted_stamp, self._policy_cmd = stamp, (float(v), float(w))
        self._pending = _Pending("driving", {"distance": goal_dist, "heading": goal_head, "action": action},
                                 (GOAL_DISTANCE_CLIPPED,) if clipped else (), (t1, t2, t3))
        return Proposal(float(v), float(w))

    # ---- watchdog / shutdown --------------------------------------------------------
    def tick(self, now: float) -> ControlOutput | None:
        """Watchdog: zeros while a goal is active and an input rule STOPs (stale, frozen, failed
        input), and while the controller is in a fault state (``FAULT_STATES``). Silence only
        when idle, reached or stopped.

        Call on a timer (e.g. 20 Hz) with the adapter clock; publish what it returns.
        """
        if self._stopped:
            return None
        if self._goal is None or self._reached:
            if self.status.state in FAULT_STATES:  # e.g. stuck: the goal was dropped, keep it stopped
                return self._zero(self.status.state, now, interventions=list(self.status.interventions),
                                  message=self.status.message, rule=self.status.rule)
            return None
        stops = self.guard.check(now)
        if stops:
            return self._stop_for(stops, now)
        if self.status.state in FAULT_STATES:
            return self._zero(self.status.state, now, interventions=list(self.status.interventions),
                              message=self.status.message, rule=self.status.rule)
        return None

    def stop(self, reason: str = "shutdown", now: float | None = None) -> ControlOutput:
        """Final zero command (state ``stopped``); later inputs are ignored."""
        self._stopped = True
        self.log.info(f"tb3nav: stopping ({reason}): zero command")
        return self._zero("stopped", now, message=reason)

    # ---- message-level helpers (rclpy or rosbags messages, duck-typed) ----------------
    def handle_laserscan(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """sensor_msgs/LaserScan -> :meth:`on_scan`; an unusable message -> zero + ``bad_scan``."""
        if self._stopped:
            return None
        try:
            scan = messages.scan_from_laserscan(msg)
        except Exception as exc:  # noqa: BLE001
            self.counters["scans"] += 1
            return self._reject("scan", BAD_SCAN, str(exc), now)
        return self.on_scan(scan.ranges, scan.geometry, scan.stamp, scan.stamp if now is None else now)

    def handle_odometry(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """nav_msgs/Odometry -> :meth:`on_odom`; an unusable message -> zero + ``bad_odom``."""
        if self._stopped:
            return None
        try:
            odom = messages.odom_from_odometry(msg)
        except Exception as exc:  # noqa: BLE001
            self.counters["odoms"] += 1
            return self._reject("odom", BAD_ODOM, str(exc), now)
        return self.on_odom(odom.x, odom.y, odom.yaw, odom.stamp, odom.stamp if now is None else now,
                            frame_id=odom.frame_id)

    def handle_goal_pose(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """geometry_msgs/PoseStamped -> :meth:`set_goal`; bad -> refused, zero command."""
        if self._stopped:
            return None
        try:
            goal = messages.goal_from_pose_stamped(msg)
        except Exception as exc:  # noqa: BLE001
            return self.refuse_goal(str(exc), now)
        return self.set_goal(goal.x, goal.y, goal.frame_id, now)

    def handle_path(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """nav_msgs/Path -> :meth:`set_path`; an unusable message -> refused, zero command."""
        if self._stopped:
            return None
        from tb3nav.runtime.path_msgs import path_from_msg

        try:
            path = path_from_msg(msg)
        except Exception as exc:  # noqa: BLE001
            return self.refuse_goal(f"path refused: {exc}", now, PATH_REFUSED)
        return self.set_path(path.points, path.frame_id, path.stamp, now)

    @property
    def pose(self) -> tuple[float, float, float] | None:
        """The last accepted odometry pose (x, y, yaw; odom frame, m/rad), or None."""
        return self.guard.ctx.pose

    # ---- internals ------------------------------------------------------------------
    def _status(self, state: str, now: float | None, **kw: Any) -> Status:
        return self.board.status(state, now, self._goal, **kw)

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
        """A zero command for the input rules' STOPs; the first names the state and the rule."""
        first = stops[0]
        names = [n for v in stops for n in v.rule.split(",")]
        key = first.state if first.state in self.counters else "stale"
        self.counters[key] += 1
        self.board.warn(f"tb3nav: {first.message}: zero command", key=first.rule)
        if any(v.drop_goal for v in stops):
            self._drop_goal()
        return self._zero(first.state, now, record, interventions=names, message=first.message, rule=first.rule)

    def _reject(self, kind: str, event: str, reason: str, now: float | None, record: bool = True) -> ControlOutput:
        self.counters["rejected_scans" if kind == "scan" else "rejected_odoms"] += 1
        self.board.warn(f"tb3nav: {kind} rejected: {reason}: zero command", key=event)
        state = "stale" if event in (SCAN_STAMP_BACKWARDS, ODOM_STAMP_BACKWARDS) else "error"
        return self._zero(state, now, record, interventions=[event], message=f"{kind} rejected: {reason}", rule=event)

    def _fault(self, exc: BaseException, now: float | None) -> ControlOutput:
        self.counters["errors"] += 1
        if isinstance(exc, ValueError):  # bad input caught by the reducer/state checks
            event, text = BAD_SCAN, f"scan rejected: {exc}"
        else:
            event, text = INTERNAL_ERROR, f"internal error in on_scan: {type(exc).__name__}: {exc}"
        self.board.warn(f"tb3nav: {text}: zero command", key=event, error=True)
        return self._zero("error", now, interventions=[event], message=text)
