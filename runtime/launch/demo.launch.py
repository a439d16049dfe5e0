"""ROS 2 launch file: the demo on DDS: mock robot + tb3nav planner on sim time, and RViz.

    ros2 launch tb3nav demo.launch.py [model:=...] [stage:=1] [robot_model:=burger] [rviz:=true]

Includes ``mock_robot.launch.py`` and ``tb3nav.launch.py`` (with ``use_sim_time:=true``: the
mock robot stamps in sim time) and starts RViz with ``config/tb3nav.rviz`` (scan, odom, tf,
plan). Send goals with RViz's "2D Goal Pose" (frame odom). ``tb3nav demo --transport ros``
does the same without RViz and sends seeded goals itself. ``model`` defaults to the
``general.onnx`` installed beside the parameters (share/tb3nav/models).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.conditions import IfCondition
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    share = FindPackageShare("tb3nav")
    arg = LaunchConfiguration

    def include(name: str, **arguments) -> IncludeLaunchDescription:
        source = PythonLaunchDescriptionSource(PathJoinSubstitution([share, "launch", name]))
        return IncludeLaunchDescription(source, launch_arguments=list(arguments.items()))

    return LaunchDescription([
        DeclareLaunchArgument("model", default_value=PathJoinSubstitution([share, "models", "general.onnx"]),
                              description="ONNX policy (default: the shipped general model)"),
        DeclareLaunchArgument("stage", default_value="1", description="ROBOTIS stage world 1-4"),
        DeclareLaunchArgument("robot_model", default_value=EnvironmentVariable("TURTLEBOT3_MODEL", default_value="burger"),
                              description="burger | waffle | waffle_pi"),
        DeclareLaunchArgument("rviz", default_value="true", description="start RViz with config/tb3nav.rviz"),
        include("mock_robot.launch.py", stage=arg("stage"), robot_model=arg("robot_model")),
        include("tb3nav.launch.py", model=arg("model"), robot_model=arg("robot_model"), use_sim_time="true"),
        Node(package="rviz2", executable="rviz2", name="rviz2", condition=IfCondition(arg("rviz")),
             arguments=["-d", PathJoinSubstitution([share, "config", "tb3nav.rviz"])],
             parameters=[{"use_sim_time": True}], output="screen"),
    ])
