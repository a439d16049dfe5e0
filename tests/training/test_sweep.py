"""``tb3nav sweep``: spec checks, the skip/resume/new logic, the study statistics, and a tiny
real sweep on a local Ray (127.0.0.1) that is killed mid-run and resumed."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tb3nav.training.sweep import SweepError, SweepSpec, job_state, parse_seeds, parse_variant, plan
from tb3nav.training.study import compare, mean_ci


def test_unknown_spec_keys_are_refused_with_a_hint():
    with pytest.raises(SweepError, match=r"unknown key 'seed'.*did you mean seeds"):
        SweepSpec.from_dict({"seed": [0, 1]})
    with pytest.raises(SweepError, match=r"stage1-double-seed0.*unknown key 'lrr'.*lr"):
        SweepSpec.from_dict({"set": ["lrr=1e-3"]})
    with pytest.raises(SweepError, match=r"variant 'v'.*unknown key 'target_synk'"):
        SweepSpec.from_dict({"variants": {"v": {"target_synk": "episode"}}})
    with pytest.raises(SweepError, match="targets"):
        SweepSpec.from_dict({"targets": "double,ddqn"})
    with pytest.raises(SweepError, match="set by the sweep grid"):
        SweepSpec.from_dict({"set": ["seed=3"]})
    with pytest.raises(SweepError, match="NAME:key=value"):
        parse_variant("no_colon")


def test_grid_names_order_and_variants():
    spec = SweepSpec.from_dict({"stages": "1,2", "targets": ["double", "dqn"], "seeds": "0-1",
                                "set": {"episodes": 7},
                                "variants": {"v0": {"preset": "paper_v0"}, "sync": "target_sync=updates;init=torch"}})
    jobs = spec.jobs()
    assert len(jobs) == 16 and jobs[0].name == "v0-stage1-double-seed0" and jobs[-1].name == "sync-stage2-dqn-seed1"
    assert {j.seed for j in jobs[:8]} == {0}  # seed-major
    assert jobs[0].config().preset == "paper_v0" and jobs[0].config().episodes == 7
    c = next(j for j in jobs if j.variant == "sync").config()
    assert (c.preset, c.robotis_compat.target_sync, c.robotis_compat.init) == ("paper", "updates", "torch")
    assert parse_seeds("0,3,5") == (0, 3, 5) and parse_seeds(3) == (3,) and parse_seeds("2-4") == (2, 3, 4) and parse_seeds([4]) == (4,)
    assert SweepSpec.from_dict({}).jobs()[0].name == "stage1-double-seed0"


def test_job_state_new_resume_done_and_refusal(tmp_path):
    spec = SweepSpec.from_dict({"seeds": [0], "targets": ["dqn"], "set": ["episodes=10"]})
    job = spec.jobs()[0]
    cfg = job.config()
    folder = tmp_path / job.name
    assert job_state(folder, cfg) == "new"
    folder.mkdir()
    (folder / "config.json").write_text(cfg.to_json())
    assert job_state(folder, cfg) == "new"  # killed before its first checkpoint
    (folder / "last.pt").write_bytes(b"x")
    assert job_state(folder, cfg) == "resume"
    (folder / "final.pt").write_bytes(b"x")
    assert job_state(folder, cfg) == "done"
    longer = SweepSpec.from_dict({"seeds": [0], "targets": ["dqn"], "set": ["episodes=20"]}).jobs()[0].config()
    assert job_state(folder, longer) == "resume"  # more episodes: continue the finished run
    other = SweepSpec.from_dict({"seeds": [0], "targets": ["dqn"], "set": ["episodes=10", "lr=1e-3"]})
    with pytest.raises(SweepError, match=r"differs in \['learner.lr'\]"):
        plan(other, tmp_path)


def test_mean_ci_and_tests():
    s = mean_ci([1.0, 2.0, 3.0, float("nan")])
    assert s["n"] == 3 and s["mean"] == 2.0 and s["sd"] == 1.0
    half = 4.302652729911275 / math.sqrt(3)  # t(0.975, df=2)
    assert s["ci95"] == pytest.approx([2.0 - half, 2.0 + half], rel=1e-6)
    c = compare([10.0, 11.0, 12.0, 13.0], [0.0, 1.0, 2.0, 3.0])
    assert c["diff"] == 10.0 and c["welch_p"] < 1e-3 and c["mannwhitney_p"] == pytest.approx(2 / 70 * 1, rel=1e-6)
    same = compare([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert same["diff"] == 0.0 and same["welch_p"] == pytest.approx(1.0)
    assert math.isnan(compare([1.0], [2.0, 3.0])["welch_p"])


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _episodes_done(run: Path) -> int:
    """Rows of a run's episodes.csv so far (0 before it exists)."""
    try:
        with (run / "episodes.csv").open() as f:
            return max(0, sum(1 for _ in f) - 1)
    except FileNotFoundError:
        return 0


