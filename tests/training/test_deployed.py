"""The deployed condition (training/deployed.py through training/rollout.py): the runtime's
SafetyGuard fed each scan with its stamp and timing and the lagged 20 Hz odometry of a rotating
lidar sim; a goal dropped by the progress checker ends the episode as a failure; rule counts per
episode and set; collisions attributed to the rule that held the robot."""

from __future__ import annotations

import json
import shutil
from collections import Counter

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.sim.scenarios import Scenario
from tb3nav.sim.worlds import GoalRule, MovingCircle, World, stage_world
from tb3nav.training import rollout as R
from tb3nav.training.deployed import DEPLOYED_SIM, DeployedSafety, runtime_guard
from tb3nav.training.worldsets import WorldSet

V1 = PolicyContract()


class Fixed:
    def __init__(self, action: int) -> None:
        self.contract, self.action = V1, action

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        return np.full(len(states), self.action, dtype=np.int64)


def line_set(n: int = 1) -> WorldSet:
    scen = tuple(Scenario(-1.0, 0.2 * k, 0.0, 0.5, 0.2 * k) for k in range(n))
    return WorldSet("line", "stage", (stage_world(1),), (scen,), ((1.5,) * n,))


class Spy(DeployedSafety):
    """The runtime guard, recording what the engine hands it."""

    def __init__(self, contract, n):
        super().__init__(contract, n)
        self.calls = []

    def filter(self, ranges, pose, t, v, w, geometry=None, stamp=None, odom=None, active=None):
        self.calls.append(dict(pose=pose.copy(), t=t.copy(), geometry=geometry, stamp=None if stamp is None else
                               stamp.copy(), odom=None if odom is None else (odom[0].copy(), odom[1].copy())))
        out = super().filter(ranges, pose, t, v, w, geometry, stamp, odom, active)
        self.calls[-1]["latest"] = [g.odom.latest for g in self.guards]
        return out


def test_the_guard_gets_the_rotating_scans_timing_and_the_lagged_odometry():
    made = []

    def factory(contract, n):
        made.append(Spy(contract, n))
        return made[-1]

    cfg = R.RolloutConfig(min_time_s=2.0, time_factor=0.0, sim=dict(DEPLOYED_SIM))
    R.run_set(Fixed(V1.actions.omegas_rad_s.index(1.5)), line_set(), cfg, guard=factory)
    calls = made[0].calls
    assert len(calls) == 10
    g = calls[0]["geometry"]
    assert (g.time_increment, g.scan_time) == (pytest.approx(0.2 / 360), pytest.approx(0.2))
    for k, c in enumerate(calls):
        now = 0.2 * k
        assert c["t"][0] == pytest.approx(now)
        assert c["stamp"][0] == pytest.approx(now - 0.2)  # the revolution's start
        stamps, poses = c["odom"]
        assert stamps[0, -1] == pytest.approx(now - 0.05)  # 50 ms late
        np.testing.assert_allclose(np.diff(stamps[0]), 0.05, atol=1e-9)  # 20 Hz
        np.testing.assert_allclose(c["pose"][0], poses[0, -1])  # the newest odometry is the guard's pose
        assert c["latest"][0][0] == pytest.approx(now - 0.05)  # ... and its history's newest
    # the policy turned at 1.5 rad/s: the odometry of 50 ms ago is 0.075 rad behind the truth
    last = calls[-1]
    assert last["odom"][1][0, -1, 2] == pytest.approx(1.5 * (0.2 * 9 - 0.05), abs=1e-6)


def test_nominal_timing_without_rotation_gives_no_history():
    made = []

    def factory(contract, n):
        made.append(Spy(contract, n))
        return made[-1]

    R.run_set(Fixed(2), line_set(), R.RolloutConfig(min_time_s=1.0, time_factor=0.0), guard=factory)
    c = made[0].calls[2]
    assert c["odom"] is None and c["stamp"][0] == pytest.approx(c["t"][0])
    assert (c["geometry"].time_increment, c["geometry"].scan_time) == (0.0, 0.0)


def test_a_goal_dropped_by_the_progress_checker_is_a_failure():
    """Circling at 0.15 m/s and 1.5 rad/s (a 0.1 m circle) never gets 0.5 m from the checkpoint:
    after 20 s of driving the progress checker drops the goal: the episode ends, 'stuck'."""
    circle = Fixed(V1.actions.omegas_rad_s.index(1.5))
    cfg = R.RolloutConfig(sim=dict(DEPLOYED_SIM))
    res = R.run_set(circle, line_set(2), cfg, guard=runtime_guard)
    for e in res.episodes:
        assert e["outcome"] == "stuck" and e["spl"] == 0.0 and e["time_ratio"] is None
        assert 20.0 <= e["time_s"] <= 21.0 and e["steps"] < e["max_steps"]
        assert e["rules"]["stuck"] == 1 and e["held_by"] == "stuck"
    s = res.summary
    assert s["success_rate"] == 0.0 and s["stuck_rate"] == 1.0 and s["timeout_rate"] == 0.0
    assert s["rule_episodes"]["stuck"] == 2 and s["collision_held_rate"] == 0.0
    alone = R.run_set(circle, line_set(2), R.RolloutConfig())
    assert {e["outcome"] for e in alone.episodes} == {"timeout"} and "rules" not in alone.episodes[0]


