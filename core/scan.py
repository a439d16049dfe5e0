"""Reduce a LaserScan of any geometry to the contract's beams (pure numpy, laser frame, m).

By angle, not index (LDS-01, LDS-02, Gazebo and Hokuyo scans land on the same beams), with
``nearest`` or ``sector_min`` and the cleaning rule ``CLEANING_RULE_TEXT``; index tables are
cached per geometry and a batch ``(..., N)`` reduces in one call. On the robot each scan is read
once (:meth:`ScanReducer.read` -> :class:`ScanReading`). The modes and the cleaning in full:
docs/architecture.md, "The scan reduction".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from tb3nav.core.contract import StateSpec

TWO_PI = 2.0 * math.pi
_TINY = float(np.finfo(np.float32).tiny)  # range_min 0: a valid return is > 0


@dataclass(frozen=True)
class ScanGeometry:
    """The angular layout, limits and timing of a LaserScan (laser frame, rad, m, s).

    ``time_increment`` / ``scan_time``: as in the message (0 = not given). ``rays_reversed``: the
    rays were reversed from the message's order (a clockwise lidar, :func:`laserscan_arrays`).
    """

    angle_min: float
    angle_increment: float
    num_ranges: int
    range_min: float = 0.0
    range_max: float = math.inf
    time_increment: float = 0.0
    scan_time: float = 0.0
    rays_reversed: bool = False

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


def valid_mask(ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
    """Rays with a valid return: finite, > 0 and within the sensor's [range_min, range_max]."""
    lo = range_min if range_min > 0.0 else _TINY
    # NaN fails both comparisons; 0.0 and negatives fail the lower one; +inf the upper one.
    return (ranges >= lo) & (ranges <= range_max)


def clean_ranges(
    ranges: np.ndarray, range_min: float, range_max: float, max_range_m: float,
    out: np.ndarray | None = None, valid: np.ndarray | None = None,
) -> np.ndarray:
    """Apply the cleaning rule to ``ranges`` (any shape): no return -> ``max_range_m``.

    Returns a float32 array (``out`` if given: a preallocated float32 array of the same shape).
    ``valid``: the :func:`valid_mask` of ``ranges`` if already computed.
    """
    r = np.asarray(ranges, dtype=np.float32)
    if valid is None:
        valid = valid_mask(r, range_min, range_max)
    top = np.float32(max_range_m)
    out = np.minimum(r, top, out=out)
    np.putmask(out, ~valid, top)
    return out


@lru_cache(maxsize=16)
def ray_units(angle_min: float, angle_increment: float, n: int) -> np.ndarray:
    """Unit vector of each ray's direction in the laser frame as complex128 ``cos + i sin``
    (read-only; cached per geometry)."""
    a = angle_min + angle_increment * np.arange(n, dtype=np.float64)
    unit = np.empty(n, dtype=np.complex128)
    unit.real, unit.imag = np.cos(a), np.sin(a)
    unit.flags.writeable = False
    return unit


@dataclass(slots=True)
class ScanReading:
    """One scan, read once (the state, the sparse-scan rule and the safety guard use it): its
    ``geometry``; ``raw`` ranges as received and ``ranges`` cleaned (float32, m; no return ->
    ``ranges_max``); ``valid`` mask and ``valid_count``; ``unit`` ray directions (complex
    cos + i sin, laser frame); ``beams``: the contract's reduced beams (m), or None."""

    geometry: ScanGeometry
    raw: np.ndarray
    ranges: np.ndarray
    valid: np.ndarray
    valid_count: int
    unit: np.ndarray
    ranges_max: np.float32
    beams: np.ndarray | None = None

    @property
    def valid_fraction(self) -> float:
        """Valid rays / all rays (0 for an empty scan)."""
        n = self.raw.size
        return self.valid_count / n if n else 0.0

    def within(self, reach_m: float) -> np.ndarray:
        """Mask of the rays with a valid return at most ``reach_m`` (m) from the lidar."""
        if np.float32(reach_m) < self.ranges_max:  # (float32, as compared) "no return" is beyond reach
            return self.ranges <= reach_m
        return self.valid & (self.raw <= reach_m)

    def points(self, idx: np.ndarray) -> np.ndarray:
        """Laser-frame positions ``x + i y`` (complex128, m) of the raw returns of rays ``idx``."""
        return self.raw[idx] * self.unit[idx]


