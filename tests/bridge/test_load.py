"""Load: scans at 100 Hz (20x the LDS-01 rate) for 30 s into the zenoh runtime process.

Checks: the runtime's memory stays bounded; every good scan is either answered or replaced
by a newer one (latest-wins), none is lost on the way; the runtime's own scan -> cmd_vel
latency and the observed round trip are printed (not asserted: this is not a benchmark).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tb3nav.bridge import builders, codec, wire
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import SessionConfig, open_session

psutil = pytest.importorskip("psutil")

RATE_HZ = 100.0
DURATION_S = 30.0
RSS_GROWTH_LIMIT_MB = 25.0


@pytest.mark.slow
def test_scans_at_100hz_for_30s(endpoint, procs, heading_model, wait_until, runtime_stats) -> None:
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    robot = ZenohNode(hub, "load_robot")
    scan_pub = robot.create_publisher("scan", codec.LASER_SCAN, wire.SENSOR_QOS)
    odom_pub = robot.create_publisher("odom", codec.ODOMETRY)
    cmd = robot.create_subscription("cmd_vel", codec.TWIST_STAMPED, depth=100_000)
    rng = np.random.default_rng(1)
    ranges = rng.uniform(0.5, 3.5, 360).astype(np.float32)
    ranges[::5] = 0.0
    replies: list[float] = []
    stop = threading.Event()

    def collect() -> None:
        while not stop.is_set():
            replies.extend(r.recv_monotonic_s for r in robot.poll(0.05) if r.topic == cmd.topic)

    collector = threading.Thread(target=collect, daemon=True)
    collector.start()
    try:
        # goal far away, robot held still: every processed scan yields a (driving) command
        runtime = procs.start("runtime", "run", "--transport", "zenoh", "--model", str(heading_model),
                              "--connect", endpoint, "--goal=4.0,4.0", "--no-collision-guard")
        proc = psutil.Process(runtime.pid)
        t_stamp = 0.0

        def publish_pair() -> float:
            nonlocal t_stamp
            # stamps one control period (0.2 s) apart, sent at RATE_HZ: every scan is one the
            # policy acts on (scans stamped faster than the contract's period are decimated)
            t_stamp += 0.2
            odom_pub.publish(builders.odometry(0.0, 0.0, 0.0, 0.0, 0.0, t_stamp))
            t = time.monotonic()
            scan_pub.publish(builders.laserscan(ranges, 0.0, 2 * np.pi / 360, 0.12, 3.5, t_stamp, scan_time=0.2))
            return t

        assert wait_until(lambda: (publish_pair() and False) or bool(replies), timeout=30, period=0.05)
        time.sleep(0.5)
        n_before, r_before = scan_pub.published, len(replies)
        sent: list[float] = []
        rss: list[tuple[float, float]] = []
        t0 = time.monotonic()
        next_t = t0
        next_rss = t0
        while (now := time.monotonic()) < t0 + DURATION_S:
            if now >= next_rss:
                rss.append((now - t0, proc.memory_info().rss / 2**20))
                next_rss += 1.0
            sent.append(publish_pair())
            next_t += 1.0 / RATE_HZ
            time.sleep(max(0.0, next_t - time.monotonic()))
        time.sleep(0.5)
        n_scans = scan_pub.published - n_before
        assert runtime.poll() is None
        assert procs.stop(runtime) == 0
        stats = runtime_stats(runtime.log_path.read_text())
        s = stats["subscriptions"]["/scan"]
        # nothing lost on the way; every received scan answered or replaced by a newer one
        assert s["lost"] == 0 and not s["dropped"], s
        assert s["received"] >= n_scans  # every scan of the window (and the warm-up's after matching)
        assert stats["commands_sent"] + s["overflow"] >= s["received"] - 2, (stats, s)
        # bounded memory: RSS after warm-up does not grow
        base = np.median([m for t, m in rss if 3 <= t <= 6])
        peak = max(m for t, m in rss if t > 6)
        print(f"\nload: {n_scans} scans in {DURATION_S:.0f} s ({n_scans / DURATION_S:.1f} Hz), "
              f"replies {len(replies) - r_before}, overflow (latest-wins) {s['overflow']}, "
              f"RSS {base:.1f} -> peak {peak:.1f} MB, runtime scan->cmd_vel {stats.get('scan_to_cmd_us')} us")
        assert peak - base <= RSS_GROWTH_LIMIT_MB, rss
        # observed round trip (scan put -> next cmd_vel), in order; printed only
        rt = []
        j = 0
        for t in sent:
            while j < len(replies) and replies[j] < t:
                j += 1
            if j < len(replies):
                rt.append(replies[j] - t)
        if rt:
            print(f"load: round trip p50 {np.percentile(rt, 50) * 1e3:.2f} ms, p99 {np.percentile(rt, 99) * 1e3:.2f} ms")
    finally:
        stop.set()
        collector.join(2)
        robot.close()
        hub.close()
