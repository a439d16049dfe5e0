"""The controller core: scans, odometry and goals in; the command to publish and a status out.

Transport-agnostic and pure (numpy, no ROS, no I/O besides a logger). The control loop
(:mod:`tb3nav.runtime.loop`), which the rclpy node (:mod:`tb3nav.runtime.node`) and the Zenoh
runner (``tb3nav.bridge.runner``) both run, drives one :class:`Controller`:

    ctl = Controller(policy, ControllerConfig())
    out = ctl.handle_laserscan(msg, now)   # or ctl.on_scan(ranges, geometry, stamp, now)
    ctl.handle_odometry(msg, now)          # or ctl.on_odom(x, y, yaw, stamp, now)
    ctl.handle_goal_pose(msg, now)         # or ctl.set_goal(x, y, frame_id, now)
    out = ctl.tick(now)                    # watchdog, on a timer (e.g. 10 Hz)
    out = ctl.stop("shutdown")             # on SIGINT/SIGTERM: publish out.command
    if out is not None: publish(out.command); publish(out.status)

Every method returns a :class:`ControlOutput` ``(command, status)`` when something must be
published, or ``None`` for silence. No method raises on bad input: the robot gets a zero
command, the status says why, and the logger gets one clear line.

Per scan (the hot path): read once (``ScanReducer.read``: cleaned ranges, valid mask, ray
directions, beams) -> the safety guard observes it (frozen? obstacle memory, scan period) -> the
input rules (a STOP is a zero command) -> goal distance/heading -> ``build_state`` into a
preallocated buffer -> ``policy.act`` -> ``contract.actions.command`` -> the command rules
(:mod:`tb3nav.runtime.safety`, :mod:`tb3nav.runtime.rules`). Times: ``now`` is the adapter's
clock, the receive time of each message, and drives staleness whatever the stamps say;
``stamp`` is the message header stamp: rejected far from the node clock once the clocks agree
(:mod:`tb3nav.runtime.stamps`), checked for going backwards, and a stamp that is not newer is
a frozen input. The policy acts at the contract's ``control_period_s`` by stamps (faster scans
are decimated; on a skipped scan only the command rules re-check the held command; slower scans
are used as they come). Poses and goals are in the odom frame (m, rad).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from tb3nav.runtime import messages
from tb3nav.runtime.contract import ROBOT_MODELS, PolicyContract
from tb3nav.runtime.odometry import OdomHistory
from tb3nav.runtime.path_follow import PathFollowConfig, PathFollower, check_path
from tb3nav.runtime.policy import Policy
from tb3nav.runtime.rules.base import Verdict
from tb3nav.runtime.rules.stale import PeriodEstimator
from tb3nav.runtime.safety import SafetyConfig, SafetyGuard
from tb3nav.runtime.scan import ScanGeometry, ScanReducer
from tb3nav.runtime.stamps import StampCheck
from tb3nav.runtime.state import (
    ScanHistory, build_state, build_state_v2, check_goal, check_pose, goal_distance_heading,
)

STATES = ("idle", "driving", "reached", "stale", "error", "stopped", "lidar_failed", "lidar_unproven",
          "lidar_paused", "odom_frozen", "stuck")
# States in which the watchdog keeps publishing zeros (silence is never safe after a fault).
FAULT_STATES = frozenset({"stale", "error", "lidar_failed", "lidar_unproven", "lidar_paused", "odom_frozen", "stuck"})

# Intervention / event names beyond the safety layer's (stable strings in the status JSON).
GOAL_DISTANCE_CLIPPED = "goal_distance_clipped"
GOAL_REFUSED = "goal_refused"
PATH_REFUSED = "path_refused"
BAD_SCAN = "bad_scan"
BAD_ODOM = "bad_odom"
SCAN_STAMP_BACKWARDS = "scan_stamp_backwards"
ODOM_STAMP_BACKWARDS = "odom_stamp_backwards"
SCAN_STAMP_SKEW = "scan_stamp_skew"
ODOM_STAMP_SKEW = "odom_stamp_skew"
INTERNAL_ERROR = "internal_error"


@dataclass(frozen=True)
class Command:
    """A velocity command in the base frame: linear x (m/s), angular z (rad/s)."""

    linear_m_s: float = 0.0
    angular_rad_s: float = 0.0

    @property
    def is_zero(self) -> bool:
        return self.linear_m_s == 0.0 and self.angular_rad_s == 0.0


ZERO = Command(0.0, 0.0)


def _num(v: float | None) -> float | None:
    """JSON-safe float: None for None/NaN/inf."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


