"""Nav2 map files (map_server YAML + PGM image) and the project's one grid, :class:`MapGrid`.

numpy + PyYAML only. The YAML fields and the classification follow nav2_map_server
(docs/architecture.md, "The scan reduction"); image row 0 is the top of the map, so grid row 0 is at the origin's y.
PGM (P5/P2, 8 or 16 bit) is read with numpy; PNG needs Pillow (the simulator extra).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FREE, OCCUPIED, UNKNOWN = 0, 1, 2
MODES = ("trinary", "scale", "raw")


def _err(path: Path, msg: str) -> ValueError:
    return ValueError(f"map {path}: {msg}")


def read_map_yaml(yaml_path: str | Path) -> dict:
    """The map YAML as a dict with defaults filled in and values checked (ValueError naming
    the field)."""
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


def _pgm_tokens(data: bytes, count: int) -> tuple[list[int], int]:
    """The first ``count`` header integers of a PGM (comments skipped) and the offset after them."""
    out: list[int] = []
    i, n = 2, len(data)
    while len(out) < count:
        while i < n and data[i:i + 1].isspace():
            i += 1
        if i < n and data[i:i + 1] == b"#":
            while i < n and data[i:i + 1] not in (b"\n", b"\r"):
                i += 1
            continue
        j = i
        while j < n and data[j:j + 1].isdigit():
            j += 1
        if j == i:
            raise ValueError("bad PGM header")
        out.append(int(data[i:j]))
        i = j
    return out, i


def read_pgm(path: str | Path) -> np.ndarray:
    """Grey pixels (H, W) uint8 of a PGM file (P5 or P2; 16-bit values scaled to 8 bit)."""
    data = Path(path).read_bytes()
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise ValueError(f"{path}: not a PGM file (magic {magic!r})")
    (w, h, maxval), off = _pgm_tokens(data, 3)
    if w <= 0 or h <= 0 or not (0 < maxval < 65536):
        raise ValueError(f"{path}: bad PGM size {w}x{h} or maxval {maxval}")
    if magic == b"P5":
        dtype = np.dtype(np.uint8) if maxval < 256 else np.dtype(">u2")
        body = data[off + 1:]
        need = w * h * dtype.itemsize
        if len(body) < need:
            raise ValueError(f"{path}: PGM data has {len(body)} bytes, expected {need}")
        px = np.frombuffer(body[:need], dtype=dtype).reshape(h, w).astype(np.float64)
    else:
        vals = data[off:].split()
        if len(vals) < w * h:
            raise ValueError(f"{path}: PGM data has {len(vals)} values, expected {w * h}")
        px = np.asarray([int(v) for v in vals[: w * h]], dtype=np.float64).reshape(h, w)
    if maxval != 255:
        px = np.round(px * 255.0 / maxval)
    return px.astype(np.uint8)


def read_image(path: str | Path) -> np.ndarray:
    """Grey pixels (H, W) uint8: PGM with numpy, anything else with Pillow (if installed)."""
    p = Path(path)
    if p.read_bytes()[:2] in (b"P5", b"P2"):
        return read_pgm(p)
    try:
        from PIL import Image
    except ImportError:
        raise ValueError(f"image {p}: not a PGM file and Pillow is not installed to read it") from None
    try:
        with Image.open(p) as im:
            return np.asarray(im.convert("L"), dtype=np.uint8)
    except OSError as exc:
        raise ValueError(f"cannot read image {p} ({exc})") from None


@dataclass(frozen=True)
class MapGrid:
    """A loaded Nav2 map. ``state[row, col]`` (FREE/OCCUPIED/UNKNOWN) with row 0 at the
    origin's y; cell (row, col) covers ``[col*res, (col+1)*res) x [row*res, (row+1)*res)`` in
    the grid frame, whose pose in the map frame is ``origin = (x, y, yaw)`` (m, rad)."""

    state: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    source: str
    meta: dict

    def blocked(self, unknown: str = "occupied") -> np.ndarray:
        """(H, W) bool: occupied cells, and unknown ones unless ``unknown="free"``."""
        if unknown not in ("occupied", "free"):
            raise ValueError(f"unknown: must be 'occupied' or 'free', got {unknown!r}")
        b = self.state == OCCUPIED
        return (b | (self.state == UNKNOWN)) if unknown == "occupied" else b

    def world_to_cell(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) float cell coordinates (not clipped) of map-frame points (m)."""
        ox, oy, oyaw = self.origin
        c, s = math.cos(oyaw), math.sin(oyaw)
        dx, dy = np.asarray(x, dtype=np.float64) - ox, np.asarray(y, dtype=np.float64) - oy
        return (-s * dx + c * dy) / self.resolution, (c * dx + s * dy) / self.resolution

    def cell_index(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) int64 cells of map-frame points (m), clipped into the grid."""
        r, c = self.world_to_cell(x, y)
        h, w = self.state.shape
        return (np.clip(np.floor(r).astype(np.int64), 0, h - 1), np.clip(np.floor(c).astype(np.int64), 0, w - 1))

    def cell_centre(self, rows, cols) -> tuple[np.ndarray, np.ndarray]:
        """Map-frame (x, y) of cell centres (m)."""
        ox, oy, oyaw = self.origin
        lx, ly = _centre_offset(cols, self.resolution), _centre_offset(rows, self.resolution)
        c, s = math.cos(oyaw), math.sin(oyaw)
        return ox + c * lx - s * ly, oy + s * lx + c * ly


def _centre_offset(index, resolution: float) -> np.ndarray:
    """The grid-frame coordinate (m) of the centre of cell ``index`` along one axis."""
    return (np.asarray(index) + 0.5) * resolution


def grid_centres(rows: int, cols: int, resolution: float, x0: float, y0: float) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) x and y (m) of the cell centres of a yaw-0 grid with origin (x0, y0), in
    :class:`MapGrid`'s convention (a rasteriser's sample points)."""
    return np.meshgrid(x0 + _centre_offset(np.arange(cols), resolution), y0 + _centre_offset(np.arange(rows), resolution))


def load_map_grid(yaml_path: str | Path) -> MapGrid:
    """Read and classify a map_server YAML + image (ValueError naming the file and field)."""
    path = Path(yaml_path)
    meta = read_map_yaml(path)
    img_path = Path(meta["image"])
    if not img_path.is_absolute():
        img_path = path.parent / img_path
    if not img_path.is_file():
        raise _err(path, f"image {img_path} not found")
    try:
        pixels = read_image(img_path)
    except ValueError as exc:
        raise _err(path, str(exc)) from None
    state = classify(pixels, meta["negate"], meta["occupied_thresh"], meta["free_thresh"], meta["mode"])
    state = np.ascontiguousarray(state[::-1])
    if not (state == FREE).any():
        raise _err(path, "the image has no free cells")
    ox, oy, oyaw = meta["origin"]
    return MapGrid(state, float(meta["resolution"]), (ox, oy, oyaw), str(path), meta)
