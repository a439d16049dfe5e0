"""Who may drive the robot: zenoh mutual TLS + access control over loopback, fresh certificates.

Topology (as documented in the README, "Secure it"): a zenoh router with ``router.json5`` (here
in the test process, on the robot rmw_zenohd), ``tb3nav mock-robot`` with ``robot.json5``,
``tb3nav run`` with ``planner.json5`` (a peer that also listens, so a peer can reach it
directly), operators as clients of the router. Certificates come from
:func:`tb3nav.bridge.security.make_certs` in a temporary directory per test session.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("cryptography")

from tb3nav.bridge import acl, builders, codec, security, wire  # noqa: E402
from tb3nav.bridge.zenoh_node import ZenohNode  # noqa: E402
from tb3nav.bridge.session import SessionConfig, build_zenoh_config, open_session  # noqa: E402

GOAL = (0.8, 0.6)


@pytest.fixture(scope="session")
def pki(tmp_path_factory):
    """Our CA with router, robot, planner, operator-alice and an 'intruder' (a CN no ACL names);
    another CA's robot; an expired and a not-yet-valid planner certificate; the zenoh configs."""
    d = tmp_path_factory.mktemp("pki")
    ids = security.default_identities(("alice",)) + [security.Identity("intruder", "intruder")]
    certs = security.make_certs(d, ids)
    confs = acl.write_configs(certs, robot_host="127.0.0.1")
    other = security.make_certs(d / "other")
    ca_key = security.load_private_key(certs.ca_key)
    ca_cert = security.load_certificate(certs.ca_cert)
    past = dt.datetime.now(dt.timezone.utc) - dt.timedelta(days=30)
    key, cert = security.make_leaf(ca_key, ca_cert, security.PLANNER_CN, days=1, not_before=past)
    security.write_pem(cert, d / "expired.pem", key, d / "expired.key")
    future = dt.datetime.now(dt.timezone.utc) + dt.timedelta(days=30)
    key, cert = security.make_leaf(ca_key, ca_cert, security.PLANNER_CN, days=1, not_before=future)
    security.write_pem(cert, d / "future.pem", key, d / "future.key")
    (d / "garbage.pem").write_text("-----BEGIN CERTIFICATE-----\nbm90IGEgY2VydA==\n-----END CERTIFICATE-----\n")
    return {"dir": d, "certs": certs, "confs": confs, "other": other}


def _client(pki, name: str | None, endpoint: str, certs=None, ca=None):
    """A client session (ValueError if zenoh cannot connect) with identity ``name`` (None: no cert)."""
    certs = certs or pki["certs"]
    files = certs.identities[name] if name else None
    return open_session(SessionConfig(mode="client", connect=[endpoint], tls_ca=str(ca or certs.ca_cert),
                                      tls_cert=str(files.cert) if files else None,
                                      tls_key=str(files.key) if files else None))


class Robot:
    """Router (this process) + ``tb3nav mock-robot`` over mTLS; the runtime on demand."""

    def __init__(self, pki, folder: Path, free_port, wait_until):
        self.pki, self.folder, self.free_port, self.wait_until = pki, folder, free_port, wait_until
        self.endpoint = f"tls/127.0.0.1:{free_port()}"
        self.router = open_session(SessionConfig(config_file=str(pki["confs"].files["router"]),
                                                 listen=[self.endpoint]))
        self.procs: list = []
        self.mock = self.start("mock", "mock-robot", "--stage", "1", "--rate-factor", "4",
                               "--zenoh-config", str(pki["confs"].files["robot"]), "--connect", self.endpoint)
        self.runtime = None
        self.runtime_endpoint = None
        # an observer with alice's certificate (operators may subscribe and receive)
        self.obs_sess = _client(pki, "operator-alice", self.endpoint)
        self.obs = ZenohNode(self.obs_sess, "observer")
        self.mock_status = self.obs.create_subscription("mock_robot/status", codec.STRING, depth=1000)
        self.rt_status = self.obs.create_subscription("tb3nav/status", codec.STRING, depth=1000)
        self.statuses: list[dict] = []
        self.rt_statuses: list[dict] = []
        assert self.wait_status(1, 60), self.log("mock")

    def start(self, name: str, *args: str):
        log = open(self.folder / f"{name}.log", "wb")
        p = subprocess.Popen([sys.executable, "-m", "tb3nav", *args], stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, env=dict(os.environ, PYTHONUNBUFFERED="1"))
        self.procs.append((p, log))
        return p

    def log(self, name: str) -> str:
        return (self.folder / f"{name}.log").read_text(errors="replace")

    def start_runtime(self, model: Path) -> None:
        if self.runtime is not None:
            return
        self.runtime_endpoint = f"tls/127.0.0.1:{self.free_port()}"
        self.runtime = self.start("runtime", "run", "--transport", "zenoh", "--model", str(model),
                                  "--zenoh-config", str(self.pki["confs"].files["planner"]), "--mode", "peer",
                                  "--connect", self.endpoint, "--listen", self.runtime_endpoint)
        assert self.wait_until(lambda: (self.poll() or True) and len(self.rt_statuses) > 0, 60), self.log("runtime")

    def poll(self) -> None:
        for rec in self.obs.poll(0):
            (self.statuses if rec.topic == self.mock_status.topic else self.rt_statuses).append(json.loads(rec.msg.data))

    def wait_status(self, n_more: int, timeout: float) -> bool:
        """Until ``n_more`` further mock robot statuses arrived (event-based waiting)."""
        self.poll()
        target = len(self.statuses) + n_more
        return self.wait_until(lambda: (self.poll() or True) and len(self.statuses) >= target, timeout)

    def close(self) -> None:
        self.obs.close()
        self.obs_sess.close()
        for p, log in self.procs:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            log.close()
        self.router.close()


