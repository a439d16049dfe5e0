"""ROS 2 launch file: the tb3nav policy node for a TurtleBot3 (Jazzy).

    ros2 launch tb3nav tb3nav.launch.py model:=/path/stage1.onnx      # after colcon build
    ros2 launch <site-packages>/tb3nav/runtime/launch/tb3nav.launch.py model:=...   # pip install
        [robot_model:=burger] [namespace:=tb3_0] [use_sim_time:=false] [goal:=1.0,0.5] \
        [params_file:=...] [tb3nav_executable:=tb3nav]

The node is started as the ``tb3nav run`` process (ExecuteProcess): the colcon-installed
executable ``<prefix>/lib/tb3nav/tb3nav`` when this file is the one installed in
``<prefix>/share/tb3nav/launch``, else ``tb3nav`` on PATH (pip install). Parameters come from ``config/<robot_model>.yaml`` beside this file
unless ``params_file`` is given; ``robot_model`` defaults to $TURTLEBOT3_MODEL (else burger).
``ros2 launch`` forwards SIGINT to the process, which publishes a zero command before exiting.
"""

from __future__ import annotations

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import EnvironmentVariable, LaunchConfiguration

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"  # runtime/config or share/tb3nav/config


def default_executable() -> str:
    """``<prefix>/lib/tb3nav/tb3nav`` of a colcon install of this file, else ``tb3nav`` (PATH)."""
    here = Path(__file__).resolve()
    if here.parent.name == "launch" and here.parents[1].name == "tb3nav" and here.parents[2].name == "share":
        exe = here.parents[3] / "lib" / "tb3nav" / "tb3nav"
        if exe.is_file():
            return str(exe)
    return "tb3nav"


def command(model: str, robot_model: str, namespace: str, use_sim_time: str, goal: str,
            params_file: str, executable: str = "tb3nav") -> list[str]:
    """The ``tb3nav run`` command line for these launch arguments."""
    params = params_file or str(CONFIG_DIR / f"{robot_model}.yaml")
    cmd = [executable, "run", "--transport", "ros", "--model", model]
    if goal:
        cmd += [f"--goal={goal}"]  # '=' form: a negative X is not taken for a flag
    cmd += ["--ros-args", "--params-file", params, "-p", f"use_sim_time:={use_sim_time}"]
    if namespace:
        cmd += ["-r", f"__ns:=/{namespace.strip('/')}"]
    return cmd


def _launch(context, *args, **kwargs):
    def get(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    cmd = command(get("model"), get("robot_model"), get("namespace"), get("use_sim_time"), get("goal"),
                  get("params_file"), get("tb3nav_executable") or default_executable())
    return [ExecuteProcess(cmd=cmd, output="screen", emulate_tty=True, sigterm_timeout="5")]


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("model", description="ONNX policy exported by tb3nav export"),
        DeclareLaunchArgument("robot_model", default_value=EnvironmentVariable("TURTLEBOT3_MODEL", default_value="burger"),
                              description="burger | waffle | waffle_pi (selects config/<model>.yaml)"),
        DeclareLaunchArgument("namespace", default_value="", description="robot namespace, e.g. tb3_0"),
        DeclareLaunchArgument("use_sim_time", default_value="false"),
        DeclareLaunchArgument("goal", default_value="", description="X,Y in the odom frame (optional)"),
        DeclareLaunchArgument("params_file", default_value="", description="override the parameters YAML"),
        DeclareLaunchArgument("tb3nav_executable", default_value="",
                              description="the tb3nav command (default: the colcon install's, else PATH)"),
        OpaqueFunction(function=_launch),
    ])
