"""The policy contract: what the policy reads and what its outputs mean, as data.

One :class:`PolicyContract` is shared by the simulator, the trainer, the exporter and the
robot. It is saved with every run and checkpoint, written into the ONNX model's metadata and
read back by the runtime, which refuses a model whose contract it cannot honour. No other
module restates these numbers.

Frames and units: beam angles are in the robot (laser) frame, radians in code, degrees only in
``beam_angles_deg``; 0 = forward (+x), counter-clockwise positive. Ranges and distances in m,
velocities in m/s and rad/s, periods in s.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

CONTRACT_VERSION = 1

REDUCTION_MODES = ("nearest", "sector_min")

# The only cleaning rule implemented; its id travels in the contract so a future rule is
# refused by an older runtime instead of being silently misread.
CLEANING_RULE = "invalid_to_max_v1"
CLEANING_RULE_TEXT = (
    "A range is 'no return' when it is 0.0, NaN, +-inf, below the sensor's range_min or above "
    "its range_max; no return maps to max_range_m. Valid ranges are clipped to "
    "[0, max_range_m]."
)

STATE_ORDER = ("ranges", "goal_distance", "goal_heading")

# Robot models: radius (m, for collision), limits (firmware-side), lidar mount offset (m, x
# in base frame; burger's LDS sits 0.032 m behind the base centre).
ROBOT_MODELS: dict[str, dict[str, float]] = {
    "burger": {"radius_m": 0.105, "max_linear_m_s": 0.22, "max_angular_rad_s": 2.84, "lidar_x_m": -0.032},
    "waffle": {"radius_m": 0.22, "max_linear_m_s": 0.26, "max_angular_rad_s": 1.82, "lidar_x_m": -0.064},
    "waffle_pi": {"radius_m": 0.22, "max_linear_m_s": 0.26, "max_angular_rad_s": 1.82, "lidar_x_m": -0.064},
}


class ContractError(ValueError):
    """A contract (or a serialised one) that this version of tb3nav cannot honour."""


def _default_beam_angles() -> tuple[float, ...]:
    return tuple(float(15 * i) for i in range(24))


@dataclass(frozen=True)
class StateSpec:
    """The 26-D policy input: ``[24 ranges (m), goal distance (m), goal heading (rad)]``.

    Attributes:
        beam_angles_deg: beam directions in the robot frame (deg, CCW, 0 = forward).
        reduction: ``nearest`` (the ray closest to each beam angle, like a 24-sample sensor)
            or ``sector_min`` (minimum over the sector of width 360/num_beams centred on it).
        max_range_m: value of "no return" and the clip for valid ranges.
        cleaning: id of the cleaning rule (see ``CLEANING_RULE_TEXT``).
        goal_distance_clip_m: goal distance is clipped to [0, this] (the training range).
        order: the order of the state's parts.
    """

    beam_angles_deg: tuple[float, ...] = field(default_factory=_default_beam_angles)
    reduction: str = "sector_min"
    max_range_m: float = 3.5
    cleaning: str = CLEANING_RULE
    goal_distance_clip_m: float = 5.0
    order: tuple[str, ...] = STATE_ORDER

    def __post_init__(self) -> None:
        object.__setattr__(self, "beam_angles_deg", tuple(float(a) for a in self.beam_angles_deg))
        object.__setattr__(self, "order", tuple(self.order))
        if len(self.beam_angles_deg) < 1:
            raise ContractError("StateSpec.beam_angles_deg: at least one beam is needed")
        if self.reduction not in REDUCTION_MODES:
            raise ContractError(
                f"StateSpec.reduction: {self.reduction!r} is not one of {REDUCTION_MODES}"
            )
        if self.cleaning != CLEANING_RULE:
            raise ContractError(
                f"StateSpec.cleaning: rule {self.cleaning!r} is not implemented (have {CLEANING_RULE!r})"
            )
        if self.order != STATE_ORDER:
            raise ContractError(f"StateSpec.order: {self.order!r} is not {STATE_ORDER!r}")
        if not (math.isfinite(self.max_range_m) and self.max_range_m > 0):
            raise ContractError(f"StateSpec.max_range_m: must be finite and > 0, got {self.max_range_m}")
        if not (math.isfinite(self.goal_distance_clip_m) and self.goal_distance_clip_m > 0):
            raise ContractError(
                f"StateSpec.goal_distance_clip_m: must be finite and > 0, got {self.goal_distance_clip_m}"
            )

    @property
    def num_beams(self) -> int:
        return len(self.beam_angles_deg)

    @property
    def state_dim(self) -> int:
        return self.num_beams + 2

    @property
    def beam_angles_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(a) for a in self.beam_angles_deg)

    @property
    def sector_width_rad(self) -> float:
        """Width of one beam's sector for ``sector_min`` (rad): 2*pi / num_beams."""
        return 2.0 * math.pi / self.num_beams


