"""Worlds: static geometry, moving obstacles, start poses and goal rules (pure data + numpy).

World frame = the robot's odom frame (m, rad, yaw CCW from +x). A :class:`World` holds
``segments`` (S, 4) walls (box faces one-sided, ``segment_one_sided``), ``circles`` (C, 3),
``moving`` (:class:`MovingCircle`), an optional ``grid`` (:class:`tb3nav.core.mapfile.MapGrid`,
``grid_unknown``), ``start``, ``goal_rule`` (:class:`GoalRule`) and ``bounds``. ``stage_world``
builds the ROBOTIS worlds; ``tb3nav.sim.nav2map`` grid worlds (docs/sim.md, "Worlds")."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from tb3nav.core.mapfile import MapGrid

VARIANTS = ("ros1", "jazzy")
STAGES = (1, 2, 3, 4)

WALL_THICKNESS_M = 0.15
STAGE3_ROTATION_RAD_S = 0.5
STAGE4_OBSTACLE_SPEED_M_S = 0.1
STAGE4_OBSTACLE_RADIUS_M = 0.12
CYLINDER_RADIUS_M = 0.15

# ROBOTIS goal rules (turtlebot3_machine_learning, ROS 1 respawnGoal.py).
ROBOTIS_FIRST_GOAL = (0.6, 0.0)
ROBOTIS_GRID = tuple(k / 10.0 for k in range(-12, 13))          # -1.2 .. 1.2 step 0.1
ROBOTIS_REJECT_CENTRES = ((0.6, 0.6), (0.6, -0.6), (-0.6, 0.6), (-0.6, -0.6), (0.0, 0.0))
ROBOTIS_REJECT_HALF_M = 0.4       # per axis, inclusive
ROBOTIS_LAST_GOAL_HALF_M = 1.0    # per axis, strict
STAGE4_GOALS = (
    (0.6, 0.0), (1.9, -0.5), (0.5, -1.9), (0.2, 1.5), (-0.8, -0.9), (-1.0, 1.0), (-1.9, 1.1),
    (0.5, -1.5), (2.0, 1.5), (0.5, 1.8), (0.0, -1.0), (-0.1, 1.6), (-2.0, -0.8),
)
JAZZY_GOAL_RANGE = (-2.1, 2.0)

STAGE4_LOOP_1 = (
    (2, 2), (1.5, 0.8), (0.5, 1.5), (-0.3, 1.3), (-1, 0.8), (-2, 1.5), (-2.2, 0.8), (-1.8, -0.3),
    (-1.5, -1), (-0.6, -0.3), (0.5, -1.4), (1.1, -2), (2, -1), (1.2, 0), (0.5, 0.5), (2.2, 1.3),
)
STAGE4_LOOP_2 = (
    (-2, -2), (-1.3, -2.1), (-0.4, -1.2), (-1, -0.6), (-0.2, -0.7), (1.1, -2), (2, -1), (1.2, 0),
    (0.5, 2), (-2.1, 1.8), (-0.5, 0.2), (-0.9, -2.1),
)
# Stage 4 inner walls: (x, y, yaw) of the centre of a 1 m x 0.15 m box.
STAGE4_INNER_WALLS = (
    (-1.937, -1.467, 0.0), (-0.22, -1.866, -math.pi / 2), (1.195, -1.002, math.pi / 2),
    (1.288, 1.93, -math.pi / 2), (1.91128, 0.4632, 0.0), (0.204, 0.215, -math.pi / 2),
    (-1.064, 1.548, 0.0), (-1.502, 0.092, -math.pi / 2),
)

GOAL_RULES = ("robotis_grid", "robotis_list", "uniform", "free_space")


@dataclass(frozen=True)
class MovingCircle:
    """A moving cylinder of radius ``radius`` (m).

    ``kind="rotate"``: at world time t the centre is ``base`` rotated about the origin by
    ``omega * t`` (rad/s, CCW). ``kind="loop"``: the centre moves at ``speed`` (m/s) along the
    closed polyline ``waypoints`` (back to the first), starting at the first waypoint at t = 0.
    """

    radius: float
    kind: str
    base: tuple[float, float] = (0.0, 0.0)
    omega: float = 0.0
    waypoints: tuple[tuple[float, float], ...] = ()
    speed: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("rotate", "loop"):
            raise ValueError(f"MovingCircle.kind: {self.kind!r} is not 'rotate' or 'loop'")
        if self.kind == "loop" and len(self.waypoints) < 2:
            raise ValueError("MovingCircle.waypoints: a loop needs at least 2 waypoints")
        if not self.radius > 0:
            raise ValueError(f"MovingCircle.radius: must be > 0, got {self.radius}")

    @property
    def loop_length_m(self) -> float:
        if self.kind != "loop":
            return 0.0
        p = np.asarray(self.waypoints, dtype=np.float64)
        return float(np.hypot(*(np.roll(p, -1, axis=0) - p).T).sum())

    @property
    def period_s(self) -> float:
        """Time (s) after which the motion repeats."""
        if self.kind == "rotate":
            return 2.0 * math.pi / abs(self.omega) if self.omega else 1.0
        return self.loop_length_m / self.speed if self.speed else 1.0

    @property
    def max_speed_m_s(self) -> float:
        if self.kind == "rotate":
            return abs(self.omega) * math.hypot(*self.base)
        return abs(self.speed)


def grid_blocked(world: "World") -> np.ndarray:
    """(H, W) uint8 blocked cells of a grid world (occupied, and unknown unless
    ``world.grid_unknown == "free"``): what rays and the robot cannot pass."""
    return np.ascontiguousarray(world.grid.blocked(world.grid_unknown), dtype=np.uint8)


def grid_params(grid: MapGrid) -> np.ndarray:
    """A grid packed for the kernels: [res, ox, oy, cos(yaw), sin(yaw), rows, cols]."""
    ox, oy, oyaw = grid.origin
    h, w = grid.state.shape
    return np.array([grid.resolution, ox, oy, math.cos(oyaw), math.sin(oyaw), h, w], dtype=np.float64)


@dataclass(frozen=True)
class GoalRule:
    """How goals are drawn (see :mod:`tb3nav.sim.goals`).

    ``robotis_grid`` (stages 1-3: ``grid_values``, away from ``reject_centres`` and the last goal),
    ``robotis_list`` (stage 4: an index into ``goals``, never the previous one), ``uniform`` (in
    ``[low, high]``: ROBOTIS Jazzy), ``free_space`` (maps: ``clearance_m``, at least ``min_distance_m``
    from the robot). ``first_goal``: an env's first goal after seeding (None: draw one)."""

    kind: str
    first_goal: tuple[float, float] | None = None
    grid_values: tuple[float, ...] = ()
    reject_centres: tuple[tuple[float, float], ...] = ()
    reject_half_m: float = ROBOTIS_REJECT_HALF_M
    last_goal_half_m: float = ROBOTIS_LAST_GOAL_HALF_M
    goals: tuple[tuple[float, float], ...] = ()
    low: float = 0.0
    high: float = 0.0
    clearance_m: float = 0.3
    min_distance_m: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in GOAL_RULES:
            raise ValueError(f"GoalRule.kind: {self.kind!r} is not one of {GOAL_RULES}")


