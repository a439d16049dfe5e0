"""Fixtures for bridge tests: real zenoh sessions on 127.0.0.1, multicast scouting off."""

from __future__ import annotations

import json
import socket
import threading
import time
from typing import Callable, Iterator

import pytest

pytest.importorskip("zenoh")
pytest.importorskip("rosbags")

from tb3nav.bridge import builders, codec  # noqa: E402
from tb3nav.bridge.zenoh_node import ZenohNode  # noqa: E402
from tb3nav.bridge.session import SessionConfig, open_session  # noqa: E402


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(pred: Callable[[], bool], timeout: float = 30.0, period: float = 0.01) -> bool:
    """Poll ``pred`` until it holds (True) or ``timeout`` s pass (False). A passing test returns
    as soon as the event happens, so the generous default only matters on a stalled machine."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(period)
    return pred()


@pytest.fixture(name="wait_until", scope="session")
def wait_until_fixture() -> Callable[..., bool]:
    return wait_until


@pytest.fixture(name="free_port", scope="session")
def free_port_fixture() -> Callable[[], int]:
    return free_port


@pytest.fixture
def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def session_pair(endpoint: str) -> Iterator[tuple[object, object]]:
    """(listening peer, client connected to it)."""
    a = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    b = open_session(SessionConfig(mode="client", connect=[endpoint]))
    try:
        yield a, b
    finally:
        b.close()
        a.close()


@pytest.fixture(scope="session")
def heading_model(tmp_path_factory):
    """A scripted heading-follower ONNX model (real OnnxPolicy / onnxruntime path)."""
    pytest.importorskip("onnx")
    from tb3nav.bridge.scripted_policy import write_heading_policy

    return write_heading_policy(tmp_path_factory.mktemp("model") / "heading.onnx")


class Procs:
    """Child processes of a test (tb3nav CLI), killed at teardown; logs in tmp_path."""

    def __init__(self, folder) -> None:
        self.folder = folder
        self.procs: list = []

    def start(self, name: str, *args: str):
        import os
        import subprocess
        import sys

        log = open(self.folder / f"{name}.log", "wb")
        p = subprocess.Popen([sys.executable, "-m", "tb3nav", *args], stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        p.log_path = self.folder / f"{name}.log"  # type: ignore[attr-defined]
        self.procs.append((p, log))
        return p

    def stop(self, p, sig=None, timeout: float = 5.0) -> int:
        import signal as _signal

        if p.poll() is None:
            p.send_signal(sig or _signal.SIGTERM)
        try:
            return p.wait(timeout=timeout)
        except Exception:
            p.kill()
            return p.wait()

    def close(self) -> None:
        for p, log in self.procs:
            if p.poll() is None:
                p.kill()
                p.wait()
            log.close()


@pytest.fixture
def procs(tmp_path) -> Iterator[Procs]:
    pr = Procs(tmp_path)
    try:
        yield pr
    finally:
        pr.close()


def runtime_stats(log_text: str) -> dict:
    """The JSON stats line the zenoh runner logs at exit."""
    import json

    for line in reversed(log_text.splitlines()):
        if "tb3nav: stats " in line:
            return json.loads(line.split("tb3nav: stats ", 1)[1])
    raise AssertionError(f"no stats line in the runtime log:\n{log_text[-2000:]}")


@pytest.fixture(name="runtime_stats")
def runtime_stats_fixture():
    return runtime_stats


class Watcher:
    """Collects, in a thread: cmd_vel (monotonic receive time, v, w), the runtime's statuses (t, state,
    rule; and whole, in ``status_log`` as (t, dict)), the mock robot's events (t, event dict) and
    collision count, and its last status (``mock_status``: sim time, pose, ...)."""

    def __init__(self, node: ZenohNode) -> None:
        self.cmd = node.create_subscription("cmd_vel", codec.TWIST_STAMPED, depth=1000)
        self.status = node.create_subscription("tb3nav/status", codec.STRING, depth=1000)
        self.mock = node.create_subscription("mock_robot/status", codec.STRING, depth=1000)
        self.node = node
        self.cmds: list[tuple[float, float, float]] = []
        self.states: list[tuple[float, str, str]] = []
        self.events: list[tuple[float, dict]] = []
        self.status_log: list[tuple[float, dict]] = []
        self.mock_status: dict = {}
        self.collisions = 0
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            for r in self.node.poll(0.05):
                if r.topic == self.cmd.topic:
                    v, w = builders.twist_of(r.msg)
                    self.cmds.append((r.recv_monotonic_s, v, w))
                elif r.topic == self.status.topic:
                    d = json.loads(r.msg.data)
                    self.states.append((r.recv_monotonic_s, d["state"], d.get("rule", "")))
                    self.status_log.append((r.recv_monotonic_s, d))
                elif r.topic == self.mock.topic:
                    d = json.loads(r.msg.data)
                    self.mock_status = d
                    self.collisions = max(self.collisions, int(d["collisions"]))
                    self.events += [(r.recv_monotonic_s, e) for e in d.get("events", [])]

    def driving_since(self, t0: float) -> bool:
        return any(t >= t0 and v > 0 for t, v, _ in self.cmds)

    def first_zero_after(self, t0: float) -> float | None:
        return next((t for t, v, w in self.cmds if t >= t0 and v == 0.0 and w == 0.0), None)

    def fault_time(self) -> float | None:
        return next((t for t, e in self.events if e["type"] == "fault"), None)

    def close(self) -> None:
        self._stop.set()
        self._t.join(2)
