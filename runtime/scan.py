"""Reduce a LaserScan of any geometry to the contract's beams (pure numpy).

The reduction works by angle, not by index: each beam k of the contract has a direction
``theta_k`` in the laser frame (0 = forward, CCW). A ray i of the scan points at
``angle_min + i * angle_increment``. So an LDS-01 (360 rays from 0), an LDS-02 (about 385
rays, angle_min near 0, varying from scan to scan), Gazebo's 6.28/359 increment and a 240
degree Hokuyo all land on the same beams.

Modes (``StateSpec.reduction``):

- ``nearest``: the ray whose direction is closest to ``theta_k``, if one lies within half a
  sector of it (else "no return"). Equivalent to a simulated sensor with 24 samples.
- ``sector_min``: the minimum cleaned range over the rays in ``[theta_k - w/2, theta_k + w/2)``
  with ``w = 2*pi / num_beams``; a sector without rays is "no return".

Cleaning (``CLEANING_RULE_TEXT``): 0.0, NaN, +-inf and values outside the sensor's
[range_min, range_max] mean "no return" and become ``max_range_m``; valid ranges are clipped
to ``max_range_m``.

Index tables depend only on the geometry (angle_min, angle_increment, N); they are computed
once per geometry and cached, so the per-scan work is a few vectorised numpy operations.
The same functions reduce a batch ``(..., N)`` of scans with one geometry (the simulator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from tb3nav.runtime.contract import StateSpec

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class ScanGeometry:
    """The angular layout and limits of a LaserScan (laser frame, rad and m)."""

    angle_min: float
    angle_increment: float
    num_ranges: int
    range_min: float = 0.0
    range_max: float = math.inf

    def validate(self) -> None:
        """Raise ValueError naming the bad field."""
        if not math.isfinite(self.angle_min):
            raise ValueError(f"scan angle_min: must be finite, got {self.angle_min}")
        if not (math.isfinite(self.angle_increment) and self.angle_increment > 0):
            raise ValueError(f"scan angle_increment: must be finite and > 0, got {self.angle_increment}")
        if self.num_ranges < 1:
            raise ValueError("scan ranges: empty scan (0 ranges)")
        if self.num_ranges * self.angle_increment > TWO_PI * 1.05:
            raise ValueError(
                f"scan ranges: {self.num_ranges} ranges at angle_increment {self.angle_increment:.6g} rad "
                f"span more than a full turn"
            )
        if math.isnan(self.range_min) or math.isnan(self.range_max) or self.range_max < self.range_min:
            raise ValueError(
                f"scan range_min/range_max: invalid limits [{self.range_min}, {self.range_max}]"
            )

    @classmethod
    def lds01(cls) -> "ScanGeometry":
        """The hls_lfcd_lds_driver layout: 360 rays from 0 at 1 deg, 0.12-3.5 m."""
        return cls(0.0, TWO_PI / 360, 360, 0.12, 3.5)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi) (floor form: ~3x faster than ``%`` on float64 arrays)."""
    return a - TWO_PI * np.floor((a + math.pi) * (1.0 / TWO_PI))


@lru_cache(maxsize=64)
def _index_table(
    angle_min: float, angle_increment: float, n: int, beams: tuple[float, ...], mode: str
) -> np.ndarray:
    """Indices into ``[ranges..., NO_RETURN]`` per beam: shape (B,) or (B, M).

    Index ``n`` (one past the last ray) selects the appended "no return" value.
    """
    ray = angle_min + angle_increment * np.arange(n, dtype=np.float64)
    theta = np.radians(np.asarray(beams, dtype=np.float64))
    half = math.pi / len(beams)
    # d[k, i]: angle from beam k to ray i, wrapped to [-pi, pi).
    d = _wrap(ray[None, :] - theta[:, None])
    if mode == "nearest":
        idx = np.argmin(np.abs(d), axis=1)
        ok = np.abs(d[np.arange(len(beams)), idx]) <= half + 1e-9
        return np.where(ok, idx, n).astype(np.intp)
    # sector_min: rays in [-half, half); pad ragged sectors with the no-return index.
    # A tiny tolerance keeps rays that sit on a boundary by rounding (e.g. 6.28/359) stable.
    # Vectorised (an LDS-02 changes geometry every scan, so this runs per scan there).
    eps = 1e-9
    member = (d >= -half - eps) & (d < half - eps)
    rows, cols = np.nonzero(member)  # row-major: grouped by beam, rays ascending
    counts = member.sum(axis=1)
    starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
    table = np.full((len(beams), max(1, int(counts.max(initial=0)))), n, dtype=np.intp)
    table[rows, np.arange(len(rows)) - starts[rows]] = cols
    return table


