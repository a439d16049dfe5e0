"""The pieces on their own: `tb3nav mock-robot` and `tb3nav run` started separately with no
flags find each other; run reports which inputs it waits for; SIGINT while connecting exits 0;
/tf and /tf_static from the mock robot (Zenoh) and in the demo's MCAP."""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import textwrap

import pytest

from tb3nav.bridge import codec
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import DEFAULT_ROBOT_LISTEN, SessionConfig, open_session

SHIPPED = os.path.join(os.path.dirname(__file__), "..", "..", "models", "general.onnx")


@pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None,
                    reason="a private network namespace (unshare -n) needs root and util-linux")
def test_mock_robot_and_run_with_no_flags_find_each_other(tmp_path) -> None:
    """Both with their defaults only (mock robot listens on tcp/127.0.0.1:7447, run connects to
    tcp/localhost:7447), in a private network namespace so the fixed port is ours alone."""
    script = tmp_path / "two_terminals.py"
    script.write_text(textwrap.dedent(f"""
        import signal, subprocess, sys, time
        subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
        tb = [sys.executable, "-m", "tb3nav"]
        mock = subprocess.Popen(tb + ["mock-robot"], stdout=open({str(tmp_path / 'mock.out')!r}, "w"),
                                stderr=subprocess.STDOUT)
        run = subprocess.Popen(tb + ["run", {SHIPPED!r}], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True)
        lines = []
        end = time.monotonic() + 120
        for line in run.stderr:  # until run says what it receives
            lines.append(line)
            if "tb3nav: receiving" in line or time.monotonic() > end:
                break
        second = subprocess.run(tb + ["mock-robot"], capture_output=True, text=True, timeout=120)
        print("SECOND_RC", second.returncode, second.stderr)
        run.send_signal(signal.SIGINT)
        _, rest = run.communicate(timeout=30)
        mock.send_signal(signal.SIGINT)
        mock.wait(timeout=30)
        print("".join(lines) + rest)
        print("RUN_RC", run.returncode)
    """))
    r = subprocess.run(["unshare", "-n", sys.executable, str(script)], capture_output=True, text=True, timeout=300)
    out = r.stdout
    assert "RUN_RC 0" in out, out + r.stderr
    assert "connecting to tcp/localhost:7447" in out
    assert "receiving /scan (360 rays, frame base_scan" in out and "/odom (odom -> base_footprint" in out
    assert "stopping (SIGINT): zero command" in out
    assert f"listen ['{DEFAULT_ROBOT_LISTEN}']" in (tmp_path / "mock.out").read_text()
    # a second mock robot finds the port taken and says what to add
    assert "SECOND_RC 1" in out and "--connect tcp/localhost:7447" in out


