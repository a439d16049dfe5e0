"""The policy contract: what the policy reads and what its outputs mean, as data.

One :class:`PolicyContract` is shared by the simulator, the trainer, the exporter and the robot
(saved with every run and checkpoint, in the ONNX metadata; docs/architecture.md). Beam angles:
robot (laser) frame, 0 = forward (+x), CCW positive, radians in code and degrees only in
``beam_angles_deg``; ranges and distances in m, velocities in m/s and rad/s, periods in s.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

CONTRACT_VERSION = 2
# Versions this tb3nav reads. v1: the paper's 26-D state (24 beams, goal distance, heading)
# and a table of turn rates at one linear speed. v2 adds a scan history, extra state parts
# (the previous command) and a per-action linear speed (e.g. a stop action).
SUPPORTED_VERSIONS = (1, 2)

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
# v2 state extras, appended after the goal heading in this order when listed in ``extras``.
STATE_EXTRAS = ("prev_linear", "prev_angular")
# Fields that exist only from a contract version on (absent from older JSON, refused there).
V2_STATE_FIELDS = ("history_len", "extras")
V2_ACTION_FIELDS = ("linears_m_s",)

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
    """The policy input (layouts v1 and v2: docs/architecture.md, "The policy contract").

    beam_angles_deg: beam directions (robot frame, deg, CCW, 0 = forward); reduction:
    ``nearest`` | ``sector_min``; max_range_m: "no return" and the clip of valid ranges (m);
    cleaning: the cleaning rule's id; goal_distance_clip_m: goal distance clipped to [0, this];
    order: the parts' order; history_len (v2): reduced scans, one per control period, newest
    first; extras (v2): parts after the goal heading, a subsequence of ``STATE_EXTRAS``.
    """

    beam_angles_deg: tuple[float, ...] = field(default_factory=_default_beam_angles)
    reduction: str = "sector_min"
    max_range_m: float = 3.5
    cleaning: str = CLEANING_RULE
    goal_distance_clip_m: float = 5.0
    order: tuple[str, ...] = STATE_ORDER
    history_len: int = 1
    extras: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "beam_angles_deg", tuple(float(a) for a in self.beam_angles_deg))
        object.__setattr__(self, "order", tuple(self.order))
        object.__setattr__(self, "extras", tuple(self.extras))
        if not (isinstance(self.history_len, int) and 1 <= self.history_len <= 16):
            raise ContractError(f"StateSpec.history_len: must be an int in [1, 16], got {self.history_len!r}")
        unknown = [e for e in self.extras if e not in STATE_EXTRAS]
        if unknown or len(set(self.extras)) != len(self.extras):
            raise ContractError(f"StateSpec.extras: {list(self.extras)} must be distinct names from {STATE_EXTRAS}")
        if self.extras != tuple(e for e in STATE_EXTRAS if e in self.extras):
            raise ContractError(f"StateSpec.extras: must follow the order {STATE_EXTRAS}, got {list(self.extras)}")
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
        return self.history_len * self.num_beams + 2 + len(self.extras)

    @property
    def goal_distance_index(self) -> int:
        """Index of the goal distance in the state (after all scans of the history)."""
        return self.history_len * self.num_beams

    @property
    def goal_heading_index(self) -> int:
        return self.history_len * self.num_beams + 1

    @property
    def is_v1(self) -> bool:
        """True if this spec is expressible in contract v1 (no history, no extras)."""
        return self.history_len == 1 and not self.extras

    def layout(self) -> list[dict[str, Any]]:
        """The state layout as data: one entry per part with its slice ``[start, stop)`` and unit."""
        parts, i, b = [], 0, self.num_beams
        for k in range(self.history_len):
            parts.append({"name": "ranges" if k == 0 else f"ranges_t-{k}", "start": i, "stop": i + b,
                          "unit": "m", "age_periods": k})
            i += b
        for name, unit in (("goal_distance", "m"), ("goal_heading", "rad")):
            parts.append({"name": name, "start": i, "stop": i + 1, "unit": unit})
            i += 1
        for name in self.extras:
            parts.append({"name": name, "start": i, "stop": i + 1,
                          "unit": "m/s" if name == "prev_linear" else "rad/s"})
            i += 1
        return parts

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
    v2: ``linears_m_s`` gives each action its own linear speed in [0, linear_m_s] (e.g. 0.0
    for a stop); empty = every action drives at ``linear_m_s`` (the top speed).
    """

    omegas_rad_s: tuple[float, ...] = (-1.5, -0.75, 0.0, 0.75, 1.5)
    linear_m_s: float = 0.15
    linears_m_s: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "omegas_rad_s", tuple(float(w) for w in self.omegas_rad_s))
        object.__setattr__(self, "linears_m_s", tuple(float(v) for v in self.linears_m_s))
        if self.linears_m_s:
            if len(self.linears_m_s) != len(self.omegas_rad_s):
                raise ContractError(
                    f"ActionSpec.linears_m_s: {len(self.linears_m_s)} values for {len(self.omegas_rad_s)} actions")
            if not all(math.isfinite(v) and 0.0 <= v <= self.linear_m_s for v in self.linears_m_s):
                raise ContractError(f"ActionSpec.linears_m_s: values must be in [0, linear_m_s={self.linear_m_s}]")
        if len(self.omegas_rad_s) < 1:
            raise ContractError("ActionSpec.omegas_rad_s: at least one action is needed")
        if not all(math.isfinite(w) for w in self.omegas_rad_s):
            raise ContractError("ActionSpec.omegas_rad_s: values must be finite")
        if not (math.isfinite(self.linear_m_s) and self.linear_m_s >= 0):
            raise ContractError(f"ActionSpec.linear_m_s: must be finite and >= 0, got {self.linear_m_s}")

    @property
    def num_actions(self) -> int:
        return len(self.omegas_rad_s)

    @property
    def linears(self) -> tuple[float, ...]:
        """The linear speed (m/s) of each action."""
        return self.linears_m_s or (self.linear_m_s,) * self.num_actions

    def table(self) -> tuple[np.ndarray, np.ndarray]:
        """The action table: (linear m/s, angular rad/s) of every index, two float64 (A,) arrays."""
        return np.array(self.linears, dtype=np.float64), np.array(self.omegas_rad_s, dtype=np.float64)

    def check_indices(self, actions: Any) -> np.ndarray:
        """``actions`` (any shape) as int64 indices, each in [0, num_actions): the one index check;
        ValueError for a non-integer value or an index out of range."""
        if isinstance(actions, (int, np.integer)) and not isinstance(actions, bool):  # one index: the robot's, per scan
            if 0 <= actions < self.num_actions:
                return np.int64(actions)
            raise self._out_of_range(int(actions), int(actions))
        a = np.asarray(actions)
        if a.dtype.kind not in "iu":
            if a.dtype.kind != "f" or not np.all(np.equal(np.mod(a, 1), 0)):
                raise ValueError(f"actions: must be integer indices, got {a.dtype} {actions!r}"[:200])
        a = a.astype(np.int64, copy=False)
        if a.size and (a.min() < 0 or a.max() >= self.num_actions):
            raise self._out_of_range(int(a.min()), int(a.max()))
        return a

    def _out_of_range(self, lo: int, hi: int) -> ValueError:
        return ValueError(f"actions: indices must be in [0, {self.num_actions - 1}], got {lo}..{hi}")

    def command(self, action: int) -> tuple[float, float]:
        """(linear m/s, angular rad/s) for an action index; ValueError if out of range."""
        a = int(self.check_indices(action))
        return (self.linears_m_s[a] if self.linears_m_s else self.linear_m_s), self.omegas_rad_s[a]


