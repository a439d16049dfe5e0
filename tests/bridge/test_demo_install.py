"""`make demo`'s install set: tb3nav[demo] pulls no torch, Ray, tensorboard or ROS wheels, and the
demo (its process and both children) runs with those imports blocked."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

from packaging.requirements import Requirement

REPO = Path(__file__).resolve().parents[2]
HEAVY = ("torch", "ray", "tensorboard", "onnxscript", "rclpy", "ros-jazzy-rclpy", "ros-jazzy-common-interfaces")
BLOCKED_MODULES = ("torch", "ray", "tensorboard", "onnxscript", "rclpy")


def extra_requirements(extra: str) -> set[str]:
    """Names of every requirement of ``tb3nav[extra]``, following tb3nav[...] self-references."""
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    names: set[str] = {Requirement(r).name for r in project["dependencies"]}
    todo, done = [extra], set()
    while todo:
        e = todo.pop()
        done.add(e)
        for r in project["optional-dependencies"][e]:
            req = Requirement(r)
            if req.name == "tb3nav":
                todo.extend(x for x in req.extras if x not in done)
            else:
                names.add(req.name)
    return names


def test_demo_extra_has_no_heavy_packages() -> None:
    demo = extra_requirements("demo")
    assert {"numpy", "onnxruntime", "eclipse-zenoh", "rosbags", "mcap", "numba", "matplotlib"} <= demo
    assert not demo & set(HEAVY), demo & set(HEAVY)
    assert "torch" in extra_requirements("dev")  # make test keeps everything
    make = (REPO / "Makefile").read_text()
    assert "install -e '.[demo]'" in make and "demo: setup-demo" in make


def test_demo_runs_with_torch_and_ros_blocked(tmp_path, heading_model) -> None:
    """A sitecustomize on PYTHONPATH blocks the heavy imports in the demo and in both children."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(
        "import sys\n"
        f"for name in {BLOCKED_MODULES!r}:\n"
        "    sys.modules[name] = None  # import name -> ImportError\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "demo"
    r = subprocess.run([sys.executable, "-m", "tb3nav", "demo", "--goals", "1", "--rate-factor", "8", "--model",
                        str(heading_model), "--out", str(out)], capture_output=True, text=True, timeout=300,
                       env=env, cwd=REPO)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1/1 goals reached" in r.stdout
    for log in ("runtime.log", "mock_robot.log"):
        assert "Error" not in (out / log).read_text()
