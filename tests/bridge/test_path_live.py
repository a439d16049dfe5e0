"""Live over Zenoh: the runtime follows a nav_msgs/Path on `plan`, and plans itself with --map.

Two processes (``tb3nav mock-robot --map office.yaml --start ...`` and ``tb3nav run --transport
zenoh``) and the test as a third zenoh client; the scripted heading-follower ONNX model drives,
so the path follower alone gets it through the doorway.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from tb3nav.bridge import builders, codec, wire
from tb3nav.bridge.zenoh_node import ZenohNode
from tb3nav.bridge.session import SessionConfig, open_session
from tb3nav.runtime.path_msgs import PathClasses, path_from_msg, path_to_msg
from tb3nav.sim.nav2map import OFFICE_MAP

pytest.importorskip("onnx")

# corridor east, then south through the doorway at x = 6 into the room below
PATH = np.array([[1.0, 5.0], [6.0, 5.0], [6.0, 3.8]])


class Client:
    def __init__(self, endpoint: str, procs) -> None:
        self.procs = procs
        s = open_session(SessionConfig(mode="client", connect=[endpoint]), wait_s=30.0,
                         should_stop=lambda: any(p.poll() is not None for p, _ in procs.procs))
        self.node = ZenohNode(s, "tb3nav_test", "/", own_session=True)
        self.topics = {n: self.node.create_subscription(n, t, wire.RELIABLE_QOS, depth=50).topic
                       for n, t in (("tb3nav/status", codec.STRING), ("mock_robot/status", codec.STRING),
                                    ("plan", codec.PATH))}
        self.mock: dict | None = None
        self.runtime: dict | None = None
        self.states: list[str] = []
        self.plans: list[np.ndarray] = []
        self.collisions = 0

    def pump(self, timeout: float = 0.05) -> None:
        for rec in self.node.poll(timeout):
            if rec.topic == self.topics["mock_robot/status"]:
                self.mock = json.loads(rec.msg.data)
                self.collisions = self.mock["collisions"]
            elif rec.topic == self.topics["tb3nav/status"]:
                self.runtime = json.loads(rec.msg.data)
                self.states.append(self.runtime["state"])
            elif rec.topic == self.topics["plan"]:
                self.plans.append(path_from_msg(rec.msg).points)

    def wait(self, pred, wall_s: float) -> bool:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            for p, _ in self.procs.procs:
                assert p.poll() is None, p.log_path.read_text()[-3000:]
            self.pump()
            if pred():
                return True
        return pred()

    def close(self) -> None:
        self.node.close()


def _start(procs, endpoint: str, model, *runtime_args: str) -> Client:
    procs.start("mock", "mock-robot", "--map", str(OFFICE_MAP), "--start=1.0,5.0,0.0", "--listen", endpoint,
                "--rate-factor", "6")
    procs.start("runtime", "run", "--transport", "zenoh", "--model", str(model), "--connect", endpoint,
                "--connect-wait", "30", *runtime_args)
    c = Client(endpoint, procs)
    assert c.wait(lambda: c.mock is not None and c.runtime is not None, 60), "processes did not come up"
    return c


def test_follows_a_path_on_plan_over_zenoh(procs, endpoint, heading_model) -> None:
    c = _start(procs, endpoint, heading_model, "--lookahead", "0.6")
    try:
        pub = c.node.create_publisher("plan", codec.PATH, wire.RELIABLE_QOS)
        classes = PathClasses.from_typestore(codec.typestore())
        # refused first: a path in a frame the runtime cannot transform (no tf): zero command
        pub.publish(path_to_msg(PATH, "map", c.mock["t"], classes))
        assert c.wait(lambda: c.runtime and "path_refused" in c.runtime["interventions"], 20), c.runtime
        assert c.runtime["command"] == [0.0, 0.0]
        pub.publish(path_to_msg(PATH, "odom", c.mock["t"], classes))
        assert c.wait(lambda: c.runtime and c.runtime["state"] == "reached", 60), (c.runtime, c.mock)
        x, y, _ = c.mock["pose"]
        assert math.hypot(x - 6.0, y - 3.8) < 0.3 and c.collisions == 0, c.mock
        assert c.runtime["goal"] == [6.0, 3.8]
        assert "driving" in c.states
    finally:
        c.close()


def test_plans_on_the_map_and_publishes_plan(procs, endpoint, heading_model) -> None:
    c = _start(procs, endpoint, heading_model, "--map", str(OFFICE_MAP))
    try:
        goal_pub = c.node.create_publisher("goal_pose", codec.POSE_STAMPED, wire.RELIABLE_QOS)
        goal_pub.publish(builders.pose_stamped(30.0, 5.0, c.mock["t"], "odom"))  # outside the map
        assert c.wait(lambda: c.runtime and "plan_failed" in c.runtime["interventions"], 20), c.runtime
        assert "outside the map" in c.runtime["message"] and c.runtime["command"] == [0.0, 0.0]
        goal_pub.publish(builders.pose_stamped(6.0, 3.8, c.mock["t"], "odom"))
        assert c.wait(lambda: c.runtime and c.runtime["state"] == "reached", 60), (c.runtime, c.mock)
        assert c.plans, "no path published on plan"
        p = c.plans[-1]
        assert p[0] == pytest.approx([1.0, 5.0], abs=0.05) and p[-1] == pytest.approx([6.0, 3.8])
        x, y, _ = c.mock["pose"]
        assert math.hypot(x - 6.0, y - 3.8) < 0.3 and c.collisions == 0, c.mock
    finally:
        c.close()


def test_mock_robot_refuses_a_start_inside_an_obstacle(endpoint) -> None:
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "tb3nav", "mock-robot", "--map", str(OFFICE_MAP), "--start=2.0,1.6,0",
                        "--listen", endpoint, "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "start (2.0, 1.6)" in p.stderr and "robot radius" in p.stderr
    p = subprocess.run([sys.executable, "-m", "tb3nav", "mock-robot", "--map", str(OFFICE_MAP), "--start=2,1",
                        "--listen", endpoint], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "X,Y,YAW" in p.stderr


def test_demo_on_the_office_map(tmp_path) -> None:
    """`tb3nav demo --map`: the shipped stage 2 model crosses the office map to seeded goals
    >= 5 m apart with the runtime's planner; the MCAP has the plan, the PNG is drawn."""
    from pathlib import Path

    from tb3nav.bridge.demo import DemoConfig, map_demo_goals, run_demo

    model = Path(__file__).resolve().parents[2] / "models" / "stage2.onnx"
    if not model.is_file():
        pytest.skip("models/stage2.onnx not shipped in this checkout")
    start, goals = map_demo_goals(str(OFFICE_MAP), 3, seed=0)
    assert (start, goals) == map_demo_goals(str(OFFICE_MAP), 3, seed=0)
    prev = start[:2]
    for g in goals:
        assert math.hypot(g[0] - prev[0], g[1] - prev[1]) >= 5.0
        prev = g
    res = run_demo(DemoConfig(map_yaml=str(OFFICE_MAP), goals=2, rate_factor=6.0, out_dir=str(tmp_path)),
                   say=lambda s: None)
    assert [o.outcome for o in res.outcomes] == ["reached"] * 2, res.summary()
    assert res.runtime_alive and Path(res.png).stat().st_size > 10_000
    from mcap.reader import make_reader

    with open(res.mcap, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert "/plan" in topics and "/goal_pose" in topics
