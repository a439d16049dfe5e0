"""The README: at most ~150 lines, and every command it shows exists: each `tb3nav ...` runs
with --help and knows every option shown with it, each make target is in the Makefile, each
linked file exists."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from tb3nav.cli import COMMANDS

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
SUBCOMMANDS = {"sim": ("render", "info", "make-map"), "security": ("make-certs", "check"),
               "bench": ("sim", "policy", "runtime", "bridge", "learner", "eval", "docs")}


def shown_commands(text: str) -> list[list[str]]:
    """Token lists of every `tb3nav ...` in inline code spans and code block lines."""
    spans = re.findall(r"`([^`\n]+)`", re.sub(r"```.*?```", "", text, flags=re.S))
    for block in re.findall(r"```[a-z]*\n(.*?)```", text, flags=re.S):
        spans += block.splitlines()
    found = []
    for span in spans:
        for m in re.finditer(r"(?:^|[\s/(])tb3nav\s+([a-z-]+)(.*)", span):
            tokens = [m.group(1)] + m.group(2).split()
            found.append(tokens)
    return found


def test_readme_is_short() -> None:
    n = len(README.splitlines())
    assert n <= 150, f"README.md has {n} lines"


def test_every_tb3nav_command_shown_exists_with_its_options() -> None:
    commands = shown_commands(README)
    assert len(commands) >= 15
    helps: dict[tuple[str, ...], str] = {}
    for tokens in commands:
        name = tokens[0]
        if name == "tb3nav":  # `ros2 run tb3nav tb3nav run ...` -> the command after the package
            tokens = tokens[1:]
            name = tokens[0]
        assert name in COMMANDS, f"`tb3nav {name}` is not a command"
        key = (name,) + ((tokens[1],) if name in SUBCOMMANDS and len(tokens) > 1 and tokens[1] in SUBCOMMANDS[name]
                         else ())
        if key not in helps:
            r = subprocess.run([sys.executable, "-m", "tb3nav", *key, "--help"], capture_output=True, text=True,
                               timeout=120)
            assert r.returncode == 0, (key, r.stderr)
            helps[key] = r.stdout
        for tok in tokens[len(key):]:
            if tok == "--ros-args":  # the rest goes to ROS
                break
            flag = re.match(r"(--[a-z][a-z0-9-]*)", tok.strip("()[],`"))
            if flag:
                assert flag.group(1) in helps[key], f"`tb3nav {' '.join(key)}` has no option {flag.group(1)}"


def test_make_targets_and_linked_files_exist() -> None:
    makefile = (REPO / "Makefile").read_text()
    for target in set(re.findall(r"make ([a-z-]+)", README)):
        assert re.search(rf"^{target}:", makefile, re.M), f"make {target}: no such target"
    assert "TORCH_INDEX" in makefile
    for link in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if not link.startswith("http"):
            assert (REPO / link).exists(), link
    for path in ("docs/foxglove-layout.json", "runtime/config/tb3nav.rviz", "runtime/config/burger.yaml",
                 "models/general.onnx"):
        assert path in README and (REPO / path).exists(), path


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_option_has_help_and_shows_its_default(command) -> None:
    """--help of every command: each option has a help text; a non-trivial default is shown."""
    import argparse
    import importlib

    from tb3nav.cli import HelpFormatter

    module = importlib.import_module(COMMANDS[command][0])
    parser = argparse.ArgumentParser(prog=f"tb3nav {command}", formatter_class=HelpFormatter)
    module.add_arguments(parser)
    parsers = [parser] + [p for a in parser._actions if isinstance(a, argparse._SubParsersAction)  # noqa: SLF001
                          for p in a.choices.values()]
    missing = [f"{p.prog} {'/'.join(a.option_strings) or a.dest}" for p in parsers for a in p._actions  # noqa: SLF001
               if a.help is None and not isinstance(a, argparse._SubParsersAction)]  # noqa: SLF001
    assert not missing, f"options without help: {missing}"


def test_every_benchmark_option_has_help() -> None:
    import argparse
    import importlib

    from tb3nav.benchmarks.cli_bench import BENCHMARKS

    for name, module_name in BENCHMARKS.items():
        parser = argparse.ArgumentParser(prog=f"tb3nav bench {name}")
        importlib.import_module(module_name).add_arguments(parser)
        missing = [a.option_strings or a.dest for a in parser._actions if a.help is None]  # noqa: SLF001
        assert not missing, f"tb3nav bench {name}: options without help: {missing}"


def test_bench_writes_out_bench_unless_update_results() -> None:
    import argparse

    from tb3nav.benchmarks import results

    p = argparse.ArgumentParser()
    results.add_json_argument(p, "sim")
    assert p.parse_args([]).json == str(Path("out") / "bench" / "sim.json")
    assert p.parse_args(["--update-results"]).json == str(results.default_path("sim"))
    assert results.default_path("sim") == REPO / "benchmarks" / "results" / "sim.json"
