<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tb3nav</name>
  <version>0.1.0</version>
  <description>Learned (Double DQN) local planner for TurtleBot3: the ONNX policy node (tb3nav run --transport ros) and its launch file.</description>
  <maintainer email="tb3nav@example.com">tb3nav maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- tb3nav run transport ros (the robot runtime) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>  <!-- Nav2 map files: the map_yaml parameter -->
  <!-- the launch files (Node actions, FindPackageShare) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- tb3nav mock-robot transport ros: /tf, /tf_static, /clock -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- Not in rosdep's keys, installed with pip into the workspace's virtual environment
       (docs/runtime.md, "colcon"): onnxruntime for the runtime; tb3nav[demo] (numba, gymnasium,
       matplotlib, eclipse-zenoh, rosbags, mcap) for the mock robot and the demo.
       demo.launch.py starts rviz2 when rviz:=true (a desktop install has it; the robot does not need it). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
