"""ROS 2 launch file: ``tb3nav mock-robot`` as a launch_ros ``Node`` (a simulated TurtleBot3 on DDS).

    ros2 launch tb3nav mock_robot.launch.py [stage:=2] [robot_model:=burger] [rate_factor:=1.0] \\
        [lidar:=lds01] [namespace:=tb3_0]

Publishes what a TurtleBot3 bringup publishes (scan, odom, /tf, /tf_static, /clock) and obeys
``cmd_vel`` (TwistStamped); see ``tb3nav mock-robot --help``. Its stamps are sim time: run the
planner with ``use_sim_time:=true`` (as ``demo.launch.py`` does).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    arg = LaunchConfiguration
    return LaunchDescription([
        DeclareLaunchArgument("stage", default_value="1", description="ROBOTIS stage world 1-4"),
        DeclareLaunchArgument("robot_model", default_value=EnvironmentVariable("TURTLEBOT3_MODEL", default_value="burger"),
                              description="burger | waffle | waffle_pi"),
        DeclareLaunchArgument("rate_factor", default_value="1.0", description="sim seconds per wall second"),
        DeclareLaunchArgument("lidar", default_value="lds01", description="lds01 | lds02"),
        DeclareLaunchArgument("namespace", default_value="", description="robot namespace, e.g. tb3_0"),
        Node(
            package="tb3nav", executable="tb3nav", name="tb3_mock_robot", namespace=arg("namespace"),
            arguments=["mock-robot", "--transport", "ros", "--stage", arg("stage"), "--robot-model", arg("robot_model"),
                       "--rate-factor", arg("rate_factor"), "--lidar", arg("lidar")],
            output="screen", emulate_tty=True,
        ),
    ])
