"""End to end: `tb3nav mock-robot` and `tb3nav run --transport zenoh` as two processes over Zenoh.

The goal-reaching tests with the shipped models need models/stage{1,2}.onnx (skipped with a
reason when absent). The demo machinery itself (processes, goals, MCAP, PNG, exit codes) is
tested with a scripted heading-follower ONNX model in stage 1 (walls only), so it runs in CI.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tb3nav.bridge.demo import DemoConfig, default_model, demo_goals, run_demo

pytest.importorskip("onnx")


def test_demo_goals_are_seeded_and_in_free_space() -> None:
    a = demo_goals(2, 10, seed=3)
    assert a == demo_goals(2, 10, seed=3) and a != demo_goals(2, 10, seed=4)
    assert a[0] == (0.6, 0.0)
    for gx, gy in a:  # ROBOTIS stage 2 rule: grid within +-1.2, away from the cylinders at (+-0.6, +-0.6)
        assert abs(gx) <= 1.2 + 1e-9 and abs(gy) <= 1.2 + 1e-9
        assert not (abs(abs(gx) - 0.6) <= 0.4 and abs(abs(gy) - 0.6) <= 0.4)


def test_demo_with_scripted_policy(tmp_path, heading_model) -> None:
    """The demo's whole path: 3 goals in stage 1, MCAP with every topic decodable, PNG."""
    out = tmp_path / "demo"
    res = run_demo(DemoConfig(stage=1, goals=3, rate_factor=8.0, model=str(heading_model), out_dir=str(out)),
                   say=lambda s: None)
    assert [o.outcome for o in res.outcomes] == ["reached"] * 3, res.summary()
    assert res.runtime_alive
    assert all(0 < o.sim_time_s < 60 for o in res.outcomes)
    assert Path(res.png).stat().st_size > 10_000
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    seen: dict[str, int] = {}
    with open(res.mcap, "rb") as f:
        for schema, channel, _msg, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
    assert {"/scan", "/odom", "/cmd_vel", "/goal_pose", "/tb3nav/status", "/mock_robot/status", "/clock", "/tf",
            "/tf_static"} <= set(seen)
    assert seen["/goal_pose"] == 3
    # the runtime ran on sim time (--use-sim-time): the mock robot's sim-time stamps agree with its clock
    log = (out / "runtime.log").read_text()
    assert "odom stamps agree with the node clock" in log and "off the node clock" not in log
    # the children are gone
    for log in ("mock_robot.log", "runtime.log"):
        assert (out / log).exists()
    assert "stopping (SIGTERM): zero command" in (out / "runtime.log").read_text()