@dataclass(frozen=True)
class ActionSpec:
    """Discrete actions: index -> angular velocity (rad/s, CCW +) at a constant linear speed.

    Default is the paper's Table III order: 0:-1.5, 1:-0.75, 2:0, 3:+0.75, 4:+1.5 rad/s.
    """

    omegas_rad_s: tuple[float, ...] = (-1.5, -0.75, 0.0, 0.75, 1.5)
    linear_m_s: float = 0.15

    def __post_init__(self) -> None:
        object.__setattr__(self, "omegas_rad_s", tuple(float(w) for w in self.omegas_rad_s))
        if len(self.omegas_rad_s) < 1:
            raise ContractError("ActionSpec.omegas_rad_s: at least one action is needed")
        if not all(math.isfinite(w) for w in self.omegas_rad_s):
            raise ContractError("ActionSpec.omegas_rad_s: values must be finite")
        if not (math.isfinite(self.linear_m_s) and self.linear_m_s >= 0):
            raise ContractError(f"ActionSpec.linear_m_s: must be finite and >= 0, got {self.linear_m_s}")

    @property
    def num_actions(self) -> int:
        return len(self.omegas_rad_s)

    def command(self, action: int) -> tuple[float, float]:
        """(linear m/s, angular rad/s) for an action index; ValueError if out of range."""
        a = int(action)
        if not 0 <= a < self.num_actions:
            raise ValueError(f"action: index {action} outside [0, {self.num_actions - 1}]")
        return self.linear_m_s, self.omegas_rad_s[a]


@dataclass(frozen=True)
class PolicyContract:
    """Everything a model's user must agree on; travels with checkpoints and ONNX models."""

    state: StateSpec = field(default_factory=StateSpec)
    actions: ActionSpec = field(default_factory=ActionSpec)
    control_period_s: float = 0.2
    robot_model: str = "burger"
    goal_tolerance_m: float = 0.2
    version: int = CONTRACT_VERSION

    def __post_init__(self) -> None:
        if self.version != CONTRACT_VERSION:
            raise ContractError(
                f"PolicyContract.version: {self.version} is not supported (this tb3nav reads {CONTRACT_VERSION})"
            )
        if self.robot_model not in ROBOT_MODELS:
            raise ContractError(
                f"PolicyContract.robot_model: {self.robot_model!r} is not one of {sorted(ROBOT_MODELS)}"
            )
        if not (math.isfinite(self.control_period_s) and self.control_period_s > 0):
            raise ContractError(f"PolicyContract.control_period_s: must be > 0, got {self.control_period_s}")
        if not (math.isfinite(self.goal_tolerance_m) and self.goal_tolerance_m > 0):
            raise ContractError(f"PolicyContract.goal_tolerance_m: must be > 0, got {self.goal_tolerance_m}")

    @property
    def robot(self) -> dict[str, float]:
        """Radius, limits and lidar offset of ``robot_model`` (see ``ROBOT_MODELS``)."""
        return ROBOT_MODELS[self.robot_model]

    # ---- serialisation -------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["state"]["beam_angles_deg"] = list(self.state.beam_angles_deg)
        d["state"]["order"] = list(self.state.order)
        d["actions"]["omegas_rad_s"] = list(self.actions.omegas_rad_s)
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "PolicyContract":
        """Build from a dict; unknown or missing keys raise :class:`ContractError`."""
        if not isinstance(d, dict):
            raise ContractError(f"contract: expected a JSON object, got {type(d).__name__}")
        d = dict(d)
        version = d.get("version")
        if version != CONTRACT_VERSION:
            raise ContractError(
                f"contract version {version!r} is not supported (this tb3nav reads {CONTRACT_VERSION})"
            )
        try:
            state = StateSpec(**_checked_keys(d.pop("state"), StateSpec, "state"))
            actions = ActionSpec(**_checked_keys(d.pop("actions"), ActionSpec, "actions"))
            return cls(state=state, actions=actions, **_checked_keys(d, cls, "contract", skip=("state", "actions")))
        except KeyError as exc:
            raise ContractError(f"contract: missing field {exc}") from None
        except TypeError as exc:
            raise ContractError(f"contract: {exc}") from None

    @classmethod
    def from_json(cls, text: str | bytes) -> "PolicyContract":
        try:
            d = json.loads(text)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ContractError(f"contract: not valid JSON ({exc})") from None
        return cls.from_dict(d)


def _checked_keys(d: Any, klass: type, where: str, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    if not isinstance(d, dict):
        raise ContractError(f"contract.{where}: expected an object")
    known = {f for f in klass.__dataclass_fields__ if f not in skip}
    unknown = set(d) - known
    if unknown:
        raise ContractError(f"contract.{where}: unknown field(s) {sorted(unknown)}")
    missing = known - set(d)
    if missing:
        raise ContractError(f"contract.{where}: missing field(s) {sorted(missing)}")
    return d
