"""Faults over real zenoh on 127.0.0.1 with the real CLI processes.

- the mock robot is killed mid-run: the runtime publishes zeros within the stale timeout and
  drives again when a new mock robot appears;
- the zenoh peer the runtime is connected to goes away and comes back (reconnect);
- garbage and truncated payloads flood `scan`: the runtime keeps running, counts them, and
  answers the next good scan; SIGTERM gives a final zero command.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tb3nav.bridge import builders, codec, wire
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import SessionConfig, open_session
from tb3nav.runtime.safety import SafetyConfig
from tests.bridge.conftest import Watcher

STALE_S = SafetyConfig().stale_timeout_s
WATCHDOG_S = 0.1  # the runner's default 10 Hz watchdog
SLACK_S = 0.6     # process scheduling on a loaded 2-core machine


def test_mock_robot_killed_then_replaced(endpoint, procs, heading_model, wait_until) -> None:
    """Hub topology: the test listens, mock robot and runtime connect as clients."""
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    node = ZenohNode(hub, "fault_watcher")
    watch = Watcher(node)
    try:
        runtime = procs.start("runtime", "run", "--transport", "zenoh", "--model", str(heading_model),
                              "--connect", endpoint, "--goal=1.5,1.5")
        mock1 = procs.start("mock1", "mock-robot", "--stage", "1", "--connect", endpoint, "--mode", "client")
        assert wait_until(lambda: watch.driving_since(0.0), timeout=30), mock1.log_path.read_text()
        time.sleep(1.5)  # > clock_reset_s of sim time, so the next robot's clock restart is accepted
        t_kill = time.monotonic()
        mock1.kill()
        mock1.wait()
        assert wait_until(lambda: watch.first_zero_after(t_kill) is not None, timeout=5)
        delay = watch.first_zero_after(t_kill) - t_kill
        assert delay <= STALE_S + 2 * WATCHDOG_S + SLACK_S, f"first zero {delay:.3f} s after the kill"
        bound = t_kill + STALE_S + 2 * WATCHDOG_S + SLACK_S

        def late() -> list:
            return [(v, w) for t, v, w in watch.cmds if t > bound]
        # the watchdog keeps sending zeros: wait for several commands after the bound (an event,
        # not a fixed sleep: under load the window after a sleep could hold none)
        assert wait_until(lambda: len(late()) >= 3, timeout=10), "no commands after the stale bound"
        assert all(v == 0.0 and w == 0.0 for v, w in late())
        assert any(s == "stale" for t, s, _ in watch.states if t > t_kill)
        t_new = time.monotonic()
        procs.start("mock2", "mock-robot", "--stage", "1", "--connect", endpoint, "--mode", "client", "--seed", "1")
        assert wait_until(lambda: watch.driving_since(t_new), timeout=30), "runtime did not resume"
        assert runtime.poll() is None
    finally:
        watch.close()
        node.close()
        hub.close()


def test_peer_goes_away_and_comes_back(endpoint, procs, heading_model, wait_until) -> None:
    """The runtime (peer) connects to a listening mock robot; the watcher connects to the runtime."""
    runtime_ep = f"tcp/127.0.0.1:{_port()}"
    mock = procs.start("mock1", "mock-robot", "--stage", "1", "--listen", endpoint)
    runtime = procs.start("runtime", "run", "--transport", "zenoh", "--model", str(heading_model), "--mode", "peer",
                          "--connect", endpoint, "--listen", runtime_ep, "--goal=-1.5,1.5")
    sess = open_session(SessionConfig(mode="client", connect=[runtime_ep]), wait_s=30)
    node = ZenohNode(sess, "peer_watcher")
    watch = Watcher(node)
    try:
        assert wait_until(lambda: watch.driving_since(0.0), timeout=30)
        time.sleep(1.5)
        t_gone = time.monotonic()
        procs.stop(mock)
        assert wait_until(lambda: watch.first_zero_after(t_gone) is not None, timeout=5)
        assert watch.first_zero_after(t_gone) - t_gone <= STALE_S + 2 * WATCHDOG_S + SLACK_S
        t_back = time.monotonic()
        procs.start("mock2", "mock-robot", "--stage", "1", "--listen", endpoint, "--seed", "2")
        assert wait_until(lambda: watch.driving_since(t_back), timeout=30), "no reconnect"
        assert runtime.poll() is None
    finally:
        watch.close()
        node.close()


def _port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_garbage_flood_on_scan(endpoint, procs, heading_model, wait_until, runtime_stats) -> None:
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    robot = ZenohNode(hub, "fake_robot")
    scan_pub = robot.create_publisher("scan", codec.LASER_SCAN, wire.SENSOR_QOS)
    odom_pub = robot.create_publisher("odom", codec.ODOMETRY)
    watch = Watcher(robot)
    stop = threading.Event()
    clock = {"t": 100.0}

    def odom_loop() -> None:
        while not stop.is_set():
            clock["t"] += 0.05
            odom_pub.publish(builders.odometry(0.0, 0.0, 0.0, 0.0, 0.0, clock["t"]))
            time.sleep(0.05)

    threading.Thread(target=odom_loop, daemon=True).start()
    rng = np.random.default_rng(0)

    def good_scan():
        r = np.full(360, 2.5, np.float32) + rng.normal(0.0, 0.005, 360).astype(np.float32)  # a lidar's noise
        return builders.laserscan(r, 0.0, 2 * np.pi / 360, 0.12, 3.5, clock["t"], scan_time=0.2)

    try:
        runtime = procs.start("runtime", "run", "--transport", "zenoh", "--model", str(heading_model),
                              "--connect", endpoint, "--goal=2.0,1.0")
        t0 = time.monotonic()
        assert wait_until(lambda: (scan_pub.publish(good_scan()) and False) or watch.driving_since(t0), timeout=30,
                          period=0.2)
        good = codec.encode(good_scan(), codec.LASER_SCAN)
        att = lambda: wire.pack_attachment(1, time.time_ns(), bytes(16))  # noqa: E731
        flood_end = time.monotonic() + 2.0
        n = 0
        while time.monotonic() < flood_end:
            hub.put(scan_pub.key, rng.bytes(int(rng.integers(0, 4000))), attachment=att())   # garbage CDR
            hub.put(scan_pub.key, good[: int(rng.integers(1, len(good)))], attachment=att())  # truncated
            hub.put(scan_pub.key, good)                                                      # no attachment
            hub.put(scan_pub.key, good, attachment=rng.bytes(int(rng.integers(0, 33))))     # short attachment
            n += 4
            if n % 200 == 0:
                hub.put(scan_pub.key, b"\x00\x01\x00\x00" + bytes(2 << 20), attachment=att())  # 2 MB
            # a decodable scan whose ranges disagree with its angles (the controller rejects it)
            bad = good_scan()
            bad.ranges = bad.ranges[:100]
            scan_pub.publish(bad)
            time.sleep(0.002)
        assert runtime.poll() is None
        t1 = time.monotonic()
        assert wait_until(lambda: (scan_pub.publish(good_scan()) and False) or watch.driving_since(t1), timeout=5,
                          period=0.2), "no answer to a good scan after the flood"
        t_term = time.monotonic()
        assert procs.stop(runtime) == 0
        assert wait_until(lambda: watch.first_zero_after(t_term) is not None, timeout=3), "no final zero"
        stats = runtime_stats(runtime.log_path.read_text())
        dropped = stats["subscriptions"]["/scan"]["dropped"]
        # attachment and size checks run in zenoh's callback: one count per sample sent. Bad CDR is
        # found when the consumer decodes, and the latest-wins queue replaces most garbage before
        # that, so how many are decoded depends on how much CPU the consumer gets: only > 0 here.
        sent = stats["subscriptions"]["/scan"]
        assert dropped.get("missing_attachment", 0) > 100 and dropped.get("bad_attachment", 0) > 100
        assert dropped.get("bad_cdr", 0) > 0 and dropped.get("too_large", 0) >= 1, sent
        assert "scan rejected" in runtime.log_path.read_text()
    finally:
        stop.set()
        watch.close()
        robot.close()
        hub.close()
