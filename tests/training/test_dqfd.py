"""DQfD around Double DQN: the large-margin loss, L2, the teacher/own replay mix, the decaying
teacher share, the teacher's labels of the agent's own states, the config fields, the learner
device, and a short run with demonstrations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tb3nav.training.train_config import ConfigError, make_config, parse_set
from tb3nav.training.dqfd import l2_penalty, large_margin_loss, teacher_masks, teacher_share_at
from tb3nav.training.replay import NO_TEACHER, MixedReplay, ReplayBuffer
from tb3nav.training.trainer import DeviceError, Learner, Trainer, prepare_run_folder, resolve_device


def test_margin_loss_is_zero_when_the_teacher_leads_by_the_margin():
    q = torch.tensor([[1.0, 0.5, 0.2],    # a_E = 0 leads by 0.5 >= margin 0.4: zero
                      [1.0, 0.7, 0.2],    # a_E = 0 leads by only 0.3: 0.4 - 0.3
                      [0.0, 2.0, 1.0]])   # a_E = 2, action 1 is 1.0 above: 1.0 + 0.4
    a = torch.tensor([0, 0, 2])
    loss = large_margin_loss(q, a, 0.4)
    assert loss.tolist() == pytest.approx([0.0, 0.1, 1.4])
    assert (large_margin_loss(torch.randn(64, 5), torch.randint(0, 5, (64,)), 0.3) >= 0).all()
    # exactly at the margin: zero; the gradient raises Q(a_E) and lowers the best other
    q = torch.tensor([[1.0, 0.6, 0.0], [1.0, 0.9, 0.0]], requires_grad=True)
    loss = large_margin_loss(q, torch.tensor([0, 0]), 0.4)
    assert loss[0].item() == pytest.approx(0.0, abs=1e-7)
    loss[1].backward()
    assert q.grad[1].tolist() == [-1.0, 1.0, 0.0]


def test_l2_penalty_sums_the_weights_not_the_biases():
    lin = torch.nn.Linear(3, 2)
    with torch.no_grad():
        lin.weight.fill_(2.0)
        lin.bias.fill_(100.0)
    assert l2_penalty(lin).item() == pytest.approx(6 * 4.0)


def _filled(n: int, value: float, dim: int = 2, teacher: bool = False) -> ReplayBuffer:
    """``n`` rows of obs ``value``; with ``teacher`` each action stored as the teacher's (demonstrations)."""
    b = ReplayBuffer(n, dim, seed=int(value))
    obs = np.full((n, dim), value, dtype=np.float32)
    action = np.arange(n, dtype=np.int64) % 5
    b.add(obs, action, np.zeros(n), obs, np.zeros(n), teacher_action=action if teacher else None)
    return b


@pytest.mark.parametrize("share", [0.0, 0.25, 0.37, 0.9])
def test_replay_mix_matches_its_configured_share(share):
    own, demo = _filled(500, 1.0), _filled(300, 7.0, teacher=True)
    mix = MixedReplay(own, demo, share, seed=3)
    b, counts = 64, []
    for _ in range(3000):
        s = mix.sample(b)
        from_demo = s["obs"][:, 0] == 7.0
        assert s["obs"].shape == (b, 2)
        # demonstrations, and only they, carry the teacher's action: their own action
        assert np.array_equal(s["teacher_action"], np.where(from_demo, s["action"], NO_TEACHER))
        counts.append(int(from_demo.sum()))
    lo = int(np.floor(share * b))
    assert set(counts) <= {lo, lo + 1}
    assert np.mean(counts) / b == pytest.approx(share, abs=0.004)


def test_teacher_share_decays_linearly_to_zero():
    cfg = make_config("fast", parse_set(["teacher_explore_start=0.5", "teacher_explore_steps=1000"]))
    assert [teacher_share_at(cfg, s) for s in (0, 500, 1000, 5000)] == [0.5, 0.25, 0.0, 0.0]
    assert teacher_share_at(make_config("fast"), 0) == 0.0


