"""Training as deployed (``TrainConfig.guard``): the runtime's safety rules between policy and sim.

The reference is the runtime's own ``SafetyGuard`` objects, stepped here one per env, fed the
scans the env's states were built from, the true pose, the episode time and the policy's
command; the env must execute exactly their commands (bit for bit), with fresh guards at
episode ends and world rebuilds and ``SafetyGuard.reset`` at new goals.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.runtime.conftest import guard_step
from tb3nav.runtime.safety import SafetyConfig, SafetyGuard
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.outcomes import OUTCOME_GOAL
from tb3nav.sim.scenarios import Scenario
from tb3nav.training.train_config import ConfigError, make_config, parse_set
from tb3nav.training.deployed import DeployedSafety
from tb3nav.training.envs import make_train_env


TINY = ["minutes=0", "episodes=0", "total_steps=1000", "tensorboard=false", "hidden=8", "batch_size=16", "train_start=32",
        "checkpoint_every=0"]
# a mixture with two slots that rebuild often and no actuation noise (the drive gets the command itself)
MIXTURE = {"stages": [1], "procedural_slots": 1, "envs_per_slot": 3, "regenerate_steps": 30,
           "latency_max_s": 0.0, "actuation_sigma": 0.0}


@pytest.fixture
def executed(monkeypatch):
    """Every BatchSim.step_velocity call's (sim, v, w): the commands the simulator executes."""
    calls = []
    original = BatchSim.step_velocity

    def spy(self, v, w, dt=None, active=None):
        calls.append((self, np.array(v, dtype=np.float64), np.array(w, dtype=np.float64)))
        return original(self, v, w, dt, active)

    monkeypatch.setattr(BatchSim, "step_velocity", spy)
    return calls


class Reference:
    """The runtime's rule objects, one per env of one BatchSim, stepped as the robot would."""

    def __init__(self, contract, n):
        self.contract = contract
        self.guards = [self._new() for _ in range(n)]

    def _new(self):
        return SafetyGuard.for_contract(SafetyConfig(), self.contract)

    def commands(self, task, v, w):
        """What the runtime sends for the envs' current scans, poses and episode times."""
        sim, dt = task.sim, task.config.contract.control_period_s
        out = []
        for i, g in enumerate(self.guards):
            step = guard_step(g, task.scans[i], task.geometries[i],
                              (float(sim.x[i]), float(sim.y[i]), float(sim.yaw[i])),
                              float(task.steps[i] * dt), float(v[i]), float(w[i]))
            out.append((step.linear, step.angular))
        return np.array(out, dtype=np.float64).reshape(-1, 2)

    def after(self, done, new_goal):
        for i in np.nonzero(done)[0]:
            self.guards[i] = self._new()
        for i in np.nonzero(new_goal & ~done)[0]:
            self.guards[i].reset()


def _check_states_from_kept_scans(env, obs):
    """The kept scans are the ones the states were built from (the reduced beams match)."""
    task, spec = env.task, env.config.contract.state
    for i in range(env.num_envs):
        beams = task.sim.reducer.reduce(task.scans[i], task.geometries[i])
        assert np.array_equal(np.minimum(beams, spec.max_range_m).astype(np.float32), obs[i, : spec.num_beams])


def _drive_and_compare(env, slots, steps, seed, executed, straight_share=0.7):
    """Step ``env`` with mostly-straight actions; after each step the commands every slot's sim
    executed must equal its reference guards' (and differ from the policy's somewhere)."""
    obs, _ = env.reset(seed=seed)
    contract = slots()[0].config.contract
    lin, ang = contract.actions.table()
    straight = int(np.flatnonzero((ang == 0.0) & (lin > 0.0))[0])
    rng = np.random.default_rng(seed)
    refs = {id(s): Reference(contract, s.num_envs) for s in slots()}
    acted = resets = goals = 0
    for _ in range(steps):
        a = np.where(rng.random(env.num_envs) < straight_share, straight, rng.integers(0, len(lin), env.num_envs))
        expect, before, k = [], [], 0
        for s in slots():
            _check_states_from_kept_scans(s, obs[k: k + s.num_envs])
            expect.append(refs[id(s)].commands(s.task, lin[a[k: k + s.num_envs]], ang[a[k: k + s.num_envs]]))
            before.append(s)
            k += s.num_envs
        executed.clear()
        obs, _, term, trunc, info = env.step(a)
        got = {id(sim): np.stack([v, w], axis=1) for sim, v, w in executed}
        k = 0
        for s, e in zip(before, expect):
            assert np.array_equal(got[id(s.sim)], e), (got[id(s.sim)], e)  # identical decisions, not approximate
            acted += int(np.any(e != np.stack([lin[a[k: k + s.num_envs]], ang[a[k: k + s.num_envs]]], 1), axis=1).sum())
            rows = slice(k, k + s.num_envs)
            done = term[rows] | trunc[rows]
            new_goal = info["outcome"][rows] == OUTCOME_GOAL
            resets, goals = resets + int(done.sum()), goals + int((new_goal & ~done).sum())
            refs[id(s)].after(done, new_goal)
            k += s.num_envs
        for s in slots():  # a rebuilt slot (new world): new guards
            refs.setdefault(id(s), Reference(contract, s.num_envs))
    return acted, resets, goals


