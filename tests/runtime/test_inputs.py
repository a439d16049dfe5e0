"""InputMonitor (runtime/inputs.py): the 'waiting for /scan and /odom' lines, pure."""

from __future__ import annotations

from tb3nav.runtime.inputs import InputMonitor


def test_waiting_then_receiving_then_silent() -> None:
    m = InputMonitor(100.0, {"scan": "/tb3_0/scan", "odom": "/tb3_0/odom", "goal_pose": "/tb3_0/goal_pose"})
    assert m.report(101.0) is None  # first report after period_s (5 s)
    assert m.report(105.0) == "tb3nav: waiting for /tb3_0/scan and /tb3_0/odom (nothing for 5 s)"
    m.seen("odom", 106.0, "odom -> base_footprint")
    assert m.report(107.0) is None
    assert m.report(110.0) == "tb3nav: waiting for /tb3_0/scan (nothing for 10 s; received /tb3_0/odom (1))"
    for k in range(11):  # scans at 5 Hz, odom at 20 Hz for 2 s
        m.seen("scan", 110.0 + 0.2 * k, "360 rays, frame base_scan" if k == 0 else None)
    for k in range(1, 41):
        m.seen("odom", 110.0 + 0.05 * k)
    assert m.report(111.0) is None  # both arrived, but not yet settle_s (2 s) of them
    line = m.report(112.0)  # odom: 40 more over the 6 s since its first, 6.7 Hz
    assert line == ("tb3nav: receiving /tb3_0/scan (360 rays, frame base_scan, 5.0 Hz) and /tb3_0/odom "
                    "(odom -> base_footprint, 6.7 Hz); no goal received on /tb3_0/goal_pose yet")
    assert m.report(113.0) is None  # said once
    assert m.report(117.0) == "tb3nav: no /tb3_0/scan for 5 s and /tb3_0/odom for 5 s (zero commands while stale)"


def test_goals_are_counted() -> None:
    m = InputMonitor(0.0)
    m.seen("scan", 0.0)
    m.seen("odom", 0.0)
    m.seen("goal_pose", 1.0)
    assert m.report(3.0).endswith("; 1 goal(s) received on /goal_pose")
    assert m.waiting_for() == []
