"""Nav2 maps (map_server YAML + PGM/PNG occupancy image) as simulator worlds, and back.

The YAML fields follow nav2_map_server: ``image`` (relative to the YAML), ``resolution``
(m/cell), ``origin`` ``[x, y, yaw]`` (pose of the lower-left pixel in the map frame),
``negate``, ``occupied_thresh``, ``free_thresh``, ``mode`` (``trinary`` default, ``scale``,
``raw``). Classification (trinary/scale): ``p = (255 - v) / 255`` (``v / 255`` when negate),
occupied if ``p > occupied_thresh``, free if ``p < free_thresh``, else unknown; raw: ``v`` is
the occupancy in percent, 255 (or > 100) unknown. Image row 0 is the top of the map, so rows
are flipped: grid row 0 is at the origin's y.

Unknown cells are obstacles by default (``unknown="occupied"``: the robot never drives or
looks into unmapped space); ``unknown="free"`` lets rays and the robot pass. The map frame is
the world (odom) frame.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tb3nav.sim.worlds import GoalRule, OccupancyGrid, World

FREE, OCCUPIED, UNKNOWN = 0, 1, 2
MODES = ("trinary", "scale", "raw")


def _err(path: Path, msg: str) -> ValueError:
    return ValueError(f"map {path}: {msg}")


def read_map_yaml(yaml_path: str | Path) -> dict:
    """The map YAML as a dict with defaults filled in and values checked."""
    import yaml

    path = Path(yaml_path)
    if not path.is_file():
        raise ValueError(f"map {path}: file not found")
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise _err(path, f"not valid YAML ({exc})") from None
    if not isinstance(meta, dict):
        raise _err(path, "expected a mapping with image, resolution, origin")
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise _err(path, f"missing field '{key}'")
    out = {
        "image": str(meta["image"]),
        "resolution": meta["resolution"],
        "origin": meta["origin"],
        "negate": meta.get("negate", 0),
        "occupied_thresh": meta.get("occupied_thresh", 0.65),
        "free_thresh": meta.get("free_thresh", 0.196),
        "mode": meta.get("mode", "trinary"),
    }
    try:
        out["resolution"] = float(out["resolution"])
        out["origin"] = [float(v) for v in out["origin"]]
        out["negate"] = int(out["negate"])
        out["occupied_thresh"] = float(out["occupied_thresh"])
        out["free_thresh"] = float(out["free_thresh"])
    except (TypeError, ValueError):
        raise _err(path, "resolution/origin/negate/thresholds must be numbers") from None
    if not (math.isfinite(out["resolution"]) and out["resolution"] > 0):
        raise _err(path, f"resolution must be > 0, got {out['resolution']}")
    if len(out["origin"]) != 3 or not all(math.isfinite(v) for v in out["origin"]):
        raise _err(path, f"origin must be [x, y, yaw], got {meta['origin']}")
    if out["negate"] not in (0, 1):
        raise _err(path, f"negate must be 0 or 1, got {out['negate']}")
    if not (0.0 <= out["free_thresh"] <= out["occupied_thresh"] <= 1.0):
        raise _err(path, "need 0 <= free_thresh <= occupied_thresh <= 1")
    if out["mode"] not in MODES:
        raise _err(path, f"mode {out['mode']!r} is not one of {MODES}")
    return out


def classify(pixels: np.ndarray, negate: int, occupied_thresh: float, free_thresh: float,
             mode: str = "trinary") -> np.ndarray:
    """Cell states (FREE/OCCUPIED/UNKNOWN) from 8-bit grey pixels, image orientation kept."""
    v = np.asarray(pixels, dtype=np.float64)
    state = np.full(v.shape, UNKNOWN, dtype=np.uint8)
    if mode == "raw":
        known = v <= 100
        p = v / 100.0
    else:
        known = np.ones(v.shape, dtype=bool)
        p = v / 255.0 if negate else (255.0 - v) / 255.0
    state[known & (p > occupied_thresh)] = OCCUPIED
    state[known & (p < free_thresh)] = FREE
    return state


def load_nav2_map(yaml_path: str | Path, unknown: str = "occupied", goal_clearance_m: float = 0.3,
                  min_goal_distance_m: float = 0.5) -> World:
    """A grid :class:`World` from a map_server YAML (see the module docstring)."""
    from PIL import Image

    path = Path(yaml_path)
    meta = read_map_yaml(path)
    if unknown not in ("occupied", "free"):
        raise ValueError(f"unknown: must be 'occupied' or 'free', got {unknown!r}")
    img_path = Path(meta["image"])
    if not img_path.is_absolute():
        img_path = path.parent / img_path
    if not img_path.is_file():
        raise _err(path, f"image {img_path} not found")
    try:
        with Image.open(img_path) as im:
            pixels = np.asarray(im.convert("L"), dtype=np.uint8)
    except OSError as exc:
        raise _err(path, f"cannot read image {img_path} ({exc})") from None
    state = classify(pixels, meta["negate"], meta["occupied_thresh"], meta["free_thresh"], meta["mode"])
    state = np.ascontiguousarray(state[::-1])
    if not (state == FREE).any():
        raise _err(path, "the image has no free cells")
    blocked = (state == OCCUPIED) | ((state == UNKNOWN) if unknown == "occupied" else False)
    res = meta["resolution"]
    ox, oy, oyaw = meta["origin"]
    grid = OccupancyGrid(np.ascontiguousarray(blocked.astype(np.uint8)), state, res, (ox, oy, oyaw), str(path))
    rows, cols = np.nonzero(state == FREE)
    cx, cy = grid.cell_centres_world(rows, cols)
    bounds = (float(cx.min() - res), float(cx.max() + res), float(cy.min() - res), float(cy.max() + res))
    mid = np.argmin(np.hypot(cx - cx.mean(), cy - cy.mean()))
    return World(
        name=path.stem,
        segments=np.zeros((0, 4)),
        segment_one_sided=np.zeros(0, dtype=bool),
        circles=np.zeros((0, 3)),
        moving=(),
        bounds=bounds,
        start=(float(cx[mid]), float(cy[mid]), 0.0),
        goal_rule=GoalRule("free_space", clearance_m=goal_clearance_m, min_distance_m=min_goal_distance_m),
        grid=grid,
        info={"map_yaml": str(path), **meta},
    )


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
                   origin: tuple[float, float, float]) -> Path:
    """Write ``state`` (grid rows, row 0 at origin y) as a trinary PGM + YAML like map_saver."""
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
    return path


def rasterize_world(world: World, resolution: float, margin_m: float = 0.25) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Cell states of a geometric world, like a SLAM map of it: box walls and static cylinders
    occupied, the interior (``world.bounds``) free, the rest unknown. Returns (state, origin)."""
    xmin, xmax, ymin, ymax = world.bounds
    x0, y0 = xmin - margin_m, ymin - margin_m
    cols = int(math.ceil((xmax - xmin + 2 * margin_m) / resolution))
    rows = int(math.ceil((ymax - ymin + 2 * margin_m) / resolution))
    cx = x0 + (np.arange(cols) + 0.5) * resolution
    cy = y0 + (np.arange(rows) + 0.5) * resolution
    px, py = np.meshgrid(cx, cy)  # (rows, cols)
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


def make_example_map(yaml_path: str | Path = EXAMPLE_MAP, resolution: float = 0.05) -> Path:
    """Write the shipped example map: stage 4's plaza (ros1) rasterised at ``resolution``."""
    from tb3nav.sim.worlds import stage_world

    state, origin = rasterize_world(stage_world(4), resolution)
    return write_nav2_map(yaml_path, state, resolution, origin)
