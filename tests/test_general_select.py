"""benchmarks/general_select.py: validation scores per candidate, alone or as deployed (--guard)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from tb3nav.benchmarks import general_select as G


@pytest.fixture()
def fake_engine(monkeypatch):
    calls = []

    def run_set(policy, world_set, config, guard=None):
        calls.append(guard)
        # alone: 0.9 success / 0.1 collision; as deployed: 0.7 / 0.0
        s = {"success_rate": 0.7, "collision_rate": 0.0} if guard else {"success_rate": 0.9, "collision_rate": 0.1}
        return SimpleNamespace(summary=s)

    import tb3nav.training.evaluate as evaluate
    import tb3nav.training.rollout as rollout

    monkeypatch.setattr(rollout, "run_set", run_set)
    monkeypatch.setattr(evaluate, "load_policy", lambda path: object())
    monkeypatch.setattr(G, "validation_set", lambda name, episodes, contract=None: name)
    return calls


def test_guard_scores_as_deployed_under_its_own_key(tmp_path, fake_engine):
    from tb3nav.training.deployed import runtime_guard

    out = tmp_path / "val.json"
    assert G.main(["m.onnx", "--episodes", "7", "--sets", "stage1,stage2", "--out", str(out)]) == 0
    assert G.main(["m.onnx", "--episodes", "7", "--sets", "stage1,stage2", "--guard", "--out", str(out)]) == 0
    assert fake_engine == [None, None, runtime_guard, runtime_guard]
    cands = json.loads(out.read_text())["candidates"]
    assert cands["m.onnx (7/set)"]["score"] == pytest.approx(0.8)  # 0.9 - 0.1
    assert cands["m.onnx (7/set, as deployed)"]["score"] == pytest.approx(0.7)  # 0.7 - 0.0
    assert cands["m.onnx (7/set, as deployed)"]["stage2"] == [0.7, 0.0]
    assert cands["m.onnx (7/set)"]["stage1"] == [0.9, 0.1]
