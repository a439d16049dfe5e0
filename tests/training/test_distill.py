"""Supervised DAgger (training/distill.py): schedule, aggregation, labels, states, resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tb3nav.training.train_config import ConfigError
from tb3nav.training.distill import (Dataset, DistillConfig, Distiller, chunk_seed, drive_and_label, label_chunk,
                                     parse_distill_set, student_actions, teacher_share)

# One stage-1 slot and one procedural slot of 2 robots: 4 envs, moving obstacles possible.
TINY = dict(rounds=2, chunks_round0=2, chunks_per_round=1, chunk_steps=12, updates_per_round=6, checkpoint_every=4,
            batch_size=32, train={"mixture": {"stages": [1], "procedural_slots": 1}})


def _cfg(**kw) -> DistillConfig:
    return DistillConfig.from_dict({**TINY, **kw})


def _bytes(root) -> dict[str, bytes]:
    return {n: (root / "dataset" / f"{n}.bin").read_bytes() for n in ("obs", "label", "action", "cost")}


def test_teacher_share_schedule():
    """Ross et al.: the teacher drives alone first (beta_1 = 1), then p^(i-1)."""
    assert [teacher_share(r, 0.5) for r in range(4)] == [1.0, 0.5, 0.25, 0.125]
    assert teacher_share(3, 0.0) == 0.0 and teacher_share(0, 0.0) == 1.0
    with pytest.raises(ValueError):
        teacher_share(-1, 0.5)


def test_config_checks_and_set_parsing():
    with pytest.raises(ConfigError, match="label"):
        _cfg(label="medium")
    with pytest.raises(ConfigError, match="beta_p"):
        _cfg(beta_p=1.5)
    with pytest.raises(ConfigError, match="unknown"):
        DistillConfig.from_dict({"roundz": 3})
    with pytest.raises(ConfigError, match="unknown key"):
        parse_distill_set(["roundz=3"])
    over = parse_distill_set(["rounds=3", "train.hidden=[32,32]", "train.teacher.horizon_s=4.8"])
    assert over == {"rounds": 3, "train": {"hidden": [32, 32], "teacher": {"horizon_s": 4.8}}}
    cfg = _cfg(**over)
    assert cfg.train_config().hidden == (32, 32) and cfg.train_config().mixture.envs_per_slot == cfg.envs_per_slot
    assert chunk_seed(0, 1, 2) != chunk_seed(0, 2, 1)


@pytest.mark.parametrize("knowledge", [{}, {"static_knowledge": "seen", "mover_knowledge": "constant_velocity"}],
                         ids=["privileged", "observable"])
def test_labels_equal_the_teachers_act_on_the_same_states(knowledge):
    """Replaying a chunk's executed actions from the same reset: the teacher's act on every
    visited state (same history) is the label, and the states are the dataset's (the privileged
    teacher and the observable one, train.teacher settings)."""
    from tb3nav.training.envs import make_teacher, make_train_env

    cfg = _cfg(noise_prob=0.4, train={**TINY["train"], "teacher": knowledge})
    planner = cfg.train_config().teacher.planner
    assert {k: getattr(planner, k) for k in knowledge} == knowledge
    rows = label_chunk(cfg.to_dict(), 0, 1, None)
    assert 0.5 < rows["stats"]["teacher_executed"] < 0.8  # noise replaced some actions
    tcfg = cfg.train_config()
    env = make_train_env(tcfg)
    obs, _ = env.reset(seed=chunk_seed(cfg.seed, 0, 1))
    teacher = make_teacher(tcfg, env)
    n = env.num_envs
    act = rows["action"].reshape(cfg.chunk_steps, n)
    label = rows["label"].reshape(cfg.chunk_steps, n)
    states = rows["obs"].reshape(cfg.chunk_steps, n, -1)
    assert (act != label).any()
    for t in range(cfg.chunk_steps):
        np.testing.assert_array_equal(obs, states[t])
        np.testing.assert_array_equal(teacher.act(), label[t])
        obs, *_ = env.step(act[t].astype(np.int64))


def test_a_label_shifted_by_one_action_is_caught():
    """The check above is sharp: the same replay against labels shifted by one action fails."""
    from tb3nav.training.envs import make_teacher, make_train_env

    cfg = _cfg(noise_prob=0.0)
    rows = label_chunk(cfg.to_dict(), 0, 0, None)
    tcfg = cfg.train_config()
    env = make_train_env(tcfg)
    env.reset(seed=chunk_seed(cfg.seed, 0, 0))
    teacher = make_teacher(tcfg, env)
    shifted = (rows["label"][: env.num_envs].astype(np.int64) + 1) % tcfg.contract.actions.num_actions
    assert not np.array_equal(teacher.act(), shifted)


class _PassGuard:
    """A guard that changes nothing: the env then keeps the scan each state was built from."""

    def __init__(self, contract, n):
        self.acted = np.zeros(n, dtype=bool)

    def reset(self, idx):
        pass

    def new_goal(self, idx):
        pass

    def filter(self, ranges, pose, t, v, w, geometry=None, **timing):
        return v, w


class _Spy:
    """The env as drive_and_label sees it, recording the scan and pose behind every state."""

    def __init__(self, env):
        self.env, self.sim = env, env.sim
        self.num_envs, self.single_action_space = env.num_envs, env.single_action_space
        self.seen: list[tuple] = []

    def record(self):
        task, s = self.env.task, self.sim
        self.seen.append((np.array(task.scans[0]), task.geometries[0], float(s.x[0]), float(s.y[0]),
                          float(s.yaw[0]), float(s.goal_x[0]), float(s.goal_y[0])))

    def step(self, actions):
        out = self.env.step(actions)
        self.record()
        return out


class _Recorder:
    def __init__(self, contract, actions):
        self.contract, self.actions, self.states = contract, list(actions), []

    def act(self, state):
        self.states.append(np.array(state, copy=True))
        return int(self.actions[len(self.states) - 1])


def test_the_students_state_in_distillation_is_the_controllers_bit_for_bit():
    """Fed the scans and poses behind each distillation state (and the distillation's commands),
    the robot's Controller builds exactly the states the student is trained on (v2: 24 x 3 +
    goal + previous command, newest scan first)."""
    from tb3nav.runtime.controller import Controller, ControllerConfig
    from tb3nav.runtime.safety import SafetyConfig
    from tb3nav.sim.env import Tb3NavVectorEnv
    from tb3nav.sim.teacher import VectorTeacher

    contract = _cfg().train_config().contract
    env = Tb3NavVectorEnv(1, config={"stage": 2, "contract": contract}, guard=_PassGuard)
    obs, _ = env.reset(seed=6)
    spy = _Spy(env)
    spy.record()
    rows = drive_and_label(spy, VectorTeacher(env), obs, 10, np.random.default_rng(0), 1.0, 0.3, None)
    steps = rows["obs"].shape[0]
    assert rows["stats"]["goals"] + rows["stats"]["collisions"] + rows["stats"]["timeouts"] == 0
    policy = _Recorder(contract, rows["action"])
    ctl = Controller(policy, ControllerConfig(safety=SafetyConfig(enabled=False)))
    period = contract.control_period_s
    for k in range(steps):
        scan, geom, x, y, yaw, gx, gy = spy.seen[k]
        t = 1.0 + k * period
        if k == 0:
            ctl.set_goal(gx, gy, "odom", t)
        ctl.on_odom(x, y, yaw, t, t)
        ctl.on_scan(scan, geom, t, t)
    assert len(policy.states) == steps > contract.state.history_len + 2
    np.testing.assert_array_equal(np.stack(policy.states), rows["obs"])
    # frame order matters: the same states with the two newest scans swapped differ
    nb = contract.state.num_beams
    swapped = rows["obs"].copy()
    swapped[:, :nb], swapped[:, nb:2 * nb] = rows["obs"][:, nb:2 * nb], rows["obs"][:, :nb]
    assert not np.array_equal(np.stack(policy.states), swapped)


def test_dagger_aggregates_rounds_and_the_student_drives(tmp_path):
    """Chunks in (round, chunk) order; each round trains on rounds 0..r; with beta_p = 0 the
    actions of rounds >= 1 are the previous round's student's greedy actions; round 0 without
    noise is the teacher's."""
    from tb3nav.training.checkpoint import load_qnetwork

    cfg = _cfg(beta_p=0.0, noise_prob=0.0)
    report = Distiller(cfg, tmp_path / "run", workers=0, log=lambda s: None).run()
    data = Dataset(tmp_path / "run" / "dataset", 76, 8)
    order = [(c["round"], c["chunk"]) for c in data.meta["chunks"]]
    assert order == [(0, 0), (0, 1), (1, 0), (2, 0)]
    per = 4 * cfg.chunk_steps
    assert [x["train_rows"] for x in report["rounds"]] == [2 * per, 3 * per, 4 * per]
    assert report["summary"]["labels"] == data.rows == 4 * per
    act, label, obs = data.array("action"), data.array("label"), data.array("obs")
    np.testing.assert_array_equal(act[: 2 * per], label[: 2 * per])
    for r in (1, 2):
        net, _, _ = load_qnetwork(tmp_path / "run" / "rounds" / f"student-r{r - 1}.pt")
        lo = (r + 1) * per
        np.testing.assert_array_equal(act[lo:lo + per], student_actions(net, obs[lo:lo + per]))
    # the final checkpoint is the last round's student, in the project's format
    final, contract, ck = load_qnetwork(tmp_path / "run" / "final.pt")
    last, _, _ = load_qnetwork(tmp_path / "run" / "rounds" / "student-r2.pt")
    assert contract.state.state_dim == 76 and json.loads(ck["distill"])["beta_p"] == 0.0
    for a, b in zip(final.state_dict().values(), last.state_dict().values()):
        assert bool((a == b).all())


