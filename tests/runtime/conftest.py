"""Fixtures for the controller/safety/messages tests: a fake policy and rosbags messages."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract


@dataclass
class FakePolicy:
    """Deterministic policy: turns toward the goal (the action whose omega best matches
    2 * heading), or always ``fixed`` if set. Records the states it saw."""

    contract: PolicyContract = field(default_factory=PolicyContract)
    fixed: int | None = None
    raises: BaseException | None = None
    seen: list = field(default_factory=list)

    def act(self, state: np.ndarray) -> int:
        if self.raises is not None:
            raise self.raises
        self.seen.append(np.array(state, copy=True))
        if self.fixed is not None:
            return self.fixed
        omegas = np.asarray(self.contract.actions.omegas_rad_s)
        return int(np.argmin(np.abs(omegas - 2.0 * float(state[-1]))))


@pytest.fixture
def fake_policy():
    return FakePolicy


class RosMsgs:
    """Builders for ROS 2 Jazzy messages from rosbags' typestore (rclpy's field layout)."""

    def __init__(self) -> None:
        from rosbags.typesys import Stores, get_typestore

        self.ts = get_typestore(Stores.ROS2_JAZZY)
        self.T = self.ts.types

    def time(self, t: float):
        sec = math.floor(t)
        return self.T["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)

    def header(self, t: float, frame: str):
        return self.T["std_msgs/msg/Header"](stamp=self.time(t), frame_id=frame)

    def laserscan(self, ranges, t: float = 0.0, angle_min: float = 0.0, angle_increment: float | None = None,
                  angle_max: float | None = None, range_min: float = 0.12, range_max: float = 3.5,
                  frame: str = "base_scan"):
        r = np.asarray(ranges, dtype=np.float32)
        n = len(r)
        inc = (2 * math.pi / 360) if angle_increment is None else angle_increment
        amax = angle_min + (n - 1) * inc if angle_max is None else angle_max
        return self.T["sensor_msgs/msg/LaserScan"](
            header=self.header(t, frame), angle_min=float(angle_min), angle_max=float(amax),
            angle_increment=float(inc), time_increment=0.0, scan_time=0.2, range_min=float(range_min),
            range_max=float(range_max), ranges=r, intensities=np.zeros(n, dtype=np.float32))

    def odometry(self, x: float, y: float, yaw: float, t: float = 0.0, quat=None, frame: str = "odom"):
        T = self.T
        qx, qy, qz, qw = quat if quat is not None else (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw))
        pwc = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36))
        v3 = T["geometry_msgs/msg/Vector3"]
        tw = T["geometry_msgs/msg/Twist"](linear=v3(x=0.0, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0))
        twc = T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36))
        return T["nav_msgs/msg/Odometry"](header=self.header(t, frame), child_frame_id="base_footprint",
                                          pose=pwc, twist=twc)

    def pose_stamped(self, x: float, y: float, frame: str = "odom", t: float = 0.0):
        T = self.T
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        return T["geometry_msgs/msg/PoseStamped"](header=self.header(t, frame), pose=pose)


@pytest.fixture(scope="session")
def ros_msgs():
    pytest.importorskip("rosbags")
    return RosMsgs()


def write_onnx_policy(path, contract: PolicyContract | None = None, seed: int = 0, meta: dict | None = None):
    """A tiny tb3nav-format ONNX policy (Gemm-Relu-Gemm-ArgMax, random weights) built with
    the onnx package (no torch), with the contract in its metadata as ``tb3nav export`` writes it."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    from tb3nav.runtime.policy import ACTION_OUTPUT, CONTRACT_KEY, FORMAT_KEY, FORMAT_VERSION, INPUT_NAME, Q_OUTPUT

    contract = contract or PolicyContract()
    sd, na = contract.state.state_dim, contract.actions.num_actions
    rng = np.random.default_rng(seed)
    w1 = numpy_helper.from_array(rng.normal(0, 0.3, (64, sd)).astype(np.float32), "w1")
    b1 = numpy_helper.from_array(np.zeros(64, np.float32), "b1")
    w2 = numpy_helper.from_array(rng.normal(0, 0.3, (na, 64)).astype(np.float32), "w2")
    b2 = numpy_helper.from_array(np.zeros(na, np.float32), "b2")
    nodes = [
        helper.make_node("Gemm", [INPUT_NAME, "w1", "b1"], ["h"], transB=1),
        helper.make_node("Relu", ["h"], ["hr"]),
        helper.make_node("Gemm", ["hr", "w2", "b2"], [Q_OUTPUT], transB=1),
        helper.make_node("ArgMax", [Q_OUTPUT], [ACTION_OUTPUT], axis=1, keepdims=0),
    ]
    graph = helper.make_graph(
        nodes, "policy",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT, ["batch", sd])],
        [helper.make_tensor_value_info(Q_OUTPUT, TensorProto.FLOAT, ["batch", na]),
         helper.make_tensor_value_info(ACTION_OUTPUT, TensorProto.INT64, ["batch"])],
        initializer=[w1, b1, w2, b2],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    props = {FORMAT_KEY: FORMAT_VERSION, CONTRACT_KEY: contract.to_json()}
    props.update(meta or {})
    for k, v in props.items():
        p = model.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(model, str(path))
    return path


@pytest.fixture
def onnx_policy_file(tmp_path):
    return write_onnx_policy(tmp_path / "policy.onnx")


@pytest.fixture
def make_onnx_policy_file(tmp_path):
    def make(name: str = "policy.onnx", **kw):
        return write_onnx_policy(tmp_path / name, **kw)

    return make


def guard_step(g, ranges, geometry, pose, now, linear, angular, stamp=None, odom_stamp=None):
    """One proposed command through ``SafetyGuard`` as an adapter feeds it: the odometry pose
    (stamped ``odom_stamp``, default ``now``; not recorded in the guard's history), then the scan
    (stamped ``stamp``, default ``now``) with the proposal."""
    from tb3nav.runtime.safety import Proposal
    from tb3nav.core.scan import read_scan

    g.on_odom(pose, now if odom_stamp is None else odom_stamp, now, record=False)
    scan = read_scan(ranges, geometry, g.max_range_m)
    return g.step(scan, now if stamp is None else stamp, now, propose=lambda: Proposal(linear, angular))
