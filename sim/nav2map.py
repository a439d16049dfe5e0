"""Nav2 maps (map_server YAML + PGM/PNG occupancy image) as simulator worlds, and back.

The file format and its parsing are :mod:`tb3nav.core.mapfile`'s. Unknown cells are obstacles by
default (``unknown="occupied"``; ``"free"`` lets rays and the robot pass). The map frame is the
world (odom) frame. A world YAML may add ``moving:`` cylinders (``{radius, waypoints, speed}``,
closed loops; m, m/s) that pass through walls (docs/sim.md, "Nav2 maps")."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tb3nav.core.mapfile import (FREE, MODES, OCCUPIED, UNKNOWN, MapGrid, classify, grid_centres, load_map_grid,
                                 read_map_yaml)
from tb3nav.sim.worlds import GoalRule, MovingCircle, World, stage_world

__all__ = ["FREE", "OCCUPIED", "UNKNOWN", "MODES", "classify", "read_map_yaml", "read_moving", "load_nav2_map",
           "grid_boundary_segments", "write_nav2_map", "rasterize_world", "make_example_map", "make_office_map"]


def load_nav2_map(yaml_path: str | Path, unknown: str = "occupied", goal_clearance_m: float = 0.3,
                  min_goal_distance_m: float = 0.5) -> World:
    """A grid :class:`World` from a map_server YAML, with the moving cylinders of its optional
    ``moving:`` list (see the module docstring; parsing is
    :func:`tb3nav.core.mapfile.load_map_grid`, shared with the robot runtime)."""
    path = Path(yaml_path)
    if unknown not in ("occupied", "free"):
        raise ValueError(f"unknown: must be 'occupied' or 'free', got {unknown!r}")
    m = load_map_grid(path)
    moving = read_moving(path)
    meta, state = m.meta, m.state
    res = m.resolution
    rows, cols = np.nonzero(state == FREE)
    cx, cy = m.cell_centre(rows, cols)
    bounds = (float(cx.min() - res), float(cx.max() + res), float(cy.min() - res), float(cy.max() + res))
    mid = np.argmin(np.hypot(cx - cx.mean(), cy - cy.mean()))
    return World(
        name=path.stem,
        segments=np.zeros((0, 4)),
        segment_one_sided=np.zeros(0, dtype=bool),
        circles=np.zeros((0, 3)),
        moving=moving,
        bounds=bounds,
        start=(float(cx[mid]), float(cy[mid]), 0.0),
        goal_rule=GoalRule("free_space", clearance_m=goal_clearance_m, min_distance_m=min_goal_distance_m),
        grid=m,
        info={"map_yaml": str(path), **meta},
        grid_unknown=unknown,
    )


MOVING_KEYS = ("radius", "waypoints", "speed")


def read_moving(yaml_path: str | Path) -> tuple[MovingCircle, ...]:
    """The ``moving:`` list of a world YAML as loop :class:`MovingCircle` s (m, m/s; map frame);
    () without one. ValueError naming the file, the entry and the field."""
    import yaml

    path = Path(yaml_path)
    meta = yaml.safe_load(path.read_text())
    items = meta.get("moving") if isinstance(meta, dict) else None
    if items is None:
        return ()
    if not isinstance(items, list):
        raise ValueError(f"map {path}: moving must be a list of {{radius, waypoints, speed}}, got {items!r}")
    out = []
    for k, item in enumerate(items):
        where = f"map {path}: moving[{k}]"
        if not isinstance(item, dict) or set(item) != set(MOVING_KEYS):
            raise ValueError(f"{where}: expected exactly the keys {', '.join(MOVING_KEYS)}, got {item!r}")
        try:
            radius, speed = float(item["radius"]), float(item["speed"])
            wps = tuple((float(p[0]), float(p[1])) for p in item["waypoints"] if len(p) == 2)
        except (TypeError, ValueError, KeyError):
            raise ValueError(f"{where}: radius and speed must be numbers, waypoints a list of [x, y]") from None
        if len(wps) != len(item["waypoints"]) or len(wps) < 2:
            raise ValueError(f"{where}.waypoints: need at least 2 points [x, y], got {item['waypoints']!r}")
        if not all(math.isfinite(v) for p in wps for v in p):
            raise ValueError(f"{where}.waypoints: must be finite")
        if any(wps[i] == wps[(i + 1) % len(wps)] for i in range(len(wps))):
            raise ValueError(f"{where}.waypoints: consecutive points (and the last and first) must differ")
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"{where}.radius: must be > 0 m, got {item['radius']!r}")
        if not (math.isfinite(speed) and speed >= 0):
            raise ValueError(f"{where}.speed: must be >= 0 m/s, got {item['speed']!r}")
        out.append(MovingCircle(radius, "loop", waypoints=wps, speed=speed))
    return tuple(out)


def grid_boundary_segments(blocked: np.ndarray) -> np.ndarray:
    """(S, 4) edges between blocked and free cells (cells outside the grid count as free), in
    grid-frame cell units, merged into maximal straight runs and oriented counter-clockwise
    around the blocked cells (blocked side on the left), so a ray from free space hits exactly
    the cell boundary a DDA walk would stop at, and back faces can be skipped."""
    b = np.pad(np.asarray(blocked, dtype=bool), 1)  # b[r+1, c+1] = blocked[r, c]
    h, w = blocked.shape
    out: list[tuple[float, float, float, float]] = []

    def runs(mask: np.ndarray):
        # start/end indices of runs of True in a 1-D mask
        d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
        return zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0])

    for r in range(h + 1):  # horizontal edges at y = r, between rows r-1 (below) and r (above)
        below, above = b[r, 1:-1], b[r + 1, 1:-1]
        for c0, c1 in runs(above & ~below):
            out.append((c0, r, c1, r))  # blocked above: walk +x
        for c0, c1 in runs(below & ~above):
            out.append((c1, r, c0, r))  # blocked below: walk -x
    for c in range(w + 1):  # vertical edges at x = c, between cols c-1 (left) and c (right)
        left, right = b[1:-1, c], b[1:-1, c + 1]
        for r0, r1 in runs(right & ~left):
            out.append((c, r1, c, r0))  # blocked right: walk -y
        for r0, r1 in runs(left & ~right):
            out.append((c, r0, c, r1))  # blocked left: walk +y
    return np.asarray(out, dtype=np.float64).reshape(-1, 4)


def write_nav2_map(yaml_path: str | Path, state: np.ndarray, resolution: float,
                   origin: tuple[float, float, float], moving: tuple[MovingCircle, ...] = ()) -> Path:
    """Write ``state`` (grid rows, row 0 at origin y) as a trinary PGM + YAML like map_saver;
    ``moving``: loop cylinders for the YAML's ``moving:`` list (see the module docstring)."""
    path = Path(yaml_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img = np.full(state.shape, 205, dtype=np.uint8)
    img[state == FREE] = 254
    img[state == OCCUPIED] = 0
    img = img[::-1]
    pgm = path.with_suffix(".pgm")
    h, w = img.shape
    pgm.write_bytes(f"P5\n{w} {h}\n255\n".encode() + img.tobytes())
    path.write_text(
        f"image: {pgm.name}\nmode: trinary\nresolution: {resolution}\n"
        f"origin: [{origin[0]}, {origin[1]}, {origin[2]}]\nnegate: 0\noccupied_thresh: 0.65\n"
        f"free_thresh: 0.196\n"
    )
    if moving:
        import yaml

        for mc in moving:
            if mc.kind != "loop":
                raise ValueError(f"write_nav2_map: only loop movers can be written, got kind {mc.kind!r}")
        items = [{"radius": float(mc.radius), "waypoints": [[float(x), float(y)] for x, y in mc.waypoints],
                  "speed": float(mc.speed)} for mc in moving]
        with path.open("a") as f:
            yaml.safe_dump({"moving": items}, f, default_flow_style=None, sort_keys=False)
    return path


def rasterize_world(world: World, resolution: float, margin_m: float = 0.25) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Cell states of a geometric world, like a SLAM map of it: box walls and static cylinders
    occupied, the interior (``world.bounds``) free, the rest unknown. Returns (state, origin)."""
    xmin, xmax, ymin, ymax = world.bounds
    x0, y0 = xmin - margin_m, ymin - margin_m
    cols = int(math.ceil((xmax - xmin + 2 * margin_m) / resolution))
    rows = int(math.ceil((ymax - ymin + 2 * margin_m) / resolution))
    px, py = grid_centres(rows, cols, resolution, x0, y0)  # (rows, cols)
    state = np.full((rows, cols), UNKNOWN, dtype=np.uint8)
    inside = (px > xmin) & (px < xmax) & (py > ymin) & (py < ymax)
    state[inside] = FREE
    seg = world.segments
    one = world.segment_one_sided
    occ = np.zeros_like(inside)
    # one-sided faces come in CCW groups of 4 (boxes): inside = left of all four faces
    for b in range(0, len(seg) - 3, 4):
        if not one[b:b + 4].all():
            continue
        left = np.ones_like(inside)
        for s in seg[b:b + 4]:
            left &= (s[2] - s[0]) * (py - s[1]) - (s[3] - s[1]) * (px - s[0]) >= 0
        occ |= left
    for c in world.circles:
        occ |= np.hypot(px - c[0], py - c[1]) <= c[2]
    state[occ] = OCCUPIED
    return state, (round(float(x0), 9), round(float(y0), 9), 0.0)


EXAMPLE_MAP = Path(__file__).parent / "maps" / "plaza.yaml"


def map_grid_of(world: World, resolution: float = 0.05) -> "MapGrid":
    """A :class:`tb3nav.core.mapfile.MapGrid` of a world: its occupancy grid, or its
    geometry rasterised like a SLAM map (walls and static cylinders occupied; m)."""
    if world.grid is not None:
        return world.grid
    state, origin = rasterize_world(world, resolution)
    return MapGrid(state, float(resolution), origin, world.name, {})


def make_example_map(yaml_path: str | Path = EXAMPLE_MAP, resolution: float = 0.05) -> Path:
    """Write the shipped example map: stage 4's plaza (ros1) rasterised at ``resolution``."""
    state, origin = rasterize_world(stage_world(4), resolution)
    return write_nav2_map(yaml_path, state, resolution, origin)


OFFICE_MAP = Path(__file__).parent / "maps" / "office.yaml"


def make_office_map(yaml_path: str | Path = OFFICE_MAP, resolution: float = 0.05) -> Path:
    """Write the shipped large example map: the 16 m x 10 m office of :mod:`tb3nav.sim.office`."""
    from tb3nav.sim.office import office_world

    state, origin = rasterize_world(office_world(), resolution)
    return write_nav2_map(yaml_path, state, resolution, origin)


def world_from_config(stage: int, variant: str = "ros1", map_yaml: str | None = None) -> World:
    """The world a config names: a Nav2 map when ``map_yaml`` is set, else a stage."""
    return load_nav2_map(map_yaml) if map_yaml else stage_world(stage, variant)
