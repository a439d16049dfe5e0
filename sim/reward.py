"""The paper's reward (REFERENCE.md section 1, from the ROBOTIS ROS 1 code), pure numpy.

Per step, for the action a taken and the state AFTER the step (as ROBOTIS):

    dpsi_a = (omega_a / OMEGA_UNIT_RAD_S) * YAW_UNIT_RAD      (yaw change the action commands)
    tr_a   = 1 - 2 * |wrap(h - dpsi_a)| / pi                    (h: heading to goal, + = left)
    r      = round(5 * tr_a, 2) * 2 ** (Dc / Dg)                (Dc: distance now, Dg: when set)

Terminal steps replace r (collision, goal: ``StageRewards``); stage 4 adds ``proximity_penalty``
(-5) while the minimum range is below 0.5 m."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

# The paper's scale: an omega of 0.75 rad/s is one yaw unit of pi/8 rad.
OMEGA_UNIT_RAD_S = 0.75
YAW_UNIT_RAD = math.pi / 8
YAW_REWARD_SCALE = 5.0
YAW_REWARD_DECIMALS = 2


@dataclass(frozen=True)
class StageRewards:
    """Terminal and shaping rewards of one stage."""

    collision: float
    goal: float
    proximity_penalty: float = 0.0
    proximity_range_m: float = 0.5


STAGE_REWARDS = {
    1: StageRewards(collision=-200.0, goal=200.0),
    2: StageRewards(collision=-150.0, goal=200.0),
    3: StageRewards(collision=-150.0, goal=200.0),
    4: StageRewards(collision=-500.0, goal=1000.0, proximity_penalty=-5.0, proximity_range_m=0.5),
}


def stage_rewards(stage: int | None) -> StageRewards:
    """Rewards of a ROBOTIS stage; maps (stage None) use stage 1's."""
    return STAGE_REWARDS[stage if stage in STAGE_REWARDS else 1]