@dataclass
class Status:
    """What the controller did with the last input (published as JSON).

    Attributes:
        state: one of ``STATES``.
        stamp: adapter time of the decision (s).
        goal: goal (x, y) in the odom frame (m), or None.
        distance_m / heading_rad: to the goal from the last pose (heading + = left).
        action: the policy's action index (None when the policy was not asked).
        command: (linear m/s, angular rad/s) sent with this status.
        interventions: names of the safety/guard events that shaped this command.
        rule: the rule that acted most restrictively (a STOP's, else the first that changed the
            command; "" when none did), as Nav2's collision_monitor names its polygon.
        message: a human-readable reason for non-driving states.
        timings_us: reduce / state / policy / total time of the last scan (microseconds).
        counters: cumulative counts (scans, odoms, commands, rejected inputs, errors, ...).
        robot_model: the robot model whose limits apply.
    """

    state: str = "idle"
    stamp: float | None = None
    goal: tuple[float, float] | None = None
    distance_m: float | None = None
    heading_rad: float | None = None
    action: int | None = None
    command: tuple[float, float] = (0.0, 0.0)
    interventions: list[str] = field(default_factory=list)
    rule: str = ""
    message: str = ""
    timings_us: dict[str, float] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=dict)
    robot_model: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (no NaN/inf; tuples as lists)."""
        return {
            "state": self.state,
            "stamp": _num(self.stamp),
            "goal": None if self.goal is None else [_num(self.goal[0]), _num(self.goal[1])],
            "distance_m": _num(self.distance_m),
            "heading_rad": _num(self.heading_rad),
            "action": self.action,
            "command": [_num(self.command[0]) or 0.0, _num(self.command[1]) or 0.0],
            "interventions": list(self.interventions),
            "rule": self.rule,
            "message": self.message,
            "timings_us": {k: round(float(v), 2) for k, v in self.timings_us.items()},
            "counters": dict(self.counters),
            "robot_model": self.robot_model,
        }


class ControlOutput(NamedTuple):
    """What to publish: the command and the status that explains it."""

    command: Command
    status: Status


@dataclass(frozen=True)
class ControllerConfig:
    """Controller parameters (saved with the run; every one is a ROS parameter of the node).

    Attributes:
        robot_model: robot whose radius/limits/lidar offset apply (None = the contract's).
        odom_frame: the odom frame's name; goals must be in it (or have an empty frame).
            The frame id seen on incoming odometry is accepted too (namespaced frames).
        goal_tolerance_m: goal reached radius (None = the contract's).
        safety: the safety layer's thresholds.
        path: path following (``plan`` topic): lookahead, search window, maximum age.
        allow_robot_model_mismatch: run a model on a robot model other than the one its
            contract was trained for (refused otherwise: radius and limits would change).
    """

    robot_model: str | None = None
    odom_frame: str = "odom"
    goal_tolerance_m: float | None = None
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    path: PathFollowConfig = field(default_factory=PathFollowConfig)
    allow_robot_model_mismatch: bool = False

    def __post_init__(self) -> None:
        if self.robot_model is not None and self.robot_model not in ROBOT_MODELS:
            raise ValueError(f"robot_model: {self.robot_model!r} is not one of {sorted(ROBOT_MODELS)}")
        if self.goal_tolerance_m is not None and not (
            math.isfinite(self.goal_tolerance_m) and self.goal_tolerance_m > 0
        ):
            raise ValueError(f"goal_tolerance_m: must be > 0, got {self.goal_tolerance_m}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def check_robot_model(trained: str, selected: str, allow: bool, log: Any) -> None:
    """Refuse (ValueError) a robot model other than the contract's unless ``allow``; warn if allowed."""
    if selected == trained:
        return
    a, b = ROBOT_MODELS[trained], ROBOT_MODELS[selected]
    what = (f"robot_model {selected!r} (radius {b['radius_m']} m, max {b['max_linear_m_s']} m/s) differs from "
            f"the model's contract {trained!r} (radius {a['radius_m']} m, max {a['max_linear_m_s']} m/s)")
    if not allow:
        raise ValueError(f"{what}: the policy was trained for a {trained}; pass --allow-robot-model-mismatch "
                         f"(parameter allow_robot_model_mismatch) to run it anyway")
    log.warning(f"tb3nav: {what}; running anyway (allow_robot_model_mismatch): the safety layer uses the "
                f"{selected}'s radius and limits, the policy still acts as for a {trained}")


def parse_goal_arg(text: str) -> tuple[float, float]:
    """``"X,Y"`` (m, odom frame) -> (x, y); ValueError with the expected format."""
    parts = str(text).replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"goal: expected 'X,Y' in metres in the odom frame, got {text!r}") from None
    check_goal(x, y)
    return x, y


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
        self._state = np.zeros(self.spec.state_dim, dtype=np.float32)
        # Contract v2: the scan history (one reduced scan per control period, newest first)
        # and the previous command, built with the simulator's own functions. Any zero command
        # (start-up, stale input, errors, goal reached) resets both: the next scan fills every
        # slot, as at the start of a training episode.
        self._history = None if self.spec.is_v1 else ScanHistory(self.spec, 1)
        self._prev_cmd = np.zeros(2)
        self._last_push: float | None = None
        self._goal: tuple[float, float] | None = None
        self.path: PathFollower | None = None  # set_path: the goal is a lookahead point on it
        self._reached = False
        self._idle_sent = False
        self._stopped = False
        self._pose: tuple[float, float, float] | None = None
        self._odom_stamp: float | None = None
        self._odom_history = OdomHistory()  # each ray of a scan is placed at the pose of its time
        self._odom_frames: set[str] = set()
        self._scan_stamp: float | None = None
        self._last_log: dict[str, float] = {}
        s = self.config.safety
        self._scan_stamps = StampCheck("scan", s.max_stamp_skew_s)
        self._odom_stamps = StampCheck("odom", s.max_stamp_skew_s)
        self._acted_stamp: float | None = None  # stamp of the last scan the policy acted on
        self._scan_dt = 0.0  # stamp interval of the last two scans (s)
        self._scan_period = PeriodEstimator()  # by stamps: the history's spacing
        self._policy_cmd: tuple[float, float] = (0.0, 0.0)  # its command before the guard
        self._last_cmd: Command = ZERO
        self.counters: dict[str, int] = {
            "scans": 0, "odoms": 0, "goals": 0, "commands": 0, "zero_commands": 0,
            "rejected_scans": 0, "rejected_odoms": 0, "refused_goals": 0, "errors": 0,
            "stale": 0, "collision_stops": 0, "clamps": 0, "goal_clips": 0, "reached": 0,
            "decimated": 0, "open_space_slow": 0, "frozen": 0, "lidar_failed": 0, "lidar_unproven": 0,
            "lidar_paused": 0, "odom_frozen": 0, "stuck": 0,
        }
        self.status = Status(state="idle", robot_model=self.robot_model, message="no goal",
                             counters=dict(self.counters))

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
            return self._refuse_goal(str(exc), now)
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
            pts = check_path(points, str(frame_id or ""), stamp, self._odom_stamp, frames, self.config.path)
        except (TypeError, ValueError) as exc:
            return self._refuse_goal(f"path refused: {exc}", now, PATH_REFUSED)
        follower = PathFollower(pts, self.config.path)
        out = self.set_goal(*follower.goal, frame_id, now)
        if out is None:
            self.path = follower
            self.log.info(f"tb3nav: following a path of {len(pts)} poses, {follower.length_m:.2f} m")
        return out

    def clear_goal(self, now: float | None = None, message: str = "goal cleared") -> ControlOutput:
        """Cancel the goal; returns a zero command (state idle)."""
        self.path = None
        self._goal = None
        self._reached = False
        self._idle_sent = True
        return self._zero("idle", now, message=message)

    def _refuse_goal(self, reason: str, now: float | None, event: str = GOAL_REFUSED) -> ControlOutput:
        self.counters["refused_goals"] += 1
        self._warn(f"tb3nav: goal refused: {reason}; current goal cancelled, stopping", key=event)
        self._goal = None
        self.path = None
        self._reached = False
        self._idle_sent = True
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
            if not math.isfinite(stamp):
                raise ValueError(f"odom stamp: must be finite, got {stamp}")
        except (TypeError, ValueError) as exc:
            return self._reject("odom", BAD_ODOM, str(exc), now)
        checked = self._odom_stamps.check(stamp, now)
        if checked.note:
            self._note(checked.note, key="odom_clock")
        if checked.reject:
            return self._reject("odom", ODOM_STAMP_SKEW, checked.reject, now)
        if self._odom_stamp is not None and stamp < self._odom_stamp:
            back = self._odom_stamp - stamp
            if back <= self.config.safety.clock_reset_s:
                return self._reject("odom", ODOM_STAMP_BACKWARDS,
                                    f"odom stamp went backwards by {back:.3f} s", now)
            self._warn(f"tb3nav: odom stamp jumped back {back:.1f} s: taking it as a clock reset", key="odom_reset")
            self.guard.clock_reset()
            self._odom_history.clear()
        pose = (float(x), float(y), float(yaw))
        if not self.guard.observe_odom(pose, stamp, now):
            self.counters["frozen"] += 1
            return self._frozen(now)
        self._pose = pose
        self._odom_stamp = stamp
        self._odom_history.add(stamp, *pose)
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
        if not math.isfinite(stamp):
            return self._reject("scan", BAD_SCAN, f"scan stamp: must be finite, got {stamp}", now)
        if self.guard.scan_stamp_repeated(stamp):  # re-sent (equal stamp): frozen, whatever the clocks say
            self.counters["frozen"] += 1
            return self._frozen(now)
        checked = self._scan_stamps.check(stamp, now)
        if checked.note:
            self._note(checked.note, key="scan_clock")
        if checked.reject:
            return self._reject("scan", SCAN_STAMP_SKEW, checked.reject, now)
        if self._scan_stamp is not None and stamp < self._scan_stamp:
            back = self._scan_stamp - stamp
            if back <= self.config.safety.clock_reset_s:
                return self._reject("scan", SCAN_STAMP_BACKWARDS, f"scan stamp went backwards by {back:.3f} s", now)
            self._warn(f"tb3nav: scan stamp jumped back {back:.1f} s: taking it as a clock reset", key="scan_reset")
            self._acted_stamp = None
            self.guard.clock_reset()
            self._odom_history.clear()
            self._scan_period.reset()
        scan = self.reducer.read(ranges, geometry)  # read once: the beams, and every rule uses it
        t_read = time.perf_counter_ns()
        if not self.guard.observe_scan(scan, stamp, now, self._odom_history):
            self.counters["frozen"] += 1
            return self._frozen(now)
        if self.guard.hold_changed:
            self.guard.hold_changed = False
            self._log_hold()
        if self._scan_stamp is not None:
            self._scan_dt = stamp - self._scan_stamp
        self._scan_period.observe(stamp)
        self._scan_stamp = stamp

        if self._goal is None:
            if self._idle_sent:
                return None
            self._idle_sent = True
            return self._zero("idle", now, message="no goal")
        if self._reached:
            return None
        stops = self.guard.check(now)
        if stops:
            return self._stop_for(stops, now)
        beams = scan.beams
        t1 = time.perf_counter_ns()
        x, y, yaw = self._pose  # type: ignore[misc]  (not stale -> odom seen)
        gx, gy = self._goal
        dist, head = goal_distance_heading(x, y, yaw, gx, gy)
        dist, head = float(dist), float(head)
        if dist <= self.goal_tolerance_m:
            self._reached = True
            self.counters["reached"] += 1
            self.log.info(f"tb3nav: goal ({gx:.3f}, {gy:.3f}) reached (distance {dist:.3f} m)")
            return self._zero("reached", now, distance=dist, heading=head, message="goal reached")
        goal_dist, goal_head = dist, head  # the status reports the final goal
        if self.path is not None:  # path following: the policy's goal is the lookahead point
            dist, head = (float(v) for v in goal_distance_heading(x, y, yaw, *self.path.target(x, y)))
        if self._decimated(stamp):
            return self._recheck_held(now)
        self.guard.observe_progress(now)
        interventions: list[str] = []
        if dist > self.spec.goal_distance_clip_m:
            interventions.append(GOAL_DISTANCE_CLIPPED)
            self.counters["goal_clips"] += 1
        if self._history is None:
            build_state(beams, dist, head, self.spec, out=self._state)
        else:
            self._state[:] = self._state_v2(beams, dist, head, stamp)
        t2 = time.perf_counter_ns()
        action = int(self.policy.act(self._state))
        t3 = time.perf_counter_ns()
        v, w = self.contract.actions.command(action)
        self._acted_stamp, self._policy_cmd = stamp, (float(v), float(w))
        v, w = self._filter(v, w, interventions, now)
        self._prev_cmd[0], self._prev_cmd[1] = v, w
        t4 = time.perf_counter_ns()
        command = self._last_cmd = Command(v, w)
        self.counters["commands"] += 1
        timings = {"reduce": (t_read - t0) / 1e3, "rules": (t1 - t_read) / 1e3, "state": (t2 - t1) / 1e3,
                   "policy": (t3 - t2) / 1e3, "total": (t4 - t0) / 1e3}
        self.status = self._status("driving", now, distance=goal_dist, heading=goal_head, action=action,
                                   command=command, interventions=interventions, timings=timings,
                                   rule=interventions[0] if interventions else "")
        return ControlOutput(command, self.status)

    def _state_v2(self, beams: np.ndarray, dist: float, head: float, stamp: float) -> np.ndarray:
        """Push the scan into the history and build the v2 state (see the contract's layout).

        A gap of more than 1.5 spacings (the control period, or the lidar's measured period when
        it is slower) since the last pushed scan breaks the history's spacing: the history
        restarts from this scan (and the gap is logged). A slow lidar's scans are used as they come.
        """
        period = max(self.contract.control_period_s, self._scan_period.period or 0.0)
        if self._last_push is not None and stamp - self._last_push > 1.5 * period:
            self._warn(f"tb3nav: {stamp - self._last_push:.2f} s between scans (control period {period} s): "
                       "scan history restarted", key="history_gap")
            self._history.reset()
            self._prev_cmd[:] = 0.0
        self._last_push = stamp
        hist = self._history.push(beams[None])
        return build_state_v2(hist[0], dist, head, self._prev_cmd, self.spec)

    def _reset_history(self) -> None:
        if self._history is not None:
            self._history.reset()
        self._prev_cmd[:] = 0.0
        self._last_push = None
    # ---- control period, sparse scans (localized checks around the hot path) -----------
    def _decimated(self, stamp: float) -> bool:
        """True if this scan comes before the next control period (by stamps).

        The policy acts on the scan nearest the period boundary: once ``stamp - last acted +
        half a scan interval >= control_period_s`` (5 Hz scans with jitter all act at a 0.2 s
        period; 10 Hz scans act on every other one; at a 1.0 s period, every fifth 5 Hz scan).
        """
        last = self._acted_stamp
        if last is None or stamp < last or stamp - last + 0.5 * self._scan_dt >= self.contract.control_period_s:
            return False
        self.counters["decimated"] += 1
        return True

    def _recheck_held(self, now: float) -> ControlOutput | None:
        """A decimated scan: the command rules re-check the held command; publish only a change."""
        if self._policy_cmd[0] <= 0.0 or self.status.state != "driving":
            return None  # nothing to guard (no forward motion wanted, or stopped for another reason)
        interventions: list[str] = []
        command = Command(*self._filter(*self._policy_cmd, interventions, now))
        if command == self._last_cmd:
            return None
        self._last_cmd = command
        self.counters["commands"] += 1
        self.status = self._status("driving", now, command=command, interventions=interventions,
                                   message="held command re-checked between control periods",
                                   rule=interventions[0] if interventions else "")
        return ControlOutput(command, self.status)

    def _filter(self, v: float, w: float, interventions: list[str], now: float) -> tuple[float, float]:
        """The command rules on a policy command; the guard is told what is sent."""
        v, w = self.guard.filter(v, w, interventions)
        self.guard.observe_command(v, w, now)
        if interventions:
            self._count_interventions(interventions)
        return v, w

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
            return self._refuse_goal(str(exc), now)
        return self.set_goal(goal.x, goal.y, goal.frame_id, now)

    def handle_path(self, msg: Any, now: float | None = None) -> ControlOutput | None:
        """nav_msgs/Path -> :meth:`set_path`; an unusable message -> refused, zero command."""
        if self._stopped:
            return None
        from tb3nav.runtime.path_msgs import path_from_msg

        try:
            path = path_from_msg(msg)
        except Exception as exc:  # noqa: BLE001
            return self._refuse_goal(f"path refused: {exc}", now, PATH_REFUSED)
        return self.set_path(path.points, path.frame_id, path.stamp, now)

    @property
    def pose(self) -> tuple[float, float, float] | None:
        """The last accepted odometry pose (x, y, yaw; odom frame, m/rad), or None."""
        return self._pose

    # ---- internals ------------------------------------------------------------------
    def _status(
        self, state: str, now: float | None, *, distance: float | None = None, heading: float | None = None,
        action: int | None = None, command: Command = ZERO, interventions: list[str] | None = None,
        message: str = "", timings: dict[str, float] | None = None, rule: str = "",
    ) -> Status:
        return Status(
            state=state, stamp=now, goal=self._goal, distance_m=distance, heading_rad=heading,
            action=action, command=(command.linear_m_s, command.angular_rad_s),
            interventions=interventions or [], rule=rule, message=message, timings_us=timings or {},
            counters=dict(self.counters), robot_model=self.robot_model,
        )

    def _zero(self, state: str, now: float | None, **kw: Any) -> ControlOutput:
        self.counters["zero_commands"] += 1
        if now is not None:
            self.guard.observe_command(0.0, 0.0, now)
        self._reset_history()
        self._last_cmd = ZERO
        self.status = self._status(state, now, **kw)
        return ControlOutput(ZERO, self.status)

    def _stop_for(self, stops: list[Verdict], now: float) -> ControlOutput:
        """A zero command for the input rules' STOPs; the first names the state and the rule."""
        first = stops[0]
        names = [n for v in stops for n in v.rule.split(",")]
        key = first.state if first.state in self.counters else "stale"
        self.counters[key] += 1
        self._warn(f"tb3nav: {first.message}: zero command", key=first.rule)
        if any(v.drop_goal for v in stops):
            self._goal, self.path, self._reached = None, None, False
            self._idle_sent = True
        return self._zero(first.state, now, interventions=names, message=first.message, rule=first.rule)

    def _frozen(self, now: float) -> ControlOutput | None:
        """A message that is not new: a zero (once a goal is active), named by the frozen rule."""
        if self._goal is None or self._reached:
            return None
        stops = self.guard.check(now)
        return self._stop_for(stops, now) if stops else None

    def _reject(self, kind: str, event: str, reason: str, now: float | None) -> ControlOutput:
        self.counters["rejected_scans" if kind == "scan" else "rejected_odoms"] += 1
        self._warn(f"tb3nav: {kind} rejected: {reason}: zero command", key=event)
        state = "stale" if event in (SCAN_STAMP_BACKWARDS, ODOM_STAMP_BACKWARDS) else "error"
        return self._zero(state, now, interventions=[event], message=f"{kind} rejected: {reason}", rule=event)

    def _fault(self, exc: BaseException, now: float | None) -> ControlOutput:
        self.counters["errors"] += 1
        if isinstance(exc, ValueError):  # bad input caught by the reducer/state checks
            event, text = BAD_SCAN, f"scan rejected: {exc}"
        else:
            event, text = INTERNAL_ERROR, f"internal error in on_scan: {type(exc).__name__}: {exc}"
        self._warn(f"tb3nav: {text}: zero command", key=event, error=True)
        return self._zero("error", now, interventions=[event], message=text)

    def _count_interventions(self, interventions: list[str]) -> None:
        for name in interventions:
            if name == "collision_stop":
                self.counters["collision_stops"] += 1
            elif name.startswith("clamp_"):
                self.counters["clamps"] += 1
            elif name == "open_space_slow":
                self.counters["open_space_slow"] += 1

    def _log_hold(self) -> None:
        """The worst-case hold moved with the lidar's measured period: say so (a warning beyond
        the collision arc's configured horizon, which the guard then stretches to cover it)."""
        hold, horizon = self.guard.hold_s, self.config.safety.horizon_s
        text = (f"tb3nav: worst-case hold now {hold:.2f} s (learned scan timeout {self.guard.stale.scan_timeout():.2f} s"
                f" + watchdog {self.guard.watchdog_period_s:.2f} s)")
        if hold > horizon:
            self.log.warning(f"{text}: beyond horizon_s {horizon:g} s; the collision arc now sweeps {hold:.2f} s")
        else:
            self.log.info(text)

    def _note(self, text: str, key: str) -> None:
        """A regime line: info (staleness never depends on stamps); a clock change is a warning."""
        if text.startswith("clock change"):
            self._warn(text, key=key)
        else:
            self.log.info(text)

    def _warn(self, text: str, key: str, error: bool = False) -> None:
        """Log, at most once per second per key (a 5 Hz fault does not flood the log)."""
        t = time.monotonic()
        if t - self._last_log.get(key, -math.inf) < 1.0:
            return
        self._last_log[key] = t
        (self.log.error if error else self.log.warning)(text)
