"""Gymnasium API: registration, check_env, native vector env, autoreset, seeding, scenarios."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import tb3nav.sim  # noqa: F401  (registers the ids)
from tb3nav.sim.env import (OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_NONE, OUTCOME_TIMEOUT, SimConfig,
                            Tb3NavEnv, Tb3NavVectorEnv)
from tb3nav.sim.scenarios import Scenario, make_scenarios


@pytest.mark.parametrize("stage", [1, 2, 3, 4])
def test_check_env_all_stages(stage):
    env = gymnasium.make(f"tb3nav/Stage{stage}-v0")
    assert isinstance(env.unwrapped, Tb3NavEnv)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.observation_space.shape == (26,)
    assert env.action_space.n == 5


def test_make_vec_is_native_with_same_step_autoreset():
    env = gymnasium.make_vec("tb3nav/Stage2-v0", num_envs=8)
    assert isinstance(env, Tb3NavVectorEnv)
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    obs, info = env.reset(seed=3)
    assert obs.shape == (8, 26) and obs.dtype == np.float32
    seen_done = False
    for _ in range(300):
        obs, r, term, trunc, infos = env.step(np.full(8, 2, dtype=np.int64))  # straight on
        assert "outcome" in infos and infos["outcome"].shape == (8,)
        assert env.single_observation_space.contains(obs[0])
        done = term | trunc
        if done.any():
            seen_done = True
            m = infos["_final_obs"]
            np.testing.assert_array_equal(m, done)
            i = int(np.nonzero(done)[0][0])
            assert not np.array_equal(infos["final_obs"][i], obs[i])
            # the new episode starts at the world's start pose, so the obs is a first obs
            assert infos["_episode_return"][i] and infos["episode_length"][i] >= 1
            assert infos["path_length"][i] >= 0
            assert env.sim.path_length[i] == 0.0
    assert seen_done


def test_collision_terminates_and_reward():
    env = Tb3NavVectorEnv(num_envs=1, config=SimConfig(stage=1))
    env.reset(seed=0)
    env.sim.yaw[:] = np.pi  # face the wall, away from the first goal
    for _ in range(200):
        obs, r, term, trunc, infos = env.step(np.array([2]))
        if term[0]:
            break
    assert term[0] and not trunc[0]
    assert infos["outcome"][0] == OUTCOME_COLLISION
    assert r[0] == -200.0


def test_goal_reset_mode_and_new_goal_mode():
    for mode in ("reset", "new_goal"):
        env = Tb3NavVectorEnv(num_envs=1, config=SimConfig(stage=1, on_goal=mode))
        env.reset(seed=0)
        # first goal is (0.6, 0) straight ahead of the start (origin, yaw 0)
        assert (env.sim.goal_x[0], env.sim.goal_y[0]) == (0.6, 0.0)
        outcomes = []
        for _ in range(40):
            obs, r, term, trunc, infos = env.step(np.array([2]))
            outcomes.append(int(infos["outcome"][0]))
            if infos["outcome"][0] == OUTCOME_GOAL:
                assert r[0] == 200.0
                break
        assert outcomes[-1] == OUTCOME_GOAL
        if mode == "reset":
            assert term[0]
        else:
            assert not term[0] and not trunc[0]
            assert (env.sim.goal_x[0], env.sim.goal_y[0]) != (0.6, 0.0)
            assert obs[0, 24] > 0.2  # the obs already holds the new goal's distance


def test_timeout_is_truncation():
    env = Tb3NavVectorEnv(num_envs=2, config=SimConfig(stage=1, max_steps=7))
    env.reset(seed=0)
    env.sim.goal_x[:], env.sim.goal_y[:] = -1.0, -1.0
    for k in range(7):
        obs, r, term, trunc, infos = env.step(np.array([4, 4]))  # spin in place-ish circles
    assert trunc.all() and not term.any()
    assert (infos["outcome"] == OUTCOME_TIMEOUT).all()
    assert (infos["episode_length"] == 7).all()


def test_seeding_reproducible():
    def run(seed):
        env = gymnasium.make_vec("tb3nav/Stage3-v0", num_envs=4)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(60):
            o, r, te, tr, inf = env.step(rng.integers(0, 5, 4))
            out += [o, r]
        return np.concatenate([np.ravel(a) for a in out])

    a, b, c = run(11), run(11), run(12)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_scenarios_deterministic_and_applied():
    cfg = SimConfig(stage=4)
    s1 = make_scenarios(cfg, 5, seed=7)
    s2 = make_scenarios(cfg, 5, seed=7)
    assert s1 == s2 and s1 != make_scenarios(cfg, 5, seed=8)
    for s in s1:
        assert np.hypot(s.goal_x - s.start_x, s.goal_y - s.start_y) >= 0.5
    env = gymnasium.make_vec("tb3nav/Stage4-v0", num_envs=5)
    env.reset(seed=0, options={"scenarios": s1})
    for i, s in enumerate(s1):
        assert env.sim.x[i] == s.start_x and env.sim.goal_y[i] == s.goal_y
        assert env.sim.t[i] == s.obstacle_phase_s
    single = gymnasium.make("tb3nav/Stage4-v0")
    obs, _ = single.reset(seed=0, options={"scenarios": [s1[0]]})
    assert single.unwrapped.sim.yaw[0] == s1[0].start_yaw


def test_config_roundtrip_and_errors():
    cfg = SimConfig(stage=3, on_goal="new_goal", dr={"beam_dropout_prob": 0.1, "random_start": True})
    d = cfg.to_dict()
    import json

    assert SimConfig.from_dict(json.loads(json.dumps(d))) == cfg
    with pytest.raises(ValueError, match="on_goal"):
        SimConfig(on_goal="bounce")
    with pytest.raises(ValueError, match="unknown"):
        SimConfig.from_dict({"stagee": 1})
    with pytest.raises(ValueError, match="beam_dropout_prob"):
        SimConfig(dr={"beam_dropout_prob": 1.5})
    env = Tb3NavVectorEnv(num_envs=2, config=SimConfig(stage=1))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        env.step(np.array([0, 9]))


def test_single_env_rgb_render_and_map_env():
    from tb3nav.sim.nav2map import EXAMPLE_MAP

    env = gymnasium.make("tb3nav/Stage3-v0", render_mode="rgb_array")
    env.reset(seed=0)
    env.step(2)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    m = gymnasium.make("tb3nav/Map-v0", map_yaml=str(EXAMPLE_MAP))
    check_env(m.unwrapped, skip_render_check=True)
    vec = gymnasium.make_vec("tb3nav/Map-v0", num_envs=4, map_yaml=str(EXAMPLE_MAP))
    obs, _ = vec.reset(seed=1)
    assert obs.shape == (4, 26)
    assert vec.sim.clearance().min() > vec.sim.radius_m
