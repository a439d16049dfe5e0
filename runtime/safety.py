"""The safety layer between the policy and the robot (pure numpy, no I/O).

:class:`SafetyConfig` holds every threshold; :class:`SafetyGuard` owns the rule objects of
:mod:`tb3nav.runtime.rules`, the obstacle memory and what the rules know of the inputs
(:class:`~tb3nav.runtime.rules.base.SafetyContext`), and applies them: the most restrictive wins,
and the status names the rule that acted. Input rules STOP (a zero command, republished at the
watchdog rate while it holds); command rules stop, replace or cap the policy's command. A command
is held at most the learned scan timeout + one watchdog period (:func:`worst_case_hold`; the
collision arc's horizon covers it). The rules, their names and what ends each stop: docs/runtime.md."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, NamedTuple

import numpy as np

from tb3nav.runtime.obstacle_memory import ENCODINGS, ObstacleMemory
from tb3nav.runtime.odometry import OdomHistory
from tb3nav.runtime.rules.base import STOP, CommandRule, InputRule, SafetyContext, Verdict
from tb3nav.runtime.rules.collision import COLLISION_ESCAPE, COLLISION_SHIELD, COLLISION_STOP, CollisionArcRule
from tb3nav.runtime.rules.frozen import ODOM_FROZEN_STAMP, SCAN_FROZEN, FrozenInputRule
from tb3nav.runtime.rules.lidar import (
    BLIND_SCAN, LIDAR_FAILED, LIDAR_PAUSED, LIDAR_UNPROVEN, OPEN_SPACE_SLOW, LidarFailedRule, LidarUnprovenRule,
    OpenSpaceRule,
)
from tb3nav.runtime.rules.limits import CLAMP_ANGULAR, CLAMP_LINEAR, NON_FINITE_COMMAND, SpeedLimitRule
from tb3nav.runtime.rules.odom import ODOM_FROZEN, OdomFrozenRule
from tb3nav.runtime.rules.progress import STUCK, ProgressRule
from tb3nav.runtime.rules.stale import NO_ODOM, NO_SCAN, STALE_ODOM, STALE_SCAN, StaleInputRule
from tb3nav.core.scan import RAY_TIME_ORDERS, ScanReading, ray_times
from tb3nav.runtime.stamps import ODOM_STAMP_BACKWARDS, REJECT, REPEAT, RESET, SCAN_STAMP_BACKWARDS, StreamStamps

__all__ = [
    "BLIND_SCAN", "CLAMP_ANGULAR", "CLAMP_LINEAR", "COLLISION_ESCAPE", "COLLISION_SHIELD", "COLLISION_STOP",
    "LIDAR_FAILED", "LIDAR_PAUSED", "LIDAR_UNPROVEN", "NON_FINITE_COMMAND", "NO_ODOM", "NO_SCAN", "ODOM_FROZEN", "ODOM_FROZEN_STAMP",
    "OPEN_SPACE_SLOW", "SCAN_FROZEN", "STALE_ODOM", "STALE_SCAN", "STUCK", "GuardStep", "Proposal", "SafetyConfig",
    "SafetyGuard", "build_rules", "worst_case_hold",
]


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety layer (m, s, m/s, rad/s). Each is a ROS parameter of the same name
    (``enabled`` is ``safety_enabled``); the table with what each does: docs/runtime.md."""

    enabled: bool = True  # every rule on (the speed limits are always on)
    stale_timeout_s: float = 0.3  # max age of the last new scan and odometry (receive time, runtime clock)
    stale_timeout_max_s: float = 1.0  # the scan timeout follows the lidar's period (1.5 periods) up to this
    collision_arc: bool = True  # the collision arc on
    stop_distance_m: float = 0.0  # swept clearance along the commanded arc below which forward motion stops
    release_distance_m: float = 0.01  # swept clearance needed to release a collision stop (>= stop)
    horizon_s: float = 0.4  # how long the commanded motion is swept ahead
    max_linear_m_s: float | None = None  # lower limits than the robot model's (None = the model's)
    max_angular_rad_s: float | None = None
    clock_reset_s: float = 1.0  # a stamp back by more: a clock reset (memory cleared); by less: rejected
    lidar_check: bool = True  # the obstacle memory, the lidar-failed and open-space rules on
    scan_encoding: str = "lds"  # lds (0.0/NaN = no return) | rep117 (+inf nothing in range, -inf too close, NaN)
    escape_turn: bool = True  # the collision arc's escape turn
    escape_angular_rad_s: float | None = None  # its rate (None = the contract's slowest non-zero turn)
    shield: bool = True  # the collision arc's shield (the nearest clear command of the action table)
    sparse_valid_fraction: float = 0.1  # fewer valid rays than this share: a sparse scan
    open_space_max_linear_m_s: float = 0.1  # forward cap on sparse scans the memory cannot verify
    memory_window_m: float = 4.0  # the obstacle memory's window around the robot
    memory_resolution_m: float = 0.05  # and its cell size
    expect_range_m: float = 3.0  # a remembered return closer than this to the lidar must be seen
    # the lidar failed when this share (and number) of the rays that showed a return in the previous
    # scan read none, over this angle, and its valid rays fell to 1 - fraction of the usual
    lidar_fail_fraction: float = 0.6
    lidar_fail_min_rays: int = 8
    lidar_fail_min_span_deg: float = 30.0
    zero_clear_scans: int = 3  # a 0.0 clears a remembered point after this many healthy scans in a row
    protect_range_m: float = 0.5  # within this range, after protect_scans
    protect_scans: int = 25
    ambiguous_pause_s: float = 2.0  # the longest pause on an empty scan after what was in range left
    allow_unproven: bool = False  # drive (capped in open space) on a lidar that never showed a return
    ray_time_order: str = "reversed"  # reversed (the LDS driver's) | forward: which ray was taken first
    frozen_scan_repeats: int = 3  # a scan bit-identical to this many scans while the robot moves: frozen
    odom_frozen_s: float = 1.0  # commanded motion this long with no odometry pose change: frozen (0 = off)
    progress_required_m: float = 0.5  # the progress checker: move this far from the checkpoint pose
    progress_time_s: float = 20.0  # within this much driving time (0 = off)
    max_stamp_skew_s: float = 0.5  # once the clocks agree, stamps further from the node clock are rejected; 0 = off

    def __post_init__(self) -> None:
        for name in ("sparse_valid_fraction", "open_space_max_linear_m_s", "max_stamp_skew_s", "stop_distance_m",
                     "release_distance_m", "horizon_s", "progress_required_m", "progress_time_s", "odom_frozen_s",
                     "lidar_fail_min_span_deg", "protect_range_m", "ambiguous_pause_s"):
            _check(name, getattr(self, name), lo=0.0)
        for name in ("stale_timeout_s", "stale_timeout_max_s", "clock_reset_s", "memory_window_m",
                     "memory_resolution_m", "expect_range_m"):
            _check(name, getattr(self, name), lo=0.0, strict=True)
        for name in ("sparse_valid_fraction", "lidar_fail_fraction"):
            _check(name, getattr(self, name), lo=0.0, hi=1.0)
        if self.ray_time_order not in RAY_TIME_ORDERS:
            raise ValueError(f"safety ray_time_order: {self.ray_time_order!r} is not one of {RAY_TIME_ORDERS}")
        for name in ("lidar_fail_min_rays", "frozen_scan_repeats", "zero_clear_scans", "protect_scans"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ValueError(f"safety {name}: must be an integer >= 1, got {v!r}")
        if self.scan_encoding not in ENCODINGS:
            raise ValueError(f"safety scan_encoding: {self.scan_encoding!r} is not one of {ENCODINGS}")
        if self.release_distance_m < self.stop_distance_m:
            raise ValueError(f"safety release_distance_m: {self.release_distance_m} is below stop_distance_m "
                             f"{self.stop_distance_m}")
        for name in ("max_linear_m_s", "max_angular_rad_s", "escape_angular_rad_s"):
            v = getattr(self, name)
            if v is not None:
                _check(name, v, lo=0.0)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _check(name: str, v: float, lo: float, hi: float = math.inf, strict: bool = False) -> None:
    if not (math.isfinite(v) and (v > lo if strict else v >= lo) and v <= hi):
        bound = f"> {lo:g}" if strict else f">= {lo:g}"
        raise ValueError(f"safety {name}: must be finite and {bound}" + (f" and <= {hi:g}" if math.isfinite(hi) else "")
                         + f", got {v}")


def worst_case_hold(config: SafetyConfig, watchdog_rate_hz: float, max_linear_m_s: float,
                    scan_timeout_s: float | None = None) -> tuple[float, float]:
    """(s, m): how long a command can be held after the last input before the watchdog's zero
    leaves, and how far the robot travels meanwhile at ``max_linear_m_s``. ``scan_timeout_s``: the
    learned scan timeout (None: ``stale_timeout_s``, the one before any scan)."""
    timeout = config.stale_timeout_s if scan_timeout_s is None else max(float(scan_timeout_s), config.stale_timeout_s)
    hold = timeout + 1.0 / max(float(watchdog_rate_hz), 1e-9)
    return hold, hold * float(max_linear_m_s)


# GuardStep.outcome: what the caller publishes.
REJECTED = "rejected"  # the input's stamp was refused: a zero (state, event, message)
STOPPED = "stopped"    # an input rule STOPs: a zero (verdicts: the first names the state)
SILENT = "silent"      # nothing to publish (not driving, or the caller proposed nothing)
COMMAND = "command"    # send (linear, angular): the proposal through the command rules


class Proposal(NamedTuple):
    """What the caller would send (m/s, rad/s). progress: a driving step (the progress checker
    counts it); rules: through the command rules (False: sent as is, e.g. the zero on arrival)."""

    linear: float
    angular: float
    progress: bool = True
    rules: bool = True


@dataclass
class GuardStep:
    """One input through the guard (:meth:`SafetyGuard.step`, :meth:`SafetyGuard.on_odom`).

    outcome: REJECTED | STOPPED | SILENT | COMMAND. linear / angular: the command (m/s, rad/s;
    zero unless COMMAND). names: the rules that acted. state: the state a STOP or a rejection
    puts the robot in ("" none). verdicts: the input rules' STOPs. event / message: a rejection's.
    frozen: the input was not new. clock_reset: its stamp jumped back (the memory restarted).
    logs: (level, key, text) lines for the adapter's log (level "info" | "warning").
    """

    outcome: str
    linear: float = 0.0
    angular: float = 0.0
    names: list[str] = field(default_factory=list)
    state: str = ""
    verdicts: list[Verdict] = field(default_factory=list)
    event: str = ""
    message: str = ""
    frozen: bool = False
    clock_reset: bool = False
    logs: list[tuple[str, str, str]] = field(default_factory=list)


def build_rules(config: SafetyConfig, guard: "SafetyGuard") -> tuple[list[InputRule], list[CommandRule]]:
    """The rule objects the config turns on, in order (the first STOP names the state).

    A new rule is a new class in :mod:`tb3nav.runtime.rules`, added here.
    """
    if not config.enabled:
        return [], [guard.limits]
    inputs: list[InputRule] = [guard.frozen, guard.stale]
    if config.lidar_check:
        if not config.allow_unproven:
            inputs.append(LidarUnprovenRule())
        inputs.append(LidarFailedRule(config.scan_encoding))
    if config.odom_frozen_s > 0.0:
        inputs.append(OdomFrozenRule(config.odom_frozen_s))
    if config.progress_time_s > 0.0:
        inputs.append(ProgressRule(config.progress_required_m, config.progress_time_s))
    commands: list[CommandRule] = [guard.collision] if config.collision_arc else []
    if config.lidar_check and config.sparse_valid_fraction > 0.0:
        commands.append(OpenSpaceRule(config.sparse_valid_fraction, config.open_space_max_linear_m_s))
    commands.append(guard.limits)
    return inputs, commands


class SafetyGuard:
    """Every safety rule of :class:`SafetyConfig`, the obstacle memory, and what they know.

    ``robot``: one entry of ``ROBOT_MODELS``; ``max_range_m``: the contract's "no return" after
    cleaning; ``escape_rate_rad_s``: the escape turn when ``config.escape_angular_rad_s`` is None;
    ``turn_rates_rad_s``: the contract's turns, the shield's alternatives. One call per input:
    :meth:`step` per scan (stamps, the scan observed, the input rules, then the caller's proposal
    through the command rules), :meth:`on_odom`, :meth:`check` per watchdog tick, :meth:`reset` per
    goal, :meth:`observe_command` for a zero sent on its own; the robot's controller and the
    simulator's deployed stack make the same calls."""

    def __init__(self, config: SafetyConfig, robot: dict[str, float], max_range_m: float,
                 escape_rate_rad_s: float = 0.75, turn_rates_rad_s: tuple[float, ...] = ()) -> None:
        self.config = config
        self.robot = dict(robot)
        self.max_range_m = float(max_range_m)
        lidar_x = float(robot.get("lidar_x_m", 0.0))
        rate = config.escape_angular_rad_s if config.escape_angular_rad_s is not None else escape_rate_rad_s
        self.memory = ObstacleMemory(config.memory_window_m, config.memory_resolution_m, config.expect_range_m,
                                     config.lidar_fail_fraction, config.lidar_fail_min_rays, lidar_x_m=lidar_x,
                                     encoding=config.scan_encoding, fail_min_span_deg=config.lidar_fail_min_span_deg,
                                     zero_clear_scans=config.zero_clear_scans, protect_range_m=config.protect_range_m,
                                     protect_scans=config.protect_scans)
        self.ctx = SafetyContext(self.memory)
        self.frozen = FrozenInputRule(config.frozen_scan_repeats)
        self.stale = StaleInputRule(config.stale_timeout_s, config.stale_timeout_max_s)
        self.collision = CollisionArcRule(
            config.stop_distance_m, config.release_distance_m, config.horizon_s, config.shield, config.escape_turn,
            float(rate), float(robot["radius_m"]), lidar_x, max_range_m, turn_rates_rad_s)
        self.limits = SpeedLimitRule(_lower(float(robot["max_linear_m_s"]), config.max_linear_m_s),
                                     _lower(float(robot["max_angular_rad_s"]), config.max_angular_rad_s))
        self.input_rules, self.command_rules = build_rules(config, self)
        self.odom = OdomHistory()  # each ray of a scan is placed at the pose of its own time
        self.scan_stamps = StreamStamps("scan", config.max_stamp_skew_s, config.clock_reset_s)
        self.odom_stamps = StreamStamps("odom", config.max_stamp_skew_s, config.clock_reset_s)
        self._memory_on = config.enabled and config.lidar_check
        self._ambiguous_since: float | None = None
        self.hold_changed = False  # the hold moved since the adapter last logged it
        self.watchdog_period_s = 0.05  # the adapter's watchdog period (s): the hold's second term
        self.hold_s = 0.0
        self._update_hold()
        self.hold_changed = False

    @classmethod
    def for_contract(cls, config: SafetyConfig, contract: Any, robot_model: str | None = None) -> "SafetyGuard":
        """The guard a robot running ``contract`` has: its robot model's radius, limits and lidar
        offset (or ``robot_model``'s), its max range, its turn rates (the shield's alternatives)
        and its slowest non-zero turn as the escape rate. The controller and the simulator's
        deployed stack both build it here."""
        from tb3nav.core.contract import ROBOT_MODELS

        turns = [abs(w) for w in contract.actions.omegas_rad_s if abs(w) > 0.0]
        return cls(config, ROBOT_MODELS[robot_model or contract.robot_model], contract.state.max_range_m,
                   escape_rate_rad_s=min(turns) if turns else 0.75, turn_rates_rad_s=contract.actions.omegas_rad_s)

    @property
    def max_linear_m_s(self) -> float:
        """The linear limit in force (m/s): the robot model's or the lower override."""
        return self.limits.max_linear_m_s

    # ---- inputs -----------------------------------------------------------------------
    def observe_scan(self, scan: ScanReading, stamp: float, now: float, odom: OdomHistory | None = None) -> bool:
        """A scan (read once; its stamp, s, judged new) received at ``now``; False when its content
        is frozen (it refreshes nothing). A new one updates the obstacle memory, each ray at the pose
        of its own time in ``odom`` (None: every ray at the last pose)."""
        if self.config.enabled and not self.frozen.scan_is_new(scan.raw, scan.valid_count, self.ctx.pose):
            return False
        ctx = self.ctx
        ctx.scan, ctx.scan_rx = scan, now
        if scan.valid_count > 0:
            ctx.proven = True
        if self._memory_on and ctx.pose is not None:
            poses = None
            ctx.scan_base = ctx.pose_now = None
            if odom is not None and len(odom):
                times = ray_times(scan.geometry, stamp, self.config.ray_time_order)  # no timing given: all at stamp
                poses = odom.poses_at(times)
                # now on the stamps' clock: the newest odometry stamp + its age on the adapter's clock
                ref_t = odom.latest[0] + max(0.0, now - ctx.odom_rx) if ctx.odom_rx is not None else times[-1]
                self._compensate(scan, poses, odom.poses_at(np.array([ref_t]))[0])
            since = self._ambiguous_since
            trust = since is not None and now - since >= self.config.ambiguous_pause_s
            ctx.check = self.memory.update(scan, ctx.pose, poses, trust_empty=trust)
            if ctx.check.ambiguous and not trust:
                self._ambiguous_since = now if since is None else since
            elif not ctx.check.ambiguous:
                self._ambiguous_since = None
            paused = ctx.check.ambiguous and not trust
            ctx.lidar_paused_until = self._ambiguous_since + self.config.ambiguous_pause_s if paused else None
        for rule in self.input_rules:
            rule.observe_scan(ctx, now)
        self._update_hold()
        return True

    def _compensate(self, scan: ScanReading, poses: np.ndarray, ref: np.ndarray) -> None:
        """Each return where it was taken (``poses``: the base at each ray's time), seen from the
        base at ``ref`` (now, extrapolated at most 0.1 s): the collision arc's points (base frame)."""
        rot = np.exp(1j * poses[:, 2])
        lidar_x = float(self.robot.get("lidar_x_m", 0.0))
        odom = poses[:, 0] + 1j * poses[:, 1] + rot * (lidar_x + np.where(scan.valid, scan.raw, 0.0) * scan.unit)
        self.ctx.scan_base = (odom - complex(ref[0], ref[1])) * np.exp(-1j * ref[2])
        self.ctx.pose_now = (float(ref[0]), float(ref[1]), float(ref[2]))

    def set_watchdog_period(self, period_s: float) -> None:
        """The adapter's watchdog period (s): the hold (and the arc's horizon) follow it."""
        self.watchdog_period_s = float(period_s)
        self._update_hold()

    def _update_hold(self) -> None:
        """The worst-case hold from the learned scan timeout; the arc's horizon covers it."""
        hold = worst_case_hold(self.config, 1.0 / self.watchdog_period_s, 0.0, self.stale.scan_timeout())[0]
        if abs(hold - self.hold_s) > 1e-3:
            self.hold_changed = True
        self.hold_s = hold
        self.collision.set_horizon(max(self.config.horizon_s, hold))

    def observe_odom(self, pose: tuple[float, float, float], now: float) -> None:
        """A new odometry pose (odom frame) received at ``now``."""
        self.frozen.odom_new()
        ctx = self.ctx
        ctx.pose, ctx.odom_rx = pose, now
        for rule in self.input_rules:
            rule.observe_odom(ctx, now)

    def observe_command(self, linear: float, angular: float, now: float) -> None:
        """The command that was sent (m/s, rad/s)."""
        for rule in self.input_rules:
            rule.observe_command(self.ctx, linear, angular, now)

    def observe_progress(self, now: float) -> None:
        """A driving step at ``now`` (the progress checker counts driving time only)."""
        for rule in self.input_rules:
            rule.observe_progress(self.ctx, now)

    # ---- decisions --------------------------------------------------------------------
    def check(self, now: float) -> list[Verdict]:
        """The input rules' STOPs at ``now`` (empty: the inputs may drive)."""
        return [v for rule in self.input_rules if (v := rule.check(self.ctx, now)) is not None and v.action == STOP]

    def filter(self, linear: float, angular: float, names: list[str]) -> tuple[float, float]:
        """The command rules on the policy's command, against the last scan and the memory."""
        for rule in self.command_rules:
            linear, angular = rule.filter(self.ctx, linear, angular, names)
        self.ctx.held = COLLISION_STOP in names  # the arc holds the robot: not the policy's lack of progress
        return linear, angular

    def step(self, scan: ScanReading, stamp: float, now: float,
             propose: Callable[[], Proposal | None] | None = None, driving: bool = True,
             on_new: Callable[[bool], None] | None = None) -> GuardStep:
        """One scan (read once; header ``stamp``, s) received at ``now``, through everything.

        The stamp is judged (a rejection is a zero) and the scan observed (frozen content refreshes
        nothing; the memory places each ray at its pose in :attr:`odom`); ``on_new(clock_reset)``
        hears of a new scan. While ``driving`` the input rules are asked (a STOP is a zero); not
        driving, none is (no goal: nothing to stop). ``propose()`` (for a new scan that passed; None:
        send nothing) gives the caller's command: a driving step for the progress checker (which
        may STOP it), then the command rules. The zeros it decides are recorded as sent.
        """
        logs: list[tuple[str, str, str]] = []
        judged = self.scan_stamps.judge(stamp, now, repeats_frozen=self.config.enabled)
        if judged.note:
            logs.append(_note(judged.note, "scan_clock"))
        reset = judged.kind == RESET
        if judged.kind == REJECT:
            self.observe_command(0.0, 0.0, now)
            state = "stale" if judged.event == SCAN_STAMP_BACKWARDS else "error"
            return GuardStep(REJECTED, names=[judged.event], state=state, event=judged.event,
                             message=judged.reason, logs=logs)
        if reset:
            logs.append(("warning", "scan_reset", f"tb3nav: {judged.reason}: taking it as a clock reset"))
            self.clock_reset()
            self.scan_stamps.forget()
        new = judged.kind != REPEAT and self.observe_scan(scan, stamp, now, self.odom)
        if new:
            self.scan_stamps.accept(stamp)
            if self.hold_changed:
                self.hold_changed = False
                logs.append(self.hold_line())
            if on_new is not None:
                on_new(reset)
        elif judged.kind == REPEAT:
            self.frozen.scan_stamp_repeated(stamp)
        if driving:
            stops = self.check(now)
            if stops:
                self.observe_command(0.0, 0.0, now)
                return GuardStep(STOPPED, names=[v.rule for v in stops], state=stops[0].state, verdicts=stops,
                                 frozen=not new, clock_reset=reset, logs=logs)
        p = propose() if (new and propose is not None) else None
        if p is None:
            return GuardStep(SILENT, frozen=not new, clock_reset=reset, logs=logs)
        names: list[str] = []
        if p.progress:
            self.observe_progress(now)
            stops = self.check(now)  # the progress checker may give up on this step
            if stops:
                self.observe_command(0.0, 0.0, now)
                return GuardStep(STOPPED, names=[v.rule for v in stops], state=stops[0].state, verdicts=stops,
                                 clock_reset=reset, logs=logs)
        v, w = self.filter(p.linear, p.angular, names) if p.rules else (p.linear, p.angular)
        self.observe_command(v, w, now)
        return GuardStep(COMMAND, v, w, names, clock_reset=reset, logs=logs)

    def on_odom(self, pose: tuple[float, float, float], stamp: float, now: float, driving: bool = True,
                record: bool = True) -> GuardStep:
        """One odometry message (odom frame; header ``stamp``, s) received at ``now``: its stamp
        judged (REJECTED: a zero), a new pose observed and added to :attr:`odom` (``record``); a
        repeated stamp refreshes nothing (STOPPED, while ``driving``, once the frozen rule says so;
        else SILENT); a new one is SILENT."""
        logs: list[tuple[str, str, str]] = []
        judged = self.odom_stamps.judge(stamp, now, repeats_frozen=self.config.enabled)
        if judged.note:
            logs.append(_note(judged.note, "odom_clock"))
        if judged.kind == REJECT:
            self.observe_command(0.0, 0.0, now)
            state = "stale" if judged.event == ODOM_STAMP_BACKWARDS else "error"
            return GuardStep(REJECTED, names=[judged.event], state=state, event=judged.event,
                             message=judged.reason, logs=logs)
        if judged.kind == REPEAT:
            self.frozen.odom_stamp_repeated(stamp)
            stops = self.check(now) if driving else []
            if stops:
                self.observe_command(0.0, 0.0, now)
                return GuardStep(STOPPED, names=[v.rule for v in stops], state=stops[0].state, verdicts=stops,
                                 frozen=True, logs=logs)
            return GuardStep(SILENT, frozen=True, logs=logs)
        reset = judged.kind == RESET
        if reset:
            logs.append(("warning", "odom_reset", f"tb3nav: {judged.reason}: taking it as a clock reset"))
            self.clock_reset()
            self.odom_stamps.forget()
        self.odom_stamps.accept(stamp)
        self.observe_odom(pose, now)
        if record:
            self.odom.add(stamp, *pose)
        return GuardStep(SILENT, clock_reset=reset, logs=logs)

    def hold_line(self) -> tuple[str, str, str]:
        """The log line of the worst-case hold (a warning beyond the configured ``horizon_s``, which
        the collision arc then stretches to cover it)."""
        hold, horizon = self.hold_s, self.config.horizon_s
        text = (f"tb3nav: worst-case hold now {hold:.2f} s (learned scan timeout {self.stale.scan_timeout():.2f} s"
                f" + watchdog {self.watchdog_period_s:.2f} s)")
        if hold > horizon:
            return ("warning", "hold", f"{text}: beyond horizon_s {horizon:g} s; the collision arc now sweeps {hold:.2f} s")
        return ("info", "hold", text)

    # ---- goal / clock ---------------------------------------------------------------
    def reset(self) -> None:
        """A new goal: every rule's per-goal state (hysteresis, escape side, progress, odom
        freeze) starts again. The obstacle memory is kept: the world did not change."""
        for rule in (*self.input_rules, *self.command_rules):
            rule.reset()

    def clock_reset(self) -> None:
        """The stamps jumped back (simulation reset): the memory and the odometry history restart
        (the stream whose stamp jumped starts a new sequence: :meth:`step`, :meth:`on_odom`)."""
        self.memory.reset()
        self.odom.clear()
        self.ctx.check = None
        self.ctx.proven = False  # trust is earned again
        self._ambiguous_since = None


def _note(text: str, key: str) -> tuple[str, str, str]:
    """A stamp regime line: info (staleness never depends on stamps); a clock change is a warning."""
    return ("warning" if text.startswith("clock change") else "info", key, text)


def _lower(model_limit: float, override: float | None) -> float:
    return model_limit if override is None else min(model_limit, float(override))
