"""benchmarks/dqfd_ab.py: each arm's row is its own checkpoint's recipe and cost and its own validation score."""

from __future__ import annotations

import json

import pytest
import torch

from tb3nav.benchmarks import docs_numbers as D
from tb3nav.benchmarks import dqfd_ab

SETS = D.DQFD_SETS


def _row(success: float, collision: float) -> dict:
    row = {s: [success, collision] for s in SETS}
    row["score"] = round(success - collision, 4)
    return row


def _checkpoint(path, *, demo_steps: int, margin_weight: float, updates: int, wall_s: float) -> None:
    cfg = {"demo_steps": demo_steps, "demo_share": 0.25 if demo_steps else 0.0, "margin": 0.05, "margin_weight": margin_weight,
           "l2_weight": 1e-5, "init_from": "models/general.pt", "minutes": 30.0}
    torch.save({"config": json.dumps(cfg), "command": "tb3nav train --preset general",
                "averaged_from": ["ep1.pt", "ep2.pt"],
                "counters": {"updates": updates, "env_steps": 10 * updates, "wall_s": wall_s}}, path)


@pytest.fixture()
def files(tmp_path):
    a, b, ref = tmp_path / "a.pt", tmp_path / "b.pt", tmp_path / "ref.pt"
    _checkpoint(a, demo_steps=1000, margin_weight=1.0, updates=500, wall_s=600.0)
    _checkpoint(b, demo_steps=0, margin_weight=0.0, updates=900, wall_s=1200.0)
    val = tmp_path / "val.json"
    val.write_text(json.dumps({"candidates": {f"{a} (50/set)": _row(0.8, 0.1), f"{b} (50/set)": _row(0.9, 0.0),
                                              f"{ref} (50/set)": _row(0.85, 0.05), "old (50/set)": _row(0.7, 0.0)}}))
    return tmp_path, a, b, ref, val


