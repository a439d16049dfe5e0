"""``tb3nav bench runtime --compare``: a second model through the same onnxruntime pipeline in the
same run, on the same scans and blocks; both models' entries, the ratios and issue 22's p50
verdict in the JSON and the docs block; a bad checkpoint exits 2. Tiny runs, no timing assertions."""

from __future__ import annotations

import json

import pytest

from tb3nav.benchmarks import docs_numbers as D
from tb3nav.benchmarks import runtime_latency as RL
from tb3nav.core.contract import PolicyContract, StateSpec

# a "v3-like" state: more beams and a longer history than the main model's (v1: 24 beams, 1 scan)
WIDE = PolicyContract(state=StateSpec(beam_angles_deg=tuple(10.0 * i for i in range(36)), history_len=5,
                                      extras=("prev_linear", "prev_angular")), version=2)
TINY = ("--scans", "40", "--warmup", "10", "--block", "10", "--replays", "2")


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory, make_ckpt):
    folder = tmp_path_factory.mktemp("rtbench")
    make_ckpt(folder / "main.pt", seed=1)
    make_ckpt(folder / "wide.pt", seed=2, contract=WIDE)
    return folder / "main.pt", folder / "wide.pt"


def test_compare_is_timed_on_the_same_scans_in_alternating_blocks(tmp_path, checkpoints, bench_args, capsys,
                                                                  monkeypatch):
    main_ckpt, wide_ckpt = checkpoints
    calls: list[tuple[int, int, int]] = []  # (state_dim of the controller's model, first scan, scans)
    timed = RL._time_pipeline

    def spy(ctl, scans, geometry, clock, first=0):
        calls.append((ctl.spec.state_dim, first, len(scans)))
        return timed(ctl, scans, geometry, clock, first)

    monkeypatch.setattr(RL, "_time_pipeline", spy)
    path = tmp_path / "runtime.json"
    args = bench_args(RL, "--checkpoint", str(main_ckpt), "--compare", str(wide_ckpt), *TINY, "--json", str(path))
    assert RL.main(args) == 0
    d = json.loads(path.read_text())
    cm = d["compare"]
    assert d["contract"] == {"version": 1, "beams": 24, "history_len": 1, "extras": [], "state_dim": 26, "num_actions": 5}
    assert cm["contract"] == {"version": 2, "beams": 36, "history_len": 5, "extras": ["prev_linear", "prev_angular"],
                              "state_dim": 184, "num_actions": 5}
    assert cm["model"] == str(wide_ckpt) and d["model"] == str(main_ckpt)
    for key in ("onnxruntime", "onnxruntime_min_over_replays"):
        assert cm[key]["scans"] == d[key]["scans"] == 40 and cm[key]["p99_us"] >= cm[key]["p50_us"] > 0
        for q in ("p50", "p99"):
            tag = "" if key == "onnxruntime" else "min_"
            assert cm[f"ratio_{tag}{q}"] == pytest.approx(cm[key][f"{q}_us"] / d[key][f"{q}_us"], rel=1e-12)
    assert set(cm["stages_us"]) >= {"reduce", "state", "policy", "rules", "total"}
    assert "onnxruntime_compare_stages_us" not in d and cm["fresh_process"]["heavy_modules"] == []
    assert cm["target_met"] == (cm["ratio_p50"] <= 1.5) and cm["target_ratio_p50"] == 1.5
    # the compare model ran every block the main model ran, on the same scans, the order alternating
    timed_blocks = [c for c in calls if c[1] >= 10]  # after the warm-up
    for dim, variants in ((26, 3), (184, 1)):  # main: onnxruntime, torch eager, without the memory
        blocks = sorted(c[1:] for c in timed_blocks if c[0] == dim)
        assert blocks == sorted([(f, 10) for f in (10, 20, 30, 40)] * 2 * variants)  # 2 replays
    first_block = [c[0] for c in timed_blocks[:4]]  # 4 variants, replay 0, block 0; block 1 runs them reversed
    assert [c[0] for c in timed_blocks[4:8]] == first_block[::-1] and 184 in first_block
    out = capsys.readouterr().out
    verdict = "met" if cm["target_met"] else "missed"
    assert f"compare p50 <= 1.5x main: {verdict} (x{cm['ratio_p50']:.2f})" in out
    assert "36 beams x 5 scans + 4 = 184 inputs" in out
    text = D.render_runtime({"runtime": d})
    assert "`--compare` wide.pt (36 beams x 5 scans, 184 inputs)" in text
    assert "main.pt (24 beams x 1 scans, 26 inputs) vs wide.pt" in text
    assert f"compare / main x{cm['ratio_p50']:.2f} at p50, x{cm['ratio_p99']:.2f} at p99" in text


def test_without_compare_there_is_no_compare_entry(tmp_path, checkpoints, bench_args):
    path = tmp_path / "runtime.json"
    assert RL.main(bench_args(RL, "--checkpoint", str(checkpoints[0]), *TINY, "--json", str(path))) == 0
    d = json.loads(path.read_text())
    assert "compare" not in d and d["contract"]["state_dim"] == 26
    assert "--compare" not in D.render_runtime({"runtime": d})


def _stats(p50: float, p99: float) -> dict:
    return {"p50_us": p50, "p99_us": p99}


@pytest.mark.parametrize("p50,met", [(140.0, True), (150.0, True), (151.0, False), (300.0, False)])
def test_the_verdict_follows_the_p50_ratio(p50, met):
    main = {"onnxruntime": _stats(100.0, 200.0), "onnxruntime_min_over_replays": _stats(90.0, 120.0)}
    cmp = {"onnxruntime": _stats(p50, 220.0), "onnxruntime_min_over_replays": _stats(200.0, 150.0)}
    r = RL.compare_ratios(main, cmp)
    assert r["ratio_p50"] == pytest.approx(p50 / 100.0) and r["ratio_p99"] == pytest.approx(1.1)
    assert r["ratio_min_p50"] == pytest.approx(200.0 / 90.0) and r["ratio_min_p99"] == pytest.approx(1.25)
    assert r["target_met"] is met and r["target_met_min_over_replays"] is False  # 2.22x without preemption
    text = D._compare_text({"model": "a/main.pt", "contract": {"beams": 24, "history_len": 3, "state_dim": 76},
                            "compare": {"model": "b/v3.pt", "contract": {"beams": 72, "history_len": 8, "state_dim": 580},
                                        "stages_us": {"policy": 1.0}, **r}})
    assert f"p50 ratio <= 1.5: {'met' if met else '**missed**'} (x{p50 / 100.0:.2f}); without preemption **missed**" in text


@pytest.mark.parametrize("which", ["missing", "garbage"])
def test_a_bad_checkpoint_exits_2_before_measuring(which, tmp_path, checkpoints, bench_args, capsys):
    bad = tmp_path / f"{which}.pt"
    if which == "garbage":
        bad.write_text("not a checkpoint")
    path = tmp_path / "runtime.json"
    for argv in (("--checkpoint", str(checkpoints[0]), "--compare", str(bad)), ("--checkpoint", str(bad))):
        assert RL.main(bench_args(RL, *argv, *TINY, "--json", str(path))) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"tb3nav bench runtime: checkpoint {bad}: ")
        assert ("no such file" if which == "missing" else "cannot be read") in err
    assert not path.exists()