def test_killed_mid_round_resumes_to_the_same_dataset_and_weights(tmp_path):
    """A run stopped after one chunk of round 0 and inside round 0's training, then resumed,
    ends with the same dataset bytes and the same final weights as an uninterrupted run."""
    import torch

    cfg = _cfg()
    full = tmp_path / "full"
    Distiller(cfg, full, workers=0, log=lambda s: None).run()

    part = tmp_path / "part"
    d = Distiller(cfg, part, workers=0, log=lambda s: None)
    d.data.append(0, 0, label_chunk(cfg.to_dict(), 0, 0, None))
    with open(part / "dataset" / "obs.bin", "ab") as f:  # a torn append of the next chunk
        f.write(b"\x01" * 1000)
    calls = {"n": 0}
    real_step = torch.optim.AdamW.step

    def dying_step(self, *a, **kw):  # killed after 5 of round 0's 6 updates (last.pt after 4)
        calls["n"] += 1
        if calls["n"] > 5:
            raise KeyboardInterrupt
        return real_step(self, *a, **kw)

    torch.optim.AdamW.step = dying_step
    try:
        with pytest.raises(KeyboardInterrupt):
            Distiller(cfg, part, workers=0, resume=True, log=lambda s: None).run()
    finally:
        torch.optim.AdamW.step = real_step
    assert (part / "last.pt").exists() and not (part / "rounds" / "student-r0.pt").exists()
    with pytest.raises(Exception, match="already holds a run"):
        Distiller(cfg, part, workers=0, log=lambda s: None)
    rep = Distiller(cfg, part, workers=0, resume=True, log=lambda s: None).run()
    assert _bytes(part) == _bytes(full)
    # the labelling numbers of the killed attempt (chunk 1 of round 0: 4 envs x chunk_steps) are kept
    assert rep["rounds"][0]["labels"] == 4 * cfg.chunk_steps and rep["rounds"][0]["label_wall_s"] > 0
    a = torch.load(full / "final.pt", weights_only=True)["model"]
    b = torch.load(part / "final.pt", weights_only=True)["model"]
    assert all(bool((a[k] == b[k]).all()) for k in a)


