"""The one evaluation engine (training/rollout.py) and its world sets (training/worldsets.py):
metrics pinned by hand-computed episodes, every world kind, the CLI = the library, the guard hook."""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.sim.nav2map import OFFICE_MAP
from tb3nav.sim.scenarios import Scenario
from tb3nav.sim.worlds import stage_world
from tb3nav.training import rollout as R
from tb3nav.training.worldsets import (OPTIMAL_MARGIN_M, WorldSet, map_set, optimal_length, optimal_planner,
                                       planner_for, procedural_set, stage_set, worlds_set, write_scenario_file)

ROOT = Path(__file__).resolve().parents[2]
PLAZA = ROOT / "sim" / "maps" / "plaza.yaml"
V1 = PolicyContract()


def general_contract() -> PolicyContract:
    from tb3nav.training.train_config import make_config

    return make_config("general").contract


class Fixed:
    """A policy that always takes one action."""

    def __init__(self, contract: PolicyContract, action: int) -> None:
        self.contract, self.action = contract, action

    def act_batch(self, states: np.ndarray) -> np.ndarray:
        return np.full(len(states), self.action, dtype=np.int64)


def straight(contract: PolicyContract = V1) -> Fixed:
    return Fixed(contract, contract.actions.omegas_rad_s.index(0.0))


def stop_policy() -> Fixed:
    c = general_contract()
    return Fixed(c, [c.actions.command(a) for a in range(c.actions.num_actions)].index((0.0, 0.0)))


def line_set(optimal_m: float = 1.5) -> WorldSet:
    """Stage 1 (an empty arena), one scenario: 1.5 m straight ahead, optimal length given."""
    scen = (Scenario(-1.0, 0.0, 0.0, 0.5, 0.0),)
    return WorldSet("line", "stage", (stage_world(1),), (scen,), ((optimal_m,),))


# ------------------------------------------------------------------ hand-computed episodes
def test_straight_episode_by_hand():
    """0.15 m/s x 0.2 s = 0.03 m per step; within the 0.2 m tolerance after 44 steps (1.32 m
    driven, 0.18 m left; 43 steps leave 0.21 m): time 8.8 s; T_opt = 1.5 m / 0.15 m/s = 10 s."""
    res = R.run_set(straight(), line_set(), R.RolloutConfig(seed=0))
    (e,) = res.episodes
    assert e["outcome"] == "goal" and e["steps"] == 44
    assert e["time_s"] == pytest.approx(8.8) and e["path_length_m"] == pytest.approx(1.32, abs=1e-6)
    assert e["optimal_time_s"] == pytest.approx(10.0) and e["time_ratio"] == pytest.approx(0.88)
    assert e["spl"] == pytest.approx(1.0)           # driven 1.32 < optimal 1.5: l / max(p, l) = 1
    assert e["time_efficiency"] == pytest.approx(0.5)  # 10 / clip(8.8, 20, 80): saturated
    assert e["max_steps"] == 500                     # max(100 s, 10 x 10 s) / 0.2 s
    s = res.summary
    assert s["success_rate"] == 1.0 and s["mean_time_to_goal_s"] == pytest.approx(8.8)
    # the robot drives y = 0 in a 4 m arena: clearance 1.0 m minus 0.105 m... at least 1.7 m from the side walls
    assert e["min_clearance_m"] == pytest.approx(min(e["min_clearance_m"], e["p5_clearance_m"]))


def test_spl_and_time_ratio_when_the_path_is_longer_than_optimal():
    res = R.run_set(straight(), line_set(optimal_m=1.2))
    (e,) = res.episodes
    assert e["spl"] == pytest.approx(1.2 / 1.32, abs=1e-6)
    assert e["time_ratio"] == pytest.approx(8.8 / 8.0)


def test_optimal_time_is_at_the_top_speed():
    assert R.optimal_time_s(1.5, V1) == pytest.approx(10.0)
    assert R.optimal_time_s(1.5, general_contract()) == pytest.approx(10.0)  # max of the per-action speeds
    cfg = R.RolloutConfig()
    assert R.step_limit(10.0, 0.2, cfg) == 500 and R.step_limit(30.0, 0.2, cfg) == 1500
    assert R.step_limit(30.0, 0.1, cfg) == 3000  # per scenario, in time


def _ep(outcome: str, time_s: float, path: float, optimal: float, p5: float = 0.2, mn: float = 0.1) -> dict:
    code = {"goal": 1, "collision": 2, "timeout": 3}[outcome]
    steps = int(round(time_s / 0.2))
    clear = np.array([mn] + [p5] * 40)
    return R.episode_record(code, steps, 0.2, path, optimal, optimal / 0.15, clear, 500)


