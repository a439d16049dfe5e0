"""Wire format: keys, hashes, payloads and attachments against rosbags and REFERENCE.md section 5.

Each test goes over a real zenoh session pair on 127.0.0.1 and reads the raw samples with a
plain zenoh subscriber (no tb3nav code on the receiving side) where the wire itself is checked.
"""

from __future__ import annotations

import re
import struct
import time

import numpy as np
import pytest
import zenoh

from tb3nav.bridge import builders, codec, wire
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import CONFIG_ENV, SessionConfig, build_zenoh_config

KEY_RE = re.compile(r"^(\d+)/(.+)/([a-z0-9_]+)::msg::dds_::([A-Za-z]+)_/RIHS01_([0-9a-f]{64})$")

# The hash prefixes listed in REFERENCE.md section 5 (a cross-check of rosbags' computation).
REFERENCE_PREFIXES = {
    codec.TWIST: "9c45bf16", codec.TWIST_STAMPED: "5f0fcd4f", codec.LASER_SCAN: "64c19139",
    codec.ODOMETRY: "3cc97dc7", codec.POSE_STAMPED: "10f3786d",
}


def sample_messages() -> dict[str, object]:
    from tb3nav.runtime.path_msgs import PathClasses, path_to_msg

    rng = np.random.default_rng(0)
    ranges = rng.uniform(0.12, 3.5, 360).astype(np.float32)
    ranges[::7] = 0.0
    return {
        codec.LASER_SCAN: builders.laserscan(ranges, 0.0, 2 * np.pi / 360, 0.12, 3.5, 12.5, scan_time=0.2,
                                             intensities=np.full(360, 100.0, np.float32)),
        codec.ODOMETRY: builders.odometry(0.5, -0.25, 0.3, 0.15, -0.75, 12.55),
        codec.TWIST: builders.twist_msg(0.15, 0.75),
        codec.TWIST_STAMPED: builders.twist_stamped(0.15, -1.5, 12.6, "base_link"),
        codec.POSE_STAMPED: builders.pose_stamped(1.2, -0.8, 3.0, "odom"),
        codec.STRING: builders.string('{"state": "driving"}'),
        codec.CLOCK: builders.clock(1234.5),
        codec.PATH: path_to_msg(np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.5]]), "odom", 12.7,
                                PathClasses.from_typestore(codec.typestore())),
        codec.TF_MESSAGE: builders.tf_message([builders.transform_stamped("odom", "base_footprint", 0.5, -0.25, 0.0,
                                                                          0.3, 12.55)]),
    }


def test_keys_and_hashes_for_every_type() -> None:
    ts = codec.typestore()
    for typename in codec.ALL_TYPES:
        key = wire.topic_key("rmw", 7, "/tb3_0/some/topic", typename)
        m = KEY_RE.match(key)
        assert m, key
        pkg, _, name = typename.split("/")
        assert m.group(1) == "7" and m.group(2) == "tb3_0/some/topic"
        assert (m.group(3), m.group(4)) == (pkg, name)
        assert key.endswith("/" + ts.hash_rihs01(typename))
        if typename in REFERENCE_PREFIXES:
            assert m.group(5).startswith(REFERENCE_PREFIXES[typename])
    # the example key of REFERENCE.md
    assert wire.topic_key("rmw", 0, "/cmd_vel", codec.TWIST_STAMPED).startswith(
        "0/cmd_vel/geometry_msgs::msg::dds_::TwistStamped_/RIHS01_5f0fcd4f")
    assert wire.topic_key("ros2dds", 0, "/tb3_0/scan", codec.LASER_SCAN) == "tb3_0/scan"
    assert wire.topic_key("ros2dds", 0, "/scan", codec.LASER_SCAN, prefix="/bot1/") == "bot1/scan"


def test_names_and_domain() -> None:
    assert wire.resolve_topic("scan", "/tb3_0") == "/tb3_0/scan"
    assert wire.resolve_topic("scan", None) == "/scan"
    assert wire.resolve_topic("/abs/odom", "/tb3_0") == "/abs/odom"
    assert wire.normalize_namespace("tb3_0/") == "/tb3_0"
    with pytest.raises(wire.WireError, match="namespace"):
        wire.normalize_namespace("/a//b")
    with pytest.raises(wire.WireError, match="type"):
        wire.dds_type_name("LaserScan")
    assert wire.domain_id_from_env({}) == 0
    assert wire.domain_id_from_env({"ROS_DOMAIN_ID": "42"}) == 42
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
        wire.domain_id_from_env({"ROS_DOMAIN_ID": "x"})


