"""A warm-started (pooled) checkpoint exports with standard ops, passes the export's parity
check, and the runtime's OnnxPolicy on the wide states it builds from scans gives the narrow
model's Q-values on the narrow states of the same scans."""

from __future__ import annotations

import contextlib
import io
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import torch

from tb3nav.cli import main
from tb3nav.export.exporter import export_checkpoint
from tb3nav.runtime.policy import OnnxPolicy
from tb3nav.runtime.scan import ScanGeometry
from tb3nav.training import checkpoint as ck
from tb3nav.training.config import make_config
from tb3nav.training.network import QNetwork

HERE = Path(__file__).resolve().parents[1] / "training"


def _cfg():
    return make_config("general", {"contract": {"state": {"history_len": 8, "beam_angles_deg": [5.0 * i for i in range(72)]}},
                                   "pool_from": {"history_len": 3, "beam_angles_deg": [15.0 * i for i in range(24)]},
                                   "hidden": (64, 64)})


def _save(path: Path, net: QNetwork, contract) -> Path:
    ck.save_checkpoint(path, {"model": net.state_dict(), "network": net.config.to_dict(),
                              "state_dim": contract.state.state_dim, "num_actions": contract.actions.num_actions,
                              "contract": contract.to_json(), "stage": 1})
    return path


def test_exported_warm_start_gives_the_narrow_models_q_on_runtime_states(tmp_path):
    import sys

    sys.path.insert(0, str(HERE))
    from test_warm_start import _scans, lds02_geometry, runtime_states

    cfg = _cfg()
    wide, narrow = cfg.contract, cfg.pooled_contract()
    torch.manual_seed(5)
    small = QNetwork(narrow.state.state_dim, 8, replace(cfg.network_config(), pool_groups=()))
    big = QNetwork(wide.state.state_dim, 8, cfg.network_config())
    big.warm_start_from(small)
    reports = {}
    for name, net, contract in (("narrow", small, narrow), ("wide", big, wide)):
        pt = _save(tmp_path / f"{name}.pt", net, contract)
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
    cfg = _cfg()
    paths = []
    for i in range(2):
        torch.manual_seed(i)
        net = QNetwork(cfg.contract.state.state_dim, 8, cfg.network_config())
        torch.nn.init.normal_(net.full.weight, std=0.01)
        paths.append(str(_save(tmp_path / f"ep{i}.pt", net, cfg.contract)))
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["average", *paths, "--out", str(tmp_path / "avg.pt")])
    assert rc == 0, err.getvalue()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(["export", str(tmp_path / "avg.pt"), "--output", str(tmp_path / "avg.onnx"), "--states", "300", "--sim-states", "200"])
    assert rc == 0, err.getvalue()
    assert OnnxPolicy(tmp_path / "avg.onnx").state_dim == 580

