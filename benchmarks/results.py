"""Benchmark results as JSON files in the repository: ``benchmarks/results/NAME.json``.

The one source of the measured numbers: ``tb3nav bench NAME --update-results`` writes its file
here (by default a run goes to ``out/bench/NAME.json``, ``--json PATH`` elsewhere, ``--json -``
nowhere), with a ``provenance`` entry (command, UTC time, git
revision, CPUs, load average); the README and docs tables are generated from these files by
:mod:`tb3nav.benchmarks.docs_numbers` and a test checks that they agree.

Standard library only (``tb3nav bench`` imports the benchmark modules to build its parsers).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import shlex
import sys
from pathlib import Path
from typing import Any

from tb3nav.provenance import atomic_write_text, git_revision

RESULTS_DIR = Path(__file__).resolve().parent / "results"


def default_path(name: str) -> Path:
    """``benchmarks/results/<name>.json`` of the source tree."""
    return RESULTS_DIR / f"{name}.json"


SCRATCH_DIR = Path("out") / "bench"  # relative to the working directory


def scratch_path(name: str) -> Path:
    """``out/bench/<name>.json``: where a run goes unless ``--update-results`` is given."""
    return SCRATCH_DIR / f"{name}.json"


def add_json_argument(parser: argparse.ArgumentParser, name: str) -> None:
    """``--json PATH`` (default ``out/bench/<name>.json``; ``-``: not written) and
    ``--update-results`` (= ``--json benchmarks/results/<name>.json``, the tracked file the docs
    are generated from). Either option overrides the other; the last one given wins."""
    parser.add_argument("--json", type=str, default=str(scratch_path(name)), metavar="PATH",
                        help=f"write the results to this JSON file (default: {scratch_path(name)}; '-' = do not write)")
    parser.add_argument("--update-results", dest="json", action="store_const", const=str(default_path(name)),
                        help=f"write benchmarks/results/{name}.json instead, the tracked file the docs are "
                             f"generated from (then run tb3nav bench docs)")


def machine() -> dict[str, Any]:
    """Where a benchmark ran: CPUs, 1-minute load average, platform and Python."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {"cpus": os.cpu_count(), "load_average_1min": None if load is None else round(load, 2),
            "platform": platform.platform(), "python": platform.python_version()}


def save(name: str, results: dict[str, Any], path: str | os.PathLike | None) -> Path | None:
    """Write ``results`` plus a ``provenance`` entry to ``path`` atomically (None or '-': skip).

    Returns the path written, or None.
    """
    if path is None or str(path) == "-":
        return None
    out = dict(results)
    out["provenance"] = {
        "benchmark": name,
        "command": "tb3nav bench " + name + "".join(" " + shlex.quote(a) for a in _bench_argv(name)),
        "measured_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "git_revision": git_revision(),
        "machine": machine(),
    }
    path = Path(path)
    atomic_write_text(path, json.dumps(out, indent=2, sort_keys=True, default=str) + "\n")
    print(f"  wrote {path}")
    return path


def load(name: str, folder: str | os.PathLike | None = None) -> dict[str, Any]:
    """The results of benchmark ``name`` (``benchmarks/results/<name>.json`` by default)."""
    path = Path(folder) / f"{name}.json" if folder is not None else default_path(name)
    if not path.is_file():
        raise FileNotFoundError(f"benchmark results {path}: missing; run `tb3nav bench {name}`")
    return json.loads(path.read_text())


def _bench_argv(name: str) -> list[str]:
    """The benchmark's own arguments: after ``bench NAME`` in ``sys.argv`` (none for ``bench
    all``), else everything after the script name (``python -m ...``)."""
    argv = sys.argv[1:]
    if "bench" in argv:
        rest = argv[argv.index("bench") + 1:]
        return rest[1:] if rest[:1] == [name] else []
    return argv