def test_summary_by_hand():
    eps = [_ep("goal", 20.0, 3.0, 1.5), _ep("timeout", 100.0, 2.0, 1.5), _ep("collision", 4.0, 0.6, 1.5, mn=0.0),
           _ep("goal", 12.0, 1.5, 1.5)]
    s = R.summarise(eps)
    assert (s["success_rate"], s["collision_rate"], s["timeout_rate"]) == (0.5, 0.25, 0.25)
    assert s["mean_time_to_goal_s"] == pytest.approx(16.0)            # successes only
    assert s["mean_time_ratio"] == pytest.approx((2.0 + 1.2) / 2)     # T_opt 10 s
    assert s["spl"] == pytest.approx((0.5 + 0 + 0 + 1.0) / 4)          # over ALL episodes
    assert s["time_efficiency"] == pytest.approx((10 / 20 + 0 + 0 + 10 / 20) / 4)
    assert s["min_clearance_m"] == 0.0
    assert s["p5_clearance_m"] == pytest.approx(np.mean([e["p5_clearance_m"] for e in eps]))
    assert R.time_efficiency(True, 50.0, 10.0) == pytest.approx(0.2) and R.time_efficiency(False, 5.0, 10.0) == 0.0


def test_success_within_100_s_beside_success():
    """The step limit max(100 s, 10 T_opt) lets long scenarios run past 100 s; success within
    100 s counts those successes out (the same horizon for every scenario)."""
    eps = [_ep("goal", 20.0, 3.0, 1.5), _ep("goal", 100.0, 3.0, 1.5), _ep("goal", 100.2, 3.0, 1.5),
           _ep("timeout", 100.0, 2.0, 1.5)]
    s = R.summarise(eps)
    assert s["success_rate"] == 0.75 and s["success_100s_rate"] == 0.5
    long = R.RolloutConfig()
    assert R.step_limit(30.0, 0.2, long) * 0.2 == pytest.approx(300.0)  # T_opt 30 s: 10 T_opt > 100 s


def test_collisions_say_whether_the_robot_drove_into_the_contact():
    hit = [_ep("collision", 4.0, 0.6, 1.5, mn=0.0) for _ in range(2)]
    eps = hit + [_ep("goal", 12.0, 1.5, 1.5)]
    eps[0]["contact_linear_m_s"], eps[1]["contact_linear_m_s"] = 0.15, 0.0
    assert R.summarise(eps)["collision_driving_rate"] == pytest.approx(1 / 3)  # of all episodes
    eps[0]["contact_linear_m_s"] = None  # a record from before the field
    assert math.isnan(R.summarise(eps)["collision_driving_rate"])
    assert R.episode_record(1, 10, 0.2, 1.0, 1.0, 6.7, np.ones(3), 500, 0.15)["contact_linear_m_s"] is None  # a goal
    # in the engine: driving into stage 1's wall, and standing on stage 3's ring until a cylinder arrives
    into_wall = WorldSet("wall", "stage", (stage_world(1),), ((Scenario(-1.0, 0.0, math.pi, 0.5, 0.0),),), ((1.5,),))
    (e,) = R.run_set(straight(), into_wall, R.RolloutConfig(seed=0)).episodes
    assert e["outcome"] == "collision" and e["contact_linear_m_s"] == pytest.approx(0.15)
    ring = WorldSet("ring", "stage", (stage_world(3),), ((Scenario(0.0, 0.85, 0.0, 0.0, 1.8),),), ((1.0,),))
    res = R.run_set(stop_policy(), ring, R.RolloutConfig(seed=0))
    (e,) = res.episodes
    assert e["outcome"] == "collision" and e["contact_linear_m_s"] == 0.0 and e["path_length_m"] == 0.0
    assert res.summary["collision_rate"] == 1.0 and res.summary["collision_driving_rate"] == 0.0