def read_scan(ranges: np.ndarray, geometry: ScanGeometry, max_range_m: float) -> ScanReading:
    """A :class:`ScanReading` without beams (no reducer: e.g. the safety guard on its own).

    Raises ValueError (naming the field) for an invalid geometry or a length mismatch.
    """
    geometry.validate()
    r = np.asarray(ranges, dtype=np.float32)
    if r.shape != (geometry.num_ranges,):
        raise ValueError(f"scan ranges: expected {geometry.num_ranges} values (from the angles), got shape {r.shape}")
    valid = valid_mask(r, geometry.range_min, geometry.range_max)
    cleaned = clean_ranges(r, geometry.range_min, geometry.range_max, max_range_m, valid=valid)
    unit = ray_units(float(geometry.angle_min), float(geometry.angle_increment), int(geometry.num_ranges))
    return ScanReading(geometry, r, cleaned, valid, int(np.count_nonzero(valid)), unit, np.float32(max_range_m))


class ScanReducer:
    """Reduces scans to ``spec.num_beams`` beams; caches index tables per geometry.

    Use one per process (or per env batch). For single scans ``(N,)`` (:meth:`read`) it keeps
    the last geometry's validated index table and ray directions (not thread-safe: one reducer
    per thread), so an unchanged geometry costs no re-validation.
    """

    def __init__(self, spec: StateSpec) -> None:
        self.spec = spec
        self._beams = spec.beam_angles_deg
        self._max = np.float32(spec.max_range_m)
        self._geometry: ScanGeometry | None = None  # last validated geometry (1-D fast path)
        self._table: np.ndarray | None = None
        self._unit = np.zeros(0, dtype=np.complex128)

    def table(self, geometry: ScanGeometry) -> np.ndarray:
        return _index_table(
            float(geometry.angle_min),
            float(geometry.angle_increment),
            int(geometry.num_ranges),
            self._beams,
            self.spec.reduction,
        )

    def read(self, ranges: np.ndarray, geometry: ScanGeometry) -> ScanReading:
        """Read one scan ``(N,)``: cleaned ranges, valid mask, ray directions and beams.

        Raises ValueError (naming the field) if the geometry is invalid or ``ranges`` does not
        have ``geometry.num_ranges`` entries.
        """
        r = np.asarray(ranges, dtype=np.float32)
        if r.ndim != 1:
            raise ValueError(f"scan ranges: expected one scan of shape ({geometry.num_ranges},), got shape {r.shape}")
        self._check_length(r, geometry)
        if geometry is not self._geometry and geometry != self._geometry:  # once per geometry
            geometry.validate()
            table = self.table(geometry)
            self._table = table if table.ndim == 1 else np.ascontiguousarray(table.T)
            self._unit = ray_units(float(geometry.angle_min), float(geometry.angle_increment),
                                   int(geometry.num_ranges))
            self._geometry = geometry
        table = self._table
        valid = valid_mask(r, geometry.range_min, geometry.range_max)
        buf = np.empty(geometry.num_ranges + 1, dtype=np.float32)  # [cleaned ranges..., NO_RETURN]
        buf[-1] = self._max
        cleaned = clean_ranges(r, geometry.range_min, geometry.range_max, self.spec.max_range_m,
                               out=buf[:-1], valid=valid)
        # the table indexes into buf; sector_min's is kept transposed, (M, B): the minimum over
        # its first axis runs along contiguous rows (~4x faster than over the last axis of (B, M))
        beams = buf.take(table) if table.ndim == 1 else buf.take(table).min(axis=0)
        return ScanReading(geometry, r, cleaned, valid, int(np.count_nonzero(valid)), self._unit,
                           self._max, beams)

    def reduce(self, ranges: np.ndarray, geometry: ScanGeometry) -> np.ndarray:
        """Beams (float32, m) from ``ranges`` of shape ``(N,)`` or ``(..., N)``.

        Raises ValueError (naming the field) if the geometry is invalid or the last axis of
        ``ranges`` does not have ``geometry.num_ranges`` entries.
        """
        r = np.asarray(ranges)
        self._check_length(r, geometry)
        if r.ndim == 1:
            return self.read(r, geometry).beams  # type: ignore[return-value]
        geometry.validate()
        table = self.table(geometry)
        buf = np.empty(r.shape[:-1] + (geometry.num_ranges + 1,), dtype=np.float32)
        buf[..., -1] = self._max
        # buf = [cleaned ranges..., NO_RETURN]; the table indexes into it.
        clean_ranges(r, geometry.range_min, geometry.range_max, self.spec.max_range_m, out=buf[..., :-1])
        picked = buf[..., table]
        return picked if table.ndim == 1 else picked.min(axis=-1)

    @staticmethod
    def _check_length(r: np.ndarray, geometry: ScanGeometry) -> None:
        if r.ndim == 0 or r.shape[-1] != geometry.num_ranges:
            got = "a scalar" if r.ndim == 0 else f"{r.shape[-1]} values"
            raise ValueError(f"scan ranges: expected {geometry.num_ranges} values (from the angles), got {got}")


