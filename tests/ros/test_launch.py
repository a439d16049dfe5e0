"""The launch files (runtime/launch/*.launch.py) as `ros2 launch` would load them.

The ROS `launch` / `launch_ros` packages have no wheel on the package index, so each file is
imported with recording stand-ins for them; ``generate_launch_description()`` then gives the
actions, and each ``Node`` is checked: the tb3nav executable, its arguments parsed by the real
``tb3nav`` parser of that command (with the ``--ros-args`` that ``Node`` appends), parameter
files and included launch files that exist, launch arguments that the included file declares.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import sys
import types
from pathlib import Path
from typing import Any

import pytest

from tb3nav.cli import COMMANDS

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / "runtime" / "launch"
SHARE = {"config": REPO / "runtime" / "config", "launch": LAUNCH, "models": REPO / "models"}


class Recorded:
    """A stand-in for any launch class: keeps its arguments."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


def _stub_class(name: str) -> type:
    return type(name, (Recorded,), {})


STUBS = {
    "launch": ["LaunchDescription"],
    "launch_ros": [],
    "launch.actions": ["DeclareLaunchArgument", "IncludeLaunchDescription"],
    "launch.conditions": ["IfCondition"],
    "launch.launch_description_sources": ["PythonLaunchDescriptionSource"],
    "launch.substitutions": ["EnvironmentVariable", "LaunchConfiguration", "PathJoinSubstitution"],
    "launch_ros.actions": ["Node"],
    "launch_ros.substitutions": ["FindPackageShare"],
}


def load(name: str, monkeypatch) -> tuple[list[Any], dict[str, type]]:
    """The actions of ``runtime/launch/<name>`` and the stand-in classes they were built from."""
    classes: dict[str, type] = {}
    for mod_name, names in STUBS.items():
        mod = types.ModuleType(mod_name)
        for n in names:
            classes[n] = _stub_class(n)
            setattr(mod, n, classes[n])
        monkeypatch.setitem(sys.modules, mod_name, mod)
    for parent in ("launch", "launch_ros"):
        sys.modules[parent].__path__ = []  # a package, so its submodules import
    spec = importlib.util.spec_from_file_location(name.replace(".", "_"), LAUNCH / name)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ld = mod.generate_launch_description()
    assert type(ld).__name__ == "LaunchDescription"
    return list(ld.args[0]), classes


def declared(actions: list[Any]) -> dict[str, Any]:
    """name -> default of each DeclareLaunchArgument (None: required)."""
    return {a.args[0]: a.kwargs.get("default_value") for a in actions if type(a).__name__ == "DeclareLaunchArgument"}


def resolve(value: Any, config: dict[str, str]) -> str:
    """A substitution as a string: LaunchConfiguration from ``config``, FindPackageShare = the
    source tree's share layout (config, launch, models)."""
    kind = type(value).__name__
    if isinstance(value, str):
        return value
    if isinstance(value, list):
        return "".join(resolve(v, config) for v in value)
    if kind == "LaunchConfiguration":
        return config[value.args[0]]
    if kind == "EnvironmentVariable":
        return value.kwargs.get("default_value", "")
    if kind == "FindPackageShare":
        assert value.args == ("tb3nav",)
        return "<share>"
    if kind == "PathJoinSubstitution":
        parts = [resolve(p, config) for p in value.args[0]]
        assert parts[0] == "<share>" and parts[1] in SHARE, parts
        return str(SHARE[parts[1]].joinpath(*parts[2:]))
    raise AssertionError(f"unexpected substitution {kind}")


def launch_config(actions: list[Any], given: dict[str, str]) -> dict[str, str]:
    """Every declared argument's value: ``given``, else its default resolved."""
    config: dict[str, str] = {}
    for name, default in declared(actions).items():
        if name in given:
            config[name] = given[name]
        else:
            assert default is not None, f"launch argument {name} has no default and was not given"
            config[name] = resolve(default, config)
    return config


def tb3nav_parser(command: str) -> argparse.ArgumentParser:
    """The real parser of ``tb3nav <command>`` (as tb3nav.cli builds it)."""
    module = importlib.import_module(COMMANDS[command][0])
    parser = argparse.ArgumentParser(prog=f"tb3nav {command}", exit_on_error=False)
    module.add_arguments(parser)
    return parser


def nodes(actions: list[Any]) -> list[Any]:
    return [a for a in actions if type(a).__name__ == "Node"]


