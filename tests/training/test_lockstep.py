"""The lockstep trainer (``training/lockstep.py``) against the single-run trainer, the reference.

Run k of a lockstep group must write what the same run writes alone: the same ``episodes.csv``
rows (every column but ``wall_s``) and the same checkpoint (weights, target weights, RMSprop
state, counters, RNG states) **bit for bit** (``torch.equal``; stated tolerance: none). Checked
for both target rules and both presets on the real simulator, over episode boundaries, the
online-bootstrap switch, target syncs at episode ends (``paper``) and every ``target_update``
updates (``paper_v0``), Keras rows with terminal rows and fit batches, a run finishing before
the others, and a resume. ``init=torch`` (``paper_v0``) draws the first weights from the
process's torch RNG, so each reference run starts from the same process RNG state as the group.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from tb3nav.sim.multi import LockstepEnvs
from tb3nav.training import checkpoint as ck
from tb3nav.training.train_config import make_config, parse_set
from tb3nav.training.envs import make_train_env
from tb3nav.training.lockstep import LockstepError, LockstepTrainer, check_group, group_key
from tb3nav.training.trainer import Trainer, prepare_run_folder

COMMON = ["max_steps=30", "tensorboard=false", "checkpoint_every=4", "online_bootstrap_steps=100"]
RUNS = [("paper", "dqn", 0, ["episodes=10"]), ("paper", "double", 1, ["episodes=10"]),
        ("paper_v0", "double", 2, ["episodes=8", "target_update=50"]),
        ("paper_v0", "dqn", 3, ["episodes=10", "target_update=50"])]
PROCESS_SEED = 12345  # the process torch RNG before each run (init=torch draws from it)


def _cfg(preset, target, seed, extra, stage=1):
    return make_config(preset, {"stage": stage, "target": target, "seed": seed}, parse_set(COMMON + extra))


def _alone(cfg, out: Path, resume: bool = False) -> None:
    prepare_run_folder(out, resume=resume, force=not resume)
    torch.manual_seed(PROCESS_SEED)
    Trainer(cfg, out, resume=resume, progress=False).run()


def _group(cfgs, outs, resume: bool = False) -> list[dict]:
    for o in outs:
        prepare_run_folder(o, resume=resume, force=not resume)
    torch.manual_seed(PROCESS_SEED)
    return LockstepTrainer(list(zip(cfgs, outs)), resume=resume).run()


def test_lockstep_envs_equal_the_envs_alone():
    """One kernel call for N envs, each env's draws on its own RNG: the same floats as N envs
    stepped alone, on every stage (stage 3/4: moving obstacles), through resets and timeouts."""
    for stage in (1, 3, 4):
        cfgs = [_cfg("paper", "dqn", s, ["episodes=1"], stage) for s in range(3)]
        multi = LockstepEnvs([c.sim for c in cfgs])
        obs = multi.reset([c.seed for c in cfgs])
        refs = [make_train_env(c) for c in cfgs]
        assert np.array_equal(obs, np.concatenate([e.reset(seed=c.seed)[0] for e, c in zip(refs, cfgs)]))
        rng = np.random.default_rng(stage)
        dones = 0
        for _ in range(120):
            a = rng.integers(0, 5, len(cfgs))
            o, r, term, trunc, outcome, final, path = multi.step(a)
            for k, env in enumerate(refs):
                o2, r2, t2, tr2, info = env.step(a[k:k + 1])
                assert np.array_equal(o[k], o2[0]) and r[k] == r2[0] and term[k] == t2[0] and trunc[k] == tr2[0]
                assert outcome[k] == info["outcome"][0]
                if t2[0] or tr2[0]:
                    dones += 1
                    assert np.array_equal(final[k], info["final_obs"][0]) and path[k] == info["path_length"][0]
        assert dones >= 6


def test_noise_table_wraparound_matches_the_env_alone():
    """An env whose noise window starts near the end of its table wraps into its own table."""
    cfgs = [_cfg("paper", "dqn", s, ["episodes=1"]) for s in range(2)]
    multi = LockstepEnvs([c.sim for c in cfgs])
    multi.reset([0, 1])
    refs = [make_train_env(c) for c in cfgs]
    for e, s in zip(refs, (0, 1)):
        e.reset(seed=s)
    for e in [*multi.envs, *refs]:  # the next offset of env 1 is 100 values before its table's end
        e.sim._offsets(1)
    for sims in (multi.envs, refs):
        s = sims[1].sim
        s._off_buf[s._off_pos] = s._noise.shape[0] - 100
    o, *_ = multi.step(np.array([2, 2]))
    for k, e in enumerate(refs):
        assert np.array_equal(o[k], e.step(np.array([2]))[0][0])


def test_run_k_of_a_group_equals_the_run_alone(tmp_path, run_files):
    cfgs = [_cfg(*r) for r in RUNS]
    for i, c in enumerate(cfgs):
        _alone(c, tmp_path / f"alone{i}")
    outs = [tmp_path / f"lock{i}" for i in range(len(cfgs))]
    res = _group(cfgs, outs)
    assert [r["stop_reason"] for r in res] == ["episodes"] * len(cfgs)
    for i in range(len(cfgs)):
        run_files.assert_run_equal(tmp_path / f"alone{i}", outs[i])
    # the loop was exercised: episode boundaries, both target rules' updates, target syncs
    counters = [ck.load_checkpoint(o / "final.pt")["counters"] for o in outs]
    assert [c["episodes"] for c in counters] == [10, 10, 8, 10]
    assert all(c["updates"] > 100 for c in counters)
    assert counters[2]["env_steps"] != counters[3]["env_steps"]  # run 2 finished first, the rest went on
    # resume: each run continues from its checkpoint as it does alone (exact_resume: its replay, env and episode)
    more = [make_config(c.preset, c.to_dict() | {"episodes": c.episodes + 3}) for c in cfgs]
    for i, c in enumerate(more[:2]):
        _alone(c, tmp_path / f"alone{i}", resume=True)
    _group(more[:2], outs[:2], resume=True)
    for i in range(2):
        run_files.assert_run_equal(tmp_path / f"alone{i}", outs[i])
        assert ck.load_checkpoint(outs[i] / "final.pt")["counters"]["resumes"] == 1


def test_a_group_of_three_gives_three_distinct_reproducible_runs(tmp_path, run_files):
    cfgs = [_cfg("paper", t, s, ["episodes=4"]) for t, s in (("double", 0), ("dqn", 1), ("double", 2))]
    outs = [tmp_path / f"g{i}" for i in range(3)]
    _group(cfgs, outs)
    finals = [ck.load_checkpoint(o / "final.pt") for o in outs]
    w = [torch.cat([t.reshape(-1) for t in f["model"].values()]) for f in finals]
    assert not torch.equal(w[0], w[1]) and not torch.equal(w[0], w[2]) and not torch.equal(w[1], w[2])
    assert len({tuple(map(tuple, run_files.rows(o)[1:])) for o in outs}) == 3
    # each run alone in a group of one (and in another group order) gives the same run again
    for i in (2, 0):
        again = tmp_path / f"one{i}"
        _group([cfgs[i]], [again])
        run_files.assert_run_equal(outs[i], again)


def test_unknown_or_inconsistent_groups_are_refused(tmp_path):
    a = _cfg("paper", "double", 0, ["episodes=2"])
    with pytest.raises(LockstepError, match="no runs"):
        check_group([], [])
    with pytest.raises(LockstepError, match=r"differ in \['hidden'\]"):
        check_group([a, _cfg("paper", "dqn", 1, ["episodes=2", "hidden=32,32"])], [tmp_path / "a", tmp_path / "b"])
    with pytest.raises(LockstepError, match=r"differ in \['sim.stage'\]"):
        check_group([a, _cfg("paper", "dqn", 1, ["episodes=2"], stage=2)], [tmp_path / "a", tmp_path / "b"])
    with pytest.raises(LockstepError, match="num_envs"):
        check_group([make_config("fast", {"stage": 1})], [tmp_path / "a"])
    with pytest.raises(LockstepError, match="optimizer"):
        check_group([_cfg("paper", "dqn", 0, ["optimizer=adam"])], [tmp_path / "a"])
    with pytest.raises(LockstepError, match="pool_from"):  # a pooled network (identity pooling here)
        check_group([_cfg("paper", "dqn", 0, ['pool_from={"max_range_m": 3.5}'])], [tmp_path / "a"])
    with pytest.raises(LockstepError, match="uses_teacher"):  # the lockstep envs have no teacher to ask
        check_group([_cfg("paper_v0", "dqn", 0, ["teacher_label_share=0.5", "margin_weight=1", "exact_resume=false"])],
                    [tmp_path / "a"])
    with pytest.raises(LockstepError, match="sim.dr"):
        check_group([_cfg("paper", "dqn", 0, ["sim.dr.v_scale_sigma=0.1"])], [tmp_path / "a"])
    with pytest.raises(LockstepError, match="share one output folder"):
        check_group([a, _cfg("paper", "dqn", 1, ["episodes=2"])], [tmp_path / "a", tmp_path / "a"])
    # what may differ inside a group: rules, presets' loop switches, seeds, stop conditions
    v0 = _cfg("paper_v0", "dqn", 5, ["episodes=9", "max_steps=40"])
    check_group([a, v0], [tmp_path / "a", tmp_path / "b"])
    assert group_key(a) == group_key(v0)


def test_replay_add_one_equals_add():
    from tb3nav.training.replay import ReplayBuffer

    rng = np.random.default_rng(0)
    a, b = ReplayBuffer(3, 4, seed=1), ReplayBuffer(3, 4, seed=1)
    for _ in range(5):  # wraps around the ring
        o, n = rng.random(4, dtype=np.float32), rng.random(4, dtype=np.float32)
        act, r, t = int(rng.integers(0, 5)), float(rng.normal() * 100), bool(rng.random() < 0.5)
        a.add(o[None], np.array([act]), np.array([r]), n[None], np.array([t]), np.array([not t]))
        b.add_one(o, act, r, n, t, not t)
    for k in ("obs", "next_obs", "action", "reward", "terminated", "truncated", "teacher_action"):
        assert np.array_equal(getattr(a, k), getattr(b, k)) and getattr(a, k).dtype == getattr(b, k).dtype
    assert (a.pos, a.size) == (b.pos, b.size)