def test_guarded_stage_env_executes_exactly_the_runtime_rules_commands(executed):
    cfg = make_config("fast", {"stage": 1}, parse_set(TINY + ["num_envs=4", "max_steps=40", "guard=true"]))
    env = make_train_env(cfg)
    assert isinstance(env.guard, DeployedSafety)
    acted, resets, goals = _drive_and_compare(env, lambda: [env], 160, 3, executed)
    assert env.step(np.zeros(4, dtype=np.int64))[-1]["guard_acted"].tolist() == env.guard.acted.tolist()
    assert acted > 10 and resets >= 8  # the rules acted, and episodes ended (guards renewed) meanwhile
    assert sum(env.guard.interventions) == acted


@pytest.mark.parametrize("lds02_prob", [0.0, 1.0])
def test_guarded_mixture_executes_the_runtime_rules_commands_across_world_rebuilds(executed, lds02_prob):
    mix = dict(MIXTURE, lds02_prob=lds02_prob)
    cfg = make_config("general", parse_set(TINY + ["max_steps=50", "guard=true"]), {"mixture": mix})
    env = make_train_env(cfg)
    acted, resets, goals = _drive_and_compare(env, lambda: env.slots, 100, 5, executed)
    assert acted > 0 and resets > 0
    assert {s.config.lidar_model for s in env.slots} == {"lds02" if lds02_prob else "lds01"}
    assert all(isinstance(s.guard, DeployedSafety) for s in env.slots)


def test_guard_off_builds_no_guard_and_drives_the_policys_commands(executed):
    cfg = make_config("fast", {"stage": 1}, parse_set(TINY + ["num_envs=3"]))
    env = make_train_env(cfg)
    assert env.guard is None and env.task.scans == [None] * 3
    lin, ang = cfg.contract.actions.table()
    env.reset(seed=0)
    a = np.array([0, 2, 4])
    *_, info = env.step(a)
    (_, v, w), = executed
    assert "guard_acted" not in info
    assert np.array_equal(v, lin[a]) and np.array_equal(w, ang[a])


def _wall_run(guard: bool, executed) -> tuple[list, bool]:
    """Stage 1, one robot 0.55 m in front of the east wall driving straight on."""
    cfg = make_config("fast", {"stage": 1}, parse_set(TINY + ["num_envs=1", "max_steps=60", f"guard={guard}"]))
    env = make_train_env(cfg)
    env.reset(seed=0, options={"scenarios": [Scenario(1.3, 0.0, 0.0, -1.0, 0.0)]})
    lin, ang = cfg.contract.actions.table()
    straight = int(np.flatnonzero((ang == 0.0) & (lin > 0.0))[0])
    cmds, collided = [], False
    for _ in range(25):
        executed.clear()
        _, _, term, _, info = env.step(np.array([straight]))
        cmds.append((float(executed[0][1][0]), float(executed[0][2][0])))
        if term[0]:
            collided = True
            break
    return cmds, collided


def test_the_guard_intervenes_when_the_policy_drives_at_a_wall(executed):
    free, hit = _wall_run(False, executed)
    assert hit and all(c == (0.15, 0.0) for c in free)            # alone: straight into the wall
    guarded, hit_guarded = _wall_run(True, executed)
    assert not hit_guarded                                         # as deployed: the rules keep it off the wall
    assert guarded[0] == (0.15, 0.0) and any(c != (0.15, 0.0) for c in guarded)


def _train(cfg, out, made: list, resume: bool = False) -> dict:
    """Trainer.run into ``out``; every env it builds is appended to ``made``. The torch RNG is
    seeded first (the learner's init draws from it before the run seeds it)."""
    import torch

    from tb3nav.training.trainer import Trainer, prepare_run_folder

    torch.manual_seed(0)

    def factory(c):
        made.append(make_train_env(c))
        return made[-1]

    if not resume:
        prepare_run_folder(out, resume=False, force=False)
    return Trainer(cfg, out, env_factory=factory, resume=resume, progress=False).run()


