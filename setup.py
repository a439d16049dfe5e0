"""ament_python entry for colcon (the metadata lives in pyproject.toml).

`colcon build` in a ROS 2 workspace runs this; it adds the ament index marker, package.xml,
the launch files, the parameter files, the RViz config and the general model under
share/tb3nav, so `ros2 launch tb3nav tb3nav.launch.py` (mock_robot / demo.launch.py) and
`ros2 run tb3nav tb3nav` find them. `pip install .` runs it too (the
same files land under <prefix>/share/tb3nav, harmless).
"""

from glob import glob

from setuptools import setup

setup(
    license="Apache-2.0",
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/tb3nav"]),
        ("share/tb3nav", ["package.xml"]),
        ("share/tb3nav/launch", glob("runtime/launch/*.launch.py")),
        ("share/tb3nav/config", glob("runtime/config/*.yaml") + glob("runtime/config/*.xml")
         + glob("runtime/config/*.rviz")),
        ("share/tb3nav/models", glob("models/general.onnx")),  # demo.launch.py's default model
    ],
)
