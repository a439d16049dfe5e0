"""The installed package, not the editable one: every source package is in pyproject's list.

The editable install (the venv here) maps whole directories, so a subpackage missing from
``[tool.setuptools] packages`` still imports here but is absent from a wheel or ``pip install .``
(the robot image, colcon): docker/check-arm64.sh found ``tb3nav.runtime.rules`` missing that way.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_every_source_package_is_listed_for_setuptools() -> None:
    tool = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(tool["packages"])
    found = set()
    for name, folder in tool["package-dir"].items():
        for init in (REPO / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(REPO / folder)
            found.add(".".join([name, *rel.parts]))
    assert found, "no packages found under package-dir"
    assert found <= listed, f"packages missing from [tool.setuptools] packages: {sorted(found - listed)}"