@pytest.mark.parametrize("lidar,flavour,cmd_vel,namespace", [
    ("lds02", "rmw", "twist", "/tb3_0"),
    ("lds01", "ros2dds", "stamped", "/robot1"),
])
def test_demo_variants(tmp_path, heading_model, lidar, flavour, cmd_vel, namespace) -> None:
    """LDS-02 scans (variable count, NaN), Twist cmd_vel, the ros2dds flavour, namespaces."""
    res = run_demo(DemoConfig(stage=1, goals=2, rate_factor=8.0, model=str(heading_model), out_dir=str(tmp_path),
                              lidar=lidar, flavour=flavour, cmd_vel=cmd_vel, namespace=namespace, png=False),
                   say=lambda s: None)
    assert [o.outcome for o in res.outcomes] == ["reached"] * 2, res.summary()
    from mcap.reader import make_reader

    with open(res.mcap, "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert f"{namespace}/scan" in topics and f"{namespace}/cmd_vel" in topics


def test_demo_runtime_command_starts_the_runtime(tmp_path, heading_model) -> None:
    """--runtime-command (docker/check-arm64.sh: the runtime in an aarch64 root): the runtime is
    started by that command, with `run` and the demo's flags after it, and drives to the goal."""
    wrapper = tmp_path / "wrapper.sh"
    marker = tmp_path / "wrapper.args"
    wrapper.write_text(f'#!/bin/sh\necho "$@" > {marker}\nexec {sys.executable} -m tb3nav "$@"\n')
    wrapper.chmod(0o755)
    p = subprocess.run([sys.executable, "-m", "tb3nav", "demo", "--model", str(heading_model), "--goals", "1",
                        "--rate-factor", "8", "--no-record", "--out", str(tmp_path / "out"),
                        "--runtime-command", f"{wrapper} "], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "1/1 goals reached" in p.stdout
    argv = marker.read_text().split()
    assert argv[:2] == ["run", str(heading_model)] and "--use-sim-time" in argv and "--connect" in argv


def test_demo_runtime_command_is_refused_where_it_cannot_apply(tmp_path, heading_model) -> None:
    for transport, command in (("ros", ["tb3nav"]), ("zenoh", [])):
        with pytest.raises(ValueError, match="runtime command"):
            run_demo(DemoConfig(model=str(heading_model), out_dir=str(tmp_path), transport=transport,
                                runtime_command=command), say=lambda s: None)


def test_demo_cli_fails_cleanly_without_model(tmp_path) -> None:
    p = subprocess.run([sys.executable, "-m", "tb3nav", "demo", "--model", str(tmp_path / "none.onnx"),
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "no such file" in p.stderr


def test_demo_bad_model_refused_before_processes_start(tmp_path) -> None:
    """A corrupt model is refused by the runtime's own loader before any child starts."""
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not an onnx model" * 10)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "tb3nav", "demo", "--model", str(bad), "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "refused by the runtime" in p.stderr and str(bad) in p.stderr
    assert not (out / "runtime.log").exists() and not (out / "mock_robot.log").exists()


def test_demo_removes_the_previous_runs_outputs(tmp_path, heading_model) -> None:
    out = tmp_path / "demo"
    out.mkdir()
    for name in ("demo_trajectory.png", "demo.mcap", "demo_summary.json"):
        (out / name).write_text("from an earlier run")
    (out / "notes.txt").write_text("the user's own file")
    run_demo(DemoConfig(stage=1, goals=1, rate_factor=8.0, model=str(heading_model), out_dir=str(out), png=False,
                        record=False), say=lambda s: None)
    assert not (out / "demo_trajectory.png").exists() and not (out / "demo.mcap").exists()
    assert json.loads((out / "demo_summary.json").read_text())["summary"]["goals"] == 1
    assert (out / "notes.txt").read_text() == "the user's own file"


def test_demo_start_inside_an_obstacle_is_named(tmp_path) -> None:
    p = subprocess.run([sys.executable, "-m", "tb3nav", "demo", "--map", "sim/maps/office.yaml", "--start=0.05,0.05,0",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120,
                       cwd=Path(__file__).resolve().parents[2])
    assert p.returncode == 2, p.stderr
    assert "--start 0.05,0.05: the robot (radius 0.105 m) would overlap an obstacle" in p.stderr
    assert not (tmp_path / "runtime.log").exists()


# With the runtime's defaults (safety layer and collision arc on), as `make demo` runs it.
@pytest.mark.slow
@pytest.mark.parametrize("stage", [1, 2])
def test_shipped_model_reaches_goals(tmp_path, stage: int) -> None:
    model = default_model()
    if not model.is_file():
        pytest.skip(f"{model} is not shipped in this checkout (trained models are added by the training/export step)")
    # lockstep up to 1 s: the sim waits for each scan's answer, so a loaded machine (late answers at
    # x10) cannot change the outcome
    res = run_demo(DemoConfig(stage=stage, goals=10, rate_factor=10.0, seed=0, model=str(model),
                              out_dir=str(tmp_path), record=False, png=False, lockstep_ms=1000.0), say=print)
    print(res.summary())
    assert res.runtime_alive
    assert res.reached >= 9, [(o.goal, o.outcome) for o in res.outcomes]


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_demo_interrupted_stops_children(tmp_path, heading_model, sig) -> None:
    import signal
    import time

    psutil = pytest.importorskip("psutil")
    p = subprocess.Popen([sys.executable, "-m", "tb3nav", "demo", "--model", str(heading_model), "--goals", "20",
                          "--rate-factor", "1", "--out", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        end = time.monotonic() + 60
        kids: list = []
        while time.monotonic() < end:  # until both children run and the first goal is out
            kids = psutil.Process(p.pid).children()
            if len(kids) == 2 and (tmp_path / "mock_robot.log").exists() and "goal" in (
                    tmp_path / "runtime.log").read_text():
                break
            time.sleep(0.2)
        assert len(kids) == 2
        p.send_signal(getattr(signal, sig))
        _, err = p.communicate(timeout=20)
        assert p.returncode == 130 and "child processes stopped" in err
        gone, alive = psutil.wait_procs(kids, timeout=5)
        assert not alive
    finally:
        if p.poll() is None:
            p.kill()
