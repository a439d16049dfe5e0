"""Bridge benchmark: scan -> cmd_vel round trip over loopback Zenoh, and scan+odom throughput.

    tb3nav bench bridge [--n 1000] [--rate-hz 20] [--model M] [--json FILE] [--tls]

1. Round trip as a robot sees it: this process publishes odometry and LDS-01 scans at
   ``--rate-hz`` to ``tb3nav run --transport zenoh`` in its own process and times each answering
   cmd_vel; baseline, interleaved: a raw zenoh echo process. 2. Throughput: the mock robot's
   publishers into a decoding session; baseline: raw puts to a counting one. ``--tls``: both over
   TCP and mutual TLS, with ratios. Target: p99 <= 2 ms. Details: docs/results.md, "Module notes"."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from tb3nav.benchmarks import results as results_io

REPO = Path(__file__).resolve().parents[1]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--n", type=int, default=1000, help="round trips to measure (each, tb3nav and baseline)")
    parser.add_argument("--warmup", type=int, default=50, help="round trips before measuring")
    parser.add_argument("--rate-hz", type=float, default=20.0,
                        help="scans per second to each responder (0: back to back, ping-pong)")
    parser.add_argument("--throughput-s", type=float, default=3.0, help="seconds per throughput run")
    parser.add_argument("--model", default=None, help="ONNX policy (default models/stage1.onnx, else a scripted one)")
    results_io.add_json_argument(parser, "bridge")
    parser.add_argument("--tls", action="store_true",
                        help="also measure over tls/ with mutual TLS (fresh certificates) and print TLS / TCP ratios")
    parser.add_argument("--echo", default=None, help=argparse.SUPPRESS)  # internal: run the echo process
    parser.add_argument("--echo-tls", nargs=3, default=None, help=argparse.SUPPRESS)  # internal: CA, cert, key


def _pct(xs: list[float], q: float) -> float:
    import numpy as np

    return float(np.percentile(np.asarray(xs), q)) if xs else float("nan")


def _free_endpoint(proto: str = "tcp") -> str:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"{proto}/127.0.0.1:{s.getsockname()[1]}"


class Link:
    """How this run's sessions meet: the endpoint and, for tls, (CA, cert, key) per side."""

    def __init__(self, endpoint: str, hub_tls: tuple[str, str, str] | None = None,
                 client_tls: tuple[str, str, str] | None = None):
        self.endpoint, self.hub_tls, self.client_tls = endpoint, hub_tls, client_tls
        self.name = endpoint.split("/", 1)[0]

    def hub_config(self) -> Any:
        return _session_config("peer", self.endpoint, self.hub_tls, listen=True)

    def client_config(self) -> Any:
        return _session_config("client", self.endpoint, self.client_tls)

    def client_args(self) -> list[str]:
        """The flags that give a tb3nav CLI process this link's client side."""
        if self.client_tls is None:
            return []
        ca, cert, key = self.client_tls
        return ["--tls-ca", ca, "--tls-cert", cert, "--tls-key", key]


def _session_config(mode: str, endpoint: str, tls: tuple[str, str, str] | None, listen: bool = False) -> Any:
    from tb3nav.bridge.session import SessionConfig

    ca, cert, key = tls or (None, None, None)
    return SessionConfig(mode=mode, listen=[endpoint] if listen else [], connect=[] if listen else [endpoint],
                         tls_ca=ca, tls_cert=cert, tls_key=key)


ECHO_TOPIC, ECHO_OUT = "bench/scan", "bench/cmd_vel"
ECHO_IN = "*/bench/scan/**"  # the rmw key of the topic bench/scan (<domain>/bench/scan/<type>/<hash>)


def _echo(endpoint: str, tls: list[str] | None = None) -> int:
    """Baseline process: every sample on the topic bench/scan is put back on bench/cmd_vel, unchanged
    (from zenoh's receiving thread, as the runtime's direct subscriptions answer)."""
    import threading

    from tb3nav.bridge.zenoh_node import zenoh_handler
    from tb3nav.bridge.session import open_session

    s = open_session(_session_config("client", endpoint, tuple(tls) if tls else None), wait_s=30)
    pub = s.declare_publisher(ECHO_OUT)
    sub = s.declare_subscriber(ECHO_IN, zenoh_handler(lambda smp: pub.put(smp.payload.to_bytes()), direct=True))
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


