"""``tb3nav bench guard``: measures the general preset's training with and without the runtime's
safety rules, writes the numbers with provenance, and the docs block renders from them; bad
arguments exit 2."""

from __future__ import annotations

import json

from tb3nav.benchmarks import docs_numbers as D
from tb3nav.benchmarks import guard_cost


def test_measures_both_arms_and_the_block_renders(tmp_path, bench_args):
    path = tmp_path / "guard.json"
    assert guard_cost.main(bench_args(guard_cost, "--seconds", "1", "--env-seconds", "0.3", "--json", str(path))) == 0
    d = json.loads(path.read_text())
    assert d["provenance"]["benchmark"] == "guard" and d["num_envs"] == 96
    for arm in ("off", "on"):
        assert all(len(v) == 1 and v[0] > 0 for v in d["runs"][arm].values())
    assert d["train_loop_cost"] == d["mean"]["off"]["train_loop"] / d["mean"]["on"]["train_loop"]
    assert 0.0 <= d["acted_share"] <= 1.0
    text = D.render_guard({"guard": d})
    assert "| training loop: env-steps/s |" in text and f"**{d['train_loop_cost']:.2f}x**" in text


def test_bad_arguments_exit_2(bench_args):
    assert guard_cost.main(bench_args(guard_cost, "--seconds", "0", "--json", "-")) == 2
    assert guard_cost.main(bench_args(guard_cost, "--rounds", "0", "--json", "-")) == 2
