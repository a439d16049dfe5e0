"""The robot's topology: a zenoh router (like rmw_zenohd), the robot's nodes as peers connected
to it, and the runtime as a client of the router (tb3nav's default mode)."""

from __future__ import annotations

import json
import time

import zenoh

from tb3nav.bridge import codec, wire
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import SessionConfig, open_session


def test_runtime_through_a_router(endpoint, procs, heading_model, wait_until) -> None:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    router = zenoh.open(conf)
    # a "ros2 topic list"-like observer on the robot side: a peer of the router
    obs_sess = open_session(SessionConfig(mode="peer", connect=[endpoint]))
    obs = ZenohNode(obs_sess, "observer")
    status = obs.create_subscription("mock_robot/status", codec.STRING, depth=100)
    try:
        procs.start("mock", "mock-robot", "--stage", "1", "--mode", "peer", "--connect", endpoint, "--rate-factor", "4")
        rt = procs.start("runtime", "run", "--transport", "zenoh", "--model", str(heading_model),
                         "--connect", endpoint, "--goal=0.8,0.6")
        # graph: the runtime's node and endpoints are visible through the router
        def graph() -> set[str]:
            keys = set()
            for reply in obs_sess.liveliness().get("@ros2_lv/0/**", timeout=1.0):
                if reply.ok is not None:
                    keys.add(str(reply.ok.key_expr))
            return keys

        want_rt = {("NN", None), ("MS", "/scan"), ("MS", "/odom"), ("MS", "/goal_pose"), ("MP", "/cmd_vel"),
                   ("MP", "/tb3nav/status")}
        want_mock = {("NN", None), ("MP", "/scan"), ("MP", "/odom"), ("MS", "/cmd_vel"), ("MS", "/goal_pose")}

        def endpoints(node_name: str) -> set:
            infos = [wire.parse_liveliness_key(k) for k in graph()]
            return {(i.kind, i.topic) for i in infos if i.node_name == node_name}

        assert wait_until(lambda: want_rt <= endpoints("tb3nav"), timeout=30), endpoints("tb3nav")
        assert wait_until(lambda: want_mock <= endpoints("tb3_mock_robot"), timeout=30)
        # the runtime drives the robot to its goal through the router (runtime reports 'reached')
        assert wait_until(lambda: "goal (0.800, 0.600) reached" in rt.log_path.read_text(), timeout=40)
        assert wait_until(lambda: status.received > 0, timeout=5)  # robot topics reach router peers
    finally:
        obs.close()
        obs_sess.close()
        router.close()
        time.sleep(0)
