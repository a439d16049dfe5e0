"""Smoke test of benchmarks/policy_latency.py (no timing assertions: benchmarks are not tests)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys


def test_benchmark_module_imports_nothing_heavy():
    code = ("import sys, tb3nav.benchmarks.policy_latency; "
            "print(sorted(m for m in ('torch', 'numpy', 'onnxruntime', 'onnx') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_benchmark_runs_and_reports_every_variant(tmp_path, make_ckpt, capsys):
    from tb3nav.benchmarks import policy_latency

    make_ckpt(tmp_path / "m.pt")
    p = argparse.ArgumentParser()
    policy_latency.add_arguments(p)
    args = p.parse_args(["--checkpoint", str(tmp_path / "m.pt"), "--calls", "300", "--warmup", "50",
                         "--no-compile", "--json", str(tmp_path / "b.json")])
    assert policy_latency.main(args) == 0
    text = capsys.readouterr().out
    assert "'torch' not in sys.modules of the runtime process: OK" in text
    data = json.loads((tmp_path / "b.json").read_text())
    assert set(data["latency"]) >= {"onnxruntime OnnxPolicy.act", "torch eager (no_grad)", "torch.jit.trace+freeze"}
    assert all(r["calls"] == 300 and r["p99_us"] >= r["p50_us"] > 0 for r in data["latency"].values())
    assert data["agreement"] == 1.0
    assert data["runtime_process"]["torch_imported"] is False and data["torch_process"]["torch_imported"] is True
