"""Sensor faults to inject into a simulated robot's outputs (pure, no I/O).

From sim time ``at_s`` on: ``lidar_dead`` (every range "no return": 0.0 from the LDS-01, NaN from
the LDS-02), ``scan_frozen`` (the last scan re-sent, same stamp and ranges), ``scan_frozen_fresh``
(the same ranges, fresh stamps), ``odom_frozen`` (fresh stamps, a pose and twist that no longer
change). Specs are ``KIND@T`` strings (``lidar_dead@2.5``), as the mock robot's ``--fault``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

FAULT_KINDS = ("lidar_dead", "scan_frozen", "scan_frozen_fresh", "odom_frozen")


@dataclass(frozen=True)
class SensorFault:
    """One fault: ``kind`` (one of ``FAULT_KINDS``) from sim time ``at_s`` (s) on."""

    kind: str
    at_s: float

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault {self.kind!r}: not one of {FAULT_KINDS}")
        if not (math.isfinite(self.at_s) and self.at_s >= 0.0):
            raise ValueError(f"fault {self.kind}: time must be finite and >= 0, got {self.at_s}")

    @classmethod
    def parse(cls, text: str) -> "SensorFault":
        """``KIND@T`` (T in sim seconds) -> a fault; ValueError naming the expected form."""
        kind, sep, at = str(text).partition("@")
        try:
            if not sep:
                raise ValueError
            return cls(kind.strip(), float(at))
        except ValueError as exc:
            raise ValueError(f"fault {text!r}: expected KIND@SECONDS with KIND one of {FAULT_KINDS}"
                             + (f" ({exc})" if str(exc) else "")) from None


class FaultInjector:
    """Applies faults to scans and odometry as they are published (one per robot)."""

    def __init__(self, faults: tuple[SensorFault, ...] | list[SensorFault] = ()) -> None:
        self.faults = tuple(faults)
        self.started: set[str] = set()
        self._scan: tuple[np.ndarray, float] | None = None  # the last healthy scan (ranges, stamp)
        self._odom: tuple[Any, ...] | None = None

    def active(self, kind: str, t: float) -> bool:
        return any(f.kind == kind and t >= f.at_s for f in self.faults)

    def newly_started(self, t: float) -> list[str]:
        """Kinds that became active at or before ``t`` and were not reported yet."""
        new = [f.kind for f in self.faults if t >= f.at_s and f.kind not in self.started]
        self.started.update(new)
        return new

    def scan(self, ranges: np.ndarray, stamp: float, t: float, no_return: float = 0.0) -> tuple[np.ndarray, float]:
        """(ranges, stamp) to publish at sim time ``t`` (``no_return``: the driver's value)."""
        if self.active("lidar_dead", t):
            return np.full_like(ranges, no_return), stamp
        frozen_stamp = self.active("scan_frozen", t)
        if frozen_stamp or self.active("scan_frozen_fresh", t):
            if self._scan is None:
                self._scan = (np.array(ranges, copy=True), stamp)
            old, old_stamp = self._scan
            return old.copy(), (old_stamp if frozen_stamp else stamp)
        self._scan = (np.array(ranges, copy=True), stamp)
        return ranges, stamp

    def odom(self, t: float, *state: Any) -> tuple[Any, ...]:
        """The odometry state (pose, twist, ... but not the stamp) to publish at ``t``."""
        if self.active("odom_frozen", t):
            if self._odom is None:
                self._odom = state
            return self._odom
        self._odom = state
        return state
