"""Procedural worlds: seeded rooms, corridors, obstacle fields and moving obstacles (pure numpy).

``procedural_world(seed)`` is deterministic per seed and returns an ordinary
:class:`~tb3nav.sim.worlds.World` (one-sided box faces, cylinders, movers on closed loops).
Kinds (``WORLD_KINDS``): ``open``, ``rooms``, ``corridor``, ``clutter``; movers (``moving=True``):
``bounce``, ``loop``, ``cross``, clear of the static geometry (docs/sim.md, "Procedural worlds").
Training draws seeds from ``TRAIN_SEED_MIN`` up; held-out evaluation below it (``heldout_seeds``).
Frames: world = odom frame, m, rad; the arena is centred on the origin."""

from __future__ import annotations

import math

import numpy as np

from tb3nav.sim.freespace import WorldArrays
from tb3nav.sim.worlds import WALL_THICKNESS_M, GoalRule, MovingCircle, World, box_faces

WORLD_KINDS = ("open", "rooms", "corridor", "clutter")
KIND_WEIGHTS = (0.35, 0.3, 0.1, 0.25)
MOVER_KINDS = ("bounce", "loop", "cross")
TRAIN_SEED_MIN = 1_000_000
MAX_MOVER_SPEED_M_S = 0.5


def heldout_seeds(n: int, offset: int = 0) -> list[int]:
    """Seeds of held-out evaluation worlds: ``offset .. offset + n - 1`` (< TRAIN_SEED_MIN)."""
    if offset < 0 or offset + n > TRAIN_SEED_MIN:
        raise ValueError(f"held-out seeds must lie in [0, {TRAIN_SEED_MIN}), got {offset}..{offset + n - 1}")
    return list(range(offset, offset + n))


def _wall(x1: float, y1: float, x2: float, y2: float) -> np.ndarray:
    """Faces of a straight wall (0.15 m thick box) from (x1, y1) to (x2, y2), centreline."""
    length = math.hypot(x2 - x1, y2 - y1)
    return box_faces(0.5 * (x1 + x2), 0.5 * (y1 + y2), math.atan2(y2 - y1, x2 - x1), length, WALL_THICKNESS_M)


def _arena_walls(half_w: float, half_h: float) -> list[np.ndarray]:
    """Four walls whose inner faces are at x = +-half_w, y = +-half_h."""
    t = 0.5 * WALL_THICKNESS_M
    xw, yw = half_w + t, half_h + t
    return [
        _wall(-xw - t, -yw, xw + t, -yw), _wall(-xw - t, yw, xw + t, yw),
        _wall(-xw, -yw, -xw, yw), _wall(xw, -yw, xw, yw),
    ]


def _wall_with_doors(a0: float, a1: float, c: float, vertical: bool, doors: list[tuple[float, float]]) -> list[np.ndarray]:
    """A wall along one axis from a0 to a1 at the other coordinate c, with door gaps (lo, hi)."""
    pieces, cur = [], a0
    for lo, hi in sorted(doors):
        if lo - cur > 0.05:
            pieces.append((cur, lo))
        cur = hi
    if a1 - cur > 0.05:
        pieces.append((cur, a1))
    out = []
    for p0, p1 in pieces:
        out.append(_wall(c, p0, c, p1) if vertical else _wall(p0, c, p1, c))
    return out