def test_the_teacher_is_asked_where_it_acts_and_where_it_labels():
    teacher = _ConstantTeacher(4000)  # static_envs: every fourth env
    cfg = make_config("fast", parse_set(["teacher_explore_start=0.5", "teacher_explore_steps=1000",
                                         "teacher_label_share=0.4", "margin_weight=1", "teacher_label_worlds=static"]))
    acts, asked = teacher_masks(cfg, 500, 4000, np.random.default_rng(0), teacher)  # acts at a share of 0.25
    static = teacher.static_envs()
    assert acts.mean() == pytest.approx(0.25, abs=0.03) and (asked >= acts).all()  # it is asked wherever it acts
    assert asked[~static].sum() == acts[~static].sum()  # labels only where nothing moves
    assert (asked & ~acts)[static].mean() == pytest.approx(0.75 * 0.4, abs=0.05)  # independent draws
    off = make_config("fast")  # neither part on: nothing asked, nothing drawn
    rng = np.random.default_rng(1)
    acts, asked = teacher_masks(off, 0, 8, rng, teacher)
    assert not asked.any() and rng.random() == np.random.default_rng(1).random()


def test_config_fields_are_checked_and_saved():
    cfg = make_config("general", parse_set(["demo_steps=100", "pretrain_updates=5", "demo_share=0.25",
                                            "margin_weight=1", "l2_weight=1e-5", "teacher.horizon_s=2.0",
                                            "device=cpu"]))
    d = cfg.to_dict()
    assert d["teacher"]["demo_share"] == 0.25 and d["teacher"]["planner"]["horizon_s"] == 2.0
    assert d["learner"]["device"] == "cpu" and d["learner"]["l2_weight"] == 1e-5
    assert type(cfg).from_dict(d) == cfg
    for bad, match in ((["demo_share=0.2"], "demo_steps"), (["pretrain_updates=3"], "demo_steps"),
                       (["demo_share=1.0", "demo_steps=5"], "demo_share"), (["device=tpu"], "device"),
                       (["teacher.horizon=2"], "teacher"), (["margin=-1"], "margin")):
        with pytest.raises(ConfigError, match=match):
            make_config("fast", parse_set(bad))
    with pytest.raises(ConfigError, match="loss_outputs"):
        make_config("paper", parse_set(["demo_steps=10"]))


def test_device_cuda_is_refused_without_a_gpu_and_auto_runs_here():
    cfg = make_config("fast")
    assert cfg.learner.device == "auto"
    learner = Learner(cfg, 26, 5)
    assert learner.device.type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert next(learner.online.parameters()).device.type == learner.device.type
    if not torch.cuda.is_available():
        with pytest.raises(DeviceError, match="device=cuda: torch sees no CUDA GPU"):
            resolve_device("cuda")
        with pytest.raises(DeviceError, match="no CUDA GPU"):
            Learner(make_config("fast", parse_set(["device=cuda"])), 26, 5)
    else:
        assert resolve_device("cuda").type == "cuda"


def test_replay_on_a_torch_device_samples_what_the_numpy_replay_samples():
    a, b = ReplayBuffer(50, 3, seed=4, with_discount=True), ReplayBuffer(50, 3, seed=4, with_discount=True,
                                                                          device=torch.device("cpu"))
    rng = np.random.default_rng(0)
    for _ in range(3):
        k = 20
        args = (rng.random((k, 3)), rng.integers(0, 5, k), rng.random(k), rng.random((k, 3)), rng.random(k) < 0.3,
                rng.random(k) < 0.2)
        a.add(*args, discount=rng.random(k), teacher_action=rng.integers(-1, 5, k))
        last = (a.pos - k + np.arange(k)) % 50
        b.add(*args, discount=a.discount[last], teacher_action=a.teacher_action[last])
    sa, sb = a.sample(32), b.sample(32)
    assert set(sa) == set(sb)
    for key in sa:
        assert isinstance(sb[key], torch.Tensor)
        assert np.array_equal(sa[key], sb[key].numpy()), key
    # the learner takes either kind of batch and gives the same targets
    learner = Learner(make_config("fast", parse_set(["n_step=3"])), 3, 5)
    assert torch.equal(learner.td_targets(sa), learner.td_targets(sb))