@pytest.fixture(scope="module")
def robot(pki, tmp_path_factory, free_port, wait_until):
    r = Robot(pki, tmp_path_factory.mktemp("secure_robot"), free_port, wait_until)
    try:
        yield r
    finally:
        r.close()


def _publish_for(node: ZenohNode, topic: str, typename: str, make, robot: Robot, statuses: int = 6) -> None:
    """Publish ``make()`` on ``topic`` every 50 ms while ``statuses`` mock robot statuses arrive."""
    pub = node.create_publisher(topic, typename)
    robot.poll()
    target = len(robot.statuses) + statuses
    end = time.monotonic() + 60
    while len(robot.statuses) < target and time.monotonic() < end:
        pub.publish(make())
        time.sleep(0.05)
        robot.poll()
    assert len(robot.statuses) >= target, robot.log("mock")


# ---- connections ----------------------------------------------------------------------------
def _raw_client(endpoint: str, ca, files=None):
    """A client session from a hand-built zenoh config, bypassing tb3nav's start-up checks, so
    that what is tested is the router refusing the link."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    tls = acl.tls_section(ca, files.cert if files else None, files.key if files else None)
    conf.insert_json5("transport/link/tls", json.dumps(tls))
    return zenoh.open(conf)


def test_peers_without_a_certificate_of_our_ca_cannot_connect(pki, robot) -> None:
    ours, other = pki["certs"], pki["other"]
    cases = {
        "no certificate": (ours.ca_cert, None),
        "another CA's certificate, trusting that CA": (other.ca_cert, other.identities["robot"]),
        "another CA's certificate, trusting ours": (ours.ca_cert, other.identities["robot"]),
    }
    for what, (ca, files) in cases.items():
        with pytest.raises(Exception, match="Unable to connect"):
            _raw_client(robot.endpoint, ca, files).close()
            pytest.fail(f"{what}: connected")
    with pytest.raises(ValueError, match="cannot open"):  # plain tcp to the TLS port
        open_session(SessionConfig(mode="client", connect=[robot.endpoint.replace("tls/", "tcp/")]))
    # tb3nav's own start-up check already names the problem for the foreign certificate
    with pytest.raises(security.CertificateError, match="not issued by the CA"):
        _client(pki, "robot", robot.endpoint, certs=other, ca=ours.ca_cert)
    _raw_client(robot.endpoint, ours.ca_cert, ours.identities["operator-alice"]).close()  # control: ours connects
    _client(pki, "operator-alice", robot.endpoint).close()


# ---- cmd_vel: only the planner ----------------------------------------------------------------
def test_only_the_planner_certificate_can_move_the_mock_robot(pki, robot) -> None:
    assert robot.runtime is None  # no other cmd_vel publisher yet
    robot.poll()
    before = robot.statuses[-1]
    cmd = lambda v: (lambda: builders.twist_stamped(v, 0.0, time.time()))  # noqa: E731
    for name in ("operator-alice", "intruder", "robot"):
        sess = _client(pki, name, robot.endpoint)
        node = ZenohNode(sess, f"rogue_{name.replace('-', '_')}", own_session=True)
        try:
            _publish_for(node, "cmd_vel", codec.TWIST_STAMPED, cmd(0.2), robot)
        finally:
            node.close()
        last = robot.statuses[-1]
        assert last["commands_received"] == before["commands_received"], (name, last)
        assert last["cmd"] == [0.0, 0.0] and last["pose"] == pytest.approx(before["pose"], abs=1e-6), (name, last)
    # control: the planner's certificate drives it
    sess = _client(pki, "planner", robot.endpoint)
    node = ZenohNode(sess, "planner_probe", own_session=True)
    try:
        _publish_for(node, "cmd_vel", codec.TWIST_STAMPED, cmd(0.1), robot, statuses=3)
        moved = robot.statuses[-1]
        assert moved["commands_received"] > before["commands_received"] and moved["cmd"][0] == pytest.approx(0.1)
        _publish_for(node, "cmd_vel", codec.TWIST_STAMPED, cmd(0.0), robot, statuses=2)
    finally:
        node.close()


# ---- goal_pose: only operators ----------------------------------------------------------------
def test_a_goal_from_a_peer_not_allowed_to_send_goals_is_dropped(pki, robot, heading_model) -> None:
    robot.start_runtime(heading_model)
    robot.poll()
    before = robot.statuses[-1]
    goal = lambda: builders.pose_stamped(-0.5, 0.5, 0.0)  # noqa: E731
    # 1. through the router; 2. straight to the runtime's own listener (its session's ACL)
    for name, endpoint in (("intruder", robot.endpoint), ("robot", robot.endpoint),
                           ("intruder", robot.runtime_endpoint), ("planner", robot.runtime_endpoint)):
        sess = _client(pki, name, endpoint)
        node = ZenohNode(sess, "rogue_goal", own_session=True)
        try:
            _publish_for(node, "goal_pose", codec.POSE_STAMPED, goal, robot)
        finally:
            node.close()
    robot.poll()
    last = robot.statuses[-1]
    assert last["pose"] == pytest.approx(before["pose"], abs=0.02), last  # the robot did not move
    assert all(s["cmd"] == [0.0, 0.0] for s in robot.statuses if s["t"] >= before["t"])
    assert robot.rt_statuses and all(s.get("goal") is None for s in robot.rt_statuses), robot.rt_statuses[-3:]
    log = robot.log("runtime")
    assert "certificate CN 'intruder': its goal_pose, scan, odom samples are dropped by the access-control list" in log
    assert "certificate CN 'tb3-router': may publish goal_pose, scan, odom" in log


def test_an_operator_goal_is_driven_to_over_mtls(pki, robot, heading_model, wait_until) -> None:
    robot.start_runtime(heading_model)
    sess = _client(pki, "operator-alice", robot.endpoint)
    node = ZenohNode(sess, "operator", own_session=True)
    try:
        pub = node.create_publisher("goal_pose", codec.POSE_STAMPED)
        reached = f"goal ({GOAL[0]:.3f}, {GOAL[1]:.3f}) reached"
        end = time.monotonic() + 60
        while "goal (0.800, 0.600)" not in robot.log("runtime") and time.monotonic() < end:
            pub.publish(builders.pose_stamped(GOAL[0], GOAL[1], 0.0))  # reliable; repeat until the runtime has it
            time.sleep(0.2)
        assert wait_until(lambda: reached in robot.log("runtime"), 60), robot.log("runtime")[-3000:]
    finally:
        node.close()
    robot.poll()
    x, y, _ = robot.statuses[-1]["pose"]
    assert ((x - GOAL[0]) ** 2 + (y - GOAL[1]) ** 2) ** 0.5 < 0.35  # ground truth: the mock robot got there


# ---- bad certificates at start-up -----------------------------------------------------------
@pytest.mark.parametrize("cert,key,problem", [
    ("expired.pem", "expired.key", "expired on"),
    ("future.pem", "future.key", "not valid before"),
    ("garbage.pem", "planner.key", "malformed PEM certificate"),
    ("planner.pem", "robot.key", "does not belong to the certificate"),
    ("missing.pem", "planner.key", "file does not exist"),
])
def test_bad_certificates_are_refused_at_start_up(pki, heading_model, free_port, cert, key, problem) -> None:
    d = pki["dir"]
    args = ["--connect", f"tls/127.0.0.1:{free_port()}", "--tls-ca", str(d / "ca.pem"),
            "--tls-cert", str(d / cert), "--tls-key", str(d / key)]
    for cmd in (["run", "--transport", "zenoh", "--model", str(heading_model), "--connect-wait", "0"], ["mock-robot"]):
        p = subprocess.run([sys.executable, "-m", "tb3nav", *cmd, *args], capture_output=True, text=True, timeout=120)
        bad = str(d / (key if "key" in problem or "belong" in problem else cert))
        assert p.returncode == 2, (cmd, p.stderr)
        assert problem in p.stderr and bad in p.stderr, (cmd, p.stderr)


def test_check_tls_files(pki) -> None:
    c, d = pki["certs"], pki["dir"]
    info = security.check_tls_files(c.ca_cert, c.identities["planner"].cert, c.identities["planner"].key)
    assert info["cn"] == security.PLANNER_CN and info["ca_cn"] == "tb3nav CA"
    with pytest.raises(security.CertificateError, match="not issued by the CA"):
        security.check_tls_files(c.ca_cert, pki["other"].identities["robot"].cert, pki["other"].identities["robot"].key)
    with pytest.raises(security.CertificateError, match="not a CA certificate"):
        security.check_tls_files(c.identities["robot"].cert)
    with pytest.raises(security.CertificateError, match="not a PEM private key"):
        security.check_tls_files(c.ca_cert, c.identities["robot"].cert, c.identities["robot"].cert)
    with pytest.raises(security.CertificateError, match="needs its private key"):
        security.check_tls_files(c.ca_cert, c.identities["robot"].cert, None)
    later = dt.datetime.now(dt.timezone.utc) + dt.timedelta(days=400)
    with pytest.raises(security.CertificateError, match="expired"):
        security.check_tls_files(c.ca_cert, c.identities["robot"].cert, c.identities["robot"].key, now=later)
    # a config file naming a bad file is refused before zenoh opens anything
    conf = json.loads(pki["confs"].files["planner"].read_text())
    conf["transport"]["link"]["tls"]["connect_certificate"] = str(d / "expired.pem")
    conf["transport"]["link"]["tls"]["connect_private_key"] = str(d / "expired.key")
    bad = d / "bad_planner.json5"
    bad.write_text(json.dumps(conf))
    with pytest.raises(security.CertificateError, match="expired"):
        build_zenoh_config(SessionConfig(config_file=str(bad)))
    # the same file through ZENOH_SESSION_CONFIG_URI: tb3nav mock-robot refuses it at start-up
    p = subprocess.run([sys.executable, "-m", "tb3nav", "mock-robot"], capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, ZENOH_SESSION_CONFIG_URI=str(bad)))
    assert p.returncode == 2 and f"{d / 'expired.pem'}: the certificate expired on" in p.stderr, p.stderr


# ---- the policy itself -----------------------------------------------------------------------
def test_robot_policy_matrix(pki) -> None:
    policy = json.loads(pki["confs"].files["robot"].read_text())["access_control"]
    key = lambda topic, ns="/": wire.topic_key("rmw", 0, wire.resolve_topic(topic, ns), {  # noqa: E731
        "cmd_vel": codec.TWIST_STAMPED, "goal_pose": codec.POSE_STAMPED, "scan": codec.LASER_SCAN}[topic])
    table = {(cn, topic): acl.permits(policy, cn, "put", key(topic))
             for cn in (security.ROUTER_CN, security.ROBOT_CN, security.PLANNER_CN, "operator-alice", "intruder", None)
             for topic in ("cmd_vel", "goal_pose", "scan")}
    assert {k for k, v in table.items() if v} == {
        (security.ROUTER_CN, "cmd_vel"), (security.ROUTER_CN, "goal_pose"), (security.ROUTER_CN, "scan"),
        (security.ROBOT_CN, "scan"), (security.PLANNER_CN, "cmd_vel"), ("operator-alice", "goal_pose")}
    assert acl.permits(policy, security.PLANNER_CN, "put", key("cmd_vel", "/tb3_0"))  # any namespace
    assert not acl.permits(policy, "operator-alice", "put", key("cmd_vel", "/tb3_0"))
    assert acl.permits(policy, "operator-alice", "declare_subscriber", key("scan"))
    assert not acl.permits(policy, "intruder", "declare_subscriber", key("scan"))
    assert acl.permits(policy, "intruder", "liveliness_token", "@ros2_lv/0/x") is False
    assert acl.permits(policy, security.ROBOT_CN, "query", "0/tb3_mock_robot/get_parameters/x/y")  # services on the robot
    assert not acl.permits(policy, "operator-alice", "query", "0/tb3_mock_robot/get_parameters/x/y")


def test_make_certs_cli_writes_files_zenoh_accepts(tmp_path) -> None:
    import zenoh

    out = tmp_path / "keys"
    p = subprocess.run([sys.executable, "-m", "tb3nav", "security", "make-certs", str(out), "--operator", "alice",
                        "--operator", "bob", "--host", "192.168.1.20", "--target-dir", "/home/ubuntu/tb3-pki"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    for name in ("ca", "router", "robot", "planner", "operator-alice", "operator-bob"):
        assert (out / f"{name}.pem").is_file() and (out / f"{name}.key").stat().st_mode & 0o077 == 0
    for name in ("router", "robot", "planner", "operator-alice", "operator-bob"):
        zenoh.Config.from_file(str(out / f"{name}.json5"))  # zenoh parses them (paths are not opened here)
    op = json.loads((out / "operator-bob.json5").read_text())
    assert op["connect"]["endpoints"] == ["tls/192.168.1.20:7447"]
    assert op["transport"]["link"]["tls"]["connect_certificate"] == "/home/ubuntu/tb3-pki/operator-bob.pem"
    cert = security.load_certificate(out / "robot.pem")
    from cryptography import x509

    sans = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert "localhost" in sans.get_values_for_type(x509.DNSName)
    assert {str(a) for a in sans.get_values_for_type(x509.IPAddress)} == {"127.0.0.1", "192.168.1.20"}
    again = subprocess.run([sys.executable, "-m", "tb3nav", "security", "make-certs", str(out)],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "exists" in again.stderr  # never overwrites keys silently
    ck = subprocess.run([sys.executable, "-m", "tb3nav", "security", "check", "--tls-ca", str(out / "ca.pem"),
                         "--tls-cert", str(out / "planner.pem"), "--tls-key", str(out / "planner.key")],
                        capture_output=True, text=True, timeout=120)
    assert ck.returncode == 0 and json.loads(ck.stdout)["cn"] == security.PLANNER_CN


def test_make_certs_force_rewrites_every_key_0600(tmp_path) -> None:
    """Keys that were world-readable before ``--force`` are 0600 after it, ca.key included."""
    out = tmp_path / "keys"
    security.make_certs(out)
    keys = sorted(out.glob("*.key"))
    assert {k.name for k in keys} >= {"ca.key", "robot.key", "router.key"}
    for k in keys:
        k.chmod(0o644)
    p = subprocess.run([sys.executable, "-m", "tb3nav", "security", "make-certs", str(out), "--force"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    for k in keys:
        assert k.stat().st_mode & 0o777 == 0o600, (k.name, oct(k.stat().st_mode))


@pytest.mark.parametrize("cmd", [["mock-robot", "--stage", "1"], ["run", "--transport", "zenoh", "--model", "M"]])
def test_tls_flags_without_a_tls_endpoint_are_refused(tmp_path, cmd) -> None:
    """--tls-* with only tcp/ endpoints would run in plain text: refused, exit 2, the flags named."""
    certs = security.make_certs(tmp_path / "pki")
    planner = certs.identities["planner"]
    with pytest.raises(ValueError, match="--tls-ca/--tls-cert/--tls-key given but no tls/ endpoint"):
        build_zenoh_config(SessionConfig(connect=["tcp/127.0.0.1:7447"], tls_ca=str(certs.ca_cert),
                                         tls_cert=str(planner.cert), tls_key=str(planner.key)))
    if "M" in cmd:
        from tb3nav.bridge.scripted_policy import write_heading_policy

        m = write_heading_policy(tmp_path / "heading.onnx")
        cmd = [c if c != "M" else str(m) for c in cmd]
    p = subprocess.run([sys.executable, "-m", "tb3nav", *cmd, "--connect", "tcp/127.0.0.1:9",
                        "--tls-ca", str(certs.ca_cert)], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "--tls-ca given but no tls/ endpoint" in p.stderr