class _Builder:
    def __init__(self, rng: np.random.Generator, half_w: float, half_h: float) -> None:
        self.rng = rng
        self.half_w, self.half_h = half_w, half_h
        self.walls: list[np.ndarray] = _arena_walls(half_w, half_h)
        self.circles: list[tuple[float, float, float]] = []
        self.keep_clear: list[tuple[float, float, float]] = []  # (x, y, r): no obstacles there

    def _free_spot(self, x: float, y: float, r: float) -> bool:
        for kx, ky, kr in self.keep_clear:
            if math.hypot(x - kx, y - ky) < kr + r:
                return False
        return True

    def scatter(self, density: float, box_frac: float, r_range: tuple[float, float],
                margin: float = 0.0) -> None:
        """Boxes and cylinders at ``density`` per m^2 of the arena (sizes from r_range, m)."""
        rng = self.rng
        area = 4.0 * self.half_w * self.half_h
        n = int(rng.poisson(density * area))
        for _ in range(n):
            r = float(rng.uniform(*r_range))
            x = float(rng.uniform(-self.half_w + margin, self.half_w - margin))
            y = float(rng.uniform(-self.half_h + margin, self.half_h - margin))
            if not self._free_spot(x, y, r):
                continue
            if rng.random() < box_frac:
                lx, ly = 2 * r * float(rng.uniform(0.5, 1.5)), 2 * r * float(rng.uniform(0.5, 1.5))
                self.walls.append(box_faces(x, y, float(rng.uniform(-math.pi, math.pi)), lx, ly))
            else:
                self.circles.append((x, y, r))

    def static_world(self, name: str) -> World:
        seg = np.concatenate(self.walls, axis=0)
        # goals keep 0.3 m from obstacles, less in narrow corridors (half the width - 3 cm)
        goal_clear = min(0.3, min(self.half_w, self.half_h) - 0.03)
        return World(
            name=name, segments=seg, segment_one_sided=np.ones(len(seg), dtype=bool),
            circles=np.asarray(self.circles, dtype=np.float64).reshape(-1, 3), moving=(),
            bounds=(-self.half_w, self.half_w, -self.half_h, self.half_h), start=(0.0, 0.0, 0.0),
            goal_rule=GoalRule("free_space", clearance_m=goal_clear, min_distance_m=1.0),
        )


def _path_clear(arrays: WorldArrays, pts: list[tuple[float, float]], radius: float, closed: bool = True) -> bool:
    """True if the polyline (closed loop) through pts keeps ``radius`` + 2 cm from static geometry."""
    p = np.asarray(pts + ([pts[0]] if closed else []), dtype=np.float64)
    xs, ys = [], []
    for (x0, y0), (x1, y1) in zip(p[:-1], p[1:]):
        k = max(2, int(math.hypot(x1 - x0, y1 - y0) / 0.05) + 1)
        f = np.linspace(0.0, 1.0, k)
        xs.append(x0 + (x1 - x0) * f)
        ys.append(y0 + (y1 - y0) * f)
    c = arrays.clearance(np.concatenate(xs), np.concatenate(ys), 0.0, grid_max_r=radius + 0.1)
    return bool(np.all(c >= radius + 0.02))


def _movers(rng: np.random.Generator, static: World, count: int) -> list[MovingCircle]:
    arrays = WorldArrays(static)
    xmin, xmax, ymin, ymax = static.bounds
    out: list[MovingCircle] = []
    for _ in range(count):
        for _try in range(30):
            r = float(rng.uniform(0.08, 0.25))
            speed = float(rng.uniform(0.05, MAX_MOVER_SPEED_M_S))
            kind = MOVER_KINDS[int(rng.integers(0, len(MOVER_KINDS)))]
            m = r + 0.05

            def pt() -> tuple[float, float]:
                return float(rng.uniform(xmin + m, xmax - m)), float(rng.uniform(ymin + m, ymax - m))
            if kind == "loop":
                pts = [pt() for _ in range(int(rng.integers(3, 6)))]
            elif kind == "bounce":
                pts = [pt(), pt()]
            else:  # cross: through the middle, end to end along the longer axis or across it
                a = float(rng.uniform(-math.pi, math.pi))
                half = 0.5 * min(xmax - xmin, ymax - ymin) - m
                cx, cy = float(rng.uniform(-0.3, 0.3)), float(rng.uniform(-0.3, 0.3))
                pts = [(cx - half * math.cos(a), cy - half * math.sin(a)), (cx + half * math.cos(a), cy + half * math.sin(a))]
            if math.hypot(pts[0][0] - pts[-1][0], pts[0][1] - pts[-1][1]) < 0.5 and len(pts) == 2:
                continue
            if _path_clear(arrays, pts, r):
                out.append(MovingCircle(r, "loop", waypoints=tuple(pts), speed=speed))
                break
    return out


