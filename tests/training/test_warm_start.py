"""Warm start of a wider state from a narrower one (issue 22, item 3): the min-pooled view
(training/pooling.py) is the narrow contract's state, built by the runtime from the same scans;
a pooled QNetwork starts out computing the narrow network's Q-values; training reaches the
whole-state layer; ``init_from`` allows exactly this case and refuses the others."""

from __future__ import annotations

import contextlib
import io
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from tb3nav.cli import main
from tb3nav.export.exporter import export_checkpoint
from tb3nav.core.contract import PolicyContract
from tb3nav.runtime.policy import OnnxPolicy
from tb3nav.core.scan import ScanGeometry, ScanReducer
from tb3nav.core.state import ScanHistory, build_state_v2
from tb3nav.sim.batch_sim import LDS02_ANGLE_JITTER_RAD, LDS02_RAY_COUNT, LDS02_REPORTED_RANGE_M
from tb3nav.training import checkpoint as ck
from tb3nav.training.train_config import ConfigError, make_config, parse_set
from tb3nav.training.network import NetworkConfig, QNetwork
from tb3nav.training.pooling import PoolingError, pool_groups
from tb3nav.training.trainer import Learner, Trainer, prepare_run_folder

MODELS = Path(__file__).resolve().parents[2] / "models"
BEAMS_72 = [5.0 * i for i in range(72)]
BEAMS_24 = [15.0 * i for i in range(24)]
WIDE = {"state": {"history_len": 8, "beam_angles_deg": BEAMS_72}}  # over the general preset's v2 contract
POOL = {"history_len": 3, "beam_angles_deg": BEAMS_24}


def _cfg(*extra: str, contract=WIDE, pool=POOL):
    layer = {"contract": contract, "hidden": (32, 32), "num_envs": 4, "minutes": 0.0, "total_steps": 64,
             "train_start": 32, "batch_size": 16, "tensorboard": False, "checkpoint_every": 1000}
    if pool is not None:
        layer["pool_from"] = pool
    return make_config("general", layer, parse_set(list(extra)))


def lds02_geometry(rng: np.random.Generator) -> ScanGeometry:
    """A geometry drawn as the simulator's LDS-02 (sim/batch_sim.py scan_lds02)."""
    n = int(rng.integers(LDS02_RAY_COUNT[0], LDS02_RAY_COUNT[1] + 1))
    amin = float(rng.normal(0.0, LDS02_ANGLE_JITTER_RAD))
    amax = 2.0 * math.pi + float(rng.normal(0.0, LDS02_ANGLE_JITTER_RAD))
    return ScanGeometry(amin, (amax - amin) / (n - 1), n, *LDS02_REPORTED_RANGE_M)


def _scans(rng: np.random.Generator, n_scans: int, n_rays: int) -> np.ndarray:
    """Ranges with every kind of invalid return: 0, NaN, inf, below 0.12 / beyond the sensor."""
    r = rng.uniform(0.05, 5.0, size=(n_scans, n_rays)).astype(np.float32)
    bad = rng.random(r.shape)
    r[bad < 0.05] = 0.0
    r[(bad >= 0.05) & (bad < 0.1)] = np.nan
    r[(bad >= 0.1) & (bad < 0.13)] = np.inf
    r[:, 40:80] = np.nan  # whole sectors without a return
    return r


def runtime_states(contract: PolicyContract, scans: np.ndarray, geometries: list[ScanGeometry]) -> np.ndarray:
    """States of one robot over ``scans`` (one per control period), built as the controller does:
    ScanReducer -> ScanHistory (reset at the start and after scan 5) -> build_state_v2."""
    spec = contract.state
    reducer, history = ScanReducer(spec), ScanHistory(spec, 1)
    out = []
    for k, (r, geom) in enumerate(zip(scans, geometries)):
        if k == 5:
            history.reset()
        h = history.push(reducer.read(r, geom).beams[None])
        out.append(build_state_v2(h[0], 1.0 + 0.3 * k, -2.0 + 0.4 * k, np.array([0.15, 0.75 - 0.1 * k]), spec))
    return np.stack(out)


def _pool(wide_states: np.ndarray, groups) -> np.ndarray:
    return np.stack([wide_states[:, list(g)].min(axis=1) for g in groups], axis=1)


