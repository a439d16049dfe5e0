"""The live view: a WebSocket client speaking the Foxglove WebSocket protocol
connects to `tb3nav demo --view` and receives a LaserScan as ROS 2 CDR."""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from tb3nav.bridge import builders, codec

pytest.importorskip("foxglove")
websockets_sync = pytest.importorskip("websockets.sync.client")

SUBPROTOCOL = "foxglove.sdk.v1"  # foxglove-sdk 0.30 (older servers: foxglove.websocket.v1)
MESSAGE_DATA = 0x01  # binary opcode: u8 op, u32 subscription id, u64 log time (ns), payload


def connect(port: int, timeout: float = 60.0):
    end = time.monotonic() + timeout
    while True:
        try:
            return websockets_sync.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=5)
        except OSError:
            if time.monotonic() > end:
                raise
            time.sleep(0.2)


def receive_one(ws, topic: str, poke=None, timeout: float = 60.0, must: bool = True) -> tuple[dict, bytes | None]:
    """Subscribe to ``topic`` once it is advertised; return (its channel, the first payload).
    ``poke()`` (optional) is called between reads, e.g. to publish."""
    channel = None
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if poke is not None:
            poke()
        try:
            frame = ws.recv(timeout=0.2)
        except TimeoutError:
            continue
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "advertise" and channel is None:
                for ch in msg["channels"]:
                    if ch["topic"] == topic:
                        channel = ch
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": ch["id"]}]}))
        elif channel is not None and frame[0] == MESSAGE_DATA:
            sub_id, _log_time = struct.unpack_from("<IQ", frame, 1)
            assert sub_id == 7
            return channel, bytes(frame[13:])
    if not must:
        return channel, None
    raise AssertionError(f"no message on {topic} within {timeout} s (advertised: {channel is not None})")


def test_live_view_serves_ros2_cdr() -> None:
    from tb3nav.bridge.live_view import LiveView

    view = LiveView(port=0)
    ranges = np.linspace(0.2, 3.0, 360).astype(np.float32)
    cdr = codec.encode(builders.laserscan(ranges, 0.0, 2 * np.pi / 360, 0.12, 3.5, 1.5), codec.LASER_SCAN)
    try:
        view.write("/scan", codec.LASER_SCAN, cdr)  # advertised from the first message on
        with connect(view.port) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            channel, payload = receive_one(ws, "/scan", poke=lambda: view.write("/scan", codec.LASER_SCAN, cdr))
        assert (channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == (
            "cdr", codec.LASER_SCAN, "ros2msg")
        assert "float32[] ranges" in channel["schema"]
        assert payload == cdr
    finally:
        view.close()


def test_demo_view_sends_the_scan(tmp_path, heading_model, free_port) -> None:
    port = free_port()
    demo = subprocess.Popen([sys.executable, "-m", "tb3nav", "demo", "--view", "--view-port", str(port),
                             "--model", str(heading_model), "--goals", "20", "--rate-factor", "1",
                             "--no-record", "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    payload = None
    try:
        with connect(port) as ws:
            _, payload = receive_one(ws, "/scan", must=False)
    finally:
        demo.terminate()
        out, _ = demo.communicate(timeout=30)
    assert payload is not None, out
    scan = codec.decode(payload, codec.LASER_SCAN)
    assert len(scan.ranges) == 360 and scan.header.frame_id == "base_scan"
    assert f"live view on ws://127.0.0.1:{port}" in out


def test_run_view_sends_scan_and_tf(endpoint, procs, heading_model, free_port) -> None:
    """`tb3nav run --view` against the mock robot: the scan it drives on and the robot's /tf."""
    port = free_port()
    procs.start("mock-robot", "mock-robot", "--listen", endpoint)
    rt = procs.start("runtime", "run", str(heading_model), "--connect", endpoint, "--view", "--view-port", str(port))
    with connect(port) as ws:
        _, payload = receive_one(ws, "/scan")
        assert len(codec.decode(payload, codec.LASER_SCAN).ranges) == 360
    with connect(port) as ws:
        _, payload = receive_one(ws, "/tf")
        (t,) = codec.decode(payload, codec.TF_MESSAGE).transforms
        assert (t.header.frame_id, t.child_frame_id) == ("odom", "base_footprint")
    assert f"live view on ws://127.0.0.1:{port}" in rt.log_path.read_text()


def test_run_view_needs_the_zenoh_transport(heading_model) -> None:
    r = subprocess.run([sys.executable, "-m", "tb3nav", "run", str(heading_model), "--transport", "ros", "--view"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "foxglove_bridge" in r.stderr