def _kill_sweep(p: subprocess.Popen) -> None:
    """SIGKILL the sweep's driver and every process it started (its local Ray: GCS, raylet, the
    workers), and wait until all of them are gone, so no run writes a file after the kill."""
    import psutil

    try:
        procs = psutil.Process(p.pid).children(recursive=True)
    except psutil.NoSuchProcess:
        procs = []
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    for q in procs:
        try:
            q.kill()
        except psutil.NoSuchProcess:
            pass
    p.wait()
    _, alive = psutil.wait_procs(procs, timeout=30)
    assert not alive, f"still running after SIGKILL: {alive}"


@pytest.mark.slow
def test_tiny_sweep_on_local_ray_killed_then_resumed(tmp_path):
    """2 runs on one Ray worker, one task per run (``--no-lockstep``: one after the other): once the first has finished and the
    second has a checkpoint, the whole sweep is killed (SIGKILL); the rerun of the same command
    skips the finished run and resumes the killed one from its checkpoint."""
    root = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "tb3nav", "sweep", "--out", str(root), "--stages", "1", "--targets", "dqn",
           "--seeds", "0,1", "--workers", "1", "--no-progress", "--no-lockstep", "--eval-episodes", "4",
           "--bias-episodes", "4",
           "--set", "episodes=50", "--set", "max_steps=30", "--set", "checkpoint_every=1",
           "--set", "tensorboard=false", "--set", "hidden=16,16"]
    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    env.pop("RAY_ADDRESS", None)
    runs = [root / "stage1-dqn-seed0", root / "stage1-dqn-seed1"]

    def finished_and_killable():  # the second run well inside its 50 episodes: far from its final.pt
        done = [r for r in runs if (r / "qbias.json").exists()]
        busy = [r for r in runs if (r / "last.pt").exists() and not (r / "final.pt").exists()
                and 3 <= _episodes_done(r) <= 30]
        return (done[0], busy[0]) if len(done) == 1 and len(busy) == 1 else None

    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 400
        pair = None
        while time.monotonic() < deadline and p.poll() is None and pair is None:
            pair = finished_and_killable()
            time.sleep(0.02)
        assert p.poll() is None and pair, f"no kill point: {p.communicate()[0].decode()[-2000:] if p.poll() is not None else 'timeout'}"
    finally:
        _kill_sweep(p)  # the driver and the local Ray it started
    done, killed = pair
    assert not (killed / "final.pt").exists()
    done_mtime = (done / "final.pt").stat().st_mtime_ns
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    status = {x["name"]: x for x in json.loads((root / "sweep.json").read_text())["runs"]}
    assert status[done.name]["state_before"] == "done" and status[done.name]["status"] == "finished"
    assert status[killed.name]["state_before"] == "resume" and status[killed.name]["status"] == "finished"
    assert (done / "final.pt").stat().st_mtime_ns == done_mtime  # not retrained
    from tb3nav.training import checkpoint as ck

    counters = ck.load_checkpoint(killed / "final.pt")["counters"]
    assert counters["resumes"] == 1 and counters["episodes"] == 50
    assert [int(x["episode"]) for x in _rows(killed / "episodes.csv")] == list(range(1, 51))
    summary = json.loads((root / "summary.json").read_text())
    assert [(c["target"], c["seeds"], c["episodes"]) for c in summary["cells"]] == [("dqn", [0, 1], [50, 50])]
    assert all((root / Path(f).name).exists() for f in summary["figures"])
    assert json.loads((killed / "eval.json").read_text())["episodes"] == 4


def test_cli_refuses_bad_keys_and_prints_the_plan(tmp_path, capsys):
    from tb3nav.cli import main

    spec = tmp_path / "spec.yaml"
    spec.write_text("stages: [1]\nseeds: 0-1\nvariants: {v0: {preset: paper_v0}}\nepisodez: 3\n")
    assert main(["sweep", "--out", str(tmp_path / "s"), "--spec", str(spec)]) == 2
    assert "unknown key 'episodez'" in capsys.readouterr().err
    assert main(["sweep", "--out", str(tmp_path / "s"), "--set", "lrr=1e-3"]) == 2
    assert "unknown key 'lrr'" in capsys.readouterr().err
    assert main(["sweep", "--out", str(tmp_path / "s"), "--group-size", "0"]) == 2
    assert "--group-size: must be >= 1" in capsys.readouterr().err
    spec.write_text("stages: [1]\nseeds: 0-1\nvariants: {v0: {preset: paper_v0}}\n")
    assert main(["sweep", "--out", str(tmp_path / "s"), "--spec", str(spec), "--targets", "dqn", "--dry-run"]) == 0
    out = capsys.readouterr().out.split()
    assert out == ["v0-stage1-dqn-seed0", "new", "v0-stage1-dqn-seed1", "new"]
    assert not (tmp_path / "s").exists()  # a dry run writes nothing


