"""The rclpy node follows a nav_msgs/Path on `plan` and, with map_yaml, plans and publishes `plan`.

Runs where ROS 2 Jazzy's rclpy is importable (skipped elsewhere). DDS stays on loopback (a
Fast DDS profile allowing only 127.0.0.1) on a random domain id. The test integrates the
commanded unicycle motion itself (5x real time) and publishes odometry and an open scan.
"""

from __future__ import annotations

import json
import math
import random
import time

import numpy as np
import pytest

LOOPBACK_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"><profiles>
  <transport_descriptors><transport_descriptor><transport_id>lo</transport_id><type>UDPv4</type>
    <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList></transport_descriptor></transport_descriptors>
  <participant profile_name="loopback_only" is_default_profile="true"><rtps>
    <userTransports><transport_id>lo</transport_id></userTransports><useBuiltinTransports>false</useBuiltinTransports>
    <builtin><initialPeersList><locator><udpv4><address>127.0.0.1</address></udpv4></locator></initialPeersList></builtin>
  </rtps></participant></profiles></dds>
"""


@pytest.fixture
def ros(tmp_path, monkeypatch):
    rclpy = pytest.importorskip("rclpy")
    profile = tmp_path / "fastdds-localhost.xml"
    profile.write_text(LOOPBACK_PROFILE)
    monkeypatch.setenv("FASTRTPS_DEFAULT_PROFILES_FILE", str(profile))
    monkeypatch.setenv("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(random.Random().randint(1, 200)))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(args=["test"])
    try:
        yield rclpy
    finally:
        rclpy.shutdown()


class Robot:
    """A peer node: integrates cmd_vel, publishes odom + scan, records cmd_vel/status/plan."""

    def __init__(self, rclpy, tb) -> None:
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from nav_msgs.msg import Odometry, Path
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan
        from std_msgs.msg import String

        self.peer = rclpy.create_node("peer")
        self.cmds, self.statuses, self.plans = [], [], []
        self.peer.create_subscription(TwistStamped, "cmd_vel", self.cmds.append, 10)
        self.peer.create_subscription(String, "tb3nav/status", lambda m: self.statuses.append(json.loads(m.data)), 50)
        self.peer.create_subscription(Path, "plan", self.plans.append, 10)
        self.scan_pub = self.peer.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        self.odom_pub = self.peer.create_publisher(Odometry, "odom", 10)
        self.plan_pub = self.peer.create_publisher(Path, "plan", 10)
        self.goal_pub = self.peer.create_publisher(PoseStamped, "goal_pose", 10)
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(tb)
        self.ex.add_node(self.peer)
        self.tb = tb
        self.pose = [0.0, 0.0, 0.0]
        self.M = (Odometry, LaserScan, PoseStamped, Path)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def step(self, dt_sim: float = 0.5, range_m: float = 3.0) -> None:
        Odometry, LaserScan, _, _ = self.M
        if self.cmds:
            v, w = self.cmds[-1].twist.linear.x, self.cmds[-1].twist.angular.z
            x, y, th = self.pose
            self.pose = [x + v * dt_sim * math.cos(th), y + v * dt_sim * math.sin(th), th + w * dt_sim]
        now = self.peer.get_clock().now().to_msg()
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = now, "odom"
        odom.pose.pose.position.x, odom.pose.pose.position.y = self.pose[0], self.pose[1]
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(self.pose[2] / 2), math.cos(self.pose[2] / 2)
        self.odom_pub.publish(odom)
        scan = LaserScan()
        scan.header.stamp, scan.header.frame_id = now, "base_scan"
        scan.angle_increment = 2 * math.pi / 360
        scan.angle_max = 2 * math.pi - scan.angle_increment
        scan.range_min, scan.range_max = 0.12, 3.5
        self._k = getattr(self, '_k', 0) + 1  # a real lidar's scans never repeat bit for bit
        scan.ranges = (np.full(360, range_m, dtype=np.float32) + np.float32(1e-4 * (self._k % 50))).tolist()
        self.scan_pub.publish(scan)
        self.spin(0.1)

    def path(self, points, frame: str = "odom"):
        from tb3nav.runtime.path_msgs import PathClasses, path_to_msg

        now = self.peer.get_clock().now().nanoseconds * 1e-9
        return path_to_msg(np.asarray(points), frame, now, PathClasses.from_rclpy())

    def close(self) -> None:
        self.ex.shutdown()
        self.tb.destroy_node()
        self.peer.destroy_node()


def test_live_node_follows_a_path(ros, fake_policy) -> None:
    from tb3nav.runtime.rclpy_node import Tb3NavNode

    tb = Tb3NavNode(fake_policy(), {"stale_timeout_s": 2.0, "lookahead_m": 0.3})
    r = Robot(ros, tb)
    try:
        r.spin(0.5)  # discovery
        for _ in range(3):
            r.step()
        r.plan_pub.publish(r.path([[0.0, 0.0], [0.6, 0.0], [0.6, 0.6]], frame="map"))
        r.spin(0.3)
        assert any("path_refused" in s["interventions"] for s in r.statuses), r.statuses[-3:]
        assert r.cmds[-1].twist.linear.x == 0.0
        r.plan_pub.publish(r.path([[0.0, 0.0], [0.6, 0.0], [0.6, 0.6]]))
        for _ in range(120):
            r.step()
            if r.statuses and r.statuses[-1]["state"] == "reached":
                break
        assert r.statuses[-1]["state"] == "reached", r.statuses[-1]
        assert math.hypot(r.pose[0] - 0.6, r.pose[1] - 0.6) <= 0.25 and r.pose[1] > 0.3
        assert r.statuses[-1]["goal"] == [0.6, 0.6]
    finally:
        r.close()


def test_live_node_plans_on_a_map(ros, fake_policy) -> None:
    from tb3nav.runtime.rclpy_node import Tb3NavNode
    from tb3nav.sim.nav2map import OFFICE_MAP

    tb = Tb3NavNode(fake_policy(), {"stale_timeout_s": 2.0, "map_yaml": str(OFFICE_MAP)})
    r = Robot(ros, tb)
    try:
        r.pose = [1.0, 5.0, 0.0]
        r.spin(0.5)
        r.step()
        _, _, PoseStamped, _ = r.M
        g = PoseStamped()
        g.header.frame_id = "odom"
        g.pose.position.x, g.pose.position.y = 6.0, 3.8
        r.goal_pub.publish(g)
        for _ in range(20):
            r.step(dt_sim=0.0)
            if r.plans:
                break
        assert r.plans, "no path published on plan"
        p = r.plans[-1].poses
        assert (p[0].pose.position.x, p[0].pose.position.y) == pytest.approx((1.0, 5.0))
        assert (p[-1].pose.position.x, p[-1].pose.position.y) == pytest.approx((6.0, 3.8))
        assert r.statuses[-1]["goal"] == [6.0, 3.8] and r.statuses[-1]["state"] == "driving"
    finally:
        r.close()