def test_attachment_layout() -> None:
    gid = bytes(range(16))
    raw = wire.pack_attachment(5, 1_700_000_000_123_456_789, gid)
    assert len(raw) == 33
    assert struct.unpack_from("<q", raw, 0)[0] == 5
    assert struct.unpack_from("<q", raw, 8)[0] == 1_700_000_000_123_456_789
    assert raw[16] == 0x10 and raw[17:] == gid
    assert wire.parse_attachment(raw) == wire.Attachment(5, 1_700_000_000_123_456_789, gid)
    for bad, reason in ((None, "missing"), (raw[:20], "33"), (raw + b"x", "33"),
                        (raw[:16] + b"\x08" + raw[17:], "gid length"),
                        (wire.pack_attachment(0, 1, gid), "sequence")):
        with pytest.raises(wire.WireError, match=reason):
            wire.parse_attachment(bad)


@pytest.mark.parametrize("typename", codec.ALL_TYPES)
def test_payload_and_attachment_on_the_wire(session_pair, wait_until, typename: str) -> None:
    a, b = session_pair
    msg = sample_messages()[typename]
    node = ZenohNode(a, "wire_test", "/tb3_0")
    pub = node.create_publisher("topic_" + typename.rsplit("/", 1)[1].lower(), typename)
    seen: list[tuple[str, bytes, bytes | None]] = []
    sub = b.declare_subscriber(
        pub.key, lambda s: seen.append((str(s.key_expr), s.payload.to_bytes(),
                                        None if s.attachment is None else s.attachment.to_bytes())))
    try:
        time.sleep(0.2)
        t0 = time.time_ns()
        for _ in range(3):
            pub.publish(msg)
        assert wait_until(lambda: len(seen) >= 3)
        t1 = time.time_ns()
        gids = set()
        for i, (key, payload, att) in enumerate(seen[:3]):
            assert key == pub.key
            assert payload[:4] == b"\x00\x01\x00\x00"  # CDR little endian encapsulation header
            assert payload == codec.encode(msg, typename)
            back = codec.typestore().deserialize_cdr(payload, typename)
            assert codec.encode(back, typename) == payload
            assert att is not None and len(att) == 33
            seq, stamp = struct.unpack_from("<qq", att)
            assert seq == i + 1
            assert t0 <= stamp <= t1
            assert att[16] == 0x10
            gids.add(att[17:])
        assert gids == {pub.gid}
    finally:
        sub.undeclare()
        node.close()


def test_decoded_values_roundtrip(session_pair) -> None:
    a, b = session_pair
    msgs = sample_messages()
    tx = ZenohNode(a, "tx")
    rx = ZenohNode(b, "rx")
    try:
        pubs = {t: tx.create_publisher("rt/" + t.rsplit("/", 1)[1], t) for t in msgs}
        for t in msgs:
            rx.create_subscription("rt/" + t.rsplit("/", 1)[1], t, depth=5)
        time.sleep(0.3)
        for t, m in msgs.items():
            pubs[t].publish(m)
        got: dict[str, object] = {}
        end = time.monotonic() + 5
        while len(got) < len(msgs) and time.monotonic() < end:
            for r in rx.poll(0.2):
                got[r.typename] = r.msg
        assert set(got) == set(msgs)
        scan = got[codec.LASER_SCAN]
        np.testing.assert_array_equal(scan.ranges, msgs[codec.LASER_SCAN].ranges)
        assert scan.header.frame_id == "base_scan" and scan.header.stamp.sec == 12
        odom = got[codec.ODOMETRY]
        assert odom.pose.pose.position.x == 0.5 and odom.child_frame_id == "base_footprint"
        assert builders.twist_of(got[codec.TWIST_STAMPED]) == (0.15, -1.5)
        assert got[codec.STRING].data == '{"state": "driving"}'
        assert got[codec.CLOCK].clock.sec == 1234 and got[codec.CLOCK].clock.nanosec == 500_000_000
    finally:
        tx.close()
        rx.close()