def procedural_world(seed: int, kind: str | None = None, moving: bool | None = None) -> World:
    """The procedural world of ``seed`` (deterministic); ``kind``/``moving`` None = drawn."""
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise ValueError(f"procedural_world: seed must be an int >= 0, got {seed!r}")
    rng = np.random.default_rng([int(seed), 0x7B3])
    if kind is None:
        kind = WORLD_KINDS[int(rng.choice(len(WORLD_KINDS), p=KIND_WEIGHTS))]
    if kind not in WORLD_KINDS:
        raise ValueError(f"procedural_world: kind {kind!r} is not one of {WORLD_KINDS}")
    if moving is None:
        moving = bool(rng.random() < 0.5)
    if kind == "corridor":
        length, width = float(rng.uniform(4.0, 10.0)), float(rng.uniform(0.55, 1.6))
        b = _Builder(rng, 0.5 * length, 0.5 * width)
        if width > 1.1:
            b.scatter(float(rng.uniform(0.0, 0.3)), 0.5, (0.05, 0.15), margin=0.0)
        moving = moving and width >= 1.0
    else:
        lo = 5.0 if kind == "rooms" else 3.0
        w, h = float(rng.uniform(lo, 10.0)), float(rng.uniform(lo, 10.0))
        b = _Builder(rng, 0.5 * w, 0.5 * h)
        if kind == "rooms":
            for vertical in ([True, False] if rng.random() < 0.5 else [bool(rng.random() < 0.5)]):
                half_a = b.half_h if vertical else b.half_w   # extent along the wall
                half_c = b.half_w if vertical else b.half_h   # where the wall sits
                c = float(rng.uniform(-0.4, 0.4)) * 2 * half_c * 0.5
                doors = []
                for _ in range(int(rng.integers(1, 3))):
                    dw = float(rng.uniform(0.5, 1.0))
                    d0 = float(rng.uniform(-half_a + 0.2, half_a - 0.2 - dw))
                    if all(d0 > hi + 0.3 or d0 + dw < lo_ - 0.3 for lo_, hi in doors):
                        doors.append((d0, d0 + dw))
                b.walls += _wall_with_doors(-half_a, half_a, c, vertical, doors)
                for d0, d1 in doors:
                    mid = 0.5 * (d0 + d1)
                    b.keep_clear.append((c, mid, 0.9) if vertical else (mid, c, 0.9))
                # keep obstacles off the inner wall itself
                for s in np.linspace(-half_a, half_a, int(2 * half_a / 0.5) + 1):
                    b.keep_clear.append((c, float(s), 0.2) if vertical else (float(s), c, 0.2))
            b.scatter(float(rng.uniform(0.0, 0.12)), 0.5, (0.1, 0.3))
        elif kind == "open":
            b.scatter(float(rng.uniform(0.0, 0.25)), 0.5, (0.08, 0.35))
        else:  # clutter
            b.scatter(float(rng.uniform(0.3, 0.8)), 0.1, (0.04, 0.12))
    static = b.static_world(f"proc-{kind}-{seed}")
    movers = _movers(rng, static, int(rng.integers(1, 5))) if moving else []
    return World(
        name=static.name + ("-moving" if movers else ""), segments=static.segments,
        segment_one_sided=static.segment_one_sided, circles=static.circles, moving=tuple(movers),
        bounds=static.bounds, start=static.start, goal_rule=static.goal_rule,
        info={"procedural": True, "kind": kind, "seed": int(seed), "moving": bool(movers)},
    )
