"""The runtime's parameters: one table for both transports (ROS parameters of the rclpy node,
flags of ``tb3nav run --transport zenoh``), and their mapping to the :class:`ControllerConfig`.

Pure (no ROS import): :data:`PARAMETERS` maps each name to its default, whose type is the
parameter's type. For floats, 0.0 means "use the contract's / robot model's value" where
noted. Safety defaults come from :class:`tb3nav.runtime.safety.SafetyConfig` (one source of
truth). Units are in the names (m, s, Hz, rad/s); positions are in the odom frame.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field
from typing import Any

from tb3nav.core.contract import ROBOT_MODELS
from tb3nav.runtime.path_follow import PathFollowConfig
from tb3nav.runtime.safety import SafetyConfig
from tb3nav.core.state import check_goal

@dataclass(frozen=True)
class ControllerConfig:
    """Controller parameters (saved with the run; every one is a ROS parameter of the node)."""

    robot_model: str | None = None  # whose radius / limits / lidar offset apply (None: the contract's)
    # goals must be in this frame (or have none); the frame of incoming odometry is accepted too
    odom_frame: str = "odom"
    goal_tolerance_m: float | None = None  # goal reached radius (None: the contract's)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    path: PathFollowConfig = field(default_factory=PathFollowConfig)  # lookahead, search window, max age
    # run a model on another robot model than its contract's (refused otherwise: radius and limits change)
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


NODE_NAME = "tb3nav"
_S = SafetyConfig()

PARAMETERS: dict[str, Any] = {
    "goal": "",  # "X,Y" (m, odom frame); empty: wait for goal_pose
    "robot_model": "",  # burger | waffle | waffle_pi; empty: the model's contract
    "allow_robot_model_mismatch": False,  # run a model trained for another robot model
    "odom_frame": "odom",
    "goal_tolerance_m": 0.0,  # 0: the contract's
    "cmd_vel_stamped": True,  # TwistStamped (Jazzy bringup default) or Twist
    "cmd_vel_frame_id": "base_footprint",
    "watchdog_rate_hz": 20.0,
    "status_rate_hz": 1.0,  # status heartbeat when nothing else is published
    "executor": "events",  # rclpy executor: events (C++ EventsExecutor, where available) | single
    "safety_enabled": _S.enabled,
    "stale_timeout_s": _S.stale_timeout_s,
    "collision_arc": _S.collision_arc,
    "stop_distance_m": _S.stop_distance_m,
    "release_distance_m": _S.release_distance_m,
    "horizon_s": _S.horizon_s,
    "max_linear_m_s": 0.0,  # 0: the robot model's limit (lower values only)
    "max_angular_rad_s": 0.0,  # 0: the robot model's limit (lower values only)
    "clock_reset_s": _S.clock_reset_s,
    "stale_timeout_max_s": _S.stale_timeout_max_s,
    "lidar_check": _S.lidar_check,
    "scan_encoding": _S.scan_encoding,  # lds (0.0/NaN = no return) | rep117 (+inf / -inf / NaN)
    "escape_turn": _S.escape_turn,
    "escape_angular_rad_s": 0.0,  # 0: the contract's slowest non-zero turn
    "shield": _S.shield,
    "map_yaml": "",  # Nav2 map YAML: plan goals on it (tb3nav.runtime.navigator); empty: follow `plan`
    "plan_margin_m": 0.05,  # global planner inflation beyond the robot radius (m)
    "lookahead_m": 0.8,  # path following lookahead (m)
    "path_max_age_s": 5.0,  # refuse `plan` messages older than this vs the odometry stamp (s)
    "sparse_valid_fraction": _S.sparse_valid_fraction,
    "open_space_max_linear_m_s": _S.open_space_max_linear_m_s,
    "memory_window_m": _S.memory_window_m,
    "memory_resolution_m": _S.memory_resolution_m,
    "expect_range_m": _S.expect_range_m,
    "lidar_fail_fraction": _S.lidar_fail_fraction,
    "lidar_fail_min_rays": _S.lidar_fail_min_rays,
    "lidar_fail_min_span_deg": _S.lidar_fail_min_span_deg,
    "zero_clear_scans": _S.zero_clear_scans,
    "protect_range_m": _S.protect_range_m,
    "protect_scans": _S.protect_scans,
    "ambiguous_pause_s": _S.ambiguous_pause_s,
    "allow_unproven": _S.allow_unproven,
    "ray_time_order": _S.ray_time_order,  # reversed: the LDS driver publishes rays in reverse acquisition order
    "frozen_scan_repeats": _S.frozen_scan_repeats,
    "odom_frozen_s": _S.odom_frozen_s,
    "progress_required_m": _S.progress_required_m,
    "progress_time_s": _S.progress_time_s,
    "max_stamp_skew_s": _S.max_stamp_skew_s,
}
# Old names still declared and read (a false one also turns its feature off): old name -> new name.
DEPRECATED = {"collision_guard": "collision_arc"}
PARAMETERS.update({old: PARAMETERS[new] for old, new in DEPRECATED.items()})


def _coerce(name: str, value: Any) -> Any:
    default = PARAMETERS[name]
    if isinstance(default, bool):
        if isinstance(value, str):
            return value.strip().lower() in ("1", "true", "yes", "on")
        return bool(value)
    if isinstance(default, int):
        try:
            v = float(value)
            if not v.is_integer():
                raise ValueError
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name}: expected an integer, got {value!r}") from None
        return int(v)
    if isinstance(default, float):
        try:
            v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name}: expected a number, got {value!r}") from None
        if not math.isfinite(v):
            raise ValueError(f"parameter {name}: must be finite, got {value!r}")
        return v
    return "" if value is None else str(value)


def resolve_parameters(values: dict[str, Any]) -> dict[str, Any]:
    """Defaults overlaid with ``values`` (coerced to the parameters' types); unknown -> ValueError."""
    unknown = set(values) - set(PARAMETERS)
    if unknown:
        raise ValueError(f"unknown parameter(s) {sorted(unknown)} (known: {sorted(PARAMETERS)})")
    out = dict(PARAMETERS)
    out.update({k: _coerce(k, v) for k, v in values.items()})
    return out


def config_from_parameters(values: dict[str, Any]) -> ControllerConfig:
    """A :class:`ControllerConfig` from parameters (ValueError naming a bad one)."""
    p = resolve_parameters(values)
    # every SafetyConfig field but `enabled` is a parameter of the same name; these few are mapped
    same = {f.name: p[f.name] for f in dataclasses.fields(SafetyConfig) if f.name in p}
    safety = SafetyConfig(**{
        **same,
        "enabled": p["safety_enabled"],
        "collision_arc": p["collision_arc"] and p["collision_guard"],
        "release_distance_m": max(p["release_distance_m"], p["stop_distance_m"]),
        "max_linear_m_s": p["max_linear_m_s"] or None,  # 0: the robot model's limit
        "max_angular_rad_s": p["max_angular_rad_s"] or None,
        "escape_angular_rad_s": p["escape_angular_rad_s"] or None,  # 0: the contract's slowest turn
    })
    return ControllerConfig(
        robot_model=p["robot_model"] or None,
        odom_frame=p["odom_frame"] or "odom",
        goal_tolerance_m=p["goal_tolerance_m"] or None,
        safety=safety,
        path=PathFollowConfig(lookahead_m=p["lookahead_m"], max_age_s=p["path_max_age_s"]),
        allow_robot_model_mismatch=p["allow_robot_model_mismatch"],
    )
