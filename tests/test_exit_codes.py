"""Exit codes, per command: 2 for a usage or input error (with a one-line message naming the
problem, no traceback), 1 for a runtime failure. The runtime failures are tested where they
happen: `tb3nav run` with no robot (tests/bridge/test_runner_cli.py), `tb3nav mock-robot` on a
taken endpoint (tests/bridge/test_standalone.py), a failed export parity check
(tests/export/test_export.py)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tb3nav.cli import COMMANDS

CASES = [  # (argv, a part of the message)
    (["run"], "the MODEL argument is missing"),
    (["run", "/nonexistent/model.onnx"], "no such file"),
    (["run", "m.onnx", "--no-such-flag"], "unrecognized arguments"),
    (["mock-robot", "--map", "/nonexistent/map.yaml"], "/nonexistent/map.yaml"),
    (["mock-robot", "--start", "1,2"], "X,Y,YAW"),
    (["demo", "--goals", "0"], "--goals must be >= 1"),
    (["demo", "--model", "/nonexistent/model.onnx"], "no such file"),
    (["eval", "/nonexistent/model.onnx"], "no such file"),
    (["export", "/nonexistent/ckpt.pt"], "no such file"),
    (["inspect", "/nonexistent/model.onnx"], "no such file"),
    (["train", "--stage", "1", "--set", "lrr=1e-3", "--out", "/nonexistent/run"], "did you mean learner.lr?"),
    (["train", "--stage", "1", "--set", "simm.lidar_noise_sigma_m=0", "--out", "/nonexistent/run"],
     "did you mean sim.lidar_noise_sigma_m?"),
    (["distill", "--out", "/nonexistent/run", "--set", "roundz=3"], "unknown key 'roundz'"),
    (["average", "/nonexistent/a.pt", "/nonexistent/b.pt", "--out", "/nonexistent/c.pt"], "no such file"),
    (["plot", "/nonexistent/run", "-o", "/nonexistent/p.png"], "no readable runs"),
    (["sweep", "--out", "/nonexistent/sweep", "--stages", "9"], "9 is not one of"),
    (["sim", "render", "--stage", "9"], "invalid choice"),
    (["security", "check", "--tls-ca", "/nonexistent/ca.pem"], "does not exist"),
    (["bench", "nonsense"], "invalid choice"),
    (["bench", "all", "--seconds", "1"], "only --update-results applies to all"),
    (["bench", "runtime", "--compare", "/nonexistent/c.pt"], "checkpoint /nonexistent/c.pt: no such file"),
    (["nonsense"], "invalid choice"),
]


def test_every_command_has_a_case() -> None:
    assert {argv[0] for argv, _ in CASES} >= set(COMMANDS)


@pytest.mark.parametrize("argv,message", CASES, ids=[" ".join(a) for a, _ in CASES])
def test_usage_and_input_errors_exit_2(argv, message, tmp_path) -> None:
    r = subprocess.run([sys.executable, "-m", "tb3nav", *argv], capture_output=True, text=True, timeout=180,
                       cwd=tmp_path)
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert message in r.stderr, r.stderr[-2000:]
    assert "Traceback" not in r.stderr
