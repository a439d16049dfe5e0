"""tb3nav run: model refusal (subprocess), --check, flag -> parameter mapping, transports."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import pytest

from tb3nav import cli_run
from tb3nav.runtime import cli_ros as cli


def tb3nav(*argv: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tb3nav", *argv], capture_output=True, text=True, timeout=timeout)


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    cli_run.add_arguments(p)  # tb3nav run's parser: --transport, the runtime's and the zenoh flags
    return p.parse_args(list(argv))


def test_corrupt_model_refused_nonzero_exit(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"\x08\x07this is not a model" * 10)
    r = tb3nav("run", "--model", str(bad), "--goal", "1,0")
    assert r.returncode != 0
    assert "model refused" in r.stderr and "bad.onnx" in r.stderr and "corrupt" in r.stderr


def test_mismatching_model_refused_names_the_mismatch(tmp_path, make_onnx_policy_file):
    from tb3nav.core.contract import PolicyContract

    good = json.loads(PolicyContract().to_json())
    good["state"]["reduction"] = "median"  # a state spec this runtime does not implement
    path = make_onnx_policy_file("odd.onnx", meta={"tb3nav.contract": json.dumps(good)})
    r = tb3nav("run", "--model", str(path))
    assert r.returncode != 0 and "reduction" in r.stderr and "median" in r.stderr
    r = tb3nav("run", "--model", str(tmp_path / "missing.onnx"))
    assert r.returncode != 0 and "no such file" in r.stderr


def test_check_prints_config_and_imports_no_torch(onnx_policy_file):
    code = (
        "import sys, json\n"
        "from tb3nav.cli import main\n"
        f"rc = main(['run', '--model', {str(onnx_policy_file)!r}, '--check', '--robot-model', 'waffle', '--allow-robot-model-mismatch',"
        " '--stale-timeout', '0.3', '--cmd-vel', 'twist', '--no-collision-guard'])\n"
        "heavy = [m for m in ('torch', 'gymnasium', 'numba', 'matplotlib') if m in sys.modules]\n"
        "print('HEAVY', heavy)\n"
        "sys.exit(rc)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "HEAVY []" in r.stdout
    out = json.loads(r.stdout[: r.stdout.rindex("}") + 1])
    assert out["robot_model"] == "waffle"
    assert out["controller"]["safety"]["stale_timeout_s"] == 0.3
    assert out["controller"]["safety"]["collision_arc"] is False  # --no-collision-guard: the old name of --no-collision-arc
    assert out["overrides"]["cmd_vel_stamped"] is False


def test_bad_goal_flag(onnx_policy_file):
    r = tb3nav("run", "--model", str(onnx_policy_file), "--goal", "one,two")
    assert r.returncode == 2 and "X,Y" in r.stderr


def test_ros_transport_without_rclpy_is_a_clear_error(onnx_policy_file):
    # rclpy is installed in CI (tb3nav[ros]); hide it, as on a machine without ROS 2
    code = ("import sys; sys.modules['rclpy'] = None\n"
            "from tb3nav.cli import main\n"
            f"sys.exit(main(['run', {str(onnx_policy_file)!r}, '--transport', 'ros', '--ros-args', '-r', '__ns:=/tb3_0']))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "rclpy" in r.stderr and "/opt/ros/jazzy" in r.stderr


def test_ros_args_remainder_and_overrides():
    a = parse("--model", "m.onnx", "--goal", "1,2", "--stop-distance", "0.2", "--ros-args", "-r", "__ns:=/tb3_0",
              "-p", "use_sim_time:=true")
    assert a.ros_args == ["-r", "__ns:=/tb3_0", "-p", "use_sim_time:=true"]
    ov = cli.parameter_overrides(a)
    assert ov == {"goal": "1,2", "stop_distance_m": 0.2}
    a = parse("--model", "m.onnx", "--no-safety", "--cmd-vel", "stamped")
    assert cli.parameter_overrides(a) == {"safety_enabled": False, "cmd_vel_stamped": True}


def test_zenoh_transport_dispatches_to_bridge_runner(monkeypatch):
    import types

    calls = []
    fake = types.ModuleType("tb3nav.bridge.runner")
    fake.add_arguments = lambda p: (p.add_argument("--connect"), p.add_argument("--model"))  # --model is shared
    fake.main = lambda args: calls.append(args) or 7
    monkeypatch.setattr(cli_run, "_zenoh_runner", lambda: fake)
    a = parse("--transport", "zenoh", "--model", "m.onnx", "--connect", "tcp/127.0.0.1:7447")
    assert a.connect == "tcp/127.0.0.1:7447"
    assert cli_run.main(a) == 7 and calls[0].model == "m.onnx"


def test_zenoh_transport_missing_runner_is_a_clear_error(monkeypatch, capsys):
    def missing():
        raise ImportError("No module named 'zenoh'")

    monkeypatch.setattr(cli_run, "_zenoh_runner", missing)
    a = parse("--transport", "zenoh", "--model", "m.onnx")
    assert cli_run.main(a) == 2
    assert "Zenoh transport is not available" in capsys.readouterr().err
