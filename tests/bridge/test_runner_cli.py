"""`tb3nav run --transport zenoh` as a process: refusals, flags, SIGINT -> zero command."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

from tb3nav.bridge import builders, codec
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import SessionConfig, open_session


def _run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tb3nav", "run", "--transport", "zenoh", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_corrupt_model_refused(tmp_path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx model")
    p = _run("--model", str(bad), "--connect", "tcp/127.0.0.1:9")
    assert p.returncode == 2 and "model refused" in p.stderr and str(bad) in p.stderr


def test_bad_flags_refused(tmp_path, heading_model) -> None:
    p = _run("--model", str(heading_model), "--zenoh-config", str(tmp_path / "missing.json5"))
    assert p.returncode == 2 and "--zenoh-config" in p.stderr
    p = _run("--model", str(heading_model), "--mode", "client", "--listen", "tcp/127.0.0.1:9")
    assert p.returncode == 2 and "client cannot" in p.stderr
    p = _run("--model", str(heading_model), "--goal", "nope")
    assert p.returncode == 2 and "goal" in p.stderr


def test_no_robot_gives_clear_error(heading_model, endpoint) -> None:
    p = _run("--model", str(heading_model), "--connect", endpoint, "--connect-wait", "0.5")
    assert p.returncode == 1 and "cannot open a client session" in p.stderr


def test_sigint_publishes_zero(endpoint, procs, heading_model, wait_until) -> None:
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    node = ZenohNode(hub, "sigint_watcher")
    cmd = node.create_subscription("cmd_vel", codec.TWIST, depth=100)
    status = node.create_subscription("tb3nav/status", codec.STRING, depth=100)
    try:
        rt = procs.start("runtime", "run", "--transport", "zenoh", "--model", str(heading_model), "--connect",
                         endpoint, "--cmd-vel", "twist")
        assert wait_until(lambda: status.received > 0, timeout=30)  # 1 Hz status heartbeat: it is up
        cmd_before = cmd.received
        rt.send_signal(signal.SIGINT)
        assert rt.wait(timeout=10) == 0
        assert wait_until(lambda: cmd.received > cmd_before, timeout=3)
        msgs = [r.msg for r in node.poll(0.2) if r.topic == cmd.topic]
        assert msgs and builders.twist_of(msgs[-1]) == (0.0, 0.0)
        assert "stopping (SIGINT): zero command" in rt.log_path.read_text()
    finally:
        node.close()
        hub.close()
        time.sleep(0)