@dataclass(frozen=True)
class PolicyContract:
    """Everything a model's user must agree on; travels with checkpoints and ONNX models."""

    state: StateSpec = field(default_factory=StateSpec)
    actions: ActionSpec = field(default_factory=ActionSpec)
    control_period_s: float = 0.2
    robot_model: str = "burger"
    goal_tolerance_m: float = 0.2
    version: int = 1

    def __post_init__(self) -> None:
        if self.version not in SUPPORTED_VERSIONS:
            raise ContractError(
                f"PolicyContract.version: {self.version} is not supported (this tb3nav reads {SUPPORTED_VERSIONS})"
            )
        if self.version == 1 and not (self.state.is_v1 and not self.actions.linears_m_s):
            raise ContractError(
                "PolicyContract.version: 1 has no scan history, state extras or per-action linear "
                "speeds; use version 2")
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
        """A JSON-ready dict; a v1 contract has exactly the v1 fields (no v2 keys)."""
        d = asdict(self)
        d["state"]["beam_angles_deg"] = list(self.state.beam_angles_deg)
        d["state"]["order"] = list(self.state.order)
        d["state"]["extras"] = list(self.state.extras)
        d["actions"]["omegas_rad_s"] = list(self.actions.omegas_rad_s)
        d["actions"]["linears_m_s"] = list(self.actions.linears_m_s)
        if self.version == 1:
            for k in V2_STATE_FIELDS:
                del d["state"][k]
            for k in V2_ACTION_FIELDS:
                del d["actions"][k]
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
        if version not in SUPPORTED_VERSIONS:
            raise ContractError(
                f"contract version {version!r} is not supported (this tb3nav reads {SUPPORTED_VERSIONS})"
            )
        v1 = version == 1
        try:
            state = StateSpec(**_checked_keys(d.pop("state"), StateSpec, "state",
                                              skip=V2_STATE_FIELDS if v1 else ()))
            actions = ActionSpec(**_checked_keys(d.pop("actions"), ActionSpec, "actions",
                                                 skip=V2_ACTION_FIELDS if v1 else ()))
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
