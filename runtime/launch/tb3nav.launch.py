"""ROS 2 launch file: the tb3nav policy node for a TurtleBot3 (Jazzy), as a launch_ros ``Node``.

    ros2 launch tb3nav tb3nav.launch.py model:=$HOME/tb3nav/model.onnx      # after colcon build
        [robot_model:=burger] [namespace:=tb3_0] [use_sim_time:=false] [params_file:=...]

Runs ``lib/tb3nav/tb3nav run MODEL --transport ros`` with ``share/tb3nav/config/<robot_model>.yaml``
(or ``params_file``) and ``use_sim_time``; ``robot_model`` defaults to $TURTLEBOT3_MODEL, else
burger. Goals come on ``goal_pose``; SIGINT makes the node publish a zero command and exit."""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    robot_model = LaunchConfiguration("robot_model")
    default_params = PathJoinSubstitution([FindPackageShare("tb3nav"), "config", [robot_model, ".yaml"]])
    return LaunchDescription([
        DeclareLaunchArgument("model", description="ONNX policy exported by tb3nav export (e.g. general.onnx)"),
        DeclareLaunchArgument("robot_model", default_value=EnvironmentVariable("TURTLEBOT3_MODEL", default_value="burger"),
                              description="burger | waffle | waffle_pi (selects config/<robot_model>.yaml)"),
        DeclareLaunchArgument("params_file", default_value=default_params, description="the parameters YAML"),
        DeclareLaunchArgument("namespace", default_value="", description="robot namespace, e.g. tb3_0"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="node clock = /clock"),
        Node(
            package="tb3nav", executable="tb3nav", name="tb3nav", namespace=LaunchConfiguration("namespace"),
            arguments=["run", LaunchConfiguration("model"), "--transport", "ros"],
            parameters=[LaunchConfiguration("params_file"), {"use_sim_time": LaunchConfiguration("use_sim_time")}],
            output="screen", emulate_tty=True, sigterm_timeout="5",
        ),
    ])
