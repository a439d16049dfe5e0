"""``exact_resume`` (on for the ``paper`` presets): a stopped and resumed run is the uninterrupted run.

A run stopped at an episode boundary, mid-episode (``total_steps``) or killed after a checkpoint
(rows after it in the CSV, a newer replay write left behind) and resumed writes the same
``episodes.csv`` rows (every column but ``wall_s``) and the same ``final.pt`` (weights, target
weights, RMSprop state, counters, RNG states; bit for bit, ``torch.equal``) as the run that
never stopped: the single trainer on the real simulator and a lockstep group of three. The
replay buffer is small, so it wraps (its ``pos`` is not its ``size``). A missing or mismatched
replay file is refused unless ``refill_replay`` is asked for.
"""

from __future__ import annotations

import csv
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from tb3nav.cli import main as tb3nav
from tb3nav.training import checkpoint as ck
from tb3nav.training.train_config import ConfigError, make_config, parse_set, with_changes
from tb3nav.training.lockstep import PER_RUN_FIELDS, LockstepTrainer
from tb3nav.training.replay import ReplayBuffer
from tb3nav.training.replay_io import load_replay, save_replay
from tb3nav.training.trainer import Trainer, prepare_run_folder

COMMON = ["max_steps=30", "tensorboard=false", "checkpoint_every=4", "online_bootstrap_steps=100",
          "buffer_size=80"]
PROCESS_SEED = 12345  # init=torch (paper_v0) draws the first weights from the process torch RNG


def _cfg(preset="paper", target="double", seed=0, *extra):
    return make_config(preset, {"stage": 1, "target": target, "seed": seed}, parse_set(COMMON + list(extra)))


def _with(cfg, **changes):
    return with_changes(cfg, **changes)


def _train(cfg, out: Path, resume: bool = False, **kw) -> dict:
    prepare_run_folder(out, resume=resume, force=not resume)
    torch.manual_seed(PROCESS_SEED)
    return Trainer(cfg, out, resume=resume, progress=False, **kw).run()


def _group(cfgs, outs, resume: bool = False) -> list[dict]:
    for o in outs:
        prepare_run_folder(o, resume=resume, force=not resume)
    torch.manual_seed(PROCESS_SEED)
    return LockstepTrainer(list(zip(cfgs, outs)), resume=resume).run()


RESUMED = ("/counters/wall_s", "/counters/resumes", "/command")  # what a resume may change


def _in_flight(out: Path) -> int:
    """Steps of the episode in flight in out/last.pt."""
    return int(ck.load_checkpoint(out / "last.pt")["resume"]["episode"]["ep_len"][0])


def test_a_stopped_and_resumed_paper_run_is_the_uninterrupted_run(tmp_path, run_files):
    full = _cfg("paper", "double", 0, "episodes=10")
    _train(full, tmp_path / "full")
    # stopped at an episode boundary (the episode limit), mid-episode (total_steps), or killed
    # after a checkpoint (rows after it in the CSV, a newer replay write left beside it)
    for name, first in (("boundary", {"episodes": 5}), ("mid", {"total_steps": 131}), ("killed", {"episodes": 4})):
        out = tmp_path / name
        _train(_with(full, **first), out)
        st = ck.load_checkpoint(out / "last.pt")["resume"]
        assert st["replay"]["size"] == 80 and st["replay"]["pos"] != 0  # the buffer wrapped
        assert (_in_flight(out) > 0) == (name == "mid")
        if name == "killed":
            with (out / "episodes.csv").open("a", newline="") as f:
                csv.writer(f).writerows([[5, 0, 1.0, 3, "goal", 1, 0.9, 0.1, 1.0, 999, 1.0]] * 2)
            shutil.copy(out / st["replay"]["file"], out / "replay-000000099999.npz")
            (out / ".replay-000000099998.npz.x.tmp").write_bytes(b"torn")
            (out / "final.pt").unlink()
        _train(full, out, resume=True)
        run_files.assert_run_equal(tmp_path / "full", out, RESUMED)
        assert sorted(p.name for p in out.glob("*replay*")) == [ck.load_checkpoint(out / "last.pt")["resume"]
                                                                 ["replay"]["file"]]
    # what makes it exact: the same stop and resume without exact_resume is another run
    old = _with(full, exact_resume=False)
    _train(old, tmp_path / "old_full")
    _train(_with(old, total_steps=131), tmp_path / "old")
    _train(old, tmp_path / "old", resume=True)
    assert run_files.rows(tmp_path / "old_full") == run_files.rows(tmp_path / "full")
    assert run_files.rows(tmp_path / "old") != run_files.rows(tmp_path / "full")


_KILLED = textwrap.dedent("""
    import sys
    from pathlib import Path
    from tb3nav.training.train_config import make_config, parse_set
    from tb3nav.training.trainer import Trainer, prepare_run_folder
    prepare_run_folder(Path(sys.argv[1]), resume=False, force=False)
    Trainer(make_config("paper", {"stage": 1}, parse_set(sys.argv[2:])), sys.argv[1], progress=False).run()
""")