def check_tb3nav_node(node: Any, config: dict[str, str]) -> argparse.Namespace:
    """Node(package=tb3nav, executable=tb3nav): its arguments, plus what launch_ros appends
    (--ros-args with the node name, namespace and parameter files), parse as tb3nav's command."""
    kw = node.kwargs
    assert (kw["package"], kw["executable"]) == ("tb3nav", "tb3nav")
    argv = [resolve(a, config) for a in kw["arguments"]]
    ros = ["--ros-args", "-r", f"__node:={kw['name']}", "-r", "__ns:=/tb3_0"]
    for p in kw.get("parameters", []):
        if not isinstance(p, dict):
            path = Path(resolve(p, config))
            assert path.is_file(), path
            ros += ["--params-file", str(path)]
    args = tb3nav_parser(argv[0]).parse_args(argv[1:] + ros)
    assert args.ros_args[:2] == ["-r", f"__node:={kw['name']}"]
    return args


@pytest.mark.parametrize("robot_model", ["burger", "waffle", "waffle_pi"])
def test_runtime_launch_is_a_node_with_the_params_yaml(monkeypatch, robot_model) -> None:
    actions, _ = load("tb3nav.launch.py", monkeypatch)
    assert declared(actions)["model"] is None  # required: which policy to run
    config = launch_config(actions, {"model": "/home/ubuntu/tb3nav/model.onnx", "robot_model": robot_model})
    (node,) = nodes(actions)
    args = check_tb3nav_node(node, config)
    assert args.transport == "ros" and args.model == "/home/ubuntu/tb3nav/model.onnx"
    params = args.ros_args[args.ros_args.index("--params-file") + 1]
    assert Path(params) == REPO / "runtime" / "config" / f"{robot_model}.yaml"
    sim_time = [p for p in node.kwargs["parameters"] if isinstance(p, dict)]
    assert resolve(sim_time[0]["use_sim_time"], config) == "false"
    assert type(node.kwargs["namespace"]).__name__ == "LaunchConfiguration"


def test_mock_robot_launch_is_a_node(monkeypatch) -> None:
    actions, _ = load("mock_robot.launch.py", monkeypatch)
    config = launch_config(actions, {"stage": "2"})
    (node,) = nodes(actions)
    args = check_tb3nav_node(node, config)
    assert args.transport == "ros" and args.stage == 2 and args.robot_model == "burger"


def test_demo_launch_includes_both_and_rviz(monkeypatch) -> None:
    actions, _ = load("demo.launch.py", monkeypatch)
    config = launch_config(actions, {})
    assert config["model"] == str(REPO / "models" / "general.onnx")
    includes = [a for a in actions if type(a).__name__ == "IncludeLaunchDescription"]
    included = {}
    for inc in includes:
        path = Path(resolve(inc.args[0].args[0], config))
        assert path.is_file(), path
        inner, _ = load(path.name, monkeypatch)
        given = {k: resolve(v, config) for k, v in inc.kwargs["launch_arguments"]}
        assert set(given) <= set(declared(inner)), (path.name, set(given) - set(declared(inner)))
        included[path.name] = (inner, launch_config(inner, given))
    assert set(included) == {"mock_robot.launch.py", "tb3nav.launch.py"}
    inner, inner_config = included["tb3nav.launch.py"]
    assert inner_config["use_sim_time"] == "true"  # the mock robot stamps in sim time
    assert check_tb3nav_node(nodes(inner)[0], inner_config).model == config["model"]
    (rviz,) = nodes(actions)
    assert rviz.kwargs["executable"] == "rviz2" and type(rviz.kwargs["condition"]).__name__ == "IfCondition"
    rviz_args = [resolve(a, config) for a in rviz.kwargs["arguments"]]
    assert rviz_args[0] == "-d" and Path(rviz_args[1]).is_file()


def test_rviz_config_and_foxglove_layout() -> None:
    import json

    import yaml

    rviz = yaml.safe_load((REPO / "runtime" / "config" / "tb3nav.rviz").read_text())
    vm = rviz["Visualization Manager"]
    assert vm["Global Options"]["Fixed Frame"] == "odom"
    topics = {d["Class"].rsplit("/", 1)[1]: d.get("Topic", {}).get("Value") for d in vm["Displays"]}
    assert topics["LaserScan"] == "/scan" and topics["Odometry"] == "/odom" and "TF" in topics
    assert topics["Path"] == "/plan" and topics["Pose"] == "/goal_pose"
    goal_tool = [t for t in vm["Tools"] if t["Class"].endswith("SetGoal")][0]
    assert goal_tool["Topic"]["Value"] == "/goal_pose"
    layout = json.loads((REPO / "docs" / "foxglove-layout.json").read_text())
    three_d = layout["configById"]["3D!tb3nav"]
    assert three_d["followTf"] == "odom" and {"/scan", "/odom", "/plan", "/goal_pose"} <= set(three_d["topics"])
    panels = set(layout["configById"])

    def leaves(node):
        return {node} if isinstance(node, str) else leaves(node["first"]) | leaves(node["second"])

    assert leaves(layout["layout"]) == panels