class _Answers:
    """When this process's zenoh callback saw each reply on a key (time.monotonic, s)."""

    def __init__(self, hub: Any, key: str) -> None:
        import threading

        self.event = threading.Event()
        self.t = 0.0
        self.sub = hub.declare_subscriber(key, self._on)

    def _on(self, _sample: Any) -> None:
        self.t = time.monotonic()
        self.event.set()

    def close(self) -> None:
        self.sub.undeclare()


def _round_trips(link: Link, hub: Any, model: Path, n: int, warmup: int, rate_hz: float
                 ) -> tuple[list[float], list[float], str, int]:
    """(baseline round trips, tb3nav round trips (s), the runtime's log, scan bytes), interleaved
    scan by scan."""
    from tb3nav.bridge import builders, codec, wire
    from tb3nav.bridge.mock_robot import MockRobot, MockRobotConfig
    from tb3nav.bridge.zenoh_node import ZenohNode

    node = ZenohNode(hub, "bench_robot")
    robot = MockRobot(node, MockRobotConfig(stage=1))
    echo_pub = node.create_publisher(ECHO_TOPIC, codec.LASER_SCAN, wire.SENSOR_QOS)  # the same publisher path
    ours = _Answers(hub, wire.topic_key(node.flavour, node.domain_id, robot.cmd_sub.topic, robot.cmd_sub.typename))
    base = _Answers(hub, ECHO_OUT)
    runtime = _spawn([sys.executable, "-m", "tb3nav", "run", "--transport", "zenoh", "--model", str(model),
                      "--connect", link.endpoint, *link.client_args(), "--goal=4.0,4.0", "--no-collision-guard"])
    echo = _spawn([sys.executable, "-m", "tb3nav.benchmarks.bridge_latency", "--echo", link.endpoint]
                  + (["--echo-tls", *link.client_tls] if link.client_tls else []))
    t_sim = 0.0

    def trip(pub: Any, answers: _Answers, timeout: float = 1.0) -> float | None:
        nonlocal t_sim
        t_sim += 0.2  # the contract's control period: every scan is acted on
        robot.t = t_sim
        robot.odom_pub.publish(builders.odometry(0.0, 0.0, 0.0, 0.0, 0.0, t_sim))
        scan = robot.make_scan()
        answers.event.clear()
        t0 = time.monotonic()
        pub.publish(scan)  # rosbags CDR serialisation + attachment + put
        return answers.t - t0 if answers.event.wait(timeout) else None

    try:
        end = time.monotonic() + 60
        for who, pub, ans, proc in (("runtime", robot.scan_pub, ours, runtime), ("echo", echo_pub, base, echo)):
            while trip(pub, ans, 0.2) is None:  # until the process is up and answering
                if time.monotonic() > end or proc.poll() is not None:
                    raise RuntimeError(f"{who} process did not answer: {_stop(proc)[-800:]}")
        period = 1.0 / rate_hz if rate_hz > 0 else 0.0
        rtt_ours: list[float] = []
        rtt_base: list[float] = []
        next_t = time.monotonic()
        for i in range(warmup + n):
            for pub, ans, out in ((robot.scan_pub, ours, rtt_ours), (echo_pub, base, rtt_base)):
                if period:  # each responder gets a scan every `period` s; the two alternate
                    next_t += period / 2
                    time.sleep(max(0.0, next_t - time.monotonic()))
                dt = trip(pub, ans)
                if dt is not None and i >= warmup:
                    out.append(dt)
        return rtt_base, rtt_ours, _stop(runtime), len(codec.encode(robot.make_scan(), codec.LASER_SCAN))
    finally:
        for p in (runtime, echo):
            if p.poll() is None:
                _stop(p)
        ours.close()
        base.close()
        node.close()