def test_groups_come_from_the_layouts_and_wrap_around():
    cfg = _cfg()
    groups = cfg.pool_groups()
    assert len(groups) == cfg.pooled_contract().state.state_dim == 3 * 24 + 4
    assert groups[0] == (71, 0, 1)  # the 15 deg sector at 0 deg: 5 deg beams 355, 0, 5
    assert groups[1] == (2, 3, 4) and groups[24] == (72 + 71, 72, 73)  # scan t-1 starts at 72
    assert groups[-4:] == ((576,), (577,), (578,), (579,))  # goal distance, heading, extras


@pytest.mark.parametrize("geometry", ["lds01", "gazebo_6.28_359"])
def test_pooled_view_is_the_narrow_state_bit_for_bit(geometry):
    cfg = _cfg()
    wide, narrow = cfg.contract, cfg.pooled_contract()
    geom = ScanGeometry.lds01() if geometry == "lds01" else ScanGeometry(0.0, 6.28 / 359, 360, 0.12, 3.5)
    scans = _scans(np.random.default_rng(1), 12, geom.num_ranges)
    w = runtime_states(wide, scans, [geom] * len(scans))
    n = runtime_states(narrow, scans, [geom] * len(scans))
    assert w.shape == (12, 580) and n.shape == (12, 76)
    assert np.array_equal(_pool(w, cfg.pool_groups()), n)
    # the pooled QNetwork's own view (the torch graph that is exported) gives the same bits
    net = QNetwork(580, 8, cfg.network_config())
    assert np.array_equal(torch.from_numpy(w)[..., net.pool_index].amin(-1).numpy(), n)


def test_lds02_geometries_pool_exactly_ray_for_ray():
    """LDS-02 rays are not on whole degrees; the sectors still tile: each narrow beam's rays are
    the union of its wide beams' rays (index tables), for 300 geometries drawn as the simulator
    draws them, and the states agree bit for bit."""
    cfg = _cfg()
    wide, narrow = cfg.contract, cfg.pooled_contract()
    rw, rn = ScanReducer(wide.state), ScanReducer(narrow.state)
    beam_groups = cfg.pool_groups()[:24]
    rng = np.random.default_rng(7)
    geoms = [lds02_geometry(rng) for _ in range(300)]
    for g in geoms:
        tw, tn = rw.table(g), rn.table(g)
        for j, grp in enumerate(beam_groups):
            assert set(tn[j]) - {g.num_ranges} == set(np.concatenate([tw[i] for i in grp])) - {g.num_ranges}
    scans = [_scans(rng, 1, g.num_ranges)[0] for g in geoms[:12]]
    w = runtime_states(wide, np.asarray(scans, dtype=object), geoms[:12])
    n = runtime_states(narrow, np.asarray(scans, dtype=object), geoms[:12])
    assert np.array_equal(_pool(w, cfg.pool_groups()), n)


def test_q_at_init_is_the_narrow_networks_bit_for_bit():
    cfg = _cfg()
    torch.manual_seed(3)
    small = QNetwork(76, 8, replace(cfg.network_config(), pool_groups=()))
    big = QNetwork(580, 8, cfg.network_config())
    big.warm_start_from(small)
    scans = _scans(np.random.default_rng(2), 12, 360)
    geo = [ScanGeometry.lds01()] * 12
    w = torch.from_numpy(runtime_states(cfg.contract, scans, geo))
    n = torch.from_numpy(runtime_states(cfg.pooled_contract(), scans, geo))
    with torch.no_grad():
        assert torch.equal(big(w), small(n))
        assert not torch.equal(big(w), QNetwork(580, 8, cfg.network_config())(w))  # not a tautology


def test_a_few_updates_reach_the_whole_state_layer():
    cfg = _cfg("lr=0.001")
    learner = Learner(cfg, 580, 8)
    assert torch.count_nonzero(learner.online.full.weight) == 0
    rng = np.random.default_rng(0)
    batch = {"obs": rng.uniform(0, 3.5, (16, 580)).astype(np.float32),
             "next_obs": rng.uniform(0, 3.5, (16, 580)).astype(np.float32),
             "action": rng.integers(0, 8, 16), "reward": rng.normal(size=16).astype(np.float32),
             "terminated": np.zeros(16, dtype=np.float32)}
    for _ in range(3):
        learner.update(batch)
    assert torch.count_nonzero(learner.online.full.weight) > 0.5 * learner.online.full.weight.numel()


