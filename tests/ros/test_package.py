"""ROS package conventions: package.xml (format 3, ament_python) and the colcon install layout."""

from __future__ import annotations

import ast
from pathlib import Path

from catkin_pkg.package import parse_package

REPO = Path(__file__).resolve().parents[2]


def test_package_xml_parses_with_catkin_pkg():
    pkg = parse_package(str(REPO / "package.xml"))
    pkg.validate()
    assert (pkg.name, pkg.package_format, pkg.get_build_type()) == ("tb3nav", 3, "ament_python")
    import tomllib

    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    assert pkg.version == project["version"]
    assert {"rclpy", "geometry_msgs", "nav_msgs", "sensor_msgs", "std_msgs"} <= {d.name for d in pkg.exec_depends}


def test_ament_python_install_layout():
    """setup.py installs the ament index marker, package.xml, launch and config under share/tb3nav;
    setup.cfg puts the executable in lib/tb3nav (where `ros2 run tb3nav tb3nav` looks)."""
    assert (REPO / "resource" / "tb3nav").is_file()
    tree = ast.parse((REPO / "setup.py").read_text())
    targets = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    assert {"share/ament_index/resource_index/packages", "share/tb3nav", "share/tb3nav/launch",
            "share/tb3nav/config"} <= targets
    assert list((REPO / "runtime" / "launch").glob("*.launch.py")) and list((REPO / "runtime" / "config").glob("*.yaml"))
    cfg = (REPO / "setup.cfg").read_text()
    assert "install_scripts=$base/lib/tb3nav" in cfg and "script_dir=$base/lib/tb3nav" in cfg