def test_paired_comparison():
    from tb3nav.training.study import compare_paired

    c = compare_paired({0: 5.0, 1: 7.0, 2: 9.0, 3: 4.0}, {0: 4.0, 1: 5.0, 2: 6.0, 5: 0.0})
    assert c["seeds"] == [0, 1, 2] and c["per_seed_diff"] == [1.0, 2.0, 3.0] and c["mean"] == 2.0
    assert 0 < c["paired_t_p"] < 0.2 and c["wilcoxon_p"] == pytest.approx(0.25)
    assert math.isnan(compare_paired({0: 1.0}, {0: 1.0})["paired_t_p"])


def test_unfinished_runs_stay_out_of_the_statistics():
    """A run still training (no final.pt, fewer episodes) must not pull its cell's mean: it is
    listed under ``unfinished`` and named by the table."""
    from tb3nav.training.study import RunRecord, format_table, summarize_records

    def rec(target, seed, finished, value):
        return RunRecord(f"stage1-{target}-seed{seed}", "", 1, target, seed, 100 if finished else 7, finished,
                         {"final_success": value})

    s = summarize_records([rec("double", 0, True, 1.0), rec("double", 1, True, 0.5), rec("double", 2, False, 0.0),
                           rec("dqn", 0, True, 0.25), rec("dqn", 1, True, 0.75)])
    double = next(c for c in s["cells"] if c["target"] == "double")
    assert double["seeds"] == [0, 1] and double["metrics"]["final_success"]["mean"] == 0.75
    assert s["comparisons"][0]["metrics"]["final_success"]["paired"]["seeds"] == [0, 1]
    assert s["unfinished"] == [{"name": "stage1-double-seed2", "episodes": 7}]
    assert "stage1-double-seed2 (7 episodes)" in format_table(s)


def test_a_run_trained_on_is_evaluated_again(tmp_path, toy_env_factory, monkeypatch):
    """run_job twice on one folder (10 then 14 episodes, the toy env): the second call resumes
    the finished run and must evaluate the new final.pt, not reuse the first run's cached
    eval.json / qbias.json (same episode counts, so only the model changed)."""
    import functools

    from tb3nav.training import evaluate as evaluate_mod
    from tb3nav.training import rollout as rollout_mod
    from tb3nav.training import trainer as trainer_mod
    from tb3nav.training import worldsets as worldsets_mod
    from tb3nav.training.sweep import run_job

    calls = []

    def fake_stage_set(stage, episodes, seed, contract, variant):
        return type("W", (), {"episodes": episodes})()

    def fake_run_set(policy, world_set):
        calls.append("eval")
        return type("R", (), {"summary": {"episodes": world_set.episodes, "success_rate": float(len(calls))}})()

    def fake_bias(policy, stage, episodes, seed, gamma, variant):
        calls.append("bias")
        return {"mean_bias": float(len(calls))}

    monkeypatch.setattr(worldsets_mod, "stage_set", fake_stage_set)
    monkeypatch.setattr(rollout_mod, "run_set", fake_run_set)
    monkeypatch.setattr(evaluate_mod, "value_bias", fake_bias)
    monkeypatch.setattr(trainer_mod, "Trainer", functools.partial(trainer_mod.Trainer, env_factory=toy_env_factory))
    common = ["max_steps=20", "tensorboard=false", "hidden=16,16"]
    first, longer = (SweepSpec.from_dict({"seeds": [0], "targets": ["dqn"], "set": [f"episodes={n}", *common]}).jobs()[0]
                     for n in (10, 14))
    run = tmp_path / first.name
    assert run_job(first.to_dict(), str(tmp_path), 3, 2)["status"] == "finished"
    assert calls == ["eval", "bias"]
    assert run_job(first.to_dict(), str(tmp_path), 3, 2)["state_before"] == "done"
    assert calls == ["eval", "bias"]  # done and evaluated: nothing recomputed
    rec = run_job(longer.to_dict(), str(tmp_path), 3, 2)
    assert (rec["state_before"], rec["status"]) == ("resume", "finished"), rec
    assert calls == ["eval", "bias", "eval", "bias"]  # the trained-on model is evaluated again
    assert json.loads((run / "eval.json").read_text())["success_rate"] == 3.0
    assert json.loads((run / "qbias.json").read_text())["mean_bias"] == 4.0