def test_lecun_init_leaves_the_whole_state_layer_at_zero():
    learner = Learner(_cfg("init=lecun_uniform"), 580, 8)
    assert torch.count_nonzero(learner.online.full.weight) == 0
    assert torch.count_nonzero(learner.online.net[0].weight) > 0


def test_network_config_round_trips_through_a_checkpoint_dict():
    nc = _cfg().network_config()
    assert ck.network_config_from_dict(nc.to_dict()) == nc
    assert ck.network_config_from_dict(NetworkConfig().to_dict() | {"pool_groups": []}) == NetworkConfig()
    with pytest.raises(ValueError, match="state_dim"):
        QNetwork(100, 8, nc)


@pytest.mark.parametrize("pool, match", [
    ({"history_len": 9, "beam_angles_deg": BEAMS_24}, "history_len"),
    ({"history_len": 3, "beam_angles_deg": [7.5 + a for a in BEAMS_24]}, "lies in no narrow beam"),
    ({"history_len": 3, "beam_angles_deg": [10.0 * i for i in range(36)]}, "lies in no narrow beam"),
    ({"history_len": 3, "beam_angles_deg": BEAMS_24, "reduction": "nearest"}, "reduction"),
    ({"history_len": 3, "beam_angles_deg": BEAMS_24, "extras": []}, "extras"),
    ({"history_len": 3, "beam_angles_deg": BEAMS_24, "max_range_m": 3.0}, "max_range_m"),
    ({"history_len": 3, "beam_count": 24}, "unknown"),
])
def test_pool_from_that_is_not_a_pooling_is_refused(pool, match):
    with pytest.raises(ConfigError, match=match):
        _cfg(pool=pool)


def test_pool_groups_refuses_ragged_tilings():
    wide = PolicyContract().state
    with pytest.raises(PoolingError, match="lies in no"):  # 24 into 16: 15 deg sectors straddle 22.5
        pool_groups(wide, replace(wide, beam_angles_deg=tuple(22.5 * i for i in range(16))))
    same = pool_groups(wide, wide)  # the identity is a pooling too
    assert same == tuple((i,) for i in range(wide.state_dim))


# ---- init_from through the trainer (the toy env of conftest.py) --------------------------
def _narrow_run(tmp_path, toy_env_factory, name="narrow", **contract):
    """A tiny plain-MLP run on the narrow contract; returns its final.pt."""
    out = tmp_path / name
    narrow = _cfg().pooled_contract().to_dict()
    for k, v in contract.items():
        narrow[k.split(".")[0]] = {**narrow[k.split(".")[0]], k.split(".")[1]: v}
    prepare_run_folder(out, resume=False, force=False)
    cfg = _cfg(contract=narrow, pool=None)
    Trainer(cfg, out, env_factory=toy_env_factory, progress=False).run()
    return out / "final.pt"