def test_a_finished_run_extended_by_more_rounds_equals_the_longer_run(tmp_path):
    """``--resume --set rounds=N`` on a finished shorter run: the kept rounds are not relabelled, and
    the dataset bytes and the final weights are those of a run started with N rounds; the shorter
    run's final fits stay on record under ``extended``."""
    import torch

    cfg = _cfg()  # rounds=2
    full = tmp_path / "full"
    Distiller(cfg, full, workers=0, log=lambda s: None).run()
    short = tmp_path / "short"
    d = Distiller(_cfg(rounds=1), short, workers=0, log=lambda s: None)
    d.run()
    d.refit(3)
    kept = (short / "rounds" / "student-r1.pt").read_bytes()
    with pytest.raises(ConfigError, match="only rounds may grow"):
        Distiller(_cfg(rounds=1, lr=2e-3), short, workers=0, resume=True, log=lambda s: None)
    with pytest.raises(ConfigError, match="only rounds may grow"):
        Distiller(_cfg(rounds=0), short, workers=0, resume=True, log=lambda s: None)
    rep = Distiller(cfg, short, workers=0, resume=True, log=lambda s: None).run()
    assert (short / "rounds" / "student-r1.pt").read_bytes() == kept
    assert _bytes(short) == _bytes(full)
    a = torch.load(full / "final.pt", weights_only=True)["model"]
    b = torch.load(short / "final.pt", weights_only=True)["model"]
    assert all(bool((a[k] == b[k]).all()) for k in a)
    assert [x["round"] for x in sorted(rep["rounds"], key=lambda x: x["round"])] == [0, 1, 2]
    assert rep["extended"][0]["from_rounds"] == 1 and rep["extended"][0]["to_rounds"] == 2
    assert set(rep["extended"][0]["refits_before"]) == {"3"} and "refits" not in rep
    assert json.loads((short / "config.json").read_text())["distill"]["rounds"] == 2


