"""``benchmarks/margin_scale.py``: the TD and margin losses of a model's own, teacher-labelled
transitions, written with provenance."""

from __future__ import annotations

import json

import pytest

from tb3nav.benchmarks import margin_scale


def test_measures_both_losses_on_labelled_transitions(tmp_path):
    out = tmp_path / "m.json"
    assert margin_scale.main(["--steps", "4", "--batches", "2", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["transitions"] > 0 and d["td_loss"] > 0 and d["margin_loss"] >= 0
    assert d["margin_over_td"] == pytest.approx(d["margin_loss"] / d["td_loss"])
    assert 0.0 <= d["greedy_is_teacher"] <= 1.0
    assert d["provenance"]["command"].startswith("python benchmarks/margin_scale.py --steps 4")
    # a larger margin can only raise the margin loss (same transitions: same seed)
    big = tmp_path / "big.json"
    assert margin_scale.main(["--steps", "4", "--batches", "2", "--margin", "0.5", "--out", str(big)]) == 0
    assert json.loads(big.read_text())["margin_loss"] > d["margin_loss"]