def test_a_short_run_with_demonstrations_pretrains_toward_the_teacher(tmp_path):
    from tb3nav.training.envs import make_teacher, make_train_env

    out = tmp_path / "run"
    cfg = make_config("fast", {"stage": 2}, parse_set([
        "num_envs=4", "minutes=0", "episodes=0", "total_steps=400", "train_start=100", "batch_size=64",
        "hidden=32,32", "tensorboard=false", "checkpoint_every=0", "demo_steps=1200", "pretrain_updates=400",
        "demo_share=0.25", "margin_weight=1.0", "margin=0.05", "l2_weight=1e-5", "teacher_explore_start=0.5",
        "teacher_explore_steps=400", "epsilon_start=0.2", "epsilon_decay_steps=400", "lr=0.003"]))
    prepare_run_folder(out, resume=False, force=False)
    summary = Trainer(cfg, out, progress=False).run()
    assert summary["counters"]["updates"] >= 400 and summary["counters"]["env_steps"] >= 400
    # the pre-trained greedy policy agrees with the teacher far above chance (1 in 5) on fresh states
    import tb3nav.training.checkpoint as ck

    net, _, _ = ck.load_qnetwork(out / "final.pt")
    env = make_train_env(cfg)
    obs, _ = env.reset(seed=99)
    teacher = make_teacher(cfg, env)
    agree = []
    for _ in range(60):
        a_t = teacher.act().copy()
        with torch.no_grad():
            a_s = net(torch.from_numpy(obs)).argmax(dim=1).numpy()
        agree.append(a_s == a_t)
        obs, *_ = env.step(a_t)
    assert np.mean(agree) > 0.5, np.mean(agree)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU: device=cuda is accepted")
def test_tb3nav_train_refuses_device_cuda_without_a_gpu_before_writing_anything(tmp_path, capsys):
    import argparse

    from tb3nav.training import cli_train

    parser = argparse.ArgumentParser()
    cli_train.add_arguments(parser)
    out = tmp_path / "run"
    rc = cli_train.main(parser.parse_args(["--stage", "1", "--out", str(out), "--set", "device=cuda"]))
    assert rc == 2 and not out.exists()
    assert "device=cuda: torch sees no CUDA GPU" in capsys.readouterr().err


def test_the_margin_loss_takes_the_teachers_label_not_the_agents_action():
    """The margin term is on the rows with a teacher action, against that action."""
    cfg = make_config("fast", parse_set(["margin_weight=0.7", "margin=0.3", "hidden=16,16"]))
    rng = np.random.default_rng(5)
    b = 32
    batch = {"obs": rng.random((b, 26), dtype=np.float32), "action": np.zeros(b, dtype=np.int64),
             "reward": rng.random(b, dtype=np.float32), "next_obs": rng.random((b, 26), dtype=np.float32),
             "terminated": np.zeros(b, dtype=np.float32), "truncated": np.zeros(b, dtype=bool)}
    label = np.select([np.arange(b) % 3 == 0, np.arange(b) % 6 == 1], [2, 0], NO_TEACHER)  # the agent took 0

    def loss_of(teacher_action):
        torch.manual_seed(0)
        learner = Learner(cfg, 26, 5)
        with torch.no_grad():
            q = learner.online(torch.from_numpy(batch["obs"]))
        return learner.update({**batch, "teacher_action": teacher_action}), q

    plain, q = loss_of(np.full(b, NO_TEACHER))
    labelled, _ = loss_of(label)
    asked = label >= 0
    want = 0.7 * large_margin_loss(q[torch.from_numpy(asked)], torch.from_numpy(label[asked]), 0.3).mean()
    assert labelled - plain == pytest.approx(want.item(), rel=1e-4)
    assert want.item() > 0.01  # a real difference, and not the one of the taken action 0:
    other = 0.7 * large_margin_loss(q[torch.from_numpy(asked)], torch.zeros(int(asked.sum()), dtype=torch.int64), 0.3)
    assert abs(other.mean().item() - want.item()) > 1e-3


class _ConstantTeacher:
    """A stand-in teacher that answers action 3 for every env it is asked about."""

    def __init__(self, k):
        self.masks = []
        self.k = k

    def act(self, mask=None):
        self.masks.append(np.ones(self.k, dtype=bool) if mask is None else np.array(mask))
        return np.full(self.k, 3, dtype=np.int64)

    def static_envs(self):
        return np.arange(self.k) % 4 == 1  # as if every fourth env's world had no movers