def test_optimal_length_is_the_shortest_not_the_followed_path():
    """One margin everywhere and no cost band: a leg 0.3 m from a wall of stage 1 (inner face at
    y = -1.85) is straight (length = distance), where the follower's planner (cost band) bends
    away from the wall."""
    w = stage_world(1)
    s = Scenario(-1.2, -1.55, 0.0, 1.2, -1.55)
    opt = optimal_planner(w, 0.105)
    assert opt.config.margin_m == OPTIMAL_MARGIN_M and opt.config.cost_weight == 0.0
    length = optimal_length(opt, s)
    assert length == pytest.approx(2.4, abs=0.03)
    from tb3nav.runtime.global_planner import path_length

    follow = planner_for(w, 0.105, 0.05, 0.3, 3.0).plan((s.start_x, s.start_y), (s.goal_x, s.goal_y))
    assert path_length(follow) > length + 0.1
    ws = stage_set(1, 5, seed=3)
    for sc, length in zip(ws.scenarios[0], ws.optimal_m[0]):
        assert length == pytest.approx(optimal_length(opt, sc))


# ------------------------------------------------------------------ every world kind
def _kinds(tmp_path) -> dict[str, WorldSet]:
    c = general_contract()
    f = write_scenario_file(tmp_path / "s.yaml", [Scenario(1.0, 5.0, 0.0, 6.5, 5.0), Scenario(5.0, 3.0, 1.57, 6.5, 7.0)])
    return {"stage": stage_set(2, 3, seed=1, contract=c), "procedural": procedural_set(2, moving=True, contract=c),
            "map": map_set(OFFICE_MAP, f), "worlds": worlds_set([OFFICE_MAP, PLAZA], 1, seed=2, min_distance_m=2.0)}


def test_always_stop_goes_nowhere_on_every_world_kind(tmp_path):
    """The --map bug: a v2 stop action was driven at the top speed. Every motion now goes through
    the contract's ActionSpec: (0, 0) stays put, and the v2 state's previous command is (0, 0)."""
    pol = stop_policy()
    seen = []
    orig = pol.act_batch

    def act(states):
        seen.append(states[:, -2:].copy())
        return orig(states)

    pol.act_batch = act
    for kind, ws in _kinds(tmp_path).items():
        res = R.run_set(pol, ws, R.RolloutConfig(min_time_s=2.0, time_factor=0.0))
        assert res.summary["kind"] == kind
        assert res.summary["success_rate"] == 0.0 and res.summary["timeout_rate"] == 1.0, kind
        for e in res.episodes:
            assert e["path_length_m"] == 0.0 and e["steps"] == 10, (kind, e)
    assert np.all(np.concatenate(seen) == 0.0)


def test_prev_cmd_is_the_command_sent():
    c = general_contract()
    seen = []
    pol = straight(c)
    orig = pol.act_batch
    pol.act_batch = lambda s: (seen.append(s[:, -2:].copy()), orig(s))[1]
    R.run_set(pol, line_set(), R.RolloutConfig(min_time_s=1.0, time_factor=0.0))
    assert seen[0].tolist() == [[0.0, 0.0]]
    assert len(seen) == 5 and all(np.allclose(x, [[0.15, 0.0]]) for x in seen[1:])


@pytest.mark.parametrize("kind", ["stage", "procedural", "map", "worlds"])
def test_cli_equals_library_per_episode(kind, tmp_path):
    from tb3nav.cli import main
    from tb3nav.training.baselines import make_baseline

    model = ROOT / "models" / "general.onnx"
    f = write_scenario_file(tmp_path / "s.yaml", [Scenario(1.0, 5.0, 0.0, 6.5, 5.0), Scenario(5.0, 3.0, 1.57, 6.5, 7.0)])
    where = {"stage": ["--stage", "2", "--episodes", "3", "--seed", "1"],
             "procedural": ["--worlds", "procedural_moving", "--episodes", "2"],
             "map": ["--map", str(OFFICE_MAP), "--scenarios", str(f)],
             "worlds": ["--map", str(OFFICE_MAP), str(PLAZA), "--scenarios", "1", "--seed", "2", "--min-distance", "2"]}
    out = tmp_path / "r.json"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["eval", str(model), "--compare", "model,apf", "--json", str(out), *where[kind]]) == 0
    d = json.loads(out.read_text())
    ws = _kinds(tmp_path)[kind]
    (got,) = d["sets"].values()
    from tb3nav.training.evaluate import load_policy

    m = load_policy(model)
    seed = {"stage": 1, "worlds": 2}.get(kind, 0)
    for name, pol in (("model", m), ("apf", make_baseline("apf", m.contract))):
        lib = R.result_json(R.run_set(pol, ws, R.RolloutConfig(seed=seed)))
        assert got[name]["episodes"] == lib["episodes"], (kind, name)
        assert d["set_kind"] == kind