def test_init_from_warm_starts_and_refuses_everything_else(tmp_path, toy_env_factory):
    src = _narrow_run(tmp_path, toy_env_factory)
    small, narrow_contract, _ = ck.load_qnetwork(src)
    out = tmp_path / "wide"
    prepare_run_folder(out, resume=False, force=False)
    # train_start above the run: no update, so final.pt holds the warm start itself
    Trainer(_cfg(f"init_from={src}", "train_start=100000"), out, env_factory=toy_env_factory, progress=False).run()
    big, wide_contract, ckpt = ck.load_qnetwork(out / "final.pt")
    assert torch.count_nonzero(big.full.weight) == 0
    assert all(torch.equal(big.net.state_dict()[k], v) for k, v in small.net.state_dict().items())
    assert ckpt["network"]["pool_groups"][0] == [71, 0, 1]
    scans = _scans(np.random.default_rng(4), 12, 360)
    geo = [ScanGeometry.lds01()] * 12
    with torch.no_grad():
        assert torch.equal(big(torch.from_numpy(runtime_states(wide_contract, scans, geo))),
                           small(torch.from_numpy(runtime_states(narrow_contract, scans, geo))))

    # a real fine-tune: the updates reach the whole-state layer
    tuned = tmp_path / "tuned"
    prepare_run_folder(tuned, resume=False, force=False)
    Trainer(_cfg(f"init_from={src}", "total_steps=200"), tuned, env_factory=toy_env_factory, progress=False).run()
    assert torch.count_nonzero(ck.load_qnetwork(tuned / "final.pt")[0].full.weight) > 0

    def refused(*extra, match, pool=POOL, contract=WIDE):
        folder = tmp_path / f"r{len(list(tmp_path.iterdir()))}"
        prepare_run_folder(folder, resume=False, force=False)
        with pytest.raises(ck.CheckpointError, match=match):
            Trainer(_cfg(*extra, pool=pool, contract=contract), folder, env_factory=toy_env_factory,
                    progress=False).run()

    refused(f"init_from={src}", "hidden=16,16", match="before pooling")  # other hidden sizes
    refused(f"init_from={src}", pool=None, match="set pool_from")  # no pooling: contracts differ
    other_actions = _narrow_run(tmp_path, toy_env_factory, "actions",
                                **{"actions.omegas_rad_s": [-1.5, -0.75, 0.0, 0.75, 1.5, 0.0, -1.0, 1.0]})
    refused(f"init_from={other_actions}", match="actions differ")
    shorter = _narrow_run(tmp_path, toy_env_factory, "h2", **{"state.history_len": 2})
    refused(f"init_from={shorter}", match="not the one pool_from describes")  # pools, but not to pool_from
    offset = _narrow_run(tmp_path, toy_env_factory, "offset", **{"state.beam_angles_deg": [7.5 + a for a in BEAMS_24]})
    refused(f"init_from={offset}", match="first beam 7.5 deg")
    # a pooled checkpoint into the same pooled run: the ordinary same-network init
    again = tmp_path / "again"
    prepare_run_folder(again, resume=False, force=False)
    Trainer(_cfg(f"init_from={tuned / 'final.pt'}", "train_start=100000"), again, env_factory=toy_env_factory,
            progress=False).run()
    a, b = ck.load_checkpoint(tuned / "final.pt")["model"], ck.load_checkpoint(again / "final.pt")["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_average_of_pooled_checkpoints(tmp_path):
    cfg = _cfg()
    nets = [QNetwork(580, 8, cfg.network_config()) for _ in range(2)]
    for net in nets:
        torch.nn.init.normal_(net.full.weight)
    paths = []
    for i, net in enumerate(nets):
        p = tmp_path / f"c{i}.pt"
        ck.save_checkpoint(p, {"model": net.state_dict(), "network": cfg.network_config().to_dict(),
                               "state_dim": 580, "num_actions": 8, "contract": cfg.contract.to_json()})
        paths.append(p)
    avg = ck.average_checkpoints(paths)
    net = ck.build_qnetwork(avg)
    assert torch.allclose(net.full.weight, (nets[0].full.weight + nets[1].full.weight) / 2)
    assert torch.equal(net.pool_index, nets[0].pool_index)


def test_warm_start_from_the_shipped_model_matches_its_onnx(tmp_path, toy_env_factory):
    """models/general.pt into the 72 x 8 run by the trainer's init_from (no update), exported:
    OnnxPolicy on the wide runtime states == models/general.onnx on the narrow ones."""
    cfg = make_config("general", {"num_envs": 4, "minutes": 0.0, "total_steps": 8, "train_start": 100000,
                                  "tensorboard": False}, parse_set([
        f"init_from={MODELS / 'general.pt'}", f"contract={json.dumps(WIDE)}", f"pool_from={json.dumps(POOL)}"]))
    out = tmp_path / "run"
    prepare_run_folder(out, resume=False, force=False)
    Trainer(cfg, out, env_factory=toy_env_factory, progress=False).run()
    export_checkpoint(out / "final.pt", tmp_path / "wide.onnx", n_random=300, n_sim=0, log=lambda *_: None)
    wide, shipped = OnnxPolicy(tmp_path / "wide.onnx"), OnnxPolicy(MODELS / "general.onnx")
    rng = np.random.default_rng(12)
    geoms = [ScanGeometry.lds01()] * 10 + [lds02_geometry(rng) for _ in range(10)]
    scans = np.asarray([_scans(rng, 1, g.num_ranges)[0] for g in geoms], dtype=object)
    qw = wide.q_values(runtime_states(wide.contract, scans, geoms))
    qn = shipped.q_values(runtime_states(shipped.contract, scans, geoms))
    assert np.allclose(qw, qn, rtol=1e-6, atol=1e-6 * float(np.abs(qn).max()))
    assert np.array_equal(qw.argmax(axis=1), qn.argmax(axis=1))


# ---- export: a warm-started (pooled) checkpoint exports with standard ops, passes the export's parity
# check, and the runtime's OnnxPolicy on the wide states it builds gives the narrow model's Q-values
def _export_cfg():
    return make_config("general", {"contract": WIDE, "pool_from": POOL, "hidden": (64, 64)})


def _save_net(path: Path, net: QNetwork, contract) -> Path:
    ck.save_checkpoint(path, {"model": net.state_dict(), "network": net.config.to_dict(),
                              "state_dim": contract.state.state_dim, "num_actions": contract.actions.num_actions,
                              "contract": contract.to_json(), "stage": 1})
    return path


def test_exported_warm_start_gives_the_narrow_models_q_on_runtime_states(tmp_path):
    cfg = _export_cfg()
    wide, narrow = cfg.contract, cfg.pooled_contract()
    torch.manual_seed(5)
    small = QNetwork(narrow.state.state_dim, 8, replace(cfg.network_config(), pool_groups=()))
    big = QNetwork(wide.state.state_dim, 8, cfg.network_config())
    big.warm_start_from(small)
    reports = {}
    for name, net, contract in (("narrow", small, narrow), ("wide", big, wide)):
        pt = _save_net(tmp_path / f"{name}.pt", net, contract)
        reports[name] = export_checkpoint(pt, tmp_path / f"{name}.onnx", n_random=500, n_sim=0, log=lambda *_: None)
    assert reports["wide"].parity.passed
    ops = set(reports["wide"].graph["nodes"])
    assert ops == {"Gather", "Reshape", "ReduceMin", "Gemm", "Add", "Relu", "ArgMax"}  # the dynamo exporter's
    onnx.checker.check_model(str(tmp_path / "wide.onnx"), full_check=True)

    rng = np.random.default_rng(11)
    geoms = [ScanGeometry.lds01()] * 10 + [lds02_geometry(rng) for _ in range(10)]
    scans = np.asarray([_scans(rng, 1, g.num_ranges)[0] for g in geoms], dtype=object)
    pw, pn = OnnxPolicy(tmp_path / "wide.onnx"), OnnxPolicy(tmp_path / "narrow.onnx")
    qw = pw.q_values(runtime_states(wide, scans, geoms))
    qn = pn.q_values(runtime_states(narrow, scans, geoms))
    assert qw.shape == (20, 8)
    # the extra term is an exact 0 (0 * finite); onnxruntime's kernels for the view path may
    # still differ from the narrow graph's by float32 rounding, so: equal within 1e-6 relative
    assert np.allclose(qw, qn, rtol=1e-6, atol=1e-6 * float(np.abs(qn).max()))
    assert np.array_equal(qw.argmax(axis=1), qn.argmax(axis=1))
    print("max |dQ| onnx wide vs narrow:", float(np.abs(qw - qn).max()), "bit-equal:", np.array_equal(qw, qn))


def test_tb3nav_average_and_export_on_pooled_checkpoints(tmp_path):
    cfg = _export_cfg()
    paths = []
    for i in range(2):
        torch.manual_seed(i)
        net = QNetwork(cfg.contract.state.state_dim, 8, cfg.network_config())
        torch.nn.init.normal_(net.full.weight, std=0.01)
        paths.append(str(_save_net(tmp_path / f"ep{i}.pt", net, cfg.contract)))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["average", *paths, "--out", str(tmp_path / "avg.pt")])
    assert rc == 0, err.getvalue()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["export", str(tmp_path / "avg.pt"), "--output", str(tmp_path / "avg.onnx"), "--states", "300", "--sim-states", "200"])
    assert rc == 0, err.getvalue()
    assert OnnxPolicy(tmp_path / "avg.onnx").state_dim == 580