def wrap(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles (rad) to (-pi, pi]."""
    return math.pi - np.mod(math.pi - np.asarray(a, dtype=np.float64), 2.0 * math.pi)


def yaw_changes(omegas_rad_s) -> np.ndarray:
    """dpsi_a (rad) for each action's omega (rad/s): (omega / 0.75) * pi/8."""
    return np.asarray(omegas_rad_s, dtype=np.float64) / OMEGA_UNIT_RAD_S * YAW_UNIT_RAD


def yaw_reward(heading_rad, dpsi_rad) -> np.ndarray:
    """tr = 1 - 2 * |wrap(h - dpsi)| / pi, in [-1, 1] (broadcasts)."""
    return 1.0 - 2.0 * np.abs(wrap(np.asarray(heading_rad) - np.asarray(dpsi_rad))) / math.pi


def distance_rate(dc_m, dg_m) -> np.ndarray:
    """2 ** (Dc / Dg)."""
    return np.power(2.0, np.asarray(dc_m, dtype=np.float64) / np.asarray(dg_m, dtype=np.float64))


def step_reward(heading_rad, dpsi_rad, dc_m, dg_m) -> np.ndarray:
    """round(5 * tr_a, 2) * 2 ** (Dc / Dg)."""
    tr = yaw_reward(heading_rad, dpsi_rad)
    return np.round(YAW_REWARD_SCALE * tr, YAW_REWARD_DECIMALS) * distance_rate(dc_m, dg_m)


def rewards(heading_rad, dpsi_rad, dc_m, dg_m, min_range_m, collided, reached,
            stage: StageRewards) -> np.ndarray:
    """Reward per env (n,): step reward (+ proximity penalty), replaced on collision / goal.

    Collision takes precedence over reaching the goal in the same step.
    """
    r = step_reward(heading_rad, dpsi_rad, dc_m, dg_m)
    if stage.proximity_penalty:
        r = r + np.where(np.asarray(min_range_m) < stage.proximity_range_m, stage.proximity_penalty, 0.0)
    r = np.where(reached, stage.goal, r)
    return np.where(collided, stage.collision, r)


def reward_scalar(heading_rad: float, dpsi_rad: float, dc_m: float, dg_m: float, min_range_m: float,
                  collided: bool, reached: bool, stage: StageRewards) -> float:
    """:func:`rewards` for one env with Python floats (the single-env fast path)."""
    if collided:
        return float(stage.collision)
    if reached:
        return float(stage.goal)
    d = heading_rad - dpsi_rad
    d = math.pi - (math.pi - d) % (2.0 * math.pi)  # wrap to (-pi, pi] like wrap()
    tr = 1.0 - 2.0 * abs(d) / math.pi
    r = float(np.round(YAW_REWARD_SCALE * tr, YAW_REWARD_DECIMALS)) * 2.0 ** (dc_m / dg_m)
    if stage.proximity_penalty and min_range_m < stage.proximity_range_m:
        r += stage.proximity_penalty
    return r


def robotis_yaw_reward(heading_rad: float, robotis_action: int) -> float:
    """The ROBOTIS ROS 1 formula (their action order 0:+1.5 ... 4:-1.5), for cross-checking."""
    angle = -math.pi / 4 + heading_rad + (math.pi / 8 * robotis_action) + math.pi / 2
    return 1 - 4 * math.fabs(0.5 - math.modf(0.25 + 0.5 * angle % (2 * math.pi) / math.pi)[0])


# ---- the progress reward (the ``general`` preset; not the paper's) ----------------------
REWARD_MODES = ("paper", "progress")


@dataclass(frozen=True)
class ProgressRewards:
    """A progress-and-clearance reward for general navigation (units: reward per event).

    Per step: ``progress_per_m`` x the goal distance gained (m) + ``step`` - ``clearance_penalty`` x
    ``max(0, 1 - c / clearance_margin_m)`` (c: the true clearance of the robot's disc, m) -
    ``reversal_penalty`` on a turn of the opposite sign to the previous one (0 = off) -
    ``mover_penalty`` x ``max(0, 1 - m / mover_margin_m)`` (m: to the nearest mover; 0 = off).
    Terminal steps replace it: collision -> ``collision``, goal -> ``goal``."""

    goal: float = 100.0
    collision: float = -100.0
    progress_per_m: float = 40.0
    step: float = -0.1
    clearance_margin_m: float = 0.12
    clearance_penalty: float = 2.0
    reversal_penalty: float = 0.0
    mover_margin_m: float = 0.35
    mover_penalty: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"ProgressRewards.{f.name}: must be a finite number, got {v!r}")
        for name in ("clearance_margin_m", "mover_margin_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"ProgressRewards.{name}: must be > 0, got {getattr(self, name)!r}")
        if self.reversal_penalty < 0 or self.clearance_penalty < 0 or self.mover_penalty < 0:
            raise ValueError("ProgressRewards: clearance_penalty, reversal_penalty and mover_penalty must be >= 0 "
                             "(penalties)")


def progress_rewards(prev_dist_m, dist_m, clearance_m, collided, reached,
                     cfg: ProgressRewards, prev_omega=None, omega=None, mover_clearance_m=None) -> np.ndarray:
    """Reward per env (n,) of :class:`ProgressRewards` (collision takes precedence).

    ``prev_omega``/``omega``: the previous and this step's commanded turn rates (rad/s, (n,)),
    needed only when ``cfg.reversal_penalty`` is set; ``mover_clearance_m`` (n,): the robot
    disc's distance to the nearest mover (m; huge without one), needed only with ``cfg.mover_penalty``."""
    r = cfg.progress_per_m * (np.asarray(prev_dist_m) - np.asarray(dist_m)) + cfg.step
    if cfg.clearance_penalty:
        near = np.clip(1.0 - np.asarray(clearance_m) / cfg.clearance_margin_m, 0.0, 1.0)
        r = r - cfg.clearance_penalty * near
    if cfg.mover_penalty:
        if mover_clearance_m is None:
            raise ValueError("progress_rewards: mover_penalty needs mover_clearance_m")
        r = r - cfg.mover_penalty * np.clip(1.0 - np.asarray(mover_clearance_m) / cfg.mover_margin_m, 0.0, 1.0)
    if cfg.reversal_penalty:
        if prev_omega is None or omega is None:
            raise ValueError("progress_rewards: reversal_penalty needs prev_omega and omega")
        r = r - cfg.reversal_penalty * (np.asarray(prev_omega) * np.asarray(omega) < 0)
    r = np.where(reached, cfg.goal, r)
    return np.where(collided, cfg.collision, r)