def geometry_from_laserscan_fields(
    angle_min: float, angle_max: float, angle_increment: float, num_ranges: int,
    range_min: float, range_max: float, time_increment: float = 0.0, scan_time: float = 0.0,
) -> ScanGeometry:
    """A :class:`ScanGeometry` from LaserScan fields, checking that they agree.

    ``len(ranges)`` must match the angles: ``angle_min + (N-1) * angle_increment`` must be
    within one increment of ``angle_max`` (drivers differ on whether angle_max is inclusive).
    A clockwise scan (``angle_increment < 0``) is refused here: :func:`laserscan_arrays` reverses it.
    """
    ti = float(time_increment) if math.isfinite(time_increment) else 0.0
    st = float(scan_time) if math.isfinite(scan_time) else 0.0
    geometry = ScanGeometry(float(angle_min), float(angle_increment), int(num_ranges),
                            float(range_min), float(range_max), abs(ti), max(st, 0.0))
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


def laserscan_arrays(ranges: np.ndarray, angle_min: float, angle_max: float, angle_increment: float,
                     range_min: float, range_max: float, time_increment: float = 0.0,
                     scan_time: float = 0.0) -> tuple[np.ndarray, ScanGeometry]:
    """(ranges, geometry) of a LaserScan, counter-clockwise: a clockwise lidar's rays
    (``angle_increment < 0``) are reversed, so the first ray is the one at the smallest angle."""
    r = np.asarray(ranges, dtype=np.float32)
    n = r.shape[0] if r.ndim == 1 else 0
    if math.isfinite(angle_increment) and angle_increment < 0.0 and n:
        g = geometry_from_laserscan_fields(angle_min + (n - 1) * angle_increment, angle_min, -angle_increment, n,
                                           range_min, range_max, time_increment, scan_time)
        if not math.isfinite(angle_max) or abs(angle_min + (n - 1) * angle_increment - angle_max) > \
                1.5 * abs(angle_increment) + 1e-6:
            raise ValueError(f"scan ranges: {n} values disagree with angle_min {angle_min:.4f}, angle_max "
                             f"{angle_max:.4f}, angle_increment {angle_increment:.6f} (clockwise)")
        return r[::-1].copy(), replace(g, rays_reversed=True)
    return r, geometry_from_laserscan_fields(angle_min, angle_max, angle_increment, n, range_min, range_max,
                                             time_increment, scan_time)


RAY_TIME_ORDERS = ("reversed", "forward")


def ray_times(geometry: ScanGeometry, stamp: float, order: str = "reversed",
              fallback_period_s: float | None = None) -> np.ndarray:
    """Each ray's acquisition time (s), in the reading's ray order.

    ``stamp`` is the first acquired ray's time; rays follow ``time_increment`` (else ``scan_time``
    / N, else ``fallback_period_s`` / N, else all at ``stamp``) in acquisition order: ``forward`` =
    the message's order, ``reversed`` = the LDS-01 driver's (it publishes rays in the reverse
    order of acquisition). A reversed clockwise scan (``rays_reversed``) keeps its message's order.
    """
    if order not in RAY_TIME_ORDERS:
        raise ValueError(f"ray time order: {order!r} is not one of {RAY_TIME_ORDERS}")
    n = int(geometry.num_ranges)
    dt = geometry.time_increment
    if dt <= 0.0:
        period = geometry.scan_time if geometry.scan_time > 0.0 else (fallback_period_s or 0.0)
        dt = period / n if n else 0.0
    k = np.arange(n, dtype=np.float64)  # message order
    if geometry.rays_reversed != (order == "reversed"):
        k = (n - 1) - k
    return stamp + dt * k
