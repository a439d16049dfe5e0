"""The control loop both transports run: inputs -> :class:`Controller` -> cmd_vel + status.

Transport-agnostic (no ROS, no zenoh import). A transport adapter (the rclpy node,
:mod:`tb3nav.runtime.rclpy_node`; the Zenoh runner, ``tb3nav.bridge.runner``) creates its
publishers and subscriptions, builds one :class:`ControlLoop` and calls its entries (``on_scan``,
``on_odom``, ``on_goal``, ``on_plan``, ``watchdog``, ``heartbeat``, ``shutdown``; table:
docs/runtime.md, "Using the core from an adapter") from its callbacks and timers. Every entry
holds one lock and never raises: an error is logged and a zero command is published."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

from tb3nav.runtime import messages
from tb3nav.runtime.controller import Controller, ControlOutput, parse_goal_arg
from tb3nav.runtime.inputs import InputMonitor
from tb3nav.runtime.safety import worst_case_hold

LATENCY_CAP = 100_000  # scan latencies kept for the exit stats


@dataclass
class LoopIO:
    """What the loop publishes on, and the classes it builds messages with.

    cmd_pub / status_pub: ``cmd_vel`` (TwistStamped or Twist, per ``stamped``) and the status
    (std_msgs/String, JSON). plan_pub / path_classes: ``plan`` (nav_msgs/Path) with ``--map``.
    """

    cmd_pub: Any
    status_pub: Any
    classes: messages.MessageClasses
    stamped: bool = True
    frame_id: str = "base_footprint"
    plan_pub: Any = None
    path_classes: Any = None


class ControlLoop:
    """One controller (and navigator, with ``--map``) behind one lock, publishing what it returns.

    ``io``: publishers and message classes (:class:`LoopIO`); ``now``: the adapter clock for
    staleness (s; the ROS node clock with ``use_sim_time``, or ``time.monotonic``); ``stamp_now``: the
    clock of outgoing header stamps (s); ``log``: a logger (``logging`` or rclpy's); ``navigator``: a
    :class:`tb3nav.runtime.navigator.MapNavigator`, or None."""

    def __init__(self, controller: Controller, io: LoopIO, now: Callable[[], float],
                 stamp_now: Callable[[], float], log: Any, navigator: Any = None) -> None:
        self.controller, self.io, self.now, self.stamp_now = controller, io, now, stamp_now
        self.log, self.navigator = log, navigator
        self.lock = threading.Lock()
        self.commands_sent = 0
        self.zeros_sent = 0
        self.scan_latency_s: list[float] = []  # callback -> cmd_vel published, per answered scan (s)
        self._status_since_heartbeat = False
        self.inputs = InputMonitor(time.monotonic())  # the adapter sets the subscribed topic names

    # ---- inputs (callbacks) ----------------------------------------------------------
    def on_scan(self, msg: Any, received_s: float | None = None) -> None:
        """A LaserScan; ``received_s`` (time.monotonic) times the answer for :meth:`stats`."""
        with self.lock:
            self._guard(self.controller.handle_laserscan, msg, received_s)
            self._poll_nav()
            self._seen("scan", msg)

    def on_odom(self, msg: Any) -> None:
        with self.lock:
            self._guard(self.controller.handle_odometry, msg)
            self._poll_nav()
            self._seen("odom", msg)

    def on_goal(self, msg: Any) -> None:
        with self.lock:
            self._seen("goal_pose", msg)
            if self.navigator is None:
                self._guard(self.controller.handle_goal_pose, msg)
            else:
                self._guard(lambda m, now: self._publish_nav(self.navigator.handle_goal_pose(m, now)), msg)
                self._poll_nav()  # plan now (after the zero command went out)

    def on_plan(self, msg: Any) -> None:
        with self.lock:
            self._guard(self.controller.handle_path, msg)

    # ---- timers ----------------------------------------------------------------------
    def watchdog(self) -> None:
        """The controller's watchdog tick: a zero command while a goal is active and input is stale."""
        with self.lock:
            self._guard(lambda _m, now: self.controller.tick(now), None)

    def heartbeat(self) -> None:
        """Publish the status if nothing was published since the last heartbeat."""
        with self.lock:
            try:
                if not self._status_since_heartbeat:
                    self.io.status_pub.publish(messages.status_to_string(self.controller.status, self.io.classes))
            except Exception as exc:  # noqa: BLE001 - a lost heartbeat is not worth dying for
                self.log.error(f"tb3nav: heartbeat failed: {type(exc).__name__}: {exc}")
            self._status_since_heartbeat = False
            line = self.inputs.report(time.monotonic())
        if line:
            self.log.info(line)

    def _seen(self, name: str, msg: Any) -> None:
        """Count an input for :attr:`inputs` (described from its first message only)."""
        stream = self.inputs.streams[name]
        detail = None
        if stream.count == 0:
            try:
                detail = _describe(name, msg)
            except Exception:  # noqa: BLE001 - a description is not worth an error
                detail = None
        self.inputs.seen(name, time.monotonic(), detail)

    # ---- start / stop ----------------------------------------------------------------
    def set_goal_arg(self, text: str, frame_id: str) -> None:
        """The ``goal`` parameter ("X,Y", m, odom frame): set as if it came on ``goal_pose``."""
        gx, gy = parse_goal_arg(text)
        with self.lock:
            if self.navigator is not None:  # planned once odometry arrives
                self._publish(self._publish_nav(self.navigator.set_goal(gx, gy, frame_id, self.now())))
            else:
                self._publish(self.controller.set_goal(gx, gy, frame_id, self.now()))

    def shutdown(self, reason: str) -> None:
        """The final zero command (the controller's ``stop``; one retry of a bare zero on error)."""
        with self.lock:
            try:
                self._publish(self.controller.stop(reason, self.now()))
            except Exception as exc:  # noqa: BLE001
                self.log.error(f"tb3nav: shutdown zero failed ({exc}); retrying once")
                self.publish_zero(reason)

    def log_hold_budget(self, watchdog_rate_hz: float) -> tuple[float, float]:
        """Log :func:`log_hold_budget` for this loop's controller."""
        return log_hold_budget(self.log, self.controller, watchdog_rate_hz)

    # ---- publishing --------------------------------------------------------------------
    def command_msg(self, linear: float, angular: float) -> Any:
        """cmd_vel message: TwistStamped (stamp ``stamp_now()``, the loop's frame) or Twist."""
        io = self.io
        if io.stamped:
            return messages.command_to_twist_stamped(linear, angular, self.stamp_now(), io.frame_id, io.classes)
        return messages.command_to_twist(linear, angular, io.classes)

    def publish_zero(self, reason: str) -> None:
        """A bare zero command (no status): the last resort after an error."""
        try:
            self.io.cmd_pub.publish(self.command_msg(0.0, 0.0))
            self.zeros_sent += 1
        except Exception as exc:  # noqa: BLE001
            self.log.error(f"tb3nav: cannot publish the zero command ({reason}): {exc}")

    def _publish(self, out: ControlOutput | None, received_s: float | None = None) -> None:
        if out is None:
            return
        cmd = out.command
        self.io.cmd_pub.publish(self.command_msg(cmd.linear_m_s, cmd.angular_rad_s))
        if received_s is not None and len(self.scan_latency_s) < LATENCY_CAP:
            self.scan_latency_s.append(time.monotonic() - received_s)
        self.commands_sent += 1
        if cmd.is_zero:
            self.zeros_sent += 1
        self.io.status_pub.publish(messages.status_to_string(out.status, self.io.classes))
        self._status_since_heartbeat = True

    def _publish_nav(self, nav: Any) -> ControlOutput | None:
        """Publish a NavOutput's path on ``plan``; returns its ControlOutput (to publish)."""
        if nav.path is not None:
            from tb3nav.runtime.path_msgs import path_to_msg

            self.io.plan_pub.publish(path_to_msg(nav.path, self.controller.config.odom_frame, self.stamp_now(),
                                                 self.io.path_classes))
        return nav.control

    def _guard(self, fn: Callable[[Any, float], ControlOutput | None], msg: Any,
               received_s: float | None = None) -> None:
        try:
            self._publish(fn(msg, self.now()), received_s)
        except Exception as exc:  # noqa: BLE001 - never let a callback kill the loop with the robot driving
            self.log.error(f"tb3nav: callback error {type(exc).__name__}: {exc}: zero command")
            self.publish_zero("callback error")

    def _poll_nav(self) -> None:
        if self.navigator is not None:
            self._guard(lambda _m, now: self._publish_nav(self.navigator.poll(now)), None)

    # ---- numbers -----------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Commands and zeros sent; ``scan_to_cmd_us``: callback -> cmd_vel published (decode,
        controller, serialise, publish; microseconds: n, p50, p99, max)."""
        d: dict[str, Any] = {"commands_sent": self.commands_sent, "zeros_sent": self.zeros_sent}
        lat = sorted(self.scan_latency_s)
        if lat:
            pick = lambda q: round(lat[min(len(lat) - 1, int(q * len(lat)))] * 1e6, 1)  # noqa: E731
            d["scan_to_cmd_us"] = {"n": len(lat), "p50": pick(0.5), "p99": pick(0.99), "max": round(lat[-1] * 1e6, 1)}
        return d


def _describe(name: str, msg: Any) -> str:
    """A short description of an input's first message for the inputs report."""
    if name == "scan":
        return f"{len(msg.ranges)} rays, frame {msg.header.frame_id}"
    if name == "odom":
        return f"{msg.header.frame_id} -> {msg.child_frame_id}"
    return f"frame {msg.header.frame_id}"


def log_hold_budget(log: Any, controller: Controller, watchdog_rate_hz: float) -> tuple[float, float]:
    """Log the worst case a command is held on old data (s, m); warn if beyond the guard's look-ahead."""
    s = controller.config.safety
    controller.guard.set_watchdog_period(1.0 / watchdog_rate_hz)
    hold, travel = worst_case_hold(s, watchdog_rate_hz, controller.guard.max_linear_m_s,
                                   controller.guard.stale.scan_timeout())
    text = (f"tb3nav: stale input stops the robot within {hold:.2f} s of the last scan/odom (scan timeout "
            f"{controller.guard.stale.scan_timeout():g} s, learned from the lidar's period up to "
            f"{s.stale_timeout_max_s:g} s, + watchdog period {1.0 / watchdog_rate_hz:.3f} s): at most "
            f"{travel * 100:.1f} cm; logged again when the lidar's period moves it")
    if s.enabled and hold > s.horizon_s:
        log.warning(f"{text}, beyond the collision arc's {s.horizon_s:g} s look-ahead: lower stale_timeout_s "
                    f"or raise watchdog_rate_hz/horizon_s")
    else:
        log.info(text)
    return hold, travel