def _run_with_constant_teacher(tmp_path, monkeypatch, steps: int, settings: list[str]):
    """A fast-preset run of 8 envs with ``_ConstantTeacher``: (its teacher, (steps, 8) actions taken,
    (steps, 8) teacher actions stored, NO_TEACHER where it was not asked)."""
    import tb3nav.training.envs as envs
    import tb3nav.training.trainer as trainer_mod

    teachers, stored = [], []
    monkeypatch.setattr(envs, "make_teacher", lambda cfg, env: teachers.append(_ConstantTeacher(env.num_envs))
                        or teachers[-1])

    class SpyStore(trainer_mod.TransitionStore):
        def add(self, t, teacher_action=None):
            a = np.array(t["action"])
            stored.append((a, np.full(a.shape, NO_TEACHER) if teacher_action is None else np.array(teacher_action)))
            super().add(t, teacher_action)

    monkeypatch.setattr(trainer_mod, "TransitionStore", SpyStore)
    cfg = make_config("fast", {"stage": 1}, parse_set([
        "num_envs=8", "minutes=0", "episodes=0", f"total_steps={steps}", "train_start=200", "batch_size=32",
        "hidden=16,16", "tensorboard=false", "checkpoint_every=0", "margin_weight=1.0",
        "init=lecun_uniform"] + settings))  # seeded init: the same run each time
    prepare_run_folder(tmp_path / "run", resume=False, force=False)
    Trainer(cfg, tmp_path / "run", progress=False).run()
    return teachers[0], np.stack([a for a, _ in stored]), np.stack([ta for _, ta in stored])


def test_teacher_labels_mark_the_configured_share_of_own_steps_and_leave_the_actions_the_agents(
        tmp_path, monkeypatch):
    teacher, actions, labels = _run_with_constant_teacher(tmp_path, monkeypatch, 2400, [
        "teacher_label_share=0.3", "epsilon_start=0.5", "epsilon_decay_steps=2400"])
    actions, labels = actions.reshape(-1), labels.reshape(-1)
    asked = labels >= 0
    assert actions.size >= 2400
    assert asked.mean() == pytest.approx(0.3, abs=0.05)  # the configured share (2400 draws: sd 0.009)
    assert set(labels[asked]) == {3}  # the teacher's answer, where it was asked
    masks = np.concatenate(teacher.masks)
    assert masks.sum() == asked.sum()  # searched only where it labels
    early, late = slice(0, 200), slice(-600, None)  # before the first update; the last quarter
    assert (actions[early][asked[early]] != 3).mean() > 0.5  # the agent acts, the labels do not replace its actions
    assert (actions[late] == 3).mean() > 0.8  # but the margin loss teaches them: the agent now answers 3


def test_labels_restricted_to_static_worlds_ask_the_teacher_only_there(tmp_path, monkeypatch):
    teacher, _, labels = _run_with_constant_teacher(tmp_path, monkeypatch, 1600, [
        "teacher_label_share=0.5", "teacher_label_worlds=static"])
    asked = labels >= 0  # (steps, 8 envs)
    static = np.arange(8) % 4 == 1
    assert not asked[:, ~static].any()  # never where the world has movers
    assert asked[:, static].mean() == pytest.approx(0.5, abs=0.06)  # the configured share where it has none (400 draws)
    assert np.concatenate(teacher.masks).sum() == asked.sum()  # searched only where it labels
    with pytest.raises(ConfigError, match="teacher.label_worlds"):
        make_config("fast", parse_set(["teacher_label_worlds=static"]))  # nothing to restrict
    with pytest.raises(ConfigError, match="teacher.label_worlds"):
        make_config("fast", parse_set(["teacher_label_share=0.5", "margin_weight=1", "teacher_label_worlds=moving"]))


def test_demonstrations_store_each_action_as_the_teachers():
    from tb3nav.training.dqfd import collect_demonstrations
    from tb3nav.training.envs import make_train_env
    from tb3nav.training.replay import TransitionStore

    cfg = make_config("fast", {"stage": 1}, parse_set(["num_envs=3"]))
    env = make_train_env(cfg)
    obs, _ = env.reset(seed=1)
    buf = ReplayBuffer(200, obs.shape[1], with_discount=True)
    teacher = _ConstantTeacher(3)
    collect_demonstrations(env, teacher, obs, TransitionStore(buf, 3, 3, 0.99), 60, 0.01, True)
    assert len(buf) > 0 and np.array_equal(buf.teacher_action[: len(buf)], buf.action[: len(buf)])
    assert set(buf.action[: len(buf)]) == {3}


def test_labels_need_the_margin_loss():
    with pytest.raises(ConfigError, match="margin_weight"):
        make_config("fast", parse_set(["teacher_label_share=0.5"]))
    with pytest.raises(ConfigError, match="teacher.label_share"):
        make_config("fast", parse_set(["teacher_label_share=1.5", "margin_weight=1"]))
    assert make_config("fast", parse_set(["teacher_label_share=0.5", "margin_weight=1"])).uses_teacher
    assert not make_config("fast").uses_teacher
