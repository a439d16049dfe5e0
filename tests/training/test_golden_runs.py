"""Short seeded runs reproduce recorded fingerprints (episodes.csv rows and final weights).

``golden_runs.json`` was recorded with the trainer before its split into the DQN step and the
run recorder (issue 14), so a refactor that changes a seeded run's results fails here. Each
case covers a switch of the loop: the fast preset (Adam, Huber, linear epsilon, hard target
updates), the paper preset (RMSprop, Keras rows over all outputs, terminal rows, episode-end
sync, online bootstrap, lecun init, dropout), n-step returns with Polyak averaging, a resume,
and the real simulator (progress reward with the reversal penalty; the general preset's
mixture of worlds and contract v2).

The CSV rows (all columns but ``wall_s``) and counters must match exactly; the weights to
1e-5 of their scale (bit-exact on the recording machine, the tolerance absorbs a CPU with other
float kernels; ``TB3NAV_GOLDEN_EXACT=1`` also demands the recorded sha256 of the weights). Re-record (only for an intended change of results) with
``TB3NAV_RECORD_GOLDEN=1 pytest tests/training/test_golden_runs.py``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from tb3nav.training import checkpoint as ck
from tb3nav.training.train_config import make_config, parse_set
from tb3nav.training.trainer import Trainer, prepare_run_folder

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden_runs.json"
RECORD = os.environ.get("TB3NAV_RECORD_GOLDEN") == "1"
EXACT = os.environ.get("TB3NAV_GOLDEN_EXACT") == "1"

# fused_optimizer=false: the recordings predate the fused Adam kernel, whose float rounding
# differs in the last digits (test_learner_speed checks both kernels take the same steps).
TOY = ["minutes=0", "episodes=0", "tensorboard=false", "hidden=8", "batch_size=16", "train_start=32",
       "fused_optimizer=false"]
CASES: dict[str, tuple[str, list[str], str]] = {
    "toy_fast": ("fast", TOY + ["num_envs=4", "total_steps=1600", "epsilon_decay_steps=800",
                                "target_update=25", "checkpoint_every=7", "on_goal=reset"], "toy"),
    "toy_paper": ("paper", TOY + ["episodes=12", "online_bootstrap_steps=60", "checkpoint_every=5"], "toy"),
    "toy_nstep_polyak": ("fast", TOY + ["num_envs=3", "total_steps=1200", "n_step=3", "tau=0.2", "target=dqn",
                                        "epsilon_decay_steps=600", "reward_scale=0.1", "checkpoint_every=0",
                                        "goal_is_terminal=false"], "toy"),
    "sim_progress": ("fast", TOY + ["num_envs=4", "total_steps=800", "epsilon_decay_steps=400", "max_steps=60",
                                    "target_update=20", "checkpoint_every=0", "sim.reward=progress",
                                    "sim.progress.reversal_penalty=0.5"], "sim"),
    "sim_general": ("general", TOY + ["total_steps=480", "epsilon_decay_steps=300", "updates_per_step=1",
                                      "n_step=2", "checkpoint_every=0",
                                      'mixture={"stages": [2], "procedural_slots": 1, "envs_per_slot": 2, '
                                      '"regenerate_steps": 40}'], "sim"),
}
RESUME_FIRST, RESUME_TOTAL = 800, 1600


def _config(preset: str, items: list[str]):
    layers = [] if preset == "general" else [{"stage": 1}]
    return make_config(preset, *layers, parse_set(items))


def _fingerprint(out: Path) -> dict:
    with (out / "episodes.csv").open(newline="") as f:
        rows = [r[:-1] for r in csv.reader(f)]  # wall_s (the last column) is wall clock
    final = ck.load_checkpoint(out / "final.pt")
    weights = {}
    digest = hashlib.sha256()
    for key in ("model", "target_model"):
        flat = torch.cat([t.detach().reshape(-1).to(torch.float32) for t in final[key].values()]).numpy()
        weights[key] = [float(v) for v in flat]
        digest.update(flat.tobytes())
    counters = {k: v for k, v in final["counters"].items() if k != "wall_s"}
    return {"rows": rows, "counters": counters, "weights": weights, "sha256": digest.hexdigest()}


def _run(name: str, tmp_path: Path, toy_env_factory) -> dict:
    out = tmp_path / name
    # A fresh network's torch init draws from the process RNG (the trainer seeds torch after
    # building the learner), so fix it here: the verdict must not depend on the tests before.
    torch.manual_seed(12345)

    def _env_factory(kind: str):
        return toy_env_factory if kind == "toy" else None

    if name == "toy_resume":
        preset, items, kind = CASES["toy_fast"]
        items = [i for i in items if not i.startswith("total_steps")]
        prepare_run_folder(out, resume=False, force=False)
        Trainer(_config(preset, items + [f"total_steps={RESUME_FIRST}"]), out, env_factory=_env_factory(kind),
                progress=False).run()
        prepare_run_folder(out, resume=True, force=False)
        Trainer(_config(preset, items + [f"total_steps={RESUME_TOTAL}"]), out, env_factory=_env_factory(kind),
                resume=True, progress=False).run()
        return _fingerprint(out)
    preset, items, kind = CASES[name]
    prepare_run_folder(out, resume=False, force=False)
    kw = {} if _env_factory(kind) is None else {"env_factory": _env_factory(kind)}
    Trainer(_config(preset, items), out, progress=False, **kw).run()
    return _fingerprint(out)


@pytest.mark.parametrize("name", [*CASES, "toy_resume"])
def test_seeded_run_matches_golden(name, tmp_path, toy_env_factory):
    got = _run(name, tmp_path, toy_env_factory)
    if RECORD:
        golden = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
        golden[name] = got
        GOLDEN.write_text(json.dumps(golden, sort_keys=True) + "\n")
    want = json.loads(GOLDEN.read_text())[name]
    assert got["rows"] == want["rows"]
    assert got["counters"] == want["counters"]
    for key in ("model", "target_model"):
        w, g = np.asarray(want["weights"][key]), np.asarray(got["weights"][key])
        assert g.shape == w.shape
        np.testing.assert_allclose(g, w, rtol=0, atol=1e-5 * max(1.0, float(np.abs(w).max())), err_msg=key)
    if EXACT:
        assert got["sha256"] == want["sha256"]
