"""Message stamps against the node clock: far-off stamps rejected where the clocks agree (pure, no I/O).

One :class:`StampCheck` per input stream (scan, odom): the first message decides whether the
sender's clock agrees with the node clock (|now - stamp| <= ``max_skew_s``); then a stamp that far
in the past or future is rejected, or, where they disagree, stamps are not judged (a note, once).
A new regime is adopted after ``switch_after`` consecutive messages agree on it; ``max_skew_s = 0``
turns the check off. :class:`StreamStamps` is the one place a stream's stamps are judged (not
finite, repeated = frozen, off the clock, backwards or a clock reset); staleness is receive time,
never stamps (docs/runtime.md, "Stamps")."""

from __future__ import annotations

import math
from typing import NamedTuple

# Status event names of stamp rejections (stable strings in the status JSON).
BAD_SCAN = "bad_scan"
BAD_ODOM = "bad_odom"
SCAN_STAMP_BACKWARDS = "scan_stamp_backwards"
ODOM_STAMP_BACKWARDS = "odom_stamp_backwards"
SCAN_STAMP_SKEW = "scan_stamp_skew"
ODOM_STAMP_SKEW = "odom_stamp_skew"
STAMP_EVENTS = {"scan": (BAD_SCAN, SCAN_STAMP_SKEW, SCAN_STAMP_BACKWARDS),
                "odom": (BAD_ODOM, ODOM_STAMP_SKEW, ODOM_STAMP_BACKWARDS)}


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


NEW, REPEAT, REJECT, RESET = "new", "repeat", "reject", "reset"


class StampVerdict(NamedTuple):
    """One stamp judged: ``kind`` NEW | REPEAT (equal to the last accepted: frozen) | REJECT
    (``event``, ``reason``) | RESET (jumped back more than ``clock_reset_s``: accepted as a new
    sequence; ``reason`` says by how much); ``note``: a regime line for the log, or None."""

    kind: str
    event: str = ""
    reason: str = ""
    note: str | None = None


class StreamStamps:
    """One stream's stamps (s), in the order they are judged: finite, repeated, off the node clock
    (:class:`StampCheck`), backwards. :meth:`accept` records the stamp of a message taken as new."""

    def __init__(self, name: str, max_skew_s: float = 0.5, clock_reset_s: float = 1.0) -> None:
        self.name = name
        self.clock = StampCheck(name, max_skew_s)
        self.clock_reset_s = float(clock_reset_s)
        self.last: float | None = None
        self._bad, self._skew, self._back = STAMP_EVENTS[name]

    def judge(self, stamp: float, now: float, repeats_frozen: bool = True) -> StampVerdict:
        """``stamp`` received at ``now``; ``repeats_frozen`` False: an equal stamp is judged as any."""
        if not math.isfinite(stamp):
            return StampVerdict(REJECT, self._bad, f"{self.name} stamp: must be finite, got {stamp}")
        if repeats_frozen and stamp == self.last:
            return StampVerdict(REPEAT)
        checked = self.clock.check(stamp, now)
        if checked.reject:
            return StampVerdict(REJECT, self._skew, checked.reject, checked.note)
        if self.last is not None and stamp < self.last:
            back = self.last - stamp
            if back <= self.clock_reset_s:
                return StampVerdict(REJECT, self._back, f"{self.name} stamp went backwards by {back:.3f} s",
                                    checked.note)
            return StampVerdict(RESET, reason=f"{self.name} stamp jumped back {back:.1f} s", note=checked.note)
        return StampVerdict(NEW, note=checked.note)

    def accept(self, stamp: float) -> None:
        self.last = float(stamp)

    def forget(self) -> None:
        """A clock reset: the next stamp starts a new sequence (the clock regime is kept)."""
        self.last = None