def test_soft_labels_follow_the_primitive_costs():
    import torch

    from tb3nav.training.distill import distill_loss

    cost = torch.tensor([[0.0, 0.05, 1e3, 1e6]])
    label = torch.tensor([0])
    good = torch.tensor([[2.0, 1.0, -9.0, -9.0]])
    bad = torch.tensor([[-9.0, 1.0, 2.0, -9.0]])
    assert distill_loss(good, label, cost, "soft", 0.05) < distill_loss(bad, label, cost, "soft", 0.05)
    assert distill_loss(good, label, cost, "hard", 0.05) < distill_loss(bad, label, cost, "hard", 0.05)


def test_labelling_on_local_ray_gives_the_same_bytes_as_in_process(tmp_path, monkeypatch):
    """Two Ray workers (init_ray on 127.0.0.1) write the dataset the in-process run writes."""
    monkeypatch.chdir(tmp_path)  # Ray puts the driver's cwd first on its workers' sys.path
    cfg = _cfg(rounds=1, chunks_round0=3, updates_per_round=2)
    Distiller(cfg, tmp_path / "serial", workers=0, log=lambda s: None).run()
    Distiller(cfg, tmp_path / "ray", workers=2, log=lambda s: None).run()
    assert _bytes(tmp_path / "serial") == _bytes(tmp_path / "ray")