def test_a_run_killed_by_sigkill_resumes_as_if_never_killed(tmp_path, run_files):
    """A real ``kill -9`` of a training process (wherever it lands: between checkpoints, or
    inside a replay or last.pt write), then a resume: the run that was never killed."""
    out, items = tmp_path / "killed", COMMON + ["checkpoint_every=2"]
    proc = subprocess.Popen([sys.executable, "-c", _KILLED, str(out), *items, "episodes=100000"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.time()
        while True:  # until a checkpoint of 6 or more episodes is there
            assert proc.poll() is None, proc.communicate()
            assert time.time() - t0 < 120, "no checkpoint in time"
            try:
                if ck.load_checkpoint(out / "last.pt")["counters"]["episodes"] >= 6:
                    break
            except ck.CheckpointError:
                pass
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL and not (out / "final.pt").exists()
    episodes = int(ck.load_checkpoint(out / "last.pt")["counters"]["episodes"]) + 3
    full = make_config("paper", {"stage": 1}, parse_set(items + [f"episodes={episodes}"]))
    _train(full, tmp_path / "full")
    _train(full, out, resume=True)
    run_files.assert_run_equal(tmp_path / "full", out, RESUMED)


def test_exact_resume_of_a_fast_run_with_four_envs(tmp_path, run_files):
    """Not the paper presets' default, but any run on the stage envs: 4 envs, random starts,
    new goals on reaching one, Adam; stopped mid-episode in every env."""
    full = make_config("fast", {"stage": 1}, parse_set(
        ["num_envs=4", "total_steps=800", "train_start=100", "batch_size=32", "hidden=16", "tensorboard=false",
         "buffer_size=500", "max_steps=60", "epsilon_decay_steps=400", "target_update=50", "checkpoint_every=5",
         "exact_resume=true"]))
    _train(full, tmp_path / "full")
    _train(_with(full, total_steps=420), tmp_path / "part")
    assert ck.load_checkpoint(tmp_path / "part" / "last.pt")["resume"]["episode"]["ep_len"].min() > 0
    _train(full, tmp_path / "part", resume=True)
    run_files.assert_run_equal(tmp_path / "full", tmp_path / "part", RESUMED)


def test_a_stopped_and_resumed_lockstep_group_is_the_uninterrupted_group(tmp_path, run_files):
    cfgs = [_cfg("paper", "double", 0, "episodes=9"), _cfg("paper", "dqn", 1, "episodes=10"),
            _cfg("paper_v0", "double", 2, "episodes=8", "target_update=50")]
    full = [tmp_path / f"full{i}" for i in range(3)]
    _group(cfgs, full)
    outs = [tmp_path / f"part{i}" for i in range(3)]
    # every run stops mid-episode, each at its own step; the resumed group runs to the end
    _group([_with(c, total_steps=s) for c, s in zip(cfgs, (83, 120, 101))], outs)
    assert all(_in_flight(o) > 0 for o in outs)
    res = _group(cfgs, outs, resume=True)
    assert [r["stop_reason"] for r in res] == ["episodes"] * 3
    for ref, got in zip(full, outs):
        run_files.assert_run_equal(ref, got, RESUMED)
        assert ck.load_checkpoint(got / "final.pt")["counters"]["resumes"] == 1


def _toy(tmp_path, toy_env_factory, **kw):
    cfg = make_config("paper", {"stage": 1}, parse_set(["tensorboard=false", "buffer_size=300", "checkpoint_every=3",
                                                        "hidden=8"]), kw)
    out = tmp_path / "toy"
    prepare_run_folder(out, resume=False, force=False)
    Trainer(cfg, out, env_factory=toy_env_factory, progress=False).run()
    return cfg, out


def _resume_toy(cfg, out, toy_env_factory, **kw):
    prepare_run_folder(out, resume=True, force=False)
    return Trainer(_with(cfg, episodes=cfg.episodes + 4), out, env_factory=toy_env_factory, resume=True,
                   progress=False, **kw).run()


@pytest.mark.parametrize("damage", ["missing", "other_step", "truncated", "no_resume_state"])
def test_a_missing_or_mismatched_replay_file_is_refused_unless_refill(damage, tmp_path, toy_env_factory, capsys):
    cfg, out = _toy(tmp_path, toy_env_factory, episodes=8)
    last = ck.load_checkpoint(out / "last.pt")
    replay = out / last["resume"]["replay"]["file"]
    if damage == "missing":
        replay.unlink()
    elif damage == "other_step":  # a consistent replay file of another step under the recorded name
        b = ReplayBuffer(300, 26)
        b.add(np.ones((5, 26)), np.zeros(5, dtype=np.int64), np.zeros(5), np.ones((5, 26)), np.zeros(5))
        meta = save_replay(out, b, {"vector_steps": 1, "env_steps": 1, "episodes": 0})
        (out / meta["file"]).replace(replay)
    elif damage == "truncated":
        replay.write_bytes(replay.read_bytes()[: last["resume"]["replay"]["bytes"] // 2])
    else:  # a last.pt of a run that saved no replay (exact_resume was off)
        del last["resume"]
        ck.save_checkpoint(out / "last.pt", last)
    before = (out / "last.pt").read_bytes()
    with pytest.raises(ck.CheckpointError, match="--refill-replay"):
        _resume_toy(cfg, out, toy_env_factory)
    assert (out / "last.pt").read_bytes() == before  # nothing written on a refused resume
    res = _resume_toy(cfg, out, toy_env_factory, refill_replay=True)
    assert "continuing with an empty replay buffer" in capsys.readouterr().err
    assert res["counters"]["episodes"] == 12 and res["counters"]["resumes"] == 1


def test_replay_file_round_trip_of_a_wrapped_buffer(tmp_path):
    rng = np.random.default_rng(0)
    b = ReplayBuffer(10, 3, seed=1)
    for _ in range(13):  # wraps: pos 3, size 10
        b.add(rng.random((1, 3)), rng.integers(0, 5, 1), rng.random(1), rng.random((1, 3)), rng.random(1) < 0.5,
              rng.random(1) < 0.5)
    meta = save_replay(tmp_path, b, {"vector_steps": 13, "env_steps": 13, "episodes": 2})
    assert (meta["pos"], meta["size"], meta["file"]) == (3, 10, "replay-000000000013.npz")
    c = ReplayBuffer(10, 3, seed=1)
    load_replay(tmp_path, c, meta)
    assert (c.pos, c.size) == (3, 10)
    for name in b.fields():
        assert np.array_equal(getattr(b, name), getattr(c, name)), name
    with pytest.raises(ck.CheckpointError, match="pos"):  # last.pt recorded another buffer state
        load_replay(tmp_path, c, {**meta, "pos": 4})
    with pytest.raises(ck.CheckpointError, match="capacity"):
        load_replay(tmp_path, ReplayBuffer(20, 3), meta)
    with pytest.raises(ValueError, match="pos 3 / size 5"):
        c.restore(b.arrays(), 3, 5)


def test_a_replay_file_from_before_teacher_labels_loads_its_expert_rows_as_teacher_actions(tmp_path):
    rng = np.random.default_rng(1)
    b = ReplayBuffer(8, 2, seed=1)  # 6 of 8 rows filled
    b.add(rng.random((6, 2)), np.array([0, 1, 2, 3, 4, 0]), rng.random(6), rng.random((6, 2)), np.zeros(6))
    meta = save_replay(tmp_path, b, {"vector_steps": 1, "env_steps": 6, "episodes": 0})
    path = tmp_path / meta["file"]
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    del arrays["teacher_action"]
    arrays["expert"] = np.array([True, False, True, False, False, True])  # the old format's flag
    np.savez(path, **arrays)
    c = ReplayBuffer(8, 2, seed=1)
    c.teacher_action[:] = 4  # restore overwrites every row: the unfilled ones hold no teacher action
    load_replay(tmp_path, c, {**meta, "bytes": path.stat().st_size})
    assert c.teacher_action.tolist() == [0, -1, 2, -1, -1, 0, -1, -1]
    assert np.array_equal(c.obs, b.obs)


def test_config_defaults_and_refusals():
    assert make_config("paper", {"stage": 1}).bookkeeping.exact_resume and make_config("paper_v0", {"stage": 1}).bookkeeping.exact_resume
    assert not make_config("fast", {"stage": 1}).bookkeeping.exact_resume and not make_config("general").bookkeeping.exact_resume
    assert "exact_resume" in make_config("paper", {"stage": 1}).to_dict()["bookkeeping"]  # saved in config.json
    assert "bookkeeping" in PER_RUN_FIELDS  # no arithmetic depends on it
    for bad in ({"n_step": 2, "loss_outputs": "taken", "terminal_rows": False, "keras_batches": False},
                {"guard": True}, {"demo_steps": 10, "loss_outputs": "taken", "terminal_rows": False,
                                  "keras_batches": False}):
        with pytest.raises(ConfigError, match="exact_resume"):
            make_config("paper", {"stage": 1}, bad)
    with pytest.raises(ConfigError, match="exact_resume"):
        make_config("general", {"exact_resume": True})


def test_cli_refuses_a_resume_without_its_replay_and_refill_replay_without_resume(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["--set", "max_steps=20", "--set", "tensorboard=false", "--set", "buffer_size=100", "--no-progress"]
    assert tb3nav(["train", "--preset", "paper", "--stage", "1", "--episodes", "2", "--out", str(out), *args]) == 0
    assert tb3nav(["train", "--out", str(tmp_path / "x"), "--stage", "1", "--refill-replay", *args]) == 2
    assert "--refill-replay needs --resume" in capsys.readouterr().err
    for p in out.glob("replay-*.npz"):
        p.unlink()
    assert tb3nav(["train", "--resume", str(out), "--episodes", "3", "--no-progress"]) == 1
    assert "no such file" in capsys.readouterr().err
    assert tb3nav(["train", "--resume", str(out), "--episodes", "3", "--refill-replay", "--no-progress"]) == 0
