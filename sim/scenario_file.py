"""Scenario files: one start pose and goal per line, YAML or CSV, checked against a world.

YAML: a list (or a ``scenarios:`` list) of ``{start: [x, y, yaw], goal: [x, y]}`` or the flat CSV
keys; CSV: a header with ``start_x,start_y,start_yaw,goal_x,goal_y`` (any order,
``obstacle_phase_s`` optional), ``#`` and blank lines skipped, ``start_yaw`` may be left out.
Units: m, rad, world (map = odom) frame. Every error is a :class:`ScenarioFileError` naming the
file and line (unknown key, non-finite value, a start or goal in or near an obstacle, outside)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from tb3nav.sim.scenarios import Scenario

FIELDS = ("start_x", "start_y", "start_yaw", "goal_x", "goal_y", "obstacle_phase_s")
REQUIRED = ("start_x", "start_y", "goal_x", "goal_y")
NESTED = ("start", "goal", "obstacle_phase_s")


class ScenarioFileError(ValueError):
    """A bad scenario file; the message names the file and the line."""


def _num(path: Path, line: int, key: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ScenarioFileError(f"{path}:{line}: {key}: expected a number, got {value!r}") from None
    if not math.isfinite(v):
        raise ScenarioFileError(f"{path}:{line}: {key}: must be finite, got {value!r}")
    return v


def _from_fields(path: Path, line: int, d: dict) -> Scenario:
    unknown = sorted(set(d) - set(FIELDS))
    if unknown:
        raise ScenarioFileError(f"{path}:{line}: unknown key(s) {unknown} (known: {list(FIELDS)})")
    missing = [k for k in REQUIRED if k not in d or d[k] in (None, "")]
    if missing:
        raise ScenarioFileError(f"{path}:{line}: missing key(s) {missing}")
    vals = {k: _num(path, line, k, d[k]) for k in FIELDS if k in d and d[k] not in (None, "")}
    return Scenario(vals["start_x"], vals["start_y"], vals.get("start_yaw", 0.0), vals["goal_x"], vals["goal_y"],
                    vals.get("obstacle_phase_s", 0.0))


def _from_yaml_entry(path: Path, line: int, d) -> Scenario:
    if not isinstance(d, dict):
        raise ScenarioFileError(f"{path}:{line}: expected a mapping, got {type(d).__name__}")
    if "start" in d or "goal" in d:
        unknown = sorted(set(d) - set(NESTED))
        if unknown:
            raise ScenarioFileError(f"{path}:{line}: unknown key(s) {unknown} (known: {list(NESTED)})")
        start, goal = d.get("start"), d.get("goal")
        if not (isinstance(start, (list, tuple)) and len(start) in (2, 3)):
            raise ScenarioFileError(f"{path}:{line}: start: expected [x, y, yaw], got {start!r}")
        if not (isinstance(goal, (list, tuple)) and len(goal) == 2):
            raise ScenarioFileError(f"{path}:{line}: goal: expected [x, y], got {goal!r}")
        flat = {"start_x": start[0], "start_y": start[1], "start_yaw": start[2] if len(start) == 3 else 0.0,
                "goal_x": goal[0], "goal_y": goal[1]}
        if "obstacle_phase_s" in d:
            flat["obstacle_phase_s"] = d["obstacle_phase_s"]
        return _from_fields(path, line, flat)
    return _from_fields(path, line, d)


def _read_yaml(path: Path, text: str) -> list[tuple[int, Scenario]]:
    import yaml

    try:
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        raise ScenarioFileError(f"{path}: not valid YAML ({exc})") from None
    if root is None:
        raise ScenarioFileError(f"{path}: no scenarios")
    seq = root
    if isinstance(root, yaml.MappingNode):
        keys = {k.value: v for k, v in root.value}
        unknown = sorted(set(keys) - {"scenarios"})
        if unknown:
            raise ScenarioFileError(f"{path}:{root.start_mark.line + 1}: unknown key(s) {unknown} (expected 'scenarios')")
        if "scenarios" not in keys:
            raise ScenarioFileError(f"{path}: missing key 'scenarios'")
        seq = keys["scenarios"]
    if not isinstance(seq, yaml.SequenceNode):
        raise ScenarioFileError(f"{path}:{seq.start_mark.line + 1}: expected a list of scenarios")
    out = []
    for node in seq.value:
        line = node.start_mark.line + 1
        try:
            value = yaml.safe_load(yaml.serialize(node))
        except yaml.YAMLError as exc:
            raise ScenarioFileError(f"{path}:{line}: {exc}") from None
        out.append((line, _from_yaml_entry(path, line, value)))
    return out


def _read_csv(path: Path, text: str) -> list[tuple[int, Scenario]]:
    rows = [(i + 1, ln) for i, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise ScenarioFileError(f"{path}: no header line")
    head_line, head = rows[0]
    header = [h.strip() for h in next(csv.reader([head]))]
    unknown = sorted(set(header) - set(FIELDS))
    if unknown:
        raise ScenarioFileError(f"{path}:{head_line}: unknown column(s) {unknown} (known: {list(FIELDS)})")
    out = []
    for line, text_line in rows[1:]:
        cells = [c.strip() for c in next(csv.reader([text_line]))]
        if len(cells) != len(header):
            raise ScenarioFileError(f"{path}:{line}: {len(cells)} values for {len(header)} columns")
        out.append((line, _from_fields(path, line, dict(zip(header, cells)))))
    return out


def read_scenario_file(path: str | Path, world=None, robot_radius_m: float = 0.105) -> list[Scenario]:
    """Scenarios of a YAML or CSV file (see the module docstring), checked against ``world``
    (a :class:`tb3nav.sim.worlds.World`) when given: starts at least ``robot_radius_m`` from
    every obstacle, goals inside the map and not inside an obstacle."""
    p = Path(path)
    if not p.is_file():
        raise ScenarioFileError(f"{p}: file not found")
    text = p.read_text()
    suffix = p.suffix.lower()
    if suffix in (".yaml", ".yml"):
        entries = _read_yaml(p, text)
    elif suffix == ".csv":
        entries = _read_csv(p, text)
    else:
        raise ScenarioFileError(f"{p}: unknown format {suffix!r} (use .yaml, .yml or .csv)")
    if not entries:
        raise ScenarioFileError(f"{p}: no scenarios")
    if world is not None:
        check_scenarios(p, entries, world, robot_radius_m)
    return [s for _, s in entries]


def check_scenarios(path: Path, entries: list[tuple[int, Scenario]], world, robot_radius_m: float) -> None:
    """ScenarioFileError for the first entry whose start or goal the world rules out."""
    import numpy as np

    from tb3nav.sim.freespace import WorldArrays

    arrays = WorldArrays(world)
    xmin, xmax, ymin, ymax = world.bounds
    grid = world.grid
    for line, s in entries:
        for name, (x, y) in (("start", (s.start_x, s.start_y)), ("goal", (s.goal_x, s.goal_y))):
            outside = not (xmin <= x <= xmax and ymin <= y <= ymax)
            if grid is not None and not outside:
                ox, oy, oyaw = grid.origin
                c, sn = math.cos(oyaw), math.sin(oyaw)
                col = math.floor((c * (x - ox) + sn * (y - oy)) / grid.resolution)
                row = math.floor((-sn * (x - ox) + c * (y - oy)) / grid.resolution)
                h, w = grid.state.shape
                outside = not (0 <= row < h and 0 <= col < w) or int(grid.state[row, col]) == 2
            if outside:
                raise ScenarioFileError(f"{path}:{line}: {name} ({x}, {y}) is outside the map {world.name} "
                                        f"(bounds x {xmin:.2f}..{xmax:.2f}, y {ymin:.2f}..{ymax:.2f}, or unknown cell)")
            clear = float(arrays.clearance(np.array([x]), np.array([y]), s.obstacle_phase_s,
                                           grid_max_r=robot_radius_m + 0.05)[0])
            need = robot_radius_m if name == "start" else 0.0
            if clear <= need:
                what = "inside an obstacle" if clear <= 0.0 else f"{clear:.3f} m from an obstacle (robot radius {robot_radius_m} m)"
                raise ScenarioFileError(f"{path}:{line}: {name} ({x}, {y}) is {what}")
