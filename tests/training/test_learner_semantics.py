"""Learner semantics tested directly (before, only the golden seeded runs caught a change):
timeouts bootstrap and terminations do not, the per-sample n-step discount reaches the target,
and contract v2 clips the goal distance the policy sees."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tb3nav.sim.outcomes import OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_NONE, OUTCOME_TIMEOUT
from tb3nav.training.train_config import make_config, parse_set
from tb3nav.training.replay import NStepFolder, make_transition
from tb3nav.training.trainer import Learner

GAMMA = 0.9


def _learner(*extra: str) -> Learner:
    torch.manual_seed(0)
    return Learner(make_config("fast", parse_set([f"gamma={GAMMA}", "hidden=8", *extra])), 3, 4)


def _q_next(learner: Learner, next_obs: np.ndarray) -> np.ndarray:
    """Double DQN's bootstrap value Q_target(s', argmax_a Q_online(s', a)), by hand."""
    with torch.no_grad():
        s = torch.from_numpy(next_obs)
        a = learner.online(s).argmax(dim=1, keepdim=True)
        return learner.target(s).gather(1, a).squeeze(1).numpy()


def test_make_transition_timeouts_bootstrap_from_the_final_obs_and_terminations_do_not():
    k = 4
    obs = np.zeros((k, 3), dtype=np.float32)
    reset_obs = np.full((k, 3), 9.0, dtype=np.float32)     # SAME_STEP autoreset: the new episode's obs
    final = np.arange(k * 3, dtype=np.float32).reshape(k, 3)
    info = {"outcome": np.array([OUTCOME_NONE, OUTCOME_TIMEOUT, OUTCOME_COLLISION, OUTCOME_GOAL]),
            "final_obs": final, "_final_obs": np.array([False, True, True, True])}
    term = np.array([False, False, True, False])          # new_goal mode: a goal does not terminate the env
    trunc = np.array([False, True, False, False])
    t = make_transition(obs, np.arange(k), np.ones(k), reset_obs, term, trunc, info, reward_scale=0.5,
                        goal_is_terminal=True, goal_outcome=OUTCOME_GOAL)
    assert t["terminated"].tolist() == [False, False, True, True]   # collision and goal stop bootstrapping
    assert t["truncated"].tolist() == [False, True, False, False]   # the timeout bootstraps
    assert np.array_equal(t["next_obs"][1:], final[1:]) and np.array_equal(t["next_obs"][0], reset_obs[0])
    assert t["reward"].tolist() == [0.5] * k
    t = make_transition(obs, np.arange(k), np.ones(k), reset_obs, term, trunc, info, reward_scale=1.0,
                        goal_is_terminal=False, goal_outcome=OUTCOME_GOAL)
    assert t["terminated"].tolist() == [False, False, True, False]  # ROBOTIS: the goal bootstraps too


def test_a_real_env_timeout_is_stored_truncated_with_its_final_obs():
    from tb3nav.sim.env import Tb3NavVectorEnv

    env = Tb3NavVectorEnv(2, stage=1, max_steps=3)
    obs, _ = env.reset(seed=0)
    for _ in range(3):
        nxt, r, term, trunc, info = env.step(np.array([2, 2]))
        t = make_transition(obs, np.array([2, 2]), r, nxt, term, trunc, info, reward_scale=1.0,
                            goal_is_terminal=True, goal_outcome=OUTCOME_GOAL)
        obs = nxt
    assert trunc.all() and not term.any()
    assert t["truncated"].all() and not t["terminated"].any()
    assert np.array_equal(t["next_obs"], info["final_obs"]) and not np.array_equal(t["next_obs"], nxt)


@pytest.mark.parametrize("target", ["double", "dqn"])
def test_td_targets_bootstrap_unless_terminated(target):
    learner = _learner(f"target={target}")
    rng = np.random.default_rng(1)
    nxt = rng.random((4, 3), dtype=np.float32)
    batch = {"obs": rng.random((4, 3), dtype=np.float32), "action": np.zeros(4, dtype=np.int64),
             "reward": np.array([1.0, 2.0, -3.0, 0.5], dtype=np.float32), "next_obs": nxt,
             "terminated": np.array([1.0, 0.0, 1.0, 0.0], dtype=np.float32),
             "truncated": np.array([False, True, False, False])}
    y = learner.td_targets(batch).numpy()
    with torch.no_grad():
        q_t = learner.target(torch.from_numpy(nxt))
        boot = _q_next(learner, nxt) if target == "double" else q_t.max(dim=1).values.numpy()
    assert y[[0, 2]].tolist() == pytest.approx([1.0, -3.0])                       # terminated: r only
    assert y[[1, 3]] == pytest.approx(batch["reward"][[1, 3]] + GAMMA * boot[[1, 3]], rel=1e-6)  # timeout too


def test_the_n_step_discount_is_per_sample():
    learner = _learner("n_step=3")
    # an episode that ends (truncated) after 3 steps: starts 0, 1, 2 fold into 3-, 2- and 1-step returns
    folder = NStepFolder(1, 3, GAMMA, obs_dim=3)
    out = None
    for t in range(3):
        out = folder.push(np.full((1, 3), t, dtype=np.float32), np.array([0]), np.array([1.0]),
                          np.full((1, 3), 5.0, dtype=np.float32), np.array([False]), np.array([t == 2]))
    order = np.argsort(out["obs"][:, 0])
    disc = out["discount"][order]
    assert disc.tolist() == pytest.approx([GAMMA ** 3, GAMMA ** 2, GAMMA])
    assert out["reward"][order].tolist() == pytest.approx([1 + GAMMA + GAMMA ** 2, 1 + GAMMA, 1.0])
    batch = {k: np.asarray(v, dtype=np.float32 if k != "action" else np.int64) for k, v in out.items()}
    y = learner.td_targets(batch).numpy()
    boot = _q_next(learner, batch["next_obs"])
    assert y == pytest.approx(batch["reward"] + batch["discount"] * boot, rel=1e-6)
    # the same batch without per-sample discounts would bootstrap with gamma for all: not the same
    plain = {k: v for k, v in batch.items() if k != "discount"}
    assert not np.allclose(learner.td_targets(plain).numpy(), y)


def test_v2_state_clips_the_goal_distance_and_keeps_the_true_one():
    from tb3nav.core.state import build_state_v2, set_goal_part
    from tb3nav.sim.sim_config import SimConfig
    from tb3nav.sim.batch_sim import BatchSim
    from tb3nav.sim.worlds import stage_world

    contract = make_config("general").contract
    spec = contract.state
    assert spec.goal_distance_clip_m == 5.0 and not spec.is_v1
    sim = BatchSim(stage_world(4), 3, SimConfig(stage=4, contract=contract), seed=0)
    sim.x[:], sim.y[:], sim.yaw[:] = 0.0, 0.0, 0.0
    sim.set_goal(None, [7.0, 4.0, 0.0], [0.0, 0.0, 3.0])
    s = sim.observe()
    k = spec.goal_distance_index
    assert s[:, k].tolist() == pytest.approx([5.0, 4.0, 3.0])                    # clipped at 5 m
    assert sim.last_goal_distance.tolist() == pytest.approx([7.0, 4.0, 3.0])    # the true distance
    assert s[:, k + 1].tolist() == pytest.approx([0.0, 0.0, math.pi / 2])
    # the runtime's own function gives the same state; a new goal (new_goal mode) is clipped too
    beams = s[:, :k].reshape(3, spec.history_len, spec.num_beams)
    again = build_state_v2(beams, sim.last_goal_distance, sim.last_goal_heading, sim.prev_cmd, spec)
    assert np.array_equal(again, s)
    set_goal_part(s, np.array([9.0, 1.0, 6.0]), np.zeros(3), spec)
    assert s[:, k].tolist() == pytest.approx([5.0, 1.0, 5.0])