@dataclass(frozen=True)
class World:
    """A 2-D world (see the module docstring for frames and arrays)."""

    name: str
    segments: np.ndarray
    segment_one_sided: np.ndarray
    circles: np.ndarray
    moving: tuple[MovingCircle, ...]
    bounds: tuple[float, float, float, float]
    start: tuple[float, float, float]
    goal_rule: GoalRule
    grid: MapGrid | None = None
    stage: int | None = None
    variant: str | None = None
    info: dict = field(default_factory=dict)
    grid_unknown: str = "occupied"

    def __post_init__(self) -> None:
        seg = np.ascontiguousarray(np.asarray(self.segments, dtype=np.float64).reshape(-1, 4))
        one = np.ascontiguousarray(np.asarray(self.segment_one_sided, dtype=np.bool_).reshape(-1))
        circ = np.ascontiguousarray(np.asarray(self.circles, dtype=np.float64).reshape(-1, 3))
        if one.shape[0] != seg.shape[0]:
            raise ValueError("World.segment_one_sided: needs one flag per segment")
        if not (np.all(np.isfinite(seg)) and np.all(np.isfinite(circ))):
            raise ValueError("World: segments/circles contain non-finite values")
        if circ.size and np.any(circ[:, 2] <= 0):
            raise ValueError("World.circles: radii must be > 0")
        object.__setattr__(self, "segments", seg)
        object.__setattr__(self, "segment_one_sided", one)
        object.__setattr__(self, "circles", circ)
        object.__setattr__(self, "moving", tuple(self.moving))
        xmin, xmax, ymin, ymax = self.bounds
        if not (xmin < xmax and ymin < ymax):
            raise ValueError(f"World.bounds: empty box {self.bounds}")

    # ---- moving obstacles ---------------------------------------------------------
    def packed_moving(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(kind (M,) int64, params (M, 4), radii (M,), waypoints (P, 2), cumulative length (P,)).

        rotate: params = [base_x, base_y, omega, 0]; loop: [first index, count, speed, length].
        """
        m = len(self.moving)
        kind = np.zeros(m, dtype=np.int64)
        params = np.zeros((m, 4), dtype=np.float64)
        radii = np.zeros(m, dtype=np.float64)
        wps: list[tuple[float, float]] = []
        cum: list[float] = []
        for k, mc in enumerate(self.moving):
            radii[k] = mc.radius
            if mc.kind == "rotate":
                params[k] = (mc.base[0], mc.base[1], mc.omega, 0.0)
            else:
                kind[k] = 1
                p = np.asarray(mc.waypoints, dtype=np.float64)
                seg = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
                params[k] = (len(wps), len(p), mc.speed, float(seg.sum()))
                c = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
                wps.extend(map(tuple, p))
                cum.extend(c.tolist())
        wp = np.asarray(wps, dtype=np.float64).reshape(-1, 2)
        return kind, params, radii, np.ascontiguousarray(wp), np.asarray(cum, dtype=np.float64)

    def moving_positions(self, t: np.ndarray | float) -> np.ndarray:
        """Centres (..., M, 2) of the moving cylinders at world time ``t`` (s)."""
        t = np.asarray(t, dtype=np.float64)
        out = np.zeros(t.shape + (len(self.moving), 2))
        for k, mc in enumerate(self.moving):
            if mc.kind == "rotate":
                a = mc.omega * t
                c, s = np.cos(a), np.sin(a)
                out[..., k, 0] = c * mc.base[0] - s * mc.base[1]
                out[..., k, 1] = s * mc.base[0] + c * mc.base[1]
            else:
                p = np.asarray(mc.waypoints, dtype=np.float64)
                seg = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
                cum = np.concatenate([[0.0], np.cumsum(seg)])
                d = np.mod(mc.speed * t, cum[-1])
                j = np.clip(np.searchsorted(cum, d, side="right") - 1, 0, len(p) - 1)
                f = (d - cum[j]) / seg[j]
                p0, p1 = p[j], p[(j + 1) % len(p)]
                out[..., k, :] = p0 + (p1 - p0) * f[..., None]
        return out

    @property
    def moving_radii(self) -> np.ndarray:
        return np.array([m.radius for m in self.moving], dtype=np.float64)

    @property
    def max_obstacle_speed_m_s(self) -> float:
        return max((m.max_speed_m_s for m in self.moving), default=0.0)

    @property
    def obstacle_period_s(self) -> float:
        """A period after which all moving obstacles repeat (lcm not needed: the largest)."""
        return max((m.period_s for m in self.moving), default=1.0)

    def describe(self) -> str:
        lines = [
            f"world {self.name}: {len(self.segments)} wall faces, {len(self.circles)} static cylinders, "
            f"{len(self.moving)} moving cylinders" + (f", grid {self.grid.state.shape} @ {self.grid.resolution} m" if self.grid else ""),
            f"  bounds x [{self.bounds[0]:.3f}, {self.bounds[1]:.3f}] y [{self.bounds[2]:.3f}, {self.bounds[3]:.3f}] m",
            f"  start (x, y, yaw) = ({self.start[0]:.3f}, {self.start[1]:.3f}, {self.start[2]:.3f})",
            f"  goal rule: {self.goal_rule.kind}" + (f", first goal {self.goal_rule.first_goal}" if self.goal_rule.first_goal else ""),
        ]
        for c in self.circles:
            lines.append(f"  cylinder at ({c[0]:.3f}, {c[1]:.3f}) r {c[2]:.3f}")
        for m in self.moving:
            if m.kind == "rotate":
                lines.append(f"  rotating cylinder base ({m.base[0]:.3f}, {m.base[1]:.3f}) r {m.radius} omega {m.omega} rad/s")
            else:
                lines.append(f"  loop cylinder r {m.radius} speed {m.speed} m/s, {len(m.waypoints)} waypoints, loop {m.loop_length_m:.2f} m")
        return "\n".join(lines)


def static_world(world: World) -> World:
    """The world without its moving cylinders."""
    return dataclasses.replace(world, moving=())


def box_faces(cx: float, cy: float, yaw: float, length: float, width: float) -> np.ndarray:
    """The 4 faces (4, 4) of a box centred at (cx, cy), its length along its yaw, CCW."""
    c, s = math.cos(yaw), math.sin(yaw)
    hl, hw = 0.5 * length, 0.5 * width
    corners = [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)]  # CCW in the box frame
    pts = [(cx + c * u - s * v, cy + s * u + c * v) for u, v in corners]
    return np.array([[*pts[i], *pts[(i + 1) % 4]] for i in range(4)], dtype=np.float64)


def _arena(centre: float, length: float) -> list[np.ndarray]:
    """Four walls centred at +-centre, each ``length`` long and WALL_THICKNESS_M thick."""
    return [
        box_faces(centre, 0.0, math.pi / 2, length, WALL_THICKNESS_M),
        box_faces(-centre, 0.0, math.pi / 2, length, WALL_THICKNESS_M),
        box_faces(0.0, centre, 0.0, length, WALL_THICKNESS_M),
        box_faces(0.0, -centre, 0.0, length, WALL_THICKNESS_M),
    ]


def stage_world(stage: int, variant: str = "ros1") -> World:
    """A ROBOTIS training world: stage 1-4, ``variant`` "ros1" (default, the paper's) or "jazzy".

    ros1: arena walls centred at +-1.925 m (4 m long; +-2.425 m, 5 m for stage 4), cylinders
    r 0.15 at (+-0.6, +-0.6) in stages 2-3 (rotating about the origin at 0.5 rad/s in stage 3),
    stage 4's plaza with eight inner walls and two r 0.12 cylinders on waypoint loops at 0.1
    m/s. jazzy: arena at +-2.425 m, cylinders at (+-1, +-1), goals uniform in [-2.1, 2.0];
    its stage 4 reuses the ros1 plaza layout (see docs/sim.md).
    """
    if stage not in STAGES:
        raise ValueError(f"stage: {stage!r} is not one of {STAGES}")
    if variant not in VARIANTS:
        raise ValueError(f"variant: {variant!r} is not one of {VARIANTS}")
    half_t = 0.5 * WALL_THICKNESS_M
    moving: list[MovingCircle] = []
    circles: list[tuple[float, float, float]] = []
    if stage == 4 or variant == "jazzy":
        walls = _arena(2.425, 5.0)
        inner = 2.425 - half_t
    else:
        walls = _arena(1.925, 4.0)
        inner = 1.925 - half_t
    if stage in (2, 3):
        c = 1.0 if variant == "jazzy" else 0.6
        centres = [(c, c), (c, -c), (-c, c), (-c, -c)]
        if stage == 2:
            circles = [(x, y, CYLINDER_RADIUS_M) for x, y in centres]
        else:
            moving = [MovingCircle(CYLINDER_RADIUS_M, "rotate", base=(x, y), omega=STAGE3_ROTATION_RAD_S)
                      for x, y in centres]
    start = (0.0, 0.0, 0.0)
    if stage == 4:
        walls += [box_faces(x, y, yaw, 1.0, WALL_THICKNESS_M) for x, y, yaw in STAGE4_INNER_WALLS]
        moving = [
            MovingCircle(STAGE4_OBSTACLE_RADIUS_M, "loop", waypoints=tuple(map(tuple, STAGE4_LOOP_1)),
                         speed=STAGE4_OBSTACLE_SPEED_M_S),
            MovingCircle(STAGE4_OBSTACLE_RADIUS_M, "loop", waypoints=tuple(map(tuple, STAGE4_LOOP_2)),
                         speed=STAGE4_OBSTACLE_SPEED_M_S),
        ]
        start = (-0.7, 0.0, 0.0)  # turtlebot3_stage_4.launch x_pos, y_pos
    if variant == "jazzy":
        rule = GoalRule("uniform", low=JAZZY_GOAL_RANGE[0], high=JAZZY_GOAL_RANGE[1])
    elif stage == 4:
        rule = GoalRule("robotis_list", first_goal=ROBOTIS_FIRST_GOAL, goals=STAGE4_GOALS)
    else:
        rule = GoalRule("robotis_grid", first_goal=ROBOTIS_FIRST_GOAL, grid_values=ROBOTIS_GRID,
                        reject_centres=ROBOTIS_REJECT_CENTRES)
    seg = np.concatenate(walls, axis=0)
    return World(
        name=f"stage{stage}" + ("" if variant == "ros1" else f"-{variant}"),
        segments=seg,
        segment_one_sided=np.ones(len(seg), dtype=bool),
        circles=np.asarray(circles, dtype=np.float64).reshape(-1, 3),
        moving=tuple(moving),
        bounds=(-inner, inner, -inner, inner),
        start=start,
        goal_rule=rule,
        stage=stage,
        variant=variant,
    )
