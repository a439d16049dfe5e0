"""The training loop on a toy vector env: learning, files, resume, signals, kill -9."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tb3nav.training import checkpoint as ck
from tb3nav.training.train_config import make_config, parse_set
from tb3nav.training.trainer import RunFolderError, Trainer, epsilon_at, prepare_run_folder

HERE = Path(__file__).resolve().parent
TINY = ["num_envs=4", "minutes=0", "episodes=0", "train_start=200", "batch_size=32", "hidden=32,32",
        "epsilon_decay_steps=3000", "on_goal=reset", "tensorboard=false", "checkpoint_every=20",
        "target_update=100"]


def _cfg(*extra: str, target: str = "double"):
    return make_config("fast", {"stage": 1, "target": target}, parse_set(TINY + list(extra)))


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.parametrize("target", ["double", "dqn"])
def test_toy_run_learns_and_writes_run_folder(tmp_path, toy_env_factory, target):
    out = tmp_path / "run"
    cfg = _cfg("total_steps=6000", target=target)
    prepare_run_folder(out, resume=False, force=False)
    res = Trainer(cfg, out, env_factory=toy_env_factory, progress=False).run()
    assert res["stop_reason"] == "total_steps" and not res["interrupted"]
    assert res["counters"]["env_steps"] == 6000
    assert {"config.json", "contract.json", "episodes.csv", "last.pt", "final.pt"} <= {p.name for p in out.iterdir()}
    rows = _rows(out / "episodes.csv")
    assert [int(r["episode"]) for r in rows] == list(range(1, len(rows) + 1))
    assert set(rows[0]) >= {"episode", "total_reward", "steps", "outcome", "epsilon", "mean_max_q"}
    late = rows[-100:]
    assert sum(r["outcome"] == "goal" for r in late) / len(late) > 0.8  # the toy task is learnt
    net, contract, d = ck.load_qnetwork(out / "final.pt")
    assert contract == cfg.contract and d["stage"] == 1 and d["target_rule"] == target
    assert "optimizer" in d and "rng" in d and d["counters"]["env_steps"] == 6000


def test_epsilon_schedules():
    paper = make_config("paper", {"stage": 1})
    assert epsilon_at(paper, 0, 0) == 1.0
    assert abs(epsilon_at(paper, 10, 0) - 0.99 ** 10) < 1e-12
    assert epsilon_at(paper, 10_000, 0) == 0.05
    fast = _cfg("total_steps=100")
    assert epsilon_at(fast, 0, 0) == 1.0 and abs(epsilon_at(fast, 0, 10**9) - fast.exploration.epsilon_min) < 1e-12


def test_run_folder_refuses_other_run(tmp_path):
    out = tmp_path / "run"
    prepare_run_folder(out, resume=False, force=False)
    (out / "config.json").write_text("{}")
    with pytest.raises(RunFolderError, match="holds another run"):
        prepare_run_folder(out, resume=False, force=False)
    prepare_run_folder(out, resume=False, force=True)
    assert not (out / "config.json").exists()
    with pytest.raises(RunFolderError, match="no checkpoint"):
        prepare_run_folder(tmp_path / "empty", resume=True, force=False)


def test_resume_continues_counters(tmp_path, toy_env_factory):
    out = tmp_path / "run"
    prepare_run_folder(out, resume=False, force=False)
    Trainer(_cfg("total_steps=1000"), out, env_factory=toy_env_factory, progress=False).run()
    first = ck.load_checkpoint(out / "last.pt")["counters"]
    prepare_run_folder(out, resume=True, force=False)
    res = Trainer(_cfg("total_steps=2000"), out, env_factory=toy_env_factory, resume=True, progress=False).run()
    c = res["counters"]
    assert c["env_steps"] == 2000 and c["resumes"] == 1 and c["episodes"] > first["episodes"]
    assert c["updates"] > first["updates"]
    eps = [int(r["episode"]) for r in _rows(out / "episodes.csv")]
    assert eps == list(range(1, len(eps) + 1))


_SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, {here!r})
    from conftest import ToyVectorEnv
    from tb3nav.training.train_config import make_config, parse_set
    from tb3nav.training.trainer import Trainer, prepare_run_folder
    out, resume = sys.argv[1], sys.argv[2] == "1"
    cfg = make_config("fast", {{"stage": 1}}, parse_set({tiny!r} + sys.argv[3:]))
    prepare_run_folder(__import__("pathlib").Path(out), resume=resume, force=False)
    res = Trainer(cfg, out, env_factory=lambda c: ToyVectorEnv(c.num_envs, c.contract),
                  resume=resume, progress=False).run()
    print("RESULT", res["stop_reason"], res["counters"]["episodes"], flush=True)
""")