def clean_ranges(
    ranges: np.ndarray, range_min: float, range_max: float, max_range_m: float,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Apply the cleaning rule to ``ranges`` (any shape): no return -> ``max_range_m``.

    Returns a float32 array (``out`` if given: a preallocated float32 array of the same shape).
    """
    r = np.asarray(ranges, dtype=np.float32)
    lo = range_min if range_min > 0.0 else float(np.finfo(np.float32).tiny)
    top = np.float32(max_range_m)
    # NaN fails both comparisons; 0.0 and negatives fail the lower one; +inf the upper one.
    invalid = ~((r >= lo) & (r <= range_max))
    out = np.minimum(r, top, out=out)
    np.copyto(out, top, where=invalid)
    return out


class ScanReducer:
    """Reduces scans to ``spec.num_beams`` beams; caches index tables per geometry.

    Use one per process (or per env batch). For single scans ``(N,)`` it keeps the last
    geometry's validated index table and a scratch buffer (not thread-safe: one reducer per
    thread), so an unchanged geometry costs no re-validation and no allocation but the result.
    """

    def __init__(self, spec: StateSpec) -> None:
        self.spec = spec
        self._beams = spec.beam_angles_deg
        self._max = np.float32(spec.max_range_m)
        self._geometry: ScanGeometry | None = None  # last validated geometry (1-D fast path)
        self._table: np.ndarray | None = None
        self._buf: np.ndarray | None = None  # [cleaned ranges..., NO_RETURN]

    def table(self, geometry: ScanGeometry) -> np.ndarray:
        return _index_table(
            float(geometry.angle_min),
            float(geometry.angle_increment),
            int(geometry.num_ranges),
            self._beams,
            self.spec.reduction,
        )

    def reduce(self, ranges: np.ndarray, geometry: ScanGeometry) -> np.ndarray:
        """Beams (float32, m) from ``ranges`` of shape ``(N,)`` or ``(..., N)``.

        Raises ValueError (naming the field) if the geometry is invalid or the last axis of
        ``ranges`` does not have ``geometry.num_ranges`` entries.
        """
        r = np.asarray(ranges)
        if r.ndim == 0 or r.shape[-1] != geometry.num_ranges:
            got = "a scalar" if r.ndim == 0 else f"{r.shape[-1]} values"
            raise ValueError(f"scan ranges: expected {geometry.num_ranges} values (from the angles), got {got}")
        if r.ndim == 1:
            if geometry != self._geometry:  # validate and look up the table once per geometry
                geometry.validate()
                self._table = self.table(geometry)
                self._buf = np.full(geometry.num_ranges + 1, self._max, dtype=np.float32)
                self._geometry = geometry
            buf, table = self._buf, self._table
        else:
            geometry.validate()
            table = self.table(geometry)
            buf = np.empty(r.shape[:-1] + (geometry.num_ranges + 1,), dtype=np.float32)
            buf[..., -1] = self._max
        # buf = [cleaned ranges..., NO_RETURN]; the table indexes into it.
        clean_ranges(r, geometry.range_min, geometry.range_max, self.spec.max_range_m, out=buf[..., :-1])
        picked = buf.take(table) if r.ndim == 1 else buf[..., table]
        return picked if table.ndim == 1 else picked.min(axis=-1)


def geometry_from_laserscan_fields(
    angle_min: float, angle_max: float, angle_increment: float, num_ranges: int,
    range_min: float, range_max: float,
) -> ScanGeometry:
    """A :class:`ScanGeometry` from LaserScan fields, checking that they agree.

    ``len(ranges)`` must match the angles: ``angle_min + (N-1) * angle_increment`` must be
    within one increment of ``angle_max`` (drivers differ on whether angle_max is inclusive).
    """
    geometry = ScanGeometry(float(angle_min), float(angle_increment), int(num_ranges),
                            float(range_min), float(range_max))
    geometry.validate()
    if not math.isfinite(angle_max):
        raise ValueError(f"scan angle_max: must be finite, got {angle_max}")
    last = angle_min + (num_ranges - 1) * angle_increment
    if abs(last - angle_max) > 1.5 * angle_increment + 1e-6:
        expected = int(round((angle_max - angle_min) / angle_increment)) + 1
        raise ValueError(
            f"scan ranges: {num_ranges} values disagree with angle_min {angle_min:.4f}, "
            f"angle_max {angle_max:.4f}, angle_increment {angle_increment:.6f} (about {expected} expected)"
        )
    return geometry
