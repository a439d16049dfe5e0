"""``tb3nav run --map``: goals -> a global path on a Nav2 map -> the controller follows it.

Pure (no I/O): the transports call :meth:`MapNavigator.handle_goal_pose` for ``goal_pose``,
:meth:`MapNavigator.poll` after each input, and publish the :class:`NavOutput` command, status
and path (on ``plan``). A new goal stops the robot and is planned on the next poll; a planning
failure cancels it (zero, status says why); a stall (``stall_progress_m`` not gained within
``stall_time_s``) replans, at most ``max_replans`` times (docs/navigation.md). Frames: the map
frame is taken as the odom frame (no tf)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from tb3nav.runtime.global_planner import GridPlanner, PlanningError

PLAN_FAILED = "plan_failed"


@dataclass(frozen=True)
class NavigatorConfig:
    """Replanning parameters (m, s)."""

    stall_time_s: float = 15.0
    stall_progress_m: float = 0.25
    max_replans: int = 5

    def __post_init__(self) -> None:
        if not (math.isfinite(self.stall_time_s) and self.stall_time_s > 0):
            raise ValueError(f"stall_time_s: must be > 0, got {self.stall_time_s}")
        if not (math.isfinite(self.stall_progress_m) and self.stall_progress_m >= 0):
            raise ValueError(f"stall_progress_m: must be >= 0, got {self.stall_progress_m}")


class NavOutput(NamedTuple):
    """What to publish: a ControlOutput (or None) and a path (K, 2) for ``plan`` (or None)."""

    control: Any
    path: np.ndarray | None


class MapNavigator:
    """Plans each goal on the map and hands the path to ``controller.set_path``."""

    def __init__(self, controller: Any, planner: GridPlanner, config: NavigatorConfig | None = None) -> None:
        self.controller = controller
        self.planner = planner
        self.config = config or NavigatorConfig()
        self.log = controller.log
        self.goal: tuple[float, float] | None = None
        self.pending = False
        self.replans = 0
        self._best = math.inf
        self._best_t = 0.0
        self.last_error = ""

    def set_goal(self, x: float, y: float, frame_id: str = "", now: float | None = None) -> NavOutput:
        """A new goal (odom frame): validated by the controller; a zero command now, the plan on
        the next :meth:`poll` (once odometry is there)."""
        from tb3nav.runtime.controller import ZERO, ControlOutput

        ctl = self.controller
        out = ctl.set_goal(x, y, frame_id, now)
        if ctl.goal is None:  # refused by the controller (frame, NaN)
            self.goal = None
            return NavOutput(out, None)
        self.goal = (float(x), float(y))
        self.replans = 0
        self.pending = True
        if ctl.pose is None:
            self.log.info("tb3nav: goal waits for odometry before planning")
        return NavOutput(ControlOutput(ZERO, ctl.status), None)

    def handle_goal_pose(self, msg: Any, now: float | None = None) -> NavOutput:
        """geometry_msgs/PoseStamped -> :meth:`set_goal` (bad message: refused, zero command)."""
        from tb3nav.runtime import messages

        try:
            g = messages.goal_from_pose_stamped(msg)
        except Exception:  # noqa: BLE001 - the controller refuses it with the reason
            self.goal = None
            return NavOutput(self.controller.handle_goal_pose(msg, now), None)
        return self.set_goal(g.x, g.y, g.frame_id, now)

    def poll(self, now: float) -> NavOutput:
        """Plan a pending goal once odometry is there; replan on a stall. Call after inputs."""
        ctl = self.controller
        if self.goal is None or ctl.goal is None:
            return NavOutput(None, None)
        if self.pending and ctl.pose is not None:
            return self._plan(now, "")
        if ctl.path is None or ctl.pose is None or ctl.status.state == "reached":
            return NavOutput(None, None)
        x, y, _ = ctl.pose
        remaining = math.hypot(self.goal[0] - x, self.goal[1] - y)
        if remaining < self._best - self.config.stall_progress_m:
            self._best, self._best_t = remaining, now
            return NavOutput(None, None)
        if now - self._best_t < self.config.stall_time_s or self.replans >= self.config.max_replans:
            return NavOutput(None, None)
        self.replans += 1
        self.log.warning(f"tb3nav: no progress for {now - self._best_t:.1f} s ({remaining:.2f} m to go): "
                         f"replanning ({self.replans}/{self.config.max_replans})")
        return self._plan(now, "")

    def _plan(self, now: float | None, frame_id: str) -> NavOutput:
        ctl = self.controller
        self.pending = False
        x, y, _ = ctl.pose
        try:
            path = self.planner.plan((x, y), self.goal)
        except PlanningError as exc:
            self.last_error = str(exc)
            self.goal = None
            ctl.log.error(f"tb3nav: no path: {exc}: goal cancelled, zero command")
            return NavOutput(ctl.refuse_goal(f"no path: {exc}", now, PLAN_FAILED), None)
        out = ctl.set_path(path, frame_id or ctl.config.odom_frame, None, now)
        self._best, self._best_t = math.hypot(self.goal[0] - x, self.goal[1] - y), (now or 0.0)
        if ctl.path is None:
            return NavOutput(out, None)
        return NavOutput(out, path)


def navigator_from_parameters(controller: Any, params: dict[str, Any]) -> MapNavigator | None:
    """A :class:`MapNavigator` on ``params["map_yaml"]`` (None when empty), inflated by the
    controller's robot radius plus ``params["plan_margin_m"]``; ValueError for a bad map."""
    from tb3nav.core.contract import ROBOT_MODELS
    from tb3nav.runtime.global_planner import PlannerConfig

    path = str(params.get("map_yaml") or "")
    if not path:
        return None
    radius = float(ROBOT_MODELS[controller.robot_model]["radius_m"])
    cfg = PlannerConfig(robot_radius_m=radius, margin_m=float(params.get("plan_margin_m", PlannerConfig.margin_m)))
    return MapNavigator(controller, GridPlanner.from_yaml(path, cfg))
