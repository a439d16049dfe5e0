"""Which inputs have arrived: the runtime's "waiting for /scan and /odom" log lines (pure, no I/O).

One :class:`InputMonitor` per control loop: :meth:`InputMonitor.seen` per scan, odom and goal (a
counter and a time, nothing on the latency path), :meth:`InputMonitor.report` from the heartbeat
timer: a line every ``period_s`` while scan or odom never arrived, once what arrived (rates, the
scan's ray count and frame), and every ``period_s`` while an input that had arrived is silent
(docs/runtime.md, "ROS 2 node"). Steady-clock seconds: a stalled sim clock does not silence it."""

from __future__ import annotations

from dataclasses import dataclass

INPUTS = ("scan", "odom")  # what the controller needs before it can drive


@dataclass
class _Stream:
    topic: str
    count: int = 0
    first_s: float | None = None
    last_s: float | None = None
    detail: str = ""


class InputMonitor:
    """Arrivals of scan, odom and goal_pose, and the lines that report them.

    Args:
        topics: input name (``scan``, ``odom``, ``goal_pose``) -> the topic as subscribed
            (e.g. ``/tb3_0/scan``); names not given keep ``/<name>``.
        period_s: how often a waiting or silent input is reported (s).
        settle_s: what was received is reported once both inputs have arrived for this long (s),
            so the rates are measured over at least this span.
        start_s: when the loop started (steady s).
    """

    def __init__(self, start_s: float, topics: dict[str, str] | None = None, period_s: float = 5.0,
                 settle_s: float = 2.0) -> None:
        names = ("scan", "odom", "goal_pose")
        self.streams = {n: _Stream((topics or {}).get(n, "/" + n)) for n in names}
        self.period_s = float(period_s)
        self.settle_s = float(settle_s)
        self.start_s = float(start_s)
        self._next_s = self.start_s + self.period_s
        self._announced = False

    def set_topic(self, name: str, topic: str) -> None:
        self.streams[name].topic = topic

    def seen(self, name: str, now_s: float, detail: str | None = None) -> None:
        """An input arrived (``detail``: a short description, kept from the first message)."""
        s = self.streams[name]
        s.count += 1
        s.last_s = now_s
        if s.first_s is None:
            s.first_s = now_s
            if detail:
                s.detail = detail

    def waiting_for(self) -> list[str]:
        """Topics of the required inputs (scan, odom) that never arrived."""
        return [self.streams[n].topic for n in INPUTS if self.streams[n].count == 0]

    def report(self, now_s: float) -> str | None:
        """The line to log now, or None (see the module doc)."""
        waiting = self.waiting_for()
        settled = all(self.streams[n].first_s is not None and now_s - self.streams[n].first_s >= self.settle_s
                      for n in INPUTS)
        if not waiting and not self._announced and settled:
            self._announced = True
            self._next_s = now_s + self.period_s
            return self._received_line(now_s)
        if now_s < self._next_s or (not waiting and not self._announced):
            return None
        self._next_s = now_s + self.period_s
        if waiting:
            got = [f"{s.topic} ({s.count})" for n, s in self.streams.items() if s.count and s.topic not in waiting]
            line = f"tb3nav: waiting for {_join(waiting)} (nothing for {now_s - self.start_s:.0f} s"
            return line + (f"; received {', '.join(got)})" if got else ")")
        silent = [f"{s.topic} for {now_s - s.last_s:.0f} s" for n, s in self.streams.items()
                  if n in INPUTS and s.last_s is not None and now_s - s.last_s >= self.period_s]
        return f"tb3nav: no {_join(silent)} (zero commands while stale)" if silent else None

    def _received_line(self, now_s: float) -> str:
        parts = []
        for n in INPUTS:
            s = self.streams[n]
            span = (s.last_s or 0.0) - (s.first_s or 0.0)
            rate = f", {(s.count - 1) / span:.1f} Hz" if s.count > 1 and span > 0 else ""
            parts.append(f"{s.topic} ({s.detail or 'first message'}{rate})")
        g = self.streams["goal_pose"]
        goal = f"{g.count} goal(s) received on {g.topic}" if g.count else f"no goal received on {g.topic} yet"
        return f"tb3nav: receiving {_join(parts)}; {goal}"


def _join(items: list[str]) -> str:
    if len(items) <= 1:
        return "".join(items)
    return ", ".join(items[:-1]) + " and " + items[-1]