def test_a_short_guarded_run_trains_saves_the_field_and_resumes(tmp_path):
    made, out = [], tmp_path / "run"
    cfg = make_config("fast", {"stage": 1}, parse_set(TINY + ["num_envs=2", "total_steps=240", "max_steps=40",
                                                             "guard=true", "epsilon_decay_steps=100000"]))
    s1 = _train(cfg, out, made)
    saved = json.loads((out / "config.json").read_text())
    assert saved["guard"] is True and s1["counters"]["env_steps"] >= 240 and s1["counters"]["updates"] > 0
    assert isinstance(made[0].guard, DeployedSafety) and sum(made[0].guard.interventions) > 0
    # the run reports the share of its env steps a rule acted on (infos["guard_acted"])
    assert s1["guard_acted_share"] == sum(made[0].guard.interventions) / s1["counters"]["env_steps"]
    from tb3nav.training.train_config import TrainConfig, with_changes

    again = with_changes(TrainConfig.from_dict(saved), total_steps=400)
    assert again.guard is True
    s2 = _train(again, out, made, resume=True)
    assert s2["counters"]["env_steps"] >= 400 and s2["counters"]["resumes"] == 1
    assert isinstance(made[1].guard, DeployedSafety) and sum(made[1].guard.interventions) > 0


def test_guarded_training_with_teacher_demonstrations_on_the_mixture(tmp_path):
    made = []
    cfg = make_config("general", parse_set(TINY + ["total_steps=120", "demo_steps=60", "pretrain_updates=5",
                                                   "demo_share=0.25", "margin_weight=1.0",
                                                   "teacher_explore_start=0.5", "teacher_explore_steps=100",
                                                   "guard=true", "n_step=2"]),
                      {"mixture": dict(MIXTURE, regenerate_steps=15)})
    summary = _train(cfg, tmp_path / "run", made)
    assert summary["counters"]["env_steps"] >= 120
    env = made[0]
    assert env.world_seeds and len(env.world_seeds) > 1             # the procedural slot was rebuilt
    assert all(isinstance(s.guard, DeployedSafety) for s in env.slots)


def test_lockstep_refuses_a_guarded_run():
    from tb3nav.training.lockstep import LockstepError, check_supported

    with pytest.raises(ConfigError, match="exact_resume: not with guard"):  # the paper presets' default
        make_config("paper", {"stage": 1}, parse_set(["guard=true"]))
    cfg = make_config("paper", {"stage": 1}, parse_set(["guard=true", "exact_resume=false"]))
    with pytest.raises(LockstepError, match="guard"):
        check_supported(cfg)


def test_tb3nav_train_guard_flag_sets_the_field():
    import argparse

    from tb3nav.training import cli_train

    p = argparse.ArgumentParser()
    cli_train.add_arguments(p)
    assert cli_train.resolve_config(p.parse_args(["--stage", "1", "--guard"])).guard is True
    assert cli_train.resolve_config(p.parse_args(["--stage", "1"])).guard is False


def test_a_new_goal_resets_the_rules_per_goal_state_and_keeps_the_guard(monkeypatch):
    """on_goal=new_goal: the episode goes on with the same guard (its obstacle memory), and the
    rules' per-goal state restarts (``SafetyGuard.reset``, as the controller on a new goal)."""
    resets = []
    original = SafetyGuard.reset
    monkeypatch.setattr(SafetyGuard, "reset", lambda self: (resets.append(self), original(self))[1])
    cfg = make_config("fast", {"stage": 1}, parse_set(TINY + ["num_envs=2", "on_goal=new_goal", "guard=true"]))
    env = make_train_env(cfg)
    env.reset(seed=0, options={"scenarios": [Scenario(0.0, 0.0, 0.0, 0.22, 0.0), Scenario(0.0, 0.0, 0.0, -1.0, 0.0)]})
    kept = list(env.guard.guards)
    lin, ang = cfg.contract.actions.table()
    straight = int(np.flatnonzero((ang == 0.0) & (lin > 0.0))[0])
    _, _, term, trunc, info = env.step(np.array([straight, straight]))
    assert info["outcome"].tolist() == [OUTCOME_GOAL, 0] and not (term | trunc).any()
    assert resets == [kept[0]] and env.guard.guards == kept
