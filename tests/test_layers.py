"""The layer rules of docs/architecture.md, enforced by import-linter (``[tool.importlinter]``).

The editable install maps ``tb3nav.runtime`` etc. onto top-level folders (setuptools
package-dir), which grimp cannot follow; so the sources are copied into a temporary tree laid
out as the installed package (``tb3nav/runtime/...``) and ``lint-imports`` runs on that.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the TOML reader pip vendors
    from pip._vendor import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]


def _stage(dest: Path) -> Path:
    """Copy every package's .py files to ``dest/tb3nav/...`` as pyproject's package-dir says."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())
    for pkg, src in cfg["tool"]["setuptools"]["package-dir"].items():
        shutil.copytree(REPO / src, dest.joinpath(*pkg.split(".")), dirs_exist_ok=True,
                        ignore=lambda d, names: [n for n in names if not (n.endswith(".py") or (Path(d) / n).is_dir())
                                                 or n == "__pycache__"])
    return dest


def test_import_linter_contracts_hold(tmp_path: Path) -> None:
    root = _stage(tmp_path / "src")
    assert (root / "tb3nav" / "runtime" / "controller.py").is_file()
    assert (root / "tb3nav" / "core" / "contract.py").is_file()
    lint = Path(sys.executable).with_name("lint-imports")
    env = dict(os.environ, PYTHONPATH=str(root))
    proc = subprocess.run([str(lint), "--config", str(REPO / "pyproject.toml"), "--no-cache", "--no-logo"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "5 kept, 0 broken" in out, out


def test_module_names_are_unique_in_the_tree() -> None:
    """One concept, one home: no two modules of the distribution share a file name (``__init__``
    and ``__main__`` aside), so a name in a traceback or a doc points at one file."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text())
    seen: dict[str, list[str]] = {}
    for src in set(cfg["tool"]["setuptools"]["package-dir"].values()):
        for f in (REPO / src).rglob("*.py"):
            if f.name not in ("__init__.py", "__main__.py") and "__pycache__" not in f.parts:
                seen.setdefault(f.name, []).append(str(f.relative_to(REPO)))
    assert {n: p for n, p in seen.items() if len(p) > 1} == {}


# The folders of the tree's packages (the docstring and private-name rules hold in every one).
PACKAGE_DIRS = ("core", "runtime", "training", "export", "tb3nav", "sim", "bridge", "benchmarks")


def test_docstrings_are_at_most_ten_lines() -> None:
    """Docstrings say what and in which units and frames, in at most 10 lines; the reasoning lives
    in docs/ (each doc's "Module notes", docs/architecture.md, docs/runtime.md)."""
    import ast

    long = []
    for f in sorted(f for d in PACKAGE_DIRS for f in (REPO / d).rglob("*.py")):
        tree = ast.parse(f.read_text())
        for node in [tree, *(n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef)))]:
            doc = ast.get_docstring(node, clean=False)
            if doc and doc.count("\n") + 1 > 10:
                long.append(f"{f.relative_to(REPO)}:{getattr(node, 'name', '<module>')}")
    assert long == []


def test_private_names_stay_in_their_module() -> None:
    """No module reads another module's ``_private`` names: an ``obj._x`` attribute access is
    allowed only where the same module defines ``_x`` (a def, a class or an assigned name)."""
    import ast

    allowed = {"_replace", "_asdict", "_fields", "_exit", "_getframe"}  # the standard library's public API
    leaks = []
    for f in sorted(f for d in PACKAGE_DIRS for f in (REPO / d).rglob("*.py")):
        tree = ast.parse(f.read_text())
        defined = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
        defined |= {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute) and isinstance(n.ctx, ast.Store)}
        defined |= {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
        for n in ast.walk(tree):
            if (isinstance(n, ast.Attribute) and n.attr.startswith("_") and not n.attr.startswith("__")
                    and n.attr not in defined and n.attr not in allowed):
                leaks.append(f"{f.relative_to(REPO)}:{n.lineno}: .{n.attr}")
    assert leaks == []


def test_every_module_is_named_in_the_architecture_table() -> None:
    """docs/architecture.md's package table is drawn from the tree: each package's row names every
    module of its folder (`` `stem` ``, or `` `sub/*` `` for a subfolder)."""
    import re

    doc = (REPO / "docs" / "architecture.md").read_text()
    table = doc[doc.index("## Packages and their imports"):doc.index("## The robot loop")]
    rows = {m.group(1): line for line in table.splitlines() if (m := re.match(r"\| `tb3nav\.(\w+)`", line))}
    missing = []
    for pkg in ("core", "runtime", "sim", "training", "export", "bridge"):
        for f in sorted((REPO / pkg).rglob("*.py")):
            if f.name != "__init__.py" and f"`{f.stem}`" not in rows[pkg] and f"`{f.parent.name}/*`" not in rows[pkg]:
                missing.append(str(f.relative_to(REPO)))
    assert missing == []