def test_ros2dds_flavour_has_plain_keys_and_no_attachment(session_pair, wait_until) -> None:
    a, b = session_pair
    node = ZenohNode(a, "dds", "/tb3_0", flavour="ros2dds")
    pub = node.create_publisher("cmd_vel", codec.TWIST)
    assert pub.key == "tb3_0/cmd_vel"
    seen: list[tuple[str, bytes, object]] = []
    sub = b.declare_subscriber("tb3_0/cmd_vel", lambda s: seen.append((str(s.key_expr), s.payload.to_bytes(), s.attachment)))
    rx = ZenohNode(b, "dds_rx", "/tb3_0", flavour="ros2dds")
    rx.create_subscription("cmd_vel", codec.TWIST)
    try:
        time.sleep(0.2)
        pub.publish(builders.twist_msg(0.1, 0.2))
        assert wait_until(lambda: len(seen) == 1)
        key, payload, att = seen[0]
        assert key == "tb3_0/cmd_vel" and att is None
        assert payload == codec.encode(builders.twist_msg(0.1, 0.2), codec.TWIST)
        out = []
        assert wait_until(lambda: bool(out.extend(rx.poll(0.05)) or out))
        assert builders.twist_of(out[0].msg) == (0.1, 0.2)
    finally:
        sub.undeclare()
        rx.close()
        node.close()


def test_liveliness_tokens(session_pair, wait_until) -> None:
    a, b = session_pair
    tokens: set[str] = set()
    deleted: set[str] = set()

    def on_token(s) -> None:
        (deleted if s.kind == zenoh.SampleKind.DELETE else tokens).add(str(s.key_expr))

    ls = b.liveliness().declare_subscriber("@ros2_lv/**", on_token, history=True)
    node = ZenohNode(a, "tb3nav_runtime", "/tb3_0", domain_id=3)
    node.create_subscription("scan", codec.LASER_SCAN, wire.SENSOR_QOS, depth=1)
    pub = node.create_publisher("cmd_vel", codec.TWIST_STAMPED, wire.RELIABLE_QOS)
    try:
        assert wait_until(lambda: len(tokens) >= 3)
        infos = {wire.parse_liveliness_key(k).kind: wire.parse_liveliness_key(k) for k in tokens}
        zid = str(a.zid())
        nn, mp, ms = infos["NN"], infos["MP"], infos["MS"]
        assert nn.domain_id == 3 and nn.zid == zid and nn.namespace == "/tb3_0"
        assert nn.node_name == "tb3nav_runtime" and nn.enclave == "/"
        assert mp.topic == "/tb3_0/cmd_vel" and mp.dds_type == "geometry_msgs::msg::dds_::TwistStamped_"
        assert mp.type_hash == wire.type_hash(codec.TWIST_STAMPED)
        assert mp.qos == "::,10:,:,:,,"          # reliable, volatile, keep last 10
        assert ms.topic == "/tb3_0/scan" and ms.qos == "2::,5:,:,:,,"  # best effort, keep last 5
        assert mp.node_id == ms.node_id == nn.node_id and mp.entity_id != ms.entity_id
        # namespace mangling as rmw_zenoh: '/' -> '%'
        assert f"/{zid}/" in pub.liveliness_key and "/%/%tb3_0/tb3nav_runtime/%tb3_0%cmd_vel/" in pub.liveliness_key
        node.close()
        # tokens are withdrawn on close (DELETE samples), so graph tools forget the node
        assert wait_until(lambda: deleted >= tokens), tokens - deleted
    finally:
        ls.undeclare()
        node.close()