def _throughput(link: Link, hub: Any, seconds: float) -> dict[str, float]:
    """Mock robot scan+odom publishers -> a second session decoding everything."""
    from tb3nav.bridge import builders, codec, wire
    from tb3nav.bridge.mock_robot import MockRobot, MockRobotConfig
    from tb3nav.bridge.zenoh_node import ZenohNode
    from tb3nav.bridge.session import open_session

    rx_sess = open_session(link.client_config())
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


def _measure(link: Link, model: Path, args: argparse.Namespace) -> dict[str, Any]:
    """Round trips (raw echo baseline, tb3nav runtime; raw samples in s) and throughput over one link."""
    from tb3nav.bridge.session import open_session

    hub = open_session(link.hub_config())
    try:
        base, ours, runtime_log, scan_bytes = _round_trips(link, hub, model, args.n, args.warmup, args.rate_hz)
        thr = _throughput(link, hub, args.throughput_s)
    finally:
        hub.close()
    runtime_stats = None
    for line in reversed(runtime_log.splitlines()):
        if "tb3nav: stats " in line:
            runtime_stats = json.loads(line.split("tb3nav: stats ", 1)[1])
            break
    return {"transport": link.name, "base": base, "ours": ours, "throughput": thr, "scan_bytes": scan_bytes,
            "scan_to_cmd_us": (runtime_stats or {}).get("scan_to_cmd_us")}