def test_mock_robot_endpoint_taken_exits_1(endpoint) -> None:
    """A second listener on the same endpoint: a runtime failure (exit 1), naming the endpoint."""
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    try:
        r = subprocess.run([sys.executable, "-m", "tb3nav", "mock-robot", "--listen", endpoint],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 1 and "cannot open a peer session" in r.stderr and endpoint in r.stderr
    finally:
        hub.close()


def test_robot_defaults() -> None:
    from tb3nav.bridge.session import robot_defaults

    assert robot_defaults(SessionConfig()).listen == [DEFAULT_ROBOT_LISTEN]
    assert robot_defaults(SessionConfig()).resolved_mode() == "peer"
    given = SessionConfig(connect=["tcp/localhost:7447"])
    assert robot_defaults(given) == given  # a router to join: no listener added


def test_run_reports_what_it_waits_for(endpoint, procs, wait_until) -> None:
    """Connected to a peer that publishes nothing: 'waiting for /scan and /odom' every 5 s."""
    hub = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    try:
        rt = procs.start("runtime", "run", SHIPPED, "--connect", endpoint)
        assert wait_until(lambda: "tb3nav: waiting for /scan and /odom (nothing for"
                          in rt.log_path.read_text(), timeout=60), rt.log_path.read_text()
        rt.send_signal(signal.SIGINT)
        assert rt.wait(timeout=15) == 0
    finally:
        hub.close()


def test_sigint_while_connecting_exits_0(endpoint, procs, wait_until) -> None:
    """Nothing listens on the endpoint: run retries; Ctrl-C then ends it with exit 0."""
    rt = procs.start("runtime", "run", SHIPPED, "--connect", endpoint, "--connect-wait", "600")
    assert wait_until(lambda: "connecting to " + endpoint in rt.log_path.read_text(), timeout=60)
    rt.send_signal(signal.SIGINT)
    assert rt.wait(timeout=15) == 0
    assert "SIGINT while connecting: no session was open, so no command was sent" in rt.log_path.read_text()


def test_sigint_during_start_up_exits_0() -> None:
    """SIGINT before any handler is installed (during imports / model loading) exits 0 too."""
    code = ("import os, signal, sys\n"
            "signal.signal(signal.SIGINT, signal.default_int_handler)\n"  # a shell's background job ignores it
            "from tb3nav import cli_run\n"
            "orig = cli_run._dispatch\n"
            "def interrupted(args):\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n"
            "    return orig(args)\n"
            "cli_run._dispatch = interrupted\n"
            "from tb3nav.cli import main\n"
            f"sys.exit(main(['run', {SHIPPED!r}, '--transport', 'ros']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "interrupted before the transport started" in r.stderr


def test_mock_robot_publishes_tf_and_tf_static(endpoint, wait_until) -> None:
    """/tf (odom -> base_footprint at the odom pose) and /tf_static (the burger URDF joints)."""
    from tb3nav.bridge.mock_robot import MockRobot, MockRobotConfig

    a = open_session(SessionConfig(mode="peer", listen=[endpoint]))
    b = open_session(SessionConfig(mode="client", connect=[endpoint]))
    robot_node, watcher = ZenohNode(a, "tb3_mock_robot"), ZenohNode(b, "tf_watcher")
    try:
        tf = watcher.create_subscription("/tf", codec.TF_MESSAGE, depth=1000)
        tf_static = watcher.create_subscription("/tf_static", codec.TF_MESSAGE, depth=100)
        odom = watcher.create_subscription("odom", codec.ODOMETRY, depth=1000)
        robot = MockRobot(robot_node, MockRobotConfig(stage=1, start=(0.3, -0.2, 0.5)))
        got: list = []

        def step_and_poll() -> bool:
            for _ in range(10):
                robot.step()
            got.extend(watcher.poll(0.0))
            return tf.received >= 20 and tf_static.received >= 2

        assert wait_until(step_and_poll, timeout=60)
        tfs = [r.msg for r in got if r.topic == tf.topic]
        odoms = {round(r.msg.header.stamp.sec + 1e-9 * r.msg.header.stamp.nanosec, 6): r.msg
                 for r in got if r.topic == odom.topic}
        t = tfs[0].transforms[0]
        assert (t.header.frame_id, t.child_frame_id) == ("odom", "base_footprint")
        assert (t.transform.translation.x, t.transform.translation.y) == pytest.approx((0.3, -0.2), abs=1e-6)
        assert 2 * math.atan2(t.transform.rotation.z, t.transform.rotation.w) == pytest.approx(0.5, abs=1e-6)
        stamp = round(t.header.stamp.sec + 1e-9 * t.header.stamp.nanosec, 6)
        assert stamp in odoms  # published with the odometry of the same instant
        static = [r.msg for r in got if r.topic == tf_static.topic][0].transforms
        chain = {(s.header.frame_id, s.child_frame_id): (s.transform.translation.x, s.transform.translation.y,
                                                         s.transform.translation.z) for s in static}
        assert chain == {("base_footprint", "base_link"): pytest.approx((0.0, 0.0, 0.010)),
                         ("base_link", "base_scan"): pytest.approx((-0.032, 0.0, 0.172))}
    finally:
        watcher.close()
        robot_node.close()
        b.close()
        a.close()
