"""Prioritised replay (training/priority.py): the sum tree's sums and search, draws in proportion
to priority^alpha, importance weights, new transitions at the max priority, the weighted loss,
and the trainer's wiring and refusals."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tb3nav.training.train_config import ConfigError, make_config, parse_set
from tb3nav.training.priority import PRIORITY_EPS, PrioritizedReplay, SumTree, beta_at
from tb3nav.training.replay import ReplayBuffer


def _filled(n: int, capacity: int | None = None, dim: int = 3) -> ReplayBuffer:
    buf = ReplayBuffer(capacity or n, dim, seed=0)
    obs = np.arange(n * dim, dtype=np.float32).reshape(n, dim)
    buf.add(obs, np.arange(n) % 2, np.arange(n, dtype=np.float32), obs + 1, np.zeros(n))
    return buf


def test_sum_tree_keeps_partial_sums_and_finds_each_prefix_mass():
    tree = SumTree(5)  # 8 leaves, 3 of them never used
    tree.set(np.array([0, 1, 2, 3, 4]), np.array([1.0, 0.0, 2.0, 3.0, 4.0]))
    assert tree.total == pytest.approx(10.0)
    # mass in [0, 1) -> leaf 0; [1, 3) -> leaf 2 (leaf 1 is empty); [3, 6) -> 3; [6, 10) -> 4
    mass = np.array([0.0, 0.999, 1.0, 2.999, 3.0, 5.999, 6.0, 9.999])
    np.testing.assert_array_equal(tree.find(mass), [0, 0, 2, 2, 3, 3, 4, 4])
    assert tree.find(np.array([10.0]))[0] == 4  # a mass rounded up to the total: still a non-empty leaf
    tree.set(np.array([4, 0]), np.array([0.5, 0.0]))  # an update recomputes every ancestor
    assert tree.total == pytest.approx(5.5)
    np.testing.assert_array_equal(tree.find(np.array([0.0, 4.9, 5.4])), [2, 3, 4])
    np.testing.assert_array_equal(tree.get(np.array([0, 2, 4])), [0.0, 2.0, 0.5])
    with pytest.raises(IndexError):
        tree.set(np.array([5]), np.array([1.0]))
    with pytest.raises(ValueError, match="finite"):
        tree.set(np.array([1]), np.array([np.nan]))
    one = SumTree(1)
    one.set(np.array([0]), np.array([2.0]))
    assert one.total == 2.0 and one.find(np.array([1.9]))[0] == 0


def test_draws_follow_priority_to_the_alpha_and_weights_undo_the_bias():
    buf = _filled(4)
    per = PrioritizedReplay(buf, alpha=0.5, beta=1.0, seed=1)
    per.sample(4)  # admits the four stored transitions at the max priority
    td = np.array([0.0, 1.0, 4.0, 9.0])
    per.update_priorities(np.arange(4), td)
    p = np.sqrt(td + PRIORITY_EPS)
    want = p / p.sum()
    counts = np.zeros(4)
    for _ in range(400):
        b = per.sample(64)
        counts += np.bincount(b["index"], minlength=4)
        # the batch is the transitions of those slots, and w = (N P)^-beta / max
        np.testing.assert_array_equal(b["reward"], b["index"].astype(np.float32))
        w = (4 * want[b["index"]]) ** -1.0
        np.testing.assert_allclose(b["weight"], w / w.max(), rtol=1e-5)
    np.testing.assert_allclose(counts / counts.sum(), want, atol=0.01)
    assert 0 < counts[0] < 20  # a zero TD error keeps PRIORITY_EPS^alpha: drawn, rarely (expected 4.3)
    uniform = PrioritizedReplay(buf, alpha=0.0, beta=1.0, seed=1)
    b = uniform.sample(64)
    np.testing.assert_allclose(b["weight"], 1.0)  # alpha 0 is uniform replay: every weight is 1


def test_new_transitions_enter_at_the_largest_priority_seen():
    buf = ReplayBuffer(8, 3, seed=0)
    per = PrioritizedReplay(buf, alpha=1.0, beta=1.0, seed=0)
    buf.add(np.zeros((2, 3)), np.zeros(2), np.zeros(2), np.zeros((2, 3)), np.zeros(2))
    per.sample(2)
    per.update_priorities(np.array([0, 1]), np.array([5.0, 0.5]))
    buf.add(np.ones((3, 3)), np.zeros(3), np.zeros(3), np.ones((3, 3)), np.zeros(3))
    per.sample(1)
    np.testing.assert_allclose(per.tree.get(np.arange(5)), np.array([5.0, 0.5, 5.0, 5.0, 5.0]) + PRIORITY_EPS)
    # the ring wraps: slots 0-1 overwritten by new transitions get the max priority again
    buf.add(np.ones((5, 3)), np.zeros(5), np.zeros(5), np.ones((5, 3)), np.zeros(5))
    per.sample(1)
    np.testing.assert_allclose(per.tree.get(np.arange(8)), 5.0 + PRIORITY_EPS)
    late = PrioritizedReplay(buf, alpha=1.0, beta=1.0, seed=0)  # made over a full buffer: all of it admitted
    late.sample(1)
    assert late.tree.total == 8.0  # max priority 1 before any update


def test_beta_anneals_from_its_start_to_one():
    cfg = make_config("general", parse_set(["prioritized=true", "per_beta_start=0.4", "per_beta_steps=1000"]))
    assert [beta_at(cfg, s) for s in (0, 500, 1000, 5000)] == pytest.approx([0.4, 0.7, 1.0, 1.0])


def test_the_weighted_loss_ignores_a_zero_weight_row_and_reports_td_errors():
    from tb3nav.training.trainer import Learner

    cfg = make_config("general", parse_set(["prioritized=true", "n_step=1", "loss=mse"]))
    rng = np.random.default_rng(0)
    dim = cfg.contract.state.state_dim

    def batch(second_reward: float, weight) -> dict:
        obs = rng.standard_normal((2, dim)).astype(np.float32)
        return {"obs": obs, "action": np.array([1, 3]), "reward": np.array([1.0, second_reward], np.float32),
                "next_obs": obs[::-1].copy(), "terminated": np.array([1.0, 1.0], np.float32),
                "weight": np.asarray(weight, np.float32)}

    outs = []
    for reward in (0.0, 50.0):
        torch.manual_seed(0)
        learner = Learner(cfg, dim, cfg.contract.actions.num_actions)
        rng = np.random.default_rng(0)
        b = batch(reward, [1.0, 0.0])
        q = learner.q_values(b["obs"])[[0, 1], [1, 3]]
        learner.update(b)
        np.testing.assert_allclose(learner.last_td_abs, np.abs(q - b["reward"]), rtol=1e-4)  # terminal: y = r
        outs.append([p.detach().clone() for p in learner.online.parameters()])
    for a, b in zip(*outs):  # the zero-weight row's reward changed nothing
        torch.testing.assert_close(a, b)
    torch.manual_seed(0)
    learner = Learner(cfg, dim, cfg.contract.actions.num_actions)
    rng = np.random.default_rng(0)
    learner.update(batch(50.0, [1.0, 1.0]))
    assert any(not torch.equal(a, p) for a, p in zip(outs[0], learner.online.parameters()))  # weight 1: it counts


def test_a_prioritized_run_updates_priorities_and_bad_settings_are_refused(tmp_path):
    from tb3nav.training.trainer import Trainer, prepare_run_folder

    cfg = make_config("fast", parse_set(["prioritized=true", "num_envs=4", "minutes=0", "episodes=0",
                                         "total_steps=400", "tensorboard=false", "checkpoint_every=0",
                                         "train_start=64", "batch_size=32", "hidden=32,32"]))
    seen = {}
    real = PrioritizedReplay.update_priorities

    def spy(self, index, td_abs):
        seen.setdefault("calls", 0)
        seen["calls"] += 1
        seen["tree"] = self
        real(self, index, td_abs)

    PrioritizedReplay.update_priorities = spy
    try:
        prepare_run_folder(tmp_path / "run", resume=False, force=False)
        Trainer(cfg, tmp_path / "run", progress=False).run()
    finally:
        PrioritizedReplay.update_priorities = real
    assert seen["calls"] > 10
    leaves = seen["tree"].tree.get(np.arange(len(seen["tree"])))
    assert leaves.min() > 0 and leaves.max() > leaves.min()  # learned priorities, not all at the max
    for bad, match in ((["prioritized=true", "demo_steps=100", "demo_share=0.2"], "demo_share"),
                       (["per_alpha=1.5"], "per_alpha"), (["per_beta_start=-0.1"], "per_beta_start"),
                       (["prioritized=true", "exact_resume=true"], "priorities are not saved")):
        with pytest.raises(ConfigError, match=match):
            make_config("fast", parse_set(bad))