def test_malformed_samples_are_dropped_and_counted(session_pair, wait_until) -> None:
    a, b = session_pair
    rx = ZenohNode(b, "rx", max_payload=64 * 1024)
    sub = rx.create_subscription("scan", codec.LASER_SCAN, wire.SENSOR_QOS, depth=100)
    good = codec.encode(sample_messages()[codec.LASER_SCAN], codec.LASER_SCAN)
    att = wire.pack_attachment(1, time.time_ns(), bytes(16))
    # reliable and blocking: the transport may not drop any of the 8 samples (with the default
    # congestion control a burst that fills the queue on a loaded machine is dropped unseen)
    put = a.declare_publisher(sub.key, congestion_control=zenoh.CongestionControl.BLOCK,
                              reliability=zenoh.Reliability.RELIABLE)
    try:
        # wait until the subscription is known to the sender (a fixed sleep loses samples on a
        # loaded machine), then send on that publisher
        assert wait_until(lambda: put.matching_status.matching, timeout=30)
        put.put(good)                                    # missing attachment
        put.put(good, attachment=att[:10])               # short attachment
        put.put(b"\x00\x01\x00\x00" + b"\xff" * 40, attachment=att)  # garbage CDR
        put.put(good[: len(good) // 2], attachment=att)   # truncated
        put.put(b"\x07\x07", attachment=att)             # shorter than a header
        put.put(b"\x00" * (128 * 1024), attachment=att)  # too large
        put.put(codec.encode(builders.string("not a scan"), codec.STRING), attachment=att)  # wrong type
        put.put(good, attachment=wire.pack_attachment(2, time.time_ns(), bytes(16)))  # the good one
        assert wait_until(lambda: sub.received + sum(sub.dropped.values()) >= 8, timeout=30)
        out = rx.poll(0.5)
        d = sub.dropped
        assert d["missing_attachment"] == 1 and d["bad_attachment"] == 1 and d["too_large"] == 1
        assert d["bad_cdr"] == 4, d
        assert len(out) == 1
        np.testing.assert_array_equal(out[0].msg.ranges, sample_messages()[codec.LASER_SCAN].ranges)
    finally:
        put.undeclare()
        rx.close()


def test_latest_wins_queue(session_pair, wait_until) -> None:
    a, b = session_pair
    tx, rx = ZenohNode(a, "tx"), ZenohNode(b, "rx")
    sub = rx.create_subscription("scan", codec.LASER_SCAN, wire.SENSOR_QOS, depth=1)
    pub = tx.create_publisher("scan", codec.LASER_SCAN, wire.SENSOR_QOS)
    time.sleep(0.3)
    try:
        m = sample_messages()[codec.LASER_SCAN]
        for i in range(10):
            m.header.stamp = codec.sec_to_stamp(float(i))
            pub.publish(m)
        assert wait_until(lambda: sub.received == 10)
        out = rx.poll(0)
        assert len(out) == 1 and out[0].msg.header.stamp.sec == 9
        assert sub.overflow == 9 and sub.lost == 0
    finally:
        tx.close()
        rx.close()


def test_session_config(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv(CONFIG_ENV, raising=False)
    import json

    def get(cfg: SessionConfig, *keys: str) -> list:
        c = build_zenoh_config(cfg)
        return [json.loads(c.get_json(k)) for k in keys]

    assert get(SessionConfig(), "mode", "connect/endpoints", "scouting/multicast/enabled") == [
        "client", ["tcp/localhost:7447"], False]
    assert get(SessionConfig(listen=["tcp/127.0.0.1:7999"]), "mode", "listen/endpoints", "connect/endpoints") == [
        "peer", ["tcp/127.0.0.1:7999"], []]
    assert get(SessionConfig(mode="peer", connect=["tcp/127.0.0.1:7999"]), "listen/endpoints") == [
        ["tcp/localhost:0"]]  # loopback only, not zenoh's all-interfaces default
    with pytest.raises(ValueError, match="client cannot"):
        build_zenoh_config(SessionConfig(mode="client", listen=["tcp/127.0.0.1:7999"]))
    with pytest.raises(ValueError, match="--zenoh-config"):
        build_zenoh_config(SessionConfig(config_file=str(tmp_path / "nope.json5")))
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "peer", connect: { endpoints: ["tcp/127.0.0.1:7555"] } }')
    monkeypatch.setenv(CONFIG_ENV, str(f))
    assert get(SessionConfig(), "mode", "connect/endpoints") == ["peer", ["tcp/127.0.0.1:7555"]]
    assert get(SessionConfig(mode="client"), "mode") == ["client"]


def test_liveliness_keys_match_rmw_zenoh_design_doc() -> None:
    """The examples in rmw_zenoh's docs/design.md (jazzy), rebuilt from our functions."""
    talker = ("@ros2_lv/0/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
              "std_msgs::msg::dds_::String_/RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/"
              "::,7:,:,:,,")
    listener = "@ros2_lv/0/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    assert wire.liveliness_key(0, "8b20917502ee955ac4476e0266340d5c", 0, 10, wire.ENTITY_PUB, "/", "talker",
                               "/chatter", codec.STRING, wire.TopicQos(reliable=True, depth=7)) == talker
    assert wire.liveliness_key(0, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 0, wire.ENTITY_NODE, "/",
                               "listener") == listener
    info = wire.parse_liveliness_key(talker)
    assert (info.kind, info.topic, info.node_name, info.qos) == ("MP", "/chatter", "talker", "::,7:,:,:,,")