def _spawn(tmp_path: Path, out: Path, resume: bool, *extra: str) -> subprocess.Popen:
    script = tmp_path / "train_toy.py"
    script.write_text(_SCRIPT.format(here=str(HERE), tiny=TINY))
    return subprocess.Popen([sys.executable, str(script), str(out), "1" if resume else "0", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_checkpoint(out: Path, proc: subprocess.Popen, min_episodes: int, timeout: float = 60.0) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        assert proc.poll() is None, proc.communicate()
        if (out / "last.pt").exists():
            try:
                if ck.load_checkpoint(out / "last.pt")["counters"]["episodes"] >= min_episodes:
                    return
            except ck.CheckpointError:
                pass
        time.sleep(0.1)
    raise AssertionError("no checkpoint written in time")


def test_sigkill_then_resume_from_last_good_checkpoint(tmp_path):
    out = tmp_path / "run"
    proc = _spawn(tmp_path, out, False, "total_steps=10000000")
    try:
        _wait_for_checkpoint(out, proc, 40)
        time.sleep(0.3)  # die between checkpoints, with csv rows written after the last one
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    saved = ck.load_checkpoint(out / "last.pt")["counters"]  # never torn
    assert not (out / "final.pt").exists()
    target = saved["env_steps"] + 400
    proc = _spawn(tmp_path, out, True, f"total_steps={target}")
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert "RESULT total_steps" in stdout
    final = ck.load_checkpoint(out / "final.pt")["counters"]
    assert final["env_steps"] == target and final["resumes"] == 1
    eps = [int(r["episode"]) for r in _rows(out / "episodes.csv")]
    assert eps == list(range(1, len(eps) + 1)) and eps[-1] == final["episodes"]
    assert not list(out.glob(".*.tmp"))


def test_sigterm_saves_checkpoint(tmp_path):
    out = tmp_path / "run"
    proc = _spawn(tmp_path, out, False, "total_steps=10000000")
    _wait_for_checkpoint(out, proc, 20)
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert "RESULT SIGTERM" in stdout
    n = int(stdout.split()[-1])
    assert ck.load_checkpoint(out / "last.pt")["counters"]["episodes"] == n
    assert not (out / "final.pt").exists()


def test_dropout_off_when_acting_and_on_in_the_loss():
    import numpy as np
    import torch

    from tb3nav.training.trainer import Learner

    cfg = make_config("paper", {"stage": 1}, parse_set(["dropout=0.5"]))
    learner = Learner(cfg, 26, 5)
    x = np.random.default_rng(0).random((8, 26), dtype=np.float32)
    assert np.array_equal(learner.q_values(x), learner.q_values(x))  # deterministic: no dropout
    assert learner._dropouts
    learner._dropout(True)  # as in the loss forward of update()
    t = torch.from_numpy(x)
    assert not torch.equal(learner.online(t), learner.online(t))  # train-mode forward drops units


def test_init_from_starts_from_a_checkpoint(tmp_path, toy_env_factory):
    import torch

    a, b = tmp_path / "a", tmp_path / "b"
    prepare_run_folder(a, resume=False, force=False)
    Trainer(_cfg("total_steps=400"), a, env_factory=toy_env_factory, progress=False).run()
    prepare_run_folder(b, resume=False, force=False)
    # train_start above the run length: no updates, so b ends with a's weights
    Trainer(_cfg("total_steps=40", "train_start=100000", f"init_from={a / 'final.pt'}"), b,
            env_factory=toy_env_factory, progress=False).run()
    wa, wb = ck.load_checkpoint(a / "final.pt"), ck.load_checkpoint(b / "final.pt")
    assert all(torch.equal(wa["model"][k], wb["model"][k]) for k in wa["model"])
    assert all(torch.equal(wa["model"][k], wb["target_model"][k]) for k in wa["model"])
    prepare_run_folder(tmp_path / "c", resume=False, force=False)
    with pytest.raises(ck.CheckpointError, match="network"):
        Trainer(_cfg("total_steps=40", "hidden=8,8", f"init_from={a / 'final.pt'}"), tmp_path / "c",
                env_factory=toy_env_factory, progress=False).run()


def test_toy_run_learns_with_n_step_returns(tmp_path, toy_env_factory):
    """n_step=3: the buffer holds gamma**m discounts (m <= 3) and the toy task is still learnt."""
    out = tmp_path / "run"
    cfg = _cfg("total_steps=6000", "n_step=3")
    prepare_run_folder(out, resume=False, force=False)
    res = Trainer(cfg, out, env_factory=toy_env_factory, progress=False).run()
    assert res["counters"]["env_steps"] == 6000
    late = _rows(out / "episodes.csv")[-100:]
    assert sum(r["outcome"] == "goal" for r in late) / len(late) > 0.8
    assert json.loads((out / "config.json").read_text())["learner"]["n_step"] == 3


def test_n_step_is_checked():
    from tb3nav.training.train_config import ConfigError

    with pytest.raises(ConfigError, match="n_step"):
        _cfg("n_step=0")
    with pytest.raises(ConfigError, match="n_step"):
        make_config("paper", {"stage": 1}, parse_set(["n_step=3"]))


def test_keep_checkpoints_keeps_each_one_for_averaging(tmp_path, toy_env_factory):
    out = tmp_path / "run"
    prepare_run_folder(out, resume=False, force=False)
    Trainer(_cfg("total_steps=3000", "keep_checkpoints=true"), out, env_factory=toy_env_factory, progress=False).run()
    kept = sorted((out / "checkpoints").glob("ep*.pt"))
    assert len(kept) >= 2 and all("optimizer" not in ck.load_checkpoint(p) for p in kept)
    avg = ck.average_checkpoints(kept)
    assert avg["averaged_from"] == [p.name for p in kept]
    prepare_run_folder(out, resume=False, force=True)  # --force clears them with the run
    assert not (out / "checkpoints").exists()


def test_fused_adam_takes_the_same_steps_as_the_for_loop_kernel():
    """fused_optimizer only changes the kernel: 50 TD updates from the same weights and batches
    end at the same weights (to float rounding, relative to their scale)."""
    import numpy as np
    import torch

    from tb3nav.training.trainer import Learner

    rng = np.random.default_rng(0)
    batches = [{"obs": rng.standard_normal((32, 6), dtype=np.float32),
                "next_obs": rng.standard_normal((32, 6), dtype=np.float32),
                "action": rng.integers(0, 5, 32), "reward": rng.standard_normal(32).astype(np.float32),
                "terminated": rng.random(32) < 0.1} for _ in range(50)]
    finals = {}
    for fused in (False, True):
        torch.manual_seed(7)
        learner = Learner(_cfg(f"fused_optimizer={str(fused).lower()}", "target_update=10", "total_steps=1"), 6, 5)
        assert learner.optimizer.defaults["fused"] is (True if fused else None)
        for b in batches:
            learner.update(b)
        finals[fused] = torch.cat([p.detach().reshape(-1) for p in learner.online.parameters()])
    scale = finals[False].abs().max()
    assert torch.max(torch.abs(finals[True] - finals[False])) <= 1e-4 * scale