def test_each_arm_reads_its_own_checkpoint_and_score(files):
    tmp, a, b, ref, val = files
    out = tmp / "ab.json"
    assert dqfd_ab.main(["--validation", str(val), "--episodes", "50", "--arm", f"margin={a}", "--arm", f"none={b}",
                         "--recorded", "early=old (50/set)", "--recorded-note", "early=an earlier run",
                         "--reference", str(ref), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [x["label"] for x in d["arms"]] == ["early", "margin", "none"]  # the recorded arm first
    early, margin, none = d["arms"]
    assert early["recorded"] == "an earlier run" and early["validation"]["score"] == pytest.approx(0.7)
    assert margin["updates"] == 500 and margin["wall_min"] == 10.0 and margin["recipe"]["margin_weight"] == 1.0
    assert none["updates"] == 900 and none["wall_min"] == 20.0 and none["recipe"]["demo_steps"] == 0
    assert margin["validation"]["score"] == pytest.approx(0.7) and none["validation"]["score"] == pytest.approx(0.9)
    assert d["reference"]["validation"]["score"] == pytest.approx(0.8)
    text = D.RENDERERS["dqfd"]({"dqfd_ab": d})
    lines = {ln.split(" | ")[0].lstrip("| "): ln for ln in text.splitlines() if ln.startswith("| ")}
    assert lines["margin"].endswith("| 0.700 | -0.100 |") and "margin loss x 1" in lines["margin"]
    assert lines["none"].endswith("| 0.900 | +0.100 |") and "no demonstrations" in lines["none"]
    assert "| 500 |" in lines["margin"] and "| 20 |" in lines["none"]


def test_a_candidate_without_a_score_is_refused_by_name(files):
    tmp, a, _b, ref, val = files
    with pytest.raises(SystemExit, match="not in the validation file"):
        dqfd_ab.main(["--validation", str(val), "--episodes", "200", "--arm", f"x={a}", "--reference", str(ref),
                      "--out", str(tmp / "ab.json")])
    with pytest.raises(SystemExit, match="expected LABEL=VALUE"):
        dqfd_ab.main(["--validation", str(val), "--arm", str(a), "--reference", str(ref), "--out", str(tmp / "x.json")])


def test_an_arm_as_deployed_is_compared_with_the_shipped_model_as_deployed(files):
    tmp, a, b, ref, val = files
    d = json.loads(val.read_text())
    d["candidates"][f"{a} (50/set, as deployed)"] = _row(0.6, 0.0)
    d["candidates"][f"{ref} (50/set, as deployed)"] = _row(0.5, 0.0)
    val.write_text(json.dumps(d))
    out = tmp / "ab.json"
    assert dqfd_ab.main(["--validation", str(val), "--episodes", "50", "--arm", f"alone={a}",
                         "--deployed-arm", f"deployed={a}", "--reference", str(ref), "--out", str(out)]) == 0
    res = json.loads(out.read_text())
    assert [x["deployed"] for x in res["arms"]] == [False, True]
    text = D.RENDERERS["dqfd"]({"dqfd_ab": res})
    lines = {ln.split(" | ")[0].lstrip("| "): ln for ln in text.splitlines() if ln.startswith("| ")}
    assert lines["alone"].endswith("| 0.700 | -0.100 |")  # against the shipped model alone (0.8)
    assert lines["deployed"].endswith("| 0.600 | +0.100 |")  # against the shipped model as deployed (0.5)
    assert f"shipped `{ref}` as deployed" in text


def test_the_state_ab_reads_each_arms_state_from_its_contract(tmp_path):
    """The state A/B (``--out state_ab.json``, the ``bench:state`` block): each arm's beams, scans
    and inputs come from the contract in its own checkpoint."""
    from tb3nav.core.contract import ActionSpec, PolicyContract, StateSpec

    def contract(beams: int, history: int) -> str:
        return PolicyContract(state=StateSpec(beam_angles_deg=tuple(360.0 / beams * i for i in range(beams)),
                                              history_len=history, extras=("prev_linear", "prev_angular")),
                              actions=ActionSpec(omegas_rad_s=(-1.5, 0.0, 1.5)), version=2).to_json()

    paths = {}
    for name, beams, history in (("narrow", 24, 3), ("wide", 72, 8)):
        paths[name] = tmp_path / f"{name}.pt"
        torch.save({"config": json.dumps({"minutes": 56.0}), "contract": contract(beams, history),
                    "counters": {"updates": 100, "env_steps": 2_500_000, "wall_s": 60.0}}, paths[name])
    ref = tmp_path / "ref.pt"
    val = tmp_path / "val.json"
    val.write_text(json.dumps({"candidates": {f"{paths['narrow']} (50/set)": _row(0.9, 0.0),
                                              f"{paths['wide']} (50/set)": _row(0.2, 0.5),
                                              f"{ref} (50/set)": _row(0.8, 0.0)}}))
    out = tmp_path / "state_ab.json"
    assert dqfd_ab.main(["--validation", str(val), "--episodes", "50", "--arm", f"v2={paths['narrow']}",
                         "--arm", f"v3={paths['wide']}", "--reference", str(ref), "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert [a["state"] for a in d["arms"]] == [{"beams": 24, "history_len": 3, "state_dim": 24 * 3 + 4},
                                               {"beams": 72, "history_len": 8, "state_dim": 72 * 8 + 4}]
    text = D.RENDERERS["state"]({"state_ab": d})
    lines = {ln.split(" | ")[0].lstrip("| "): ln for ln in text.splitlines() if ln.startswith("| ")}
    assert "| 72 beams x 8 scans (580 inputs) |" in lines["v3"] and "| 2.50 M |" in lines["v3"]
    assert lines["v3"].endswith("| -0.300 | -1.100 |") and lines["v2"].endswith("| 0.900 | +0.100 |")
    assert "benchmarks/results/state_ab.json" in text


def test_the_recipe_cell_names_every_method_an_arm_used():
    def cell(**recipe) -> str:
        return D._recipe({"recipe": {"demo_steps": 0, **recipe}})

    assert cell() == "no demonstrations"
    assert cell(teacher_explore_start=0.5, teacher_explore_steps=3_000_000) == (
        "the teacher takes 50 % of the actions at first, decaying to 0 over 3 M env steps, no demonstrations")
    assert cell(teacher_explore_start=0.5, teacher_explore_steps=3_000_000,
                teacher={"static_margin_m": 0.05, "mover_band_m": 0.5}) == (
        "the teacher takes 50 % of the actions at first, decaying to 0 over 3 M env steps, "
        "teacher mover_band_m 0.5, static_margin_m 0.05, no demonstrations")
    assert cell(teacher={"static_margin_m": 0.05}) == "no demonstrations"  # a teacher that never acted
    assert cell(teacher_label_share=0.25, margin_weight=1.0, margin=0.05, teacher={"horizon_s": 2.0}) == (
        "the teacher labels 25 % of the agent's own states (margin loss x 1 (0.05)), teacher horizon_s 2, "
        "no demonstrations")
    assert cell(teacher_label_share=0.0, margin_weight=1.0) == "no demonstrations"
    assert cell(dueling=True) == "dueling heads (V + A - mean A; the init_from Q kept), no demonstrations"
    assert cell(prioritized=True, per_alpha=0.6, per_beta_start=0.4) == (
        "prioritised replay (alpha 0.6, beta 0.4 -> 1), no demonstrations")
    assert cell(prioritized=False, per_alpha=0.6) == "no demonstrations"
    assert cell(sim={"progress": {"mover_penalty": 2.0}}) == (
        "reward: a mover term of 2 within 0.35 m of a mover, no demonstrations")
    assert cell(guard=True, demo_steps=1000, demo_share=0.25, margin_weight=0.0) == (
        "trained with the safety rules (`guard`), 1,000 teacher steps, 25 % of each batch, margin loss off")


def test_a_distilled_arm_reads_its_dagger_recipe_and_the_runs_cost(files):
    """A ``tb3nav distill`` checkpoint: teacher knowledge, label mode (a final fit's own), rounds,
    network and view from the checkpoint; labels and labelling + training + final-fit minutes from
    its run's report.json."""
    tmp, _a, _b, ref, val = files
    run = tmp / "distill"
    run.mkdir()
    (run / "report.json").write_text(json.dumps({
        "summary": {"labels": 1000, "label_wall_s": 300.0, "train_wall_s": 120.0},
        "refits": {"12": {"train_wall_s": 30.0}, "soft-12": {"train_wall_s": 60.0}}}))
    from tb3nav.training.train_config import make_config

    contract = make_config("general", {"contract": {"state": {"beam_angles_deg": [5.0 * i for i in range(72)],
                                                              "history_len": 4}}}).contract.to_json()
    cfg = {"teacher": {"mover_knowledge": "constant_velocity"}, "hidden": [256, 256], "conv_channels": [8, 8]}
    ck = run / "refit-soft-12.pt"
    torch.save({"config": json.dumps(cfg), "contract": contract, "counters": {"round": 4, "refit_updates": 12},
                "distill": json.dumps({"label": "soft", "rounds": 4, "beta_p": 0.5, "noise_prob": 0.2})}, ck)
    d = json.loads(val.read_text())
    d["candidates"][f"{ck} (50/set)"] = _row(0.7, 0.05)
    val.write_text(json.dumps(d))
    out = tmp / "distill_ab.json"
    assert dqfd_ab.main(["--validation", str(val), "--episodes", "50", "--arm", f"c={ck}", "--reference", str(ref),
                         "--out", str(out)]) == 0
    arm = json.loads(out.read_text())["arms"][0]
    assert arm["labels"] == 1000 and arm["wall_min"] == 8.0  # (300 + 120 + the soft fit's 60) s
    assert arm["distill"]["teacher"] == {"static_knowledge": "map", "mover_knowledge": "constant_velocity"}
    assert arm["distill"]["label"] == "soft" and arm["distill"]["final_fit_updates"] == 12
    cell = D._distill(arm)
    assert cell.startswith("true map, constant-velocity movers teacher -> conv 8-8 + MLP 256-256, 72 beams x 4 scans, "
                           "previous command; soft labels (final fit); DAgger 4 rounds, 1,000 labels")
