"""Replay real lidar recordings (not TurtleBot3 lidars) through the controller core.

Data: ``shared/data/real-scans`` beside the repository (see its README). Skipped if absent.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tb3nav.runtime.controller import Controller, ControllerConfig
from tb3nav.runtime.safety import SafetyConfig

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real-scans"


def _need(name: str) -> Path:
    path = DATA / name
    if not path.is_file():
        pytest.skip(f"real scan recording {path} not present")
    return path


# ---- exp1.dat (BreezySLAM, Hokuyo URG-04LX, 682 ranges in mm over 240 deg) -------------
def exp1_scans(path: Path):
    """LaserScan-like objects (duck-typed) per line of exp1.dat, per the README."""
    span = math.radians(240.0)
    n = 682
    for line in path.read_text().splitlines():
        tok = line.split()
        if len(tok) < 706:
            continue
        t = int(tok[0]) * 1e-6
        ranges = np.asarray(tok[24:24 + n], dtype=np.float64) / 1000.0
        sec = math.floor(t)
        yield SimpleNamespace(
            header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=int((t - sec) * 1e9)), frame_id="laser"),
            angle_min=-span / 2, angle_max=span / 2, angle_increment=span / (n - 1),
            range_min=0.02, range_max=5.6, ranges=ranges.astype(np.float32),
        )


# ---- lsm_demo.bag (ROS 1 bag v2.0, uncompressed chunks) ----------------------------------
def _records(buf: bytes, pos: int = 0):
    """(header fields, data) of the ROS 1 bag records in buf from pos."""
    while pos + 4 <= len(buf):
        (hl,) = struct.unpack_from("<I", buf, pos)
        hdr = buf[pos + 4: pos + 4 + hl]
        fields, p = {}, 0
        while p < len(hdr):
            (fl,) = struct.unpack_from("<I", hdr, p)
            key, _, value = hdr[p + 4: p + 4 + fl].partition(b"=")
            fields[key.decode("ascii")] = value
            p += 4 + fl
        (dl,) = struct.unpack_from("<I", buf, pos + 4 + hl)
        start = pos + 8 + hl
        yield fields, buf[start: start + dl]
        pos = start + dl


def bag_messages(path: Path) -> list[bytes]:
    """Raw message data of every message: bag header -> index_pos -> chunk infos -> chunks.

    (The index data records of this bag have a wrong length, which is what trips rosbags'
    reader; the chunk info records give the chunk positions directly.)
    """
    data = path.read_bytes()
    assert data.startswith(b"#ROSBAG V2.0\n")
    header, _ = next(_records(data, 13))
    assert header["op"] == b"\x03"
    (index_pos,) = struct.unpack("<Q", header["index_pos"])
    chunk_pos = [struct.unpack("<Q", f["chunk_pos"])[0] for f, _ in _records(data, index_pos) if f["op"] == b"\x06"]
    out = []
    for pos in chunk_pos:
        fields, body = next(_records(data, pos))
        assert fields["op"] == b"\x05" and fields["compression"] == b"none"
        out += [d for f, d in _records(body) if f["op"] == b"\x02"]
    return out


# These recordings have no odometry (the robot "stands still"): the rules that check the scans and
# the progress against odometry are off.
NO_ODOM_RULES = ControllerConfig(safety=SafetyConfig(odom_frozen_s=0.0, lidar_check=False, progress_time_s=0.0))


def replay(ctl: Controller, scans) -> list:
    """Drive toward a goal while replaying scans (odometry fresh, robot standing still)."""
    outs = []
    for msg in scans:
        t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        ctl.on_odom(0.0, 0.0, 0.0, stamp=t, now=t)
        outs.append(ctl.handle_laserscan(msg, now=t))
    return outs


def check_replay(ctl: Controller, outs: list, policy) -> None:
    # these lidars scan at ~10 Hz: the policy acts once per control period (0.2 s), the scans in
    # between are decimated (the held command is re-checked by the guard, nothing to publish)
    silent = sum(o is None for o in outs)
    assert silent == ctl.counters["decimated"] and len(policy.seen) == len(outs) - silent
    outs = [o for o in outs if o is not None]
    assert len(outs) >= len(policy.seen) > 0
    assert all(o.status.state == "driving" for o in outs), \
        {o.status.state: o.status.message for o in outs if o.status.state != "driving"}
    for o in outs:
        assert math.isfinite(o.command.linear_m_s) and math.isfinite(o.command.angular_rad_s)
    beams = np.stack([s[: ctl.spec.num_beams] for s in policy.seen])
    assert np.all(np.isfinite(beams)) and np.all((beams > 0) & (beams <= ctl.spec.max_range_m))
    angles = np.asarray(ctl.spec.beam_angles_deg)
    behind = (angles >= 135) & (angles <= 225)  # outside a 240 deg field of view centred forward
    assert np.all(beams[:, behind] == ctl.spec.max_range_m), "no-return beams behind a 240 deg lidar"
    front = (angles <= 90) | (angles >= 270)
    assert (beams[:, front] < ctl.spec.max_range_m).mean() > 0.3, "walls of the room seen in front"


def test_exp1_dat_replay(fake_policy):
    scans = list(exp1_scans(_need("exp1.dat")))
    assert len(scans) == 756
    policy = fake_policy()
    ctl = Controller(policy, NO_ODOM_RULES)
    ctl.set_goal(2.0, 1.0)
    check_replay(ctl, replay(ctl, scans), policy)
    assert ctl.status.counters["rejected_scans"] == 0


def test_lsm_demo_bag_replay(fake_policy):
    rosbags = pytest.importorskip("rosbags.typesys")
    ts = rosbags.get_typestore(rosbags.Stores.ROS1_NOETIC)
    raw = bag_messages(_need("lsm_demo.bag"))
    assert len(raw) >= 278
    scans = [ts.deserialize_ros1(r, "sensor_msgs/msg/LaserScan") for r in raw]
    assert {len(s.ranges) for s in scans} == {681} and scans[0].header.frame_id == "/laser"
    policy = fake_policy()
    ctl = Controller(policy, NO_ODOM_RULES)
    ctl.set_goal(2.0, -1.0)
    check_replay(ctl, replay(ctl, scans), policy)


# ---- the lidar rules on real data (issue 33): a healthy real lidar never reads as failing ---------
def exp1_odometry(path: Path) -> list[tuple[float, float, float, float]]:
    """(t, x, y, yaw) per scan line of exp1.dat from its wheel encoders (README: 2000 counts per
    turn, wheel radius 77 mm, half wheel base 165 mm), integrated as a differential drive."""
    per_count = 2.0 * math.pi * 0.077 / 2000.0
    x = y = yaw = 0.0
    out, prev = [], None
    for line in path.read_text().splitlines():
        tok = line.split()
        if len(tok) < 706:
            continue
        t, left, right = int(tok[0]) * 1e-6, int(tok[2]), int(tok[3])
        if prev is not None:
            dl, dr = (left - prev[0]) * per_count, (right - prev[1]) * per_count
            d, dth = (dl + dr) / 2.0, (dr - dl) / (2.0 * 0.165)
            x += d * math.cos(yaw + dth / 2.0)
            y += d * math.sin(yaw + dth / 2.0)
            yaw += dth
        prev = (left, right)
        out.append((t, x, y, yaw))
    return out


LIDAR_RULES_ON = ControllerConfig(safety=SafetyConfig(odom_frozen_s=0.0, progress_time_s=0.0))


def _lidar_rule_counts(ctl: Controller) -> dict[str, int]:
    return {k: ctl.counters[k] for k in ("lidar_failed", "lidar_paused", "lidar_unproven", "frozen")}


def test_exp1_dat_with_its_wheel_odometry_never_reads_as_a_failing_lidar(fake_policy):
    """The Hokuyo recording (about half its readings 0) replayed with the robot's own wheel
    odometry and every lidar rule on: 0 lidar_failed (the old memory check: 82 of 756 scans)."""
    path = _need("exp1.dat")
    ctl = Controller(fake_policy(), LIDAR_RULES_ON)
    ctl.set_goal(20.0, 1.0)
    odom = exp1_odometry(path)
    assert math.hypot(odom[-1][1], odom[-1][2]) > 5.0  # the robot really drove
    states = set()
    for msg, (t, x, y, yaw) in zip(exp1_scans(path), odom):
        ctl.on_odom(x, y, yaw, stamp=t - 1e-3, now=t)
        out = ctl.handle_laserscan(msg, now=t)
        if out is not None:
            states.add(out.status.state)
    assert _lidar_rule_counts(ctl) == {"lidar_failed": 0, "lidar_paused": 0, "lidar_unproven": 0, "frozen": 0}
    assert states == {"driving"}


def test_lsm_demo_bag_with_every_lidar_rule_on_never_reads_as_failing(fake_policy):
    rosbags = pytest.importorskip("rosbags.typesys")
    ts = rosbags.get_typestore(rosbags.Stores.ROS1_NOETIC)
    scans = [ts.deserialize_ros1(r, "sensor_msgs/msg/LaserScan") for r in bag_messages(_need("lsm_demo.bag"))]
    ctl = Controller(fake_policy(), LIDAR_RULES_ON)
    ctl.set_goal(2.0, -1.0)
    outs = replay(ctl, scans)
    assert _lidar_rule_counts(ctl) == {"lidar_failed": 0, "lidar_paused": 0, "lidar_unproven": 0, "frozen": 0}
    assert {o.status.state for o in outs if o is not None} == {"driving"}


def test_an_lds02_like_lidar_with_nan_and_varying_ray_counts_never_reads_as_failing(fake_policy):
    """LDS-02 format (ld08_driver): about 380-390 rays a scan, angle_min/max varying around 0
    and 2 pi, NaN for no return, range_max 100: driving through a room, 0 lidar rules act."""
    from tests.runtime.lidar_world import cast

    rng = np.random.default_rng(5)
    ctl = Controller(fake_policy(), LIDAR_RULES_ON)
    ctl.set_goal(1.5, 0.8)
    x = y = yaw = 0.0
    for k in range(60):
        t = 0.2 * k
        n = int(rng.integers(378, 392))
        amin = float(rng.normal(0.0, 0.01))
        inc = 2 * math.pi / n
        a = yaw + amin + inc * np.arange(n)
        r = cast(x, y, a, [(0.8, -0.6, 0.2)], 2.2, max_range=8.0) + rng.normal(0.0, 0.005, n)
        r[rng.random(n) < 0.05] = np.nan  # dropouts: NaN
        msg = SimpleNamespace(
            header=SimpleNamespace(stamp=SimpleNamespace(sec=int(t), nanosec=int(round((t % 1) * 1e9))), frame_id="base_scan"),
            angle_min=amin, angle_max=amin + inc * (n - 1), angle_increment=inc, range_min=0.0, range_max=100.0,
            ranges=r.astype(np.float32), time_increment=0.0, scan_time=0.2)
        ctl.on_odom(x, y, yaw, stamp=t, now=t)
        out = ctl.handle_laserscan(msg, now=t)
        assert out is None or out.status.state in ("driving", "reached"), out.status
        v, w = (out.command.linear_m_s, out.command.angular_rad_s) if out is not None else (0.0, 0.0)
        x, y, yaw = x + v * 0.2 * math.cos(yaw), y + v * 0.2 * math.sin(yaw), yaw + w * 0.2
    assert _lidar_rule_counts(ctl) == {"lidar_failed": 0, "lidar_paused": 0, "lidar_unproven": 0, "frozen": 0}
    assert ctl.counters["commands"] > 20
