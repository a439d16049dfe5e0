"""The policy's input on the robot, by scan stamps (s; pure numpy, no I/O).

Which scans the policy acts on (one per the contract's ``control_period_s``; faster scans are
decimated) and the state it gets: contract v1, the reduced scan and the goal; v2, the scan history
spaced by the control period (or the lidar's period when slower) and the previous command, built
with the simulator's own functions (:mod:`tb3nav.core.state`).
"""

from __future__ import annotations

import numpy as np

from tb3nav.core.contract import PolicyContract
from tb3nav.runtime.rules.stale import PeriodEstimator
from tb3nav.core.state import ScanHistory, build_state, build_state_v2


class PolicyInput:
    """The state buffer, the v2 scan history and previous command, and the control-period clock."""

    def __init__(self, contract: PolicyContract) -> None:
        self.contract, self.spec = contract, contract.state
        self.state = np.zeros(self.spec.state_dim, dtype=np.float32)
        self.history = None if self.spec.is_v1 else ScanHistory(self.spec, 1)
        self.prev_cmd = np.zeros(2)  # the last command sent (m/s, rad/s): v2's extras
        self.acted_stamp: float | None = None  # stamp of the last scan the policy acted on
        self.scan_stamp: float | None = None
        self.scan_dt = 0.0  # stamp interval of the last two scans (s)
        self.scan_period = PeriodEstimator()  # by stamps: the history's spacing
        self._last_push: float | None = None

    def new_scan(self, stamp: float, clock_reset: bool) -> None:
        """A new scan's stamp (a clock reset restarts the period clock)."""
        if clock_reset:
            self.acted_stamp = None
            self.scan_period.reset()
        if self.scan_stamp is not None:
            self.scan_dt = stamp - self.scan_stamp
        self.scan_period.observe(stamp)
        self.scan_stamp = stamp

    def decimated(self, stamp: float) -> bool:
        """True if this scan comes before the next control period: the policy acts once
        ``stamp - last acted + half a scan interval >= control_period_s`` (5 Hz scans with jitter
        all act at 0.2 s; 10 Hz scans every other one; at a 1.0 s period, every fifth 5 Hz scan)."""
        last = self.acted_stamp
        return not (last is None or stamp < last
                    or stamp - last + 0.5 * self.scan_dt >= self.contract.control_period_s)

    def build(self, beams: np.ndarray, dist: float, head: float, stamp: float) -> str | None:
        """Fill :attr:`state` for the scan's beams and the goal (m, rad); returns a warning when a
        gap of more than 1.5 spacings since the last pushed scan restarted the v2 history."""
        if self.history is None:
            build_state(beams, dist, head, self.spec, out=self.state)
            return None
        gap = None
        period = max(self.contract.control_period_s, self.scan_period.period or 0.0)
        if self._last_push is not None and stamp - self._last_push > 1.5 * period:
            gap = (f"tb3nav: {stamp - self._last_push:.2f} s between scans (control period {period} s): "
                   "scan history restarted")
            self.history.reset()
            self.prev_cmd[:] = 0.0
        self._last_push = stamp
        hist = self.history.push(beams[None])
        self.state[:] = build_state_v2(hist[0], dist, head, self.prev_cmd, self.spec)
        return gap

    def reset(self) -> None:
        """A zero was sent (start-up, stale input, errors, arrival): the next scan fills every
        history slot and the previous command is zero, as at the start of a training episode."""
        if self.history is not None:
            self.history.reset()
        self.prev_cmd[:] = 0.0
        self._last_push = None
