"""Simulator configuration dataclasses (saved with every run; JSON round-trip).

``SimConfig`` is re-exported by :mod:`tb3nav.sim.env`. Units: m, s, rad.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from tb3nav.core.contract import PolicyContract
from tb3nav.sim.reward import ProgressRewards

ON_GOAL_MODES = ("reset", "new_goal")
LIDAR_MODELS = ("lds01", "lds02")


@dataclass(frozen=True)
class DomainRandomization:
    """Sim-to-real randomisation; everything off by default (m, s, rad)."""

    range_noise_sigma_m: float = 0.0  # each episode adds U(0, this) to the lidar noise sigma
    beam_dropout_prob: float = 0.0  # a ray returns 0.0 (no return) with this probability, per scan
    v_scale_sigma: float = 0.0  # multiplicative actuation noise per step: v <- v (1 + N(0, sigma))
    w_scale_sigma: float = 0.0  # and w likewise
    v_add_sigma_m_s: float = 0.0  # additive actuation noise per step
    w_add_sigma_rad_s: float = 0.0
    action_latency_steps: int = 0  # 0 | 1: a step applies the previous step's action (the first its own)
    random_start: bool = False  # each episode at a random free pose and yaw
    control_period_jitter_s: float = 0.0  # each step lasts control_period_s + U(-j, j)
    latency_max_s: float = 0.0  # per episode U(0, this): the previous command drives that long into a step
    radius_margin_m: float = 0.0  # the collision disc is this much larger than the robot model's radius

    def __post_init__(self) -> None:
        for name in ("range_noise_sigma_m", "v_scale_sigma", "w_scale_sigma", "v_add_sigma_m_s",
                     "w_add_sigma_rad_s", "control_period_jitter_s", "latency_max_s", "radius_margin_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"DomainRandomization.{name}: must be a finite number >= 0, got {v!r}")
        if not (0.0 <= self.beam_dropout_prob < 1.0):
            raise ValueError(f"DomainRandomization.beam_dropout_prob: must be in [0, 1), got {self.beam_dropout_prob!r}")
        if self.action_latency_steps not in (0, 1):
            raise ValueError(f"DomainRandomization.action_latency_steps: must be 0 or 1, got {self.action_latency_steps!r}")

    @property
    def enabled(self) -> bool:
        return self != DomainRandomization()


@dataclass(frozen=True)
class SimConfig:
    """What the simulator and its envs need; frozen, JSON-serialisable (m, s, rad).

    The rotating lidar's and the lagged odometry's conventions: docs/sim.md, "A rotating lidar"."""

    stage: int = 1  # ROBOTIS stage 1-4 (ignored when map_yaml is set)
    variant: str = "ros1"  # ros1 (the paper's worlds) | jazzy
    map_yaml: str | None = None  # a Nav2 map_server YAML: the world is that map
    contract: PolicyContract = field(default_factory=PolicyContract)  # state, actions, period, robot, goal tolerance
    max_steps: int = 500  # episode length limit (truncation)
    on_goal: str = "reset"  # reset (terminate, the paper) | new_goal (ROBOTIS ROS 1: a new goal, go on)
    lidar_noise_sigma_m: float = 0.01  # Gaussian range noise sigma of the LDS model
    substep_max_m: float = 0.01  # largest relative displacement (robot + fastest mover) per physics sub-step
    start_margin_m: float = 0.1  # random starts keep this clearance beyond the robot radius
    goal_clearance_m: float = 0.3  # goals on maps keep this clearance from obstacles
    noise_table_size: int = 1 << 20  # pre-generated standard normals (a power of 2)
    parallel_threshold: int = 32  # batches of at least this many envs may use the multi-threaded kernels
    kernel_dispatch: str = "auto"  # auto (time serial vs parallel now and then) | serial | parallel
    # maps: dda (walk the cells) | edges (the blocked cells' boundary as one-sided segments: same
    # hits, faster for clean maps) | auto (edges when the boundary has at most 1500 straight runs)
    grid_rays: str = "auto"
    dr: DomainRandomization = field(default_factory=DomainRandomization)
    # lds01 (360 rays from 0, 0.0 = no return) | lds02 (ld08_driver-like: a new ray count and jittered
    # end angles every scan, NaN = no return), reduced by the runtime's ScanReducer as on the robot
    lidar_model: str = "lds01"
    reward: str = "paper"  # paper (per stage, REFERENCE.md section 1) | progress (ProgressRewards)
    progress: ProgressRewards = field(default_factory=ProgressRewards)  # the progress reward's weights
    # each ray cast from the pose (and movers) of its own acquisition time in the last revolution,
    # stamped at the revolution's start (hls_lfcd_lds_driver: rays published in reverse order)
    lidar_rotating: bool = False
    lidar_scan_time_s: float = 0.2  # one revolution (the LDS-01 spins at 5 Hz)
    # odometry at t is the true pose of t - odom_lag_s (on the odom_rate_hz grid), received at t; the
    # state's goal distance / heading and a guard's pose use it; 0 = the true pose now
    odom_lag_s: float = 0.0
    odom_rate_hz: float = 20.0  # turtlebot3_node publishes at 20 Hz

    def __post_init__(self) -> None:
        if isinstance(self.contract, dict):
            object.__setattr__(self, "contract", PolicyContract.from_dict(self.contract))
        if isinstance(self.dr, dict):
            object.__setattr__(self, "dr", _dataclass_from_dict(DomainRandomization, self.dr, "dr"))
        if isinstance(self.progress, dict):
            object.__setattr__(self, "progress", _dataclass_from_dict(ProgressRewards, self.progress, "progress"))
        if not isinstance(self.progress, ProgressRewards):
            raise ValueError(f"SimConfig.progress: expected ProgressRewards, got {type(self.progress).__name__}")
        if not isinstance(self.contract, PolicyContract):
            raise ValueError(f"SimConfig.contract: expected a PolicyContract, got {type(self.contract).__name__}")
        if self.map_yaml is None and self.stage not in (1, 2, 3, 4):
            raise ValueError(f"SimConfig.stage: must be 1-4, got {self.stage!r}")
        if self.variant not in ("ros1", "jazzy"):
            raise ValueError(f"SimConfig.variant: must be 'ros1' or 'jazzy', got {self.variant!r}")
        if self.on_goal not in ON_GOAL_MODES:
            raise ValueError(f"SimConfig.on_goal: must be one of {ON_GOAL_MODES}, got {self.on_goal!r}")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise ValueError(f"SimConfig.max_steps: must be an int >= 1, got {self.max_steps!r}")
        for name in ("lidar_noise_sigma_m", "start_margin_m", "goal_clearance_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"SimConfig.{name}: must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.substep_max_m, (int, float)) and self.substep_max_m > 0):
            raise ValueError(f"SimConfig.substep_max_m: must be > 0, got {self.substep_max_m!r}")
        n = self.noise_table_size
        if not (isinstance(n, int) and n >= 1024 and n & (n - 1) == 0):
            raise ValueError(f"SimConfig.noise_table_size: must be a power of 2 >= 1024, got {n!r}")
        if self.grid_rays not in ("auto", "dda", "edges"):
            raise ValueError(f"SimConfig.grid_rays: must be auto, dda or edges, got {self.grid_rays!r}")
        if self.kernel_dispatch not in ("auto", "serial", "parallel"):
            raise ValueError(f"SimConfig.kernel_dispatch: must be auto, serial or parallel, got {self.kernel_dispatch!r}")
        if self.lidar_model not in LIDAR_MODELS:
            raise ValueError(f"SimConfig.lidar_model: must be one of {LIDAR_MODELS}, got {self.lidar_model!r}")
        if self.reward not in ("paper", "progress"):
            raise ValueError(f"SimConfig.reward: must be 'paper' or 'progress', got {self.reward!r}")
        if not isinstance(self.lidar_rotating, bool):
            raise ValueError(f"SimConfig.lidar_rotating: must be true or false, got {self.lidar_rotating!r}")
        for name, lo, hi in (("lidar_scan_time_s", 1e-3, 10.0), ("odom_lag_s", 0.0, 2.0), ("odom_rate_hz", 0.1, 1000.0)):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and not isinstance(v, bool) and lo <= v <= hi):
                raise ValueError(f"SimConfig.{name}: must be a number in [{lo}, {hi}], got {v!r}")
        if not (isinstance(self.parallel_threshold, int) and self.parallel_threshold >= 1):
            raise ValueError(f"SimConfig.parallel_threshold: must be an int >= 1, got {self.parallel_threshold!r}")

    @property
    def timed(self) -> bool:
        """Whether the sim keeps a motion record (a rotating lidar or lagged odometry)."""
        return self.lidar_rotating or self.odom_lag_s > 0

    @property
    def collision_radius_m(self) -> float:
        """The robot's collision disc (m): the contract robot's radius plus ``dr.radius_margin_m``."""
        return float(self.contract.robot["radius_m"]) + float(self.dr.radius_margin_m)

    def replace(self, **changes: Any) -> "SimConfig":
        return dataclasses.replace(self, **changes)

    def with_overrides(self, over: Mapping[str, Any]) -> "SimConfig":
        """This config with the fields in ``over`` replaced; ``dr`` and ``progress`` may be partial
        mappings of their fields. Unknown fields or bad values raise ValueError naming them."""
        changes = dict(_checked(type(self), over, "SimConfig"))
        for name, klass in (("dr", DomainRandomization), ("progress", ProgressRewards)):
            sub = changes.get(name)
            if isinstance(sub, Mapping):
                changes[name] = dataclasses.replace(getattr(self, name), **_checked(klass, sub, name))
        try:
            return dataclasses.replace(self, **changes)
        except TypeError as exc:
            raise ValueError(f"SimConfig: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["contract"] = self.contract.to_dict()
        d["dr"] = dataclasses.asdict(self.dr)
        d["progress"] = dataclasses.asdict(self.progress)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "SimConfig":
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError naming them."""
        return _dataclass_from_dict(cls, d, "SimConfig")


def _checked(klass: type, d: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(d, Mapping):
        raise ValueError(f"{where}: expected a mapping, got {type(d).__name__}")
    known = {f.name for f in dataclasses.fields(klass)}
    unknown = sorted(set(d) - known)
    if unknown:
        import difflib

        close = sorted({m for k in unknown for m in difflib.get_close_matches(k, sorted(known), n=2)})
        raise ValueError(f"{where}: unknown field(s) {unknown}" + (f" (did you mean {', '.join(close)}?)" if close else ""))
    return d


def _dataclass_from_dict(klass: type, d: Any, where: str) -> Any:
    return klass(**_checked(klass, d, where))