# ------------------------------------------------------------------ guard hook and commands
class Recorder:
    def __init__(self, contract, n, scale=1.0):
        self.n, self.scale, self.calls, self.geometries = n, scale, [], []
        self.acted = np.zeros(n, dtype=bool)

    def filter(self, ranges, pose, t, v, w, geometry, **timing):
        self.calls.append((ranges.shape, pose.shape, t.copy(), v.copy(), w.copy()))
        self.geometries.append(geometry)
        return self.scale * v, w

    def reset(self, idx):
        pass

    def new_goal(self, idx):
        pass


def test_guard_sees_scan_pose_time_and_command_and_can_stop_the_robot():
    made = []

    def factory(contract, n, scale=1.0):
        made.append(Recorder(contract, n, scale))
        return made[-1]

    free = R.run_set(straight(), line_set())
    same = R.run_set(straight(), line_set(), guard=factory)
    assert same.episodes == free.episodes                      # identity guard: identical results
    shape, pose, t, v, w = made[0].calls[3]
    assert shape == (1, 360) and pose == (1, 3) and t.tolist() == [pytest.approx(0.6)]
    assert v.tolist() == [0.15] and w.tolist() == [0.0]
    held = R.run_set(straight(), line_set(), R.RolloutConfig(min_time_s=2.0, time_factor=0.0),
                     guard=lambda c, n: factory(c, n, 0.0))
    assert held.episodes[0]["outcome"] == "timeout" and held.episodes[0]["path_length_m"] == 0.0


def test_guard_gets_the_scan_the_state_was_built_from_lds02_included():
    made = []

    def factory(contract, n):
        made.append(Recorder(contract, n))
        return made[-1]

    R.run_set(straight(), line_set(), R.RolloutConfig(min_time_s=1.0, time_factor=0.0), guard=factory)
    assert made[0].geometries[0].num_ranges == 360                  # LDS-01
    from tb3nav.training.deployed import runtime_guard

    cfg = R.RolloutConfig(min_time_s=1.0, time_factor=0.0, sim={"lidar_model": "lds02"})
    R.run_set(straight(), line_set(), cfg, guard=factory)
    g = made[1].geometries[0]
    assert made[1].calls[0][0] == (1, g.num_ranges) and g.num_ranges != 360  # an LDS-02 scan, its own geometry
    assert R.run_set(straight(), line_set(), cfg, guard=runtime_guard).episodes[0]["steps"] == 5


def test_runtime_guard_uses_the_runtime_rule_objects():
    import tb3nav.runtime.safety as safety
    from tb3nav.training import deployed

    g = deployed.runtime_guard(V1, 3)
    assert deployed.SafetyGuard is safety.SafetyGuard and deployed.SafetyConfig is safety.SafetyConfig
    assert len(g.guards) == 3 and all(type(x) is safety.SafetyGuard for x in g.guards)
    # a wall 0.15 m ahead of the lidar: the runtime's collision rule blocks driving straight on
    ranges = np.full((3, 360), 3.0, np.float32)
    ranges[0, list(range(0, 30)) + list(range(330, 360))] = 0.15
    v, w = g.filter(ranges, np.zeros((3, 3)), np.zeros(3), np.full(3, 0.15), np.zeros(3))
    assert (v[0], w[0]) != (0.15, 0.0) and g.interventions[0] == 1
    assert v[1:].tolist() == [0.15, 0.15] and w[1:].tolist() == [0.0, 0.0] and g.interventions[1:] == [0, 0]


def test_continuous_commands_from_baselines_only():
    class Fake:
        continuous = True
        contract = V1

        def commands(self, s):
            return np.zeros(len(s)), np.zeros(len(s))

    with pytest.raises(ValueError, match="baselines only"):
        R.run_set(Fake(), line_set())
    from tb3nav.training.baselines import make_baseline

    r = R.run_set(make_baseline("dwa_continuous", V1), line_set())
    assert r.episodes[0]["outcome"] == "goal"


def test_world_set_checks():
    with pytest.raises(ValueError, match="kind"):
        WorldSet("x", "moon", (), (), ())
    with pytest.raises(ValueError, match="one optimal length"):
        WorldSet("x", "stage", (stage_world(1),), ((Scenario(0, 0, 0, 1, 1),),), ((),))
    assert math.isfinite(stage_set(3, 2, 0).optimal_m[0][0])


def test_eval_jobs_give_the_same_episodes(tmp_path):
    from tb3nav.cli import main

    out = {}
    for jobs in (1, 2):
        f = tmp_path / f"j{jobs}.json"
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["eval", "--compare", "dwa,apf", "--stage", "1", "--episodes", "3", "--jobs", str(jobs),
                         "--json", str(f)]) == 0
        out[jobs] = json.loads(f.read_text())["sets"]
    assert out[1] == out[2]