class Holder:
    """A guard whose lidar rule holds every env still (as ``lidar_failed`` would)."""

    def __init__(self, contract, n):
        self.acted = np.zeros(n, dtype=bool)
        self.dropped = np.zeros(n, dtype=bool)
        self.held = np.full(n, "", dtype=object)
        self.rule_steps = [Counter() for _ in range(n)]
        self.hold_from = 3  # steps driven before the rule holds

    def filter(self, ranges, pose, t, v, w, geometry, stamp=None, odom=None, active=None):
        v, w = np.array(v, dtype=float), np.array(w, dtype=float)
        for i in range(len(v)):
            if active is not None and not active[i]:
                continue
            if t[i] >= 0.2 * self.hold_from - 1e-9:
                v[i] = w[i] = 0.0
                self.held[i] = "lidar_failed"
                self.acted[i] = True
                self.rule_steps[i].update(["lidar_failed"])
            else:
                self.held[i] = ""
        return v, w

    def reset(self, idx):
        pass

    def new_goal(self, idx):
        pass


def mover_set() -> WorldSet:
    """A cylinder sweeping along y = 0 through the robot's start (and back) at 0.3 m/s; a second
    robot far off its path."""
    mover = MovingCircle(0.15, "loop", waypoints=((1.5, 0.0), (-1.5, 0.0)), speed=0.3)
    world = World("sweep", np.zeros((0, 4)), np.zeros(0, bool), np.zeros((0, 3)), (mover,), (-3, 3, -3, 3),
                  (0.0, 0.0, 0.0), GoalRule("uniform", low=-0.5, high=0.5))
    scen = (Scenario(-0.5, 0.0, np.pi, -0.5, -2.0, 0.0), Scenario(0.0, 2.0, 0.0, 2.0, 2.0, 0.0))
    return WorldSet("sweep", "stage", (world,), (scen,), ((2.0, 2.0),))


def test_rule_counts_and_a_collision_held_by_a_rule():
    res = R.run_set(Fixed(2), mover_set(), R.RolloutConfig(min_time_s=20.0, time_factor=0.0), guard=Holder)
    struck, far = res.episodes
    assert struck["outcome"] == "collision" and struck["contact_linear_m_s"] == 0.0
    assert struck["held_by"] == "lidar_failed"  # not "struck while standing": a rule held it there
    assert struck["rules"] == {"lidar_failed": struck["steps"] - 3}
    assert far["outcome"] == "timeout" and far["held_by"] is None and far["rules"] == {"lidar_failed": 97}
    s = res.summary
    assert s["collision_held_rate"] == 0.5 and s["collision_held_by"] == {"lidar_failed": 1}
    assert s["rule_steps"] == {"lidar_failed": struck["steps"] - 3 + 97} and s["rule_episodes"] == {"lidar_failed": 2}
    assert s["collision_driving_rate"] == 0.0


def test_the_runtime_guard_names_its_state_and_counts_rules_per_episode():
    g = DeployedSafety(V1, 2)
    dead = np.zeros((2, 360), np.float32)  # a lidar dead from boot: never proven, never driven
    dead[1] = 2.0
    for k in range(3):
        v, w = g.filter(dead, np.zeros((2, 3)), np.full(2, 0.2 * k), np.full(2, 0.15), np.zeros(2))
    assert v[0] == 0.0 and g.held[0] == "lidar_unproven" and g.rule_steps[0]["lidar_unproven"] == 3
    assert v[1] == 0.15 and g.held[1] == "" and g.rule_steps[1] == Counter() and not g.dropped.any()
    g.filter(dead, np.zeros((2, 3)), np.full(2, 0.6), np.full(2, 0.15), np.zeros(2), active=np.array([False, True]))
    assert g.rule_steps[0]["lidar_unproven"] == 3  # an ended episode is not stepped
    g.reset(np.array([0]))
    assert g.rule_steps[0] == Counter() and g.held[0] == ""


def test_the_table_shows_rule_counts_and_stuck_against_alone(tmp_path):
    from tb3nav.benchmarks import general_table

    folder = tmp_path / "general"
    shutil.copytree(general_table.RESULTS, folder)
    f = folder / "model__procedural_moving__deployed.json"
    d = json.loads(f.read_text())
    alone = {(e["world"], e["scenario"]): e["outcome"]
             for e in json.loads((folder / "model__procedural_moving__nominal.json").read_text())["episodes"]}
    eps = d["episodes"]
    for e in eps:
        e["rules"], e["held_by"] = {}, None
        if e["outcome"] == "stuck":  # the stored drops: this test counts its own one
            e["outcome"] = "timeout"
    eps[0]["rules"] = {"collision_stop": 4, "lidar_failed": 3}
    eps[1]["rules"] = {"collision_stop": 2}
    hit = next(e for e in eps if e["outcome"] == "collision")
    hit["held_by"] = "lidar_failed"
    goal = next(e for e in eps if e["outcome"] == "goal" and alone[(e["world"], e["scenario"])] != "timeout")
    goal["outcome"] = "stuck"
    f.write_text(json.dumps(d))
    rows = general_table.render_text(folder).splitlines()
    row = next(x for x in rows if x.startswith("| procedural_moving | general (learned) | collision_stop"))
    cells = row.split(" | ")
    assert cells[2] == "collision_stop 6 (2), lidar_failed 3 (1)"
    assert cells[3] == "3" and cells[4] == "1 (1)" and cells[5].rstrip(" |") == "lidar_failed 1"
    main = next(x for x in rows if x.startswith("| procedural_moving | general (learned) |") and "->" in x)
    n = len(eps)
    assert main.split(" | ")[5] == f"{100 / n:.1f} %" and main.split(" | ")[7] == f"{100 / n:.1f} %"