def test_grid_is_packed_into_lockstep_groups_per_worker():
    from tb3nav.training.sweep import pack_groups

    spec = SweepSpec.from_dict({"stages": "1,2", "seeds": "0-9", "set": {"episodes": 5},
                                "variants": {"robotis": {}, "v0": {"preset": "paper_v0"}, "fast": {"preset": "fast"}}})
    jobs = spec.jobs()
    groups = pack_groups(jobs, workers=2)
    lock = [g for g in groups if len(g) > 1]
    # paper and paper_v0 share a group per stage (their loop switches are per run); fast runs alone
    assert sorted(len(g) for g in lock) == [40, 40]
    assert all(len({j.stage for j in g}) == 1 and {j.variant for j in g} == {"v0", "robotis"} for g in lock)
    assert sum(len(g) == 1 for g in groups) == 40 and all(g[0].variant == "fast" for g in groups if len(g) == 1)
    assert sorted(j.name for g in groups for j in g) == sorted(j.name for j in jobs)  # each job once
    assert [len(g) for g in pack_groups(jobs[:8], workers=4)] == [2, 2, 2, 2]  # 2 stages, split for the workers
    assert max(len(g) for g in pack_groups(jobs, workers=1, group_size=7)) <= 7
    with pytest.raises(SweepError, match="group size"):
        pack_groups(jobs, workers=1, group_size=0)


@pytest.mark.slow
def test_a_killed_lockstep_group_resumes_each_run_where_it_stopped(tmp_path):
    """3 runs (2 rules, 2 presets) in one lockstep group on one Ray worker, killed (SIGKILL)
    once every run has a checkpoint and none has finished; the rerun of the same command resumes
    each run from its own last.pt in one group again and finishes all three."""
    root = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "tb3nav", "sweep", "--out", str(root), "--stages", "1", "--targets", "double,dqn",
           "--seeds", "0", "--variant", "v0:preset=paper_v0", "--variant", "robotis:target_update=2000",
           "--workers", "1", "--no-progress", "--eval-episodes", "2", "--bias-episodes", "0",
           "--set", "episodes=40", "--set", "max_steps=30", "--set", "checkpoint_every=1",
           "--set", "tensorboard=false", "--set", "hidden=16,16"]
    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    env.pop("RAY_ADDRESS", None)
    runs = [root / f"{v}-stage1-{t}-seed0" for v in ("v0", "robotis") for t in ("double", "dqn")]

    def killable():
        return all((r / "last.pt").exists() for r in runs) and not any((r / "final.pt").exists() for r in runs)

    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 400
        ok = False
        while time.monotonic() < deadline and p.poll() is None and not ok:
            ok = killable()
            time.sleep(0.02)
        assert p.poll() is None and ok, f"no kill point: {p.communicate()[0].decode()[-2000:] if p.poll() is not None else 'timeout'}"
    finally:
        _kill_sweep(p)
    from tb3nav.training import checkpoint as ck

    before = {r.name: ck.load_checkpoint(r / "last.pt")["counters"]["episodes"] for r in runs}
    assert all(0 < e < 40 for e in before.values()), before
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=400)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    status = {x["name"]: x for x in json.loads((root / "sweep.json").read_text())["runs"]}
    for run in runs:
        assert status[run.name]["state_before"] == "resume" and status[run.name]["status"] == "finished"
        assert sorted(status[run.name]["group"]) == sorted(x.name for x in runs)  # one group again
        counters = ck.load_checkpoint(run / "final.pt")["counters"]
        assert counters["resumes"] == 1 and counters["episodes"] == 40
        rows = [int(x["episode"]) for x in _rows(run / "episodes.csv")]
        assert rows == list(range(1, 41))  # rows after the kill's checkpoint dropped, then continued
        assert json.loads((run / "eval.json").read_text())["episodes"] == 2
    assert len(list((root / "groups").glob("*.log"))) == 1


def test_holm_adjusts_one_family_and_skips_missing_values():
    from tb3nav.training.study import holm

    # m = 4 finite p: sorted 0.01, 0.02, 0.03, 0.5 -> 0.04, max(0.04, 0.06), max(.., 0.06), min(1, 0.5)
    adj = holm([0.03, None, 0.01, float("nan"), 0.5, 0.02])
    assert adj[1] is None and adj[3] is None
    assert adj[2] == pytest.approx(0.04) and adj[5] == pytest.approx(0.06) and adj[0] == pytest.approx(0.06)
    assert adj[4] == pytest.approx(0.5)
    assert all(a >= p for a, p in zip([adj[i] for i in (0, 2, 4, 5)], [0.03, 0.01, 0.5, 0.02]))
    assert holm([0.9, 0.8]) == [1.0, 1.0]
