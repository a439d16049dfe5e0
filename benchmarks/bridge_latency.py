"""Bridge benchmark: scan -> cmd_vel round trip over loopback Zenoh, and scan+odom throughput.

    tb3nav bench bridge [--n 2000] [--model M] [--json FILE]
    python benchmarks/bridge_latency.py

1. Round trip (ping-pong, one scan in flight): the mock robot's scan publisher (an LDS-01
   scan of stage 1, CDR by rosbags, rmw attachment) -> ``tb3nav run --transport zenoh`` in its
   own process (decode, controller, ONNX policy, safety, TwistStamped) -> cmd_vel back in this
   process (timed when its zenoh callback runs). Baseline in the same run: a raw zenoh echo
   process that sends the same payload bytes straight back (transport + two process hops
   only), timed the same way.
2. Throughput: the mock robot's scan+odom publishers (serialise + attachment + put) as fast as
   possible into a second session over loopback TCP that decodes every sample; baseline: raw
   puts of pre-serialised bytes to a subscriber that only counts.

Target here: p99 <= 2 ms round trip. No heavy imports at module level (``tb3nav bench``
imports this module to build its parser).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=int, default=2000, help="round trips to measure")
    parser.add_argument("--warmup", type=int, default=200, help="round trips before measuring")
    parser.add_argument("--throughput-s", type=float, default=3.0, help="seconds per throughput run")
    parser.add_argument("--model", default=None, help="ONNX policy (default models/stage1.onnx, else a scripted one)")
    parser.add_argument("--json", default=None, metavar="FILE", help="also write the numbers as JSON")
    parser.add_argument("--echo", default=None, help=argparse.SUPPRESS)  # internal: run the echo process


def _pct(xs: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(xs), q)) if xs else float("nan")


def _free_endpoint() -> str:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _echo(endpoint: str) -> int:
    """Baseline process: every sample on bench/ping is put back on bench/pong, unchanged."""
    import threading

    from tb3nav.bridge.session import SessionConfig, open_session

    s = open_session(SessionConfig(mode="client", connect=[endpoint]), wait_s=30)
    pub = s.declare_publisher("bench/pong")
    sub = s.declare_subscriber("bench/ping", lambda smp: pub.put(smp.payload.to_bytes()))
    threading.Event().wait(600)  # killed by the benchmark
    sub.undeclare()
    s.close()
    return 0


def _spawn(argv: list[str]) -> Any:
    import os
    import subprocess

    return subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))


def _stop(p: Any) -> str:
    import signal
    import subprocess

    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
    try:
        _, err = p.communicate(timeout=5)
    except subprocess.TimeoutExpired:
        p.kill()
        _, err = p.communicate()
    return err.decode(errors="replace") if err else ""


def _wait_reply(node: Any, topic: str, timeout: float) -> Any:
    end = time.perf_counter() + timeout
    while True:
        left = end - time.perf_counter()
        if left <= 0:
            return None
        for rec in node.poll(left):
            if rec.topic == topic:
                return rec


def _baseline_round_trip(endpoint: str, hub: Any, payload: bytes, n: int, warmup: int) -> list[float]:
    import threading

    got = threading.Event()
    arrived = [0.0]

    def on_pong(_s: Any) -> None:
        arrived[0] = time.monotonic()  # when the reply reaches this process (callback)
        got.set()

    sub = hub.declare_subscriber("bench/pong", on_pong)
    pub = hub.declare_publisher("bench/ping")
    echo = _spawn([sys.executable, "-m", "tb3nav.benchmarks.bridge_latency", "--echo", endpoint])
    try:
        end = time.monotonic() + 30
        while not got.is_set():  # until the echo process is connected and matched
            if time.monotonic() > end or echo.poll() is not None:
                raise RuntimeError(f"echo process did not answer: {_stop(echo)[-500:]}")
            pub.put(payload)
            got.wait(0.1)
        rtt = []
        for i in range(warmup + n):
            got.clear()
            t0 = time.monotonic()
            pub.put(payload)
            if not got.wait(1.0):
                continue
            if i >= warmup:
                rtt.append(arrived[0] - t0)
        return rtt
    finally:
        _stop(echo)
        sub.undeclare()
        pub.undeclare()


def _tb3nav_round_trip(endpoint: str, hub: Any, model: Path, n: int, warmup: int) -> tuple[list[float], str]:
    from tb3nav.bridge import builders, codec
    from tb3nav.bridge.mock_robot import MockRobot, MockRobotConfig
    from tb3nav.bridge.node import ZenohNode

    node = ZenohNode(hub, "bench_mock_robot")
    robot = MockRobot(node, MockRobotConfig(stage=1))
    cmd = robot.cmd_sub  # the mock robot's own cmd_vel subscription (TwistStamped)
    runtime = _spawn([sys.executable, "-m", "tb3nav", "run", "--transport", "zenoh", "--model", str(model),
                      "--connect", endpoint, "--goal=4.0,4.0", "--no-collision-guard"])
    t_sim = 0.0

    def send_scan() -> float:
        nonlocal t_sim
        t_sim += 0.2
        robot.t = t_sim
        robot.odom_pub.publish(builders.odometry(0.0, 0.0, 0.0, 0.0, 0.0, t_sim))
        scan = robot.make_scan()
        t0 = time.monotonic()
        robot.scan_pub.publish(scan)  # includes the rosbags CDR serialisation
        return t0

    try:
        end = time.monotonic() + 60
        while True:  # until the runtime is up and answering
            if time.monotonic() > end or runtime.poll() is not None:
                raise RuntimeError(f"runtime did not answer: {_stop(runtime)[-800:]}")
            send_scan()
            if _wait_reply(node, cmd.topic, 0.2) is not None:
                break
        rtt = []
        for i in range(warmup + n):
            node.poll(0)  # drop anything stale
            t0 = send_scan()
            rec = _wait_reply(node, cmd.topic, 1.0)
            if rec is not None and i >= warmup:
                rtt.append(rec.recv_monotonic_s - t0)  # cmd_vel reaches this process (callback)
        return rtt, _stop(runtime)
    finally:
        if runtime.poll() is None:
            _stop(runtime)
        node.close()


def _throughput(endpoint: str, hub: Any, seconds: float) -> dict[str, float]:
    """Mock robot scan+odom publishers -> a second session decoding everything."""
    from tb3nav.bridge import builders, codec, wire
    from tb3nav.bridge.mock_robot import MockRobot, MockRobotConfig
    from tb3nav.bridge.node import ZenohNode
    from tb3nav.bridge.session import SessionConfig, open_session

    rx_sess = open_session(SessionConfig(mode="client", connect=[endpoint]))
    rx = ZenohNode(rx_sess, "bench_rx", own_session=True)
    rx.create_subscription("scan", codec.LASER_SCAN, wire.SENSOR_QOS, depth=100_000)
    rx.create_subscription("odom", codec.ODOMETRY, wire.RELIABLE_QOS, depth=100_000)
    tx = ZenohNode(hub, "bench_tx")
    robot = MockRobot(tx, MockRobotConfig(stage=1))
    scan = robot.make_scan()
    odom = builders.odometry(0.1, 0.2, 0.3, 0.15, 0.5, 1.0)
    raw_scan, raw_odom = codec.encode(scan, codec.LASER_SCAN), codec.encode(odom, codec.ODOMETRY)
    time.sleep(0.3)
    out: dict[str, float] = {}
    try:
        # tb3nav path: serialise + attachment + put; receiver: callback + decode
        decoded = 0
        t0 = time.perf_counter()
        sent = 0
        while time.perf_counter() - t0 < seconds:
            for _ in range(50):
                robot.scan_pub.publish(scan)
                robot.odom_pub.publish(odom)
                sent += 2
            decoded += len(rx.poll(0))
        pub_s = time.perf_counter() - t0
        end = time.perf_counter() + 2.0
        while time.perf_counter() < end and decoded < sent * 0.999:
            decoded += len(rx.poll(0.05))
        rx_s = time.perf_counter() - t0
        out["tb3nav_publish_msgs_s"] = sent / pub_s
        out["tb3nav_decoded_msgs_s"] = decoded / rx_s
        out["tb3nav_delivered_fraction"] = decoded / sent
        # baseline: raw puts of the same bytes, receiver only counts
        counter = {"n": 0}

        def count(_s: Any) -> None:
            counter["n"] += 1

        sub = rx_sess.declare_subscriber("bench/raw/**", count)
        p1 = hub.declare_publisher("bench/raw/scan")
        p2 = hub.declare_publisher("bench/raw/odom")
        time.sleep(0.3)
        t0 = time.perf_counter()
        sent = 0
        while time.perf_counter() - t0 < seconds:
            for _ in range(50):
                p1.put(raw_scan)
                p2.put(raw_odom)
                sent += 2
        pub_s = time.perf_counter() - t0
        end = time.perf_counter() + 2.0
        while time.perf_counter() < end and counter["n"] < sent * 0.999:
            time.sleep(0.01)
        out["raw_zenoh_publish_msgs_s"] = sent / pub_s
        out["raw_zenoh_received_msgs_s"] = counter["n"] / (time.perf_counter() - t0)
        sub.undeclare()
        p1.undeclare()
        p2.undeclare()
    finally:
        tx.close()
        rx.close()
    return out


def main(args: argparse.Namespace) -> int:
    if getattr(args, "echo", None):
        return _echo(args.echo)
    import tempfile

    from tb3nav.bridge import codec
    from tb3nav.bridge.session import SessionConfig, open_session

    model = Path(args.model) if args.model else REPO / "models" / "stage1.onnx"
    tmp = None
    if not model.is_file():
        from tb3nav.bridge.scripted_policy import write_heading_policy

        tmp = tempfile.TemporaryDirectory()
        model = write_heading_policy(Path(tmp.name) / "heading.onnx")
        print(f"note: {REPO / 'models' / 'stage1.onnx'} absent; using a scripted heading-follower ONNX model "
              f"(same onnxruntime path and graph size class)")
    endpoint = _free_endpoint()
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    try:
        from tb3nav.bridge import builders
        import numpy as np

        scan_bytes = codec.encode(builders.laserscan(np.ones(360, np.float32), 0.0, 2 * np.pi / 360, 0.12, 3.5,
                                                     1.0, intensities=np.ones(360, np.float32)), codec.LASER_SCAN)
        import gc

        gc.collect()
        gc.freeze()  # as the runner does: no multi-ms full collections inside the timed loops
        base = _baseline_round_trip(endpoint, hub, scan_bytes, args.n, args.warmup)
        ours, runtime_log = _tb3nav_round_trip(endpoint, hub, model, args.n, args.warmup)
        thr = _throughput(endpoint, hub, args.throughput_s)
    finally:
        hub.close()
        if tmp is not None:
            tmp.cleanup()
    runtime_stats = None
    for line in reversed(runtime_log.splitlines()):
        if "tb3nav: stats " in line:
            runtime_stats = json.loads(line.split("tb3nav: stats ", 1)[1])
            break
    res = {
        "model": str(model if tmp is None else "scripted heading follower"),
        "scan_bytes": len(scan_bytes),
        "round_trip_ms": {"tb3nav": {"n": len(ours), "p50": _pct(ours, 50) * 1e3, "p99": _pct(ours, 99) * 1e3,
                                     "max": max(ours) * 1e3 if ours else None},
                          "raw_zenoh_echo": {"n": len(base), "p50": _pct(base, 50) * 1e3, "p99": _pct(base, 99) * 1e3}},
        "runtime_scan_to_cmd_us": (runtime_stats or {}).get("scan_to_cmd_us"),
        "throughput": thr,
    }
    rt, b = res["round_trip_ms"]["tb3nav"], res["round_trip_ms"]["raw_zenoh_echo"]
    print(f"round trip scan -> cmd_vel over loopback zenoh ({len(scan_bytes)} B scan, {rt['n']} samples):")
    print(f"  tb3nav runtime process   p50 {rt['p50']:.3f} ms   p99 {rt['p99']:.3f} ms   (target p99 <= 2 ms: "
          f"{'met' if rt['p99'] <= 2.0 else 'NOT met'})")
    print(f"  raw zenoh echo baseline  p50 {b['p50']:.3f} ms   p99 {b['p99']:.3f} ms")
    print(f"  ratio tb3nav / baseline  p50 {rt['p50'] / b['p50']:.2f}x   p99 {rt['p99'] / b['p99']:.2f}x")
    if res["runtime_scan_to_cmd_us"]:
        s = res["runtime_scan_to_cmd_us"]
        print(f"  inside the runtime (callback -> cmd_vel put): p50 {s['p50']:.0f} us, p99 {s['p99']:.0f} us")
    print("throughput scan+odom (msgs/s):")
    print(f"  tb3nav publish {thr['tb3nav_publish_msgs_s']:.0f}, decoded by receiver {thr['tb3nav_decoded_msgs_s']:.0f} "
          f"({thr['tb3nav_delivered_fraction'] * 100:.1f} % delivered)")
    print(f"  raw zenoh publish {thr['raw_zenoh_publish_msgs_s']:.0f}, received {thr['raw_zenoh_received_msgs_s']:.0f}"
          f"  -> tb3nav/raw publish ratio {thr['tb3nav_publish_msgs_s'] / thr['raw_zenoh_publish_msgs_s']:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