def test_eval_guard_runs_the_runtime_rules_and_says_so(tmp_path, monkeypatch):
    import tb3nav.training.rollout as rollout
    from tb3nav.cli import main
    from tb3nav.training.deployed import runtime_guard

    seen, real = [], rollout.run_set

    def spy(policy, world_set, config=None, guard=None, progress=None):
        seen.append(guard)
        return real(policy, world_set, config, guard=guard, progress=progress)

    monkeypatch.setattr(rollout, "run_set", spy)
    described = {}
    for flag in ([], ["--guard"]):
        f = tmp_path / f"g{len(flag)}.json"
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["eval", "--policy", "dwa", "--stage", "1", "--episodes", "2", "--no-progress",
                         "--json", str(f), *flag]) == 0
        described[bool(flag)] = json.loads(f.read_text())
    assert seen == [None, runtime_guard]
    assert "runtime SafetyGuard" in json.dumps(described[True])
    assert "runtime SafetyGuard" not in json.dumps(described[False])


def test_eval_jobs_with_the_model_run_the_models_stage(tmp_path):
    """Issue 36: ``--compare model,dwa --jobs 2`` built the set per job from the job's own policy
    (a baseline has no stage: exit 2); now one set is built once and handed to every job."""
    from tb3nav.cli import main

    model = str(ROOT / "models" / "general.onnx")
    out = {}
    for jobs in (1, 2):
        f = tmp_path / f"m{jobs}.json"
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["eval", model, "--compare", "model,dwa", "--episodes", "3", "--jobs", str(jobs),
                         "--json", str(f)]) == 0
        out[jobs] = json.loads(f.read_text())
    assert out[1]["sets"] == out[2]["sets"] and set(out[2]["sets"]["stage1"]) == {"model", "dwa"}
    assert (out[2]["stage"], out[2]["variant"]) == (1, "ros1")


def _eval_args(*argv: str):
    import argparse

    from tb3nav.training.cli_eval import add_arguments

    p = argparse.ArgumentParser()
    add_arguments(p)
    return p.parse_args(list(argv))


def test_one_variant_for_every_policy_of_a_call():
    """The variant is decided once: from the model's training config (baselines too), or
    --variant; a model trained on another variant than --variant is refused."""
    from types import SimpleNamespace

    from tb3nav.training.cli_eval import UsageError, build_set, decide_variant

    jazzy = SimpleNamespace(contract=general_contract(), stage=1, train_config={"variant": "jazzy"})
    args = _eval_args("m.onnx", "--compare", "dwa,model", "--stage", "1", "--episodes", "2")
    for names in (["dwa", "model"], ["dwa"]):
        ws = build_set(args, jazzy, names)
        assert ws.worlds[0].variant == "jazzy" and ws.name == "stage1-jazzy"
    assert decide_variant(_eval_args("--stage", "1"), None, ["dwa"]) == "ros1"
    assert decide_variant(_eval_args("--stage", "1", "--variant", "jazzy"), None, ["dwa", "apf"]) == "jazzy"
    explicit = _eval_args("m.onnx", "--stage", "1", "--variant", "ros1")
    with pytest.raises(UsageError, match="trained on the 'jazzy'"):
        decide_variant(explicit, jazzy, ["model", "dwa"])
    assert decide_variant(explicit, jazzy, ["dwa"]) == "ros1"  # the model only lends its contract
    assert decide_variant(_eval_args("m.onnx", "--variant", "jazzy"), jazzy, ["model"]) == "jazzy"


def test_eval_refuses_a_model_on_another_variant_and_records_the_variant(tmp_path, capsys):
    from tb3nav.cli import main

    model = str(ROOT / "models" / "general.onnx")  # trained on ros1
    assert main(["eval", model, "--compare", "model,dwa", "--variant", "jazzy", "--episodes", "2"]) == 2
    err = capsys.readouterr().err
    assert "--variant jazzy" in err and "'ros1'" in err
    f = tmp_path / "j.json"
    assert main(["eval", model, "--compare", "dwa,apf", "--stage", "1", "--variant", "jazzy", "--episodes", "2",
                 "--json", str(f)]) == 0
    d = json.loads(f.read_text())
    assert (d["stage"], d["variant"]) == (1, "jazzy") and list(d["sets"]) == ["stage1-jazzy"]
