"""Procedural worlds: deterministic per seed, free and reachable scenarios, mover kinematics,
and the mixture env used by the general preset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tb3nav.sim.sim_config import SimConfig
from tb3nav.sim.batch_sim import BatchSim
from tb3nav.sim.procgen import MAX_MOVER_SPEED_M_S, TRAIN_SEED_MIN, WORLD_KINDS, heldout_seeds, procedural_world
from tb3nav.sim.worlds import MovingCircle, World


def _same(a: World, b: World) -> bool:
    return (np.array_equal(a.segments, b.segments) and np.array_equal(a.circles, b.circles)
            and a.moving == b.moving and a.bounds == b.bounds)


@pytest.mark.parametrize("seed", [0, 7, 123456])
def test_deterministic_per_seed(seed):
    assert _same(procedural_world(seed), procedural_world(seed))
    assert not _same(procedural_world(seed), procedural_world(seed + 1))


@pytest.mark.parametrize("kind", WORLD_KINDS)
def test_every_kind_builds_within_spec(kind):
    for seed in range(6):
        w = procedural_world(seed, kind=kind, moving=True)
        xmin, xmax, ymin, ymax = w.bounds
        assert w.info["kind"] == kind
        if kind == "corridor":
            assert 4.0 <= xmax - xmin <= 10.0 and 0.55 <= ymax - ymin <= 1.6
        else:
            assert 3.0 <= xmax - xmin <= 10.0 and 3.0 <= ymax - ymin <= 10.0
        for m in w.moving:
            assert 0.0 < m.speed <= MAX_MOVER_SPEED_M_S
            for x, y in m.waypoints:   # movers stay inside the arena
                assert xmin < x < xmax and ymin < y < ymax


def test_movers_keep_clear_of_static_geometry():
    from tb3nav.sim.freespace import WorldArrays
    from tb3nav.sim.worlds import static_world

    for seed in range(30):
        w = procedural_world(seed, moving=True)
        if not w.moving:
            continue
        arrays = WorldArrays(static_world(w))
        for m in w.moving:
            t = np.linspace(0.0, m.period_s, 200)
            one = World("m", w.segments, w.segment_one_sided, w.circles, (m,), w.bounds, w.start, w.goal_rule)
            p = one.moving_positions(t)[:, 0]
            c = arrays.clearance(p[:, 0], p[:, 1], 0.0, grid_max_r=1.0)
            assert c.min() >= m.radius, f"seed {seed}: a mover passes through static geometry"


def test_heldout_seeds_never_overlap_training():
    assert max(heldout_seeds(200)) < TRAIN_SEED_MIN
    with pytest.raises(ValueError):
        heldout_seeds(10, offset=TRAIN_SEED_MIN - 5)


def test_starts_and_goals_free_and_reachable():
    from tb3nav.training.worldsets import procedural_set

    for moving in (False, True):
        ws = procedural_set(12, moving=moving)
        assert len(ws.worlds) == 12
        for w, (s,), (length,) in zip(ws.worlds, ws.scenarios, ws.optimal_m):
            sim = BatchSim(w, 1, seed=0)
            sim.reset_envs(None, [s])
            assert sim.clearance()[0] >= sim.radius_m      # the start is free (at its phase)
            assert math.isfinite(length) and length >= math.hypot(s.goal_x - s.start_x, s.goal_y - s.start_y) - 0.1
            if moving:
                assert w.moving
        again = procedural_set(12, moving=moving)
        assert again.scenarios == ws.scenarios


def test_mover_moves_at_its_speed_and_does_not_tunnel():
    """A robot standing on a fast mover's path is hit (sub-stepping), never passed through."""
    from tb3nav.sim.worlds import GoalRule

    seg = np.array([[-3, -3, 3, -3], [3, -3, 3, 3], [3, 3, -3, 3], [-3, 3, -3, -3]], dtype=np.float64)
    mover = MovingCircle(0.1, "loop", waypoints=((-2.0, 0.0), (2.0, 0.0)), speed=0.5)
    w = World("cross", seg, np.zeros(4, dtype=bool), np.zeros((0, 3)), (mover,), (-3, 3, -3, 3),
              (0.0, 0.0, 0.0), GoalRule("uniform", low=-1, high=1))
    p = w.moving_positions(np.array([0.0, 1.0, 2.0]))[:, 0]
    np.testing.assert_allclose(np.diff(p[:, 0]), 0.5)                # 0.5 m/s along +x
    sim = BatchSim(w, 1, seed=0)
    from tb3nav.sim.scenarios import Scenario

    sim.reset_envs(None, [Scenario(1.0, 0.0, 0.0, 2.5, 2.5, obstacle_phase_s=0.0)])
    hit_step = None
    for k in range(40):
        if sim.step_velocity(0.0, 0.0, 0.2)[0]:
            hit_step = k
            break
    # contact when the mover's centre (from x = -2 at 0.5 m/s) is radius + robot radius
    # (0.205 m) short of x = 1.0, i.e. at t = 5.59 s
    assert hit_step is not None
    t_expected = (1.0 - 0.205 + 2.0) / 0.5
    assert t_expected - 0.2 <= (hit_step + 1) * 0.2 <= t_expected + 0.2


def test_mixture_env_steps_and_regenerates():
    from tb3nav.sim.mixture import MixtureConfig, MixtureVectorEnv
    from tb3nav.training.train_config import GENERAL_CONTRACT, make_config

    cfg = make_config("general")

    env = MixtureVectorEnv(cfg.sim, MixtureConfig(stages=(1, 4), procedural_slots=2,
                                                              envs_per_slot=2, regenerate_steps=5))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (8, cfg.contract.state.state_dim)
    assert GENERAL_CONTRACT["version"] == 2
    seeds0 = list(env.world_seeds)
    rng = np.random.default_rng(0)
    for k in range(5):
        obs, r, term, trunc, info = env.step(rng.integers(0, 8, 8))
    assert np.all(term | trunc)                     # every slot regenerated at step 5
    assert info["_final_obs"].all()
    assert env.world_seeds[: len(seeds0)] == seeds0 and len(env.world_seeds) == 4
    assert all(s >= TRAIN_SEED_MIN for s in env.world_seeds)
    env2 = MixtureVectorEnv(cfg.sim, MixtureConfig(stages=(1, 4), procedural_slots=2,
                                                               envs_per_slot=2, regenerate_steps=5))
    obs2, _ = env2.reset(seed=0)
    assert env2.world_seeds == seeds0
