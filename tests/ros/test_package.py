"""ROS package conventions: package.xml (format 3, ament_python) and the colcon install layout."""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from catkin_pkg.package import parse_package

REPO = Path(__file__).resolve().parents[2]


def test_package_xml_parses_with_catkin_pkg():
    pkg = parse_package(str(REPO / "package.xml"))
    pkg.validate()
    assert (pkg.name, pkg.package_format, pkg.get_build_type()) == ("tb3nav", 3, "ament_python")
    version = re.search(r'^version = "([^"]+)"', (REPO / "pyproject.toml").read_text(), re.M).group(1)
    assert pkg.version == version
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


def _source_tree(dest: Path) -> None:
    """The repository's tracked and new (not ignored) files, as a fresh clone would have them."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, capture_output=True,
                           text=True, check=True).stdout.split()
    for rel in files:
        src = REPO / rel
        if src.is_file() and not rel.startswith(("models/", "docs/img/")):  # weights/images: not needed
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


def test_colcon_build_installs_node_launch_and_config(tmp_path):
    """`colcon build` (colcon-core + colcon-ros) in a temporary workspace: the ament index marker,
    the executable in lib/tb3nav, the launch file and parameters in share/tb3nav, found through
    ament_index_python the way `ros2 run` / `ros2 launch` look them up."""
    ws = tmp_path / "ws"
    _source_tree(ws / "src" / "tb3nav")
    colcon = Path(sys.executable).with_name("colcon")
    r = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=ws, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    prefix = ws / "install" / "tb3nav"
    assert (prefix / "lib" / "tb3nav" / "tb3nav").is_file()
    share = prefix / "share" / "tb3nav"
    assert (share / "package.xml").is_file() and (share / "launch" / "tb3nav.launch.py").is_file()
    assert {p.name for p in (share / "config").glob("*.yaml")} == {"burger.yaml", "waffle.yaml", "waffle_pi.yaml"}
    code = ("from ament_index_python.packages import get_package_prefix, get_package_share_directory\n"
            "print(get_package_prefix('tb3nav')); print(get_package_share_directory('tb3nav'))\n")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.split() == [str(prefix), str(share)]
    # the installed launch files start the installed executable (Node(package="tb3nav",
    # executable="tb3nav") resolves to lib/tb3nav/tb3nav) with the installed config and model
    demo = (share / "launch" / "demo.launch.py").read_text()  # includes the other two from share/tb3nav/launch
    assert '"mock_robot.launch.py"' in demo and '"tb3nav.launch.py"' in demo
    for name in ("tb3nav.launch.py", "mock_robot.launch.py"):
        tree = ast.parse((share / "launch" / name).read_text())
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "Node"]
        kw = {k.arg: getattr(k.value, "value", None) for k in calls[0].keywords}
        assert (kw["package"], kw["executable"]) == ("tb3nav", "tb3nav"), name
    assert (share / "config" / "tb3nav.rviz").is_file()