def _summarise(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One transport's runs pooled: percentiles over all round trips, mean throughput."""
    base = [x for p in parts for x in p["base"]]
    ours = [x for p in parts for x in p["ours"]]
    thr = {k: sum(p["throughput"][k] for p in parts) / len(parts) for k in parts[0]["throughput"]}
    return {
        "transport": parts[0]["transport"], "runs": len(parts),
        "round_trip_ms": {"tb3nav": {"n": len(ours), "p50": _pct(ours, 50) * 1e3, "p99": _pct(ours, 99) * 1e3,
                                     "max": max(ours) * 1e3 if ours else None},
                          "raw_zenoh_echo": {"n": len(base), "p50": _pct(base, 50) * 1e3, "p99": _pct(base, 99) * 1e3}},
        "runtime_scan_to_cmd_us": parts[-1]["scan_to_cmd_us"],
        "throughput": thr,
    }


def _report(res: dict[str, Any], scan_len: int, rate_hz: float) -> None:
    rt, b, thr = res["round_trip_ms"]["tb3nav"], res["round_trip_ms"]["raw_zenoh_echo"], res["throughput"]
    runs = f", {res['runs']} runs pooled" if res["runs"] > 1 else ""
    pace = f"scans at {rate_hz:g} Hz" if rate_hz > 0 else "back to back"
    print(f"round trip scan -> cmd_vel over loopback zenoh {res['transport']}, timed by the robot process "
          f"({scan_len} B scan, {pace}, {rt['n']} samples{runs}):")
    print(f"  tb3nav runtime process   p50 {rt['p50']:.3f} ms   p99 {rt['p99']:.3f} ms   (target p99 <= 2 ms: "
          f"{'met' if rt['p99'] <= 2.0 else 'NOT met'})")
    print(f"  raw zenoh echo baseline  p50 {b['p50']:.3f} ms   p99 {b['p99']:.3f} ms   (interleaved, same pace)")
    print(f"  ratio tb3nav / baseline  p50 {rt['p50'] / b['p50']:.2f}x   p99 {rt['p99'] / b['p99']:.2f}x")
    if res["runtime_scan_to_cmd_us"]:
        s = res["runtime_scan_to_cmd_us"]
        print(f"  inside the runtime (callback -> cmd_vel put): p50 {s['p50']:.0f} us, p99 {s['p99']:.0f} us")
    print(f"throughput scan+odom over {res['transport']} (msgs/s{', mean of runs' if runs else ''}):")
    print(f"  tb3nav publish {thr['tb3nav_publish_msgs_s']:.0f}, decoded by receiver {thr['tb3nav_decoded_msgs_s']:.0f} "
          f"({thr['tb3nav_delivered_fraction'] * 100:.1f} % delivered)")
    print(f"  raw zenoh publish {thr['raw_zenoh_publish_msgs_s']:.0f}, received {thr['raw_zenoh_received_msgs_s']:.0f}"
          f"  -> tb3nav/raw publish ratio {thr['tb3nav_publish_msgs_s'] / thr['raw_zenoh_publish_msgs_s']:.2f}")


def _tls_ratios(tcp: dict[str, Any], tls: dict[str, Any]) -> dict[str, float]:
    out = {}
    for who in ("raw_zenoh_echo", "tb3nav"):
        for q in ("p50", "p99"):
            out[f"{who}_{q}"] = tls["round_trip_ms"][who][q] / tcp["round_trip_ms"][who][q]
    for k in ("tb3nav_publish_msgs_s", "tb3nav_decoded_msgs_s", "raw_zenoh_publish_msgs_s"):
        out[k] = tls["throughput"][k] / tcp["throughput"][k]
    return out


def main(args: argparse.Namespace) -> int:
    if getattr(args, "echo", None):
        return _echo(args.echo, getattr(args, "echo_tls", None))
    import tempfile

    model = Path(args.model) if args.model else REPO / "models" / "stage1.onnx"
    tmp = tempfile.TemporaryDirectory()
    if not model.is_file():
        from tb3nav.bridge.scripted_policy import write_heading_policy

        model = write_heading_policy(Path(tmp.name) / "heading.onnx")
        print(f"note: {REPO / 'models' / 'stage1.onnx'} absent; using a scripted heading-follower ONNX model "
              f"(same onnxruntime path and graph size class)")
    links = [Link(_free_endpoint("tcp"))]
    if args.tls:
        from tb3nav.bridge import security

        certs = security.make_certs(Path(tmp.name) / "pki")
        ids = certs.identities
        files = lambda n: (str(certs.ca_cert), str(ids[n].cert), str(ids[n].key))  # noqa: E731
        tls = Link(_free_endpoint("tls"), hub_tls=files("robot"), client_tls=files("planner"))
        links = [links[0], tls, tls, links[0]]  # ABBA order: load drift on a shared machine cancels out
    try:
        import gc

        gc.collect()
        gc.freeze()  # as the runner does: no multi-ms full collections inside the timed loops
        parts = [_measure(link, model, args) for link in links]
    finally:
        tmp.cleanup()
    runs = [_summarise([p for p in parts if p["transport"] == t]) for t in dict.fromkeys(p["transport"] for p in parts)]
    scan_bytes = parts[0]["scan_bytes"]
    res: dict[str, Any] = {"model": str(model) if args.model or (REPO / "models" / "stage1.onnx").is_file()
                           else "scripted heading follower", "scan_bytes": scan_bytes,
                           "rate_hz": args.rate_hz, **runs[0]}
    for r in runs:
        _report(r, scan_bytes, args.rate_hz)
    if len(runs) > 1:
        res["tls"] = runs[1]
        ratio = res["tls_over_tcp"] = _tls_ratios(runs[0], runs[1])
        print("TLS (mutual, EC P-256) / TCP, same run (order tcp, tls, tls, tcp):")
        print(f"  round trip raw echo   p50 {ratio['raw_zenoh_echo_p50']:.2f}x   p99 {ratio['raw_zenoh_echo_p99']:.2f}x")
        print(f"  round trip tb3nav     p50 {ratio['tb3nav_p50']:.2f}x   p99 {ratio['tb3nav_p99']:.2f}x   "
              f"({runs[1]['round_trip_ms']['tb3nav']['p50'] - runs[0]['round_trip_ms']['tb3nav']['p50']:+.3f} ms p50)")
        print(f"  throughput            tb3nav publish {ratio['tb3nav_publish_msgs_s']:.2f}x, decoded "
              f"{ratio['tb3nav_decoded_msgs_s']:.2f}x, raw publish {ratio['raw_zenoh_publish_msgs_s']:.2f}x")
    results_io.save("bridge", res, args.json)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
