"""Message stamps against the node clock: far-off stamps rejected where the clocks agree (pure, no I/O).

One :class:`StampCheck` per input stream (scan, odom). The first message decides whether the
sender's clock agrees with the node clock (|now - stamp| <= ``max_skew_s``):

- **clocks agree** (NTP-synced robot and laptop, or ``use_sim_time`` with /clock): a stamp more
  than ``max_skew_s`` in the past (a delayed or replayed message) or in the future is rejected:
  the caller sends a zero command and logs the reason.
- **clocks disagree** (sim-time stamps on a wall-clock node, an unsynced robot): stamps cannot
  be judged against the clock, and a note says so once.

Staleness is never judged from stamps: it is the receive time on the runtime's clock (the safety
rules, :mod:`tb3nav.runtime.rules.stale`); a stamp that is not newer than the last is a frozen
input (:mod:`tb3nav.runtime.rules.frozen`).

A change of regime is accepted only after ``switch_after`` consecutive messages agree on it
(a clock that was changed on purpose, or NTP stepping), so one far-off stamp is rejected,
never adopted. ``max_skew_s = 0`` turns the check off (receive time always).
"""

from __future__ import annotations

from typing import NamedTuple


class StampResult(NamedTuple):
    """reject: reason or None; note: a one-off line for the log (regime decided or changed) or None."""

    reject: str | None
    note: str | None


class StampCheck:
    """Stamps of one stream (``name``: "scan", "odom") against the node clock (s)."""

    def __init__(self, name: str, max_skew_s: float = 0.5, switch_after: int = 10) -> None:
        self.name = name
        self.max_skew_s = float(max_skew_s)
        self.switch_after = int(switch_after)
        self.agree: bool | None = None
        self._streak = 0

    def reset(self) -> None:
        self.agree, self._streak = None, 0

    def check(self, stamp: float, now: float) -> StampResult:
        if self.max_skew_s <= 0.0:
            return StampResult(None, None)
        offset = now - stamp
        agrees = abs(offset) <= self.max_skew_s
        if self.agree is None:
            self.agree = agrees
            return StampResult(None, self._regime(offset))
        if agrees == self.agree:
            self._streak = 0
            return StampResult(None, None)
        self._streak += 1
        if self._streak >= self.switch_after:
            self.agree, self._streak = agrees, 0
            return StampResult(None, "clock change: " + self._regime(offset))
        if not self.agree:  # one stamp that happens to agree: keep using receive times
            return StampResult(None, None)
        where = "in the past of" if offset > 0 else "in the future of"
        return StampResult(f"{self.name} stamp {abs(offset):.3f} s {where} the node clock (max "
                                f"{self.max_skew_s:g} s: delayed, replayed or mis-stamped)", None)

    def _regime(self, offset: float) -> str:
        if abs(offset) <= self.max_skew_s:
            return (f"tb3nav: {self.name} stamps agree with the node clock (offset {offset:+.3f} s): "
                    f"stamps off by more than {self.max_skew_s:g} s are rejected")
        return (f"tb3nav: {self.name} stamps are {offset:+.1f} s off the node clock: not judged against it "
                f"(sync the clocks, or use_sim_time with /clock, to judge stamps)")