def test_cli_runs_resumes_and_refuses_a_changed_config(tmp_path, capsys):
    """`tb3nav distill`: config.json holds the DistillConfig and the resolved TrainConfig; a second
    start without --resume, or a --resume with --set, exits 2; --resume of a finished run is a no-op."""
    from tb3nav.cli import main

    out = tmp_path / "run"
    sets = [f"--set={k}={json.dumps(v)}" for k, v in {**TINY, "rounds": 1}.items()]
    assert main(["distill", "--out", str(out), "--workers", "0", *sets]) == 0
    saved = json.loads((out / "config.json").read_text())
    assert saved["distill"]["rounds"] == 1 and saved["train"]["preset"] == "general"
    assert saved["train"]["mixture"]["envs_per_slot"] == 2
    assert main(["distill", "--out", str(out), "--workers", "0", *sets]) == 2
    assert main(["distill", "--out", str(out), "--resume", "--set", "label=soft"]) == 2
    assert main(["distill", "--out", str(out), "--resume", "--set", "rounds=0"]) == 2  # rounds only grow
    before = _bytes(out)
    assert main(["distill", "--out", str(out), "--workers", "0", "--resume", "--refit", "5"]) == 0
    assert _bytes(out) == before
    import torch

    a = torch.load(out / "final.pt", weights_only=True)["model"]
    b = torch.load(out / "refit-5.pt", weights_only=True)["model"]
    assert any(not bool((a[k] == b[k]).all()) for k in a)  # refit trained on from final.pt
    rep = json.loads((out / "report.json").read_text())
    assert len(rep["refits"]["5"]["label_accuracy_per_round"]) == 2
    # a refit with the other label mode: its own file and report entry, another loss, the run's config kept
    assert main(["distill", "--out", str(out), "--workers", "0", "--resume", "--refit", "5", "--refit-label", "soft"]) == 0
    c = torch.load(out / "refit-soft-5.pt", weights_only=True)["model"]
    assert any(not bool((b[k] == c[k]).all()) for k in b)
    rep = json.loads((out / "report.json").read_text())
    assert set(rep["refits"]) == {"5", "soft-5"} and rep["refits"]["soft-5"]["mean_loss_last_segment"] != rep["refits"]["5"]["mean_loss_last_segment"]
    # a soft refit at another temperature (the stored costs, no relabelling): its own file, another loss
    assert main(["distill", "--out", str(out), "--workers", "0", "--resume", "--refit", "5", "--refit-label", "soft",
                 "--refit-temperature", "0.5"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["refits"]["soft-t0.5-5"]["mean_loss_last_segment"] != rep["refits"]["soft-5"]["mean_loss_last_segment"]
    assert (out / "refit-soft-t0.5-5.pt").exists()
    assert main(["distill", "--out", str(out), "--workers", "0", "--resume", "--refit", "5", "--refit-label", "soft",
                 "--refit-temperature", "0"]) == 2
    assert main(["distill", "--out", str(out), "--workers", "0", "--resume", "--refit", "5",
                 "--refit-temperature", "0.5"]) == 2  # the run's labels are hard: no temperature
    fresh = tmp_path / "fresh"  # a bad final fit is refused before any labelling
    assert main(["distill", "--out", str(fresh), "--workers", "0", *sets, "--refit", "5", "--refit-label", "soft",
                 "--refit-temperature", "-1"]) == 2 and not fresh.exists()
    assert json.loads((out / "config.json").read_text())["distill"]["label"] == "hard"
    assert "already holds a run" in capsys.readouterr().err


def test_the_q_head_maps_the_students_logits_onto_the_reward_scale_and_keeps_its_actions(tmp_path, capsys):
    """``tb3nav distill --q-head``: Q = scale x logit + offset on every state (the greedy action kept),
    a checkpoint ``tb3nav train --set init_from=`` loads into the same network; a scale <= 0 exits 2."""
    import torch

    from tb3nav.cli import main
    from tb3nav.training.checkpoint import build_qnetwork, load_checkpoint

    out = tmp_path / "run"
    sets = [f"--set={k}={json.dumps(v)}" for k, v in {**TINY, "rounds": 0}.items()]
    assert main(["distill", "--out", str(out), "--workers", "0", *sets]) == 0
    assert main(["distill", "--out", str(out), "--q-head", "final.pt", "--q-scale", "0.5", "--q-offset", "2.0"]) == 0
    src, dst = load_checkpoint(out / "final.pt"), load_checkpoint(out / "final-qhead.pt")
    a, b = build_qnetwork(src, "model", "src"), build_qnetwork(dst, "model", "dst")
    x = torch.from_numpy(np.random.default_rng(0).normal(size=(64, a.state_dim)).astype(np.float32))
    with torch.no_grad():
        la, qb = a(x), b(x)
    assert torch.allclose(qb, 0.5 * la + 2.0, atol=1e-5)
    assert torch.equal(qb.argmax(1), la.argmax(1))
    assert dst["contract"] == src["contract"] and dst["counters"]["q_head"]["scale"] == 0.5
    assert main(["distill", "--out", str(out), "--q-head", "final.pt", "--q-scale", "0"]) == 2
    assert "scale must be > 0" in capsys.readouterr().err
