"""Scenario files (YAML and CSV): parsing, and errors that name the line."""

from __future__ import annotations

import pytest

from tb3nav.sim.nav2map import OFFICE_MAP, load_nav2_map
from tb3nav.sim.scenario_file import ScenarioFileError, read_scenario_file
from tb3nav.sim.scenarios import Scenario


@pytest.fixture(scope="module")
def office():
    return load_nav2_map(OFFICE_MAP)


def test_yaml_nested_and_flat_entries(tmp_path, office) -> None:
    f = tmp_path / "s.yaml"
    f.write_text("scenarios:\n  - {start: [1.0, 1.0, 0.5], goal: [14.5, 8.5]}\n"
                 "  - {start_x: 2.0, start_y: 9.0, goal_x: 6.0, goal_y: 5.0}\n")
    assert read_scenario_file(f, office) == [Scenario(1.0, 1.0, 0.5, 14.5, 8.5), Scenario(2.0, 9.0, 0.0, 6.0, 5.0)]
    g = tmp_path / "list.yml"
    g.write_text("- {start: [1.0, 1.0], goal: [3.0, 1.0]}\n")
    assert read_scenario_file(g) == [Scenario(1.0, 1.0, 0.0, 3.0, 1.0)]


def test_csv(tmp_path, office) -> None:
    f = tmp_path / "s.csv"
    f.write_text("# comment\ngoal_x,goal_y,start_x,start_y,start_yaw\n14.5,8.5,1,1,0.25\n\n6,5,2,9,0\n")
    assert read_scenario_file(f, office) == [Scenario(1.0, 1.0, 0.25, 14.5, 8.5), Scenario(2.0, 9.0, 0.0, 6.0, 5.0)]


@pytest.mark.parametrize("name,text,match", [
    ("a.yaml", "scenarios:\n  - {start: [1, 1, 0], goal: [3, 1]}\n  - {start: [1, 1, 0], goal: [3, 1], speed: 2}\n",
     r"a.yaml:3: unknown key\(s\) \['speed'\]"),
    ("b.yaml", "scenarios:\n  - {start: [1, 1, 0], goal: [3, 1]}\n  - {start: [2.0, 1.6, 0], goal: [3, 1]}\n",
     r"b.yaml:3: start \(2.0, 1.6\) is inside an obstacle"),
    ("c.yaml", "scenarios:\n  - {start: [1, 1, 0], goal: [30, 1]}\n", r"c.yaml:2: goal \(30.0, 1.0\) is outside the map"),
    ("d.yaml", "scenarios:\n  - {start: [1, 1, 0], goal: [3, x]}\n", r"d.yaml:2: goal_y: expected a number"),
    ("e.yaml", "runs:\n  - {start: [1, 1, 0], goal: [3, 1]}\n", r"e.yaml:1: unknown key\(s\) \['runs'\]"),
    ("f.csv", "start_x,start_y,goal_x,goal_y\n1,1,3,1\n1,1,3\n", r"f.csv:3: 3 values for 4 columns"),
    ("g.csv", "start_x,start_y,goal_x,goal_y,colour\n1,1,3,1,red\n", r"g.csv:1: unknown column\(s\) \['colour'\]"),
    ("h.csv", "start_x,start_y,goal_x,goal_y\n1,1,3,1\n0.08,1.0,3,1\n",
     r"h.csv:3: start \(0.08, 1.0\) is 0.0.. m from an obstacle"),
    ("i.csv", "start_x,start_y,goal_x\n1,1,3\n", r"i.csv:2: missing key\(s\) \['goal_y'\]"),
    ("j.txt", "", r"unknown format"),
])
def test_errors_name_the_line(tmp_path, office, name, text, match) -> None:
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(ScenarioFileError, match=match):
        read_scenario_file(f, office)


def test_shipped_office_scenarios_are_valid(office) -> None:
    from pathlib import Path

    s = read_scenario_file(Path(OFFICE_MAP).with_name("office_scenarios.yaml"), office)
    assert len(s) == 50
    assert min(((x.goal_x - x.start_x) ** 2 + (x.goal_y - x.start_y) ** 2) ** 0.5 for x in s) >= 5.0


def test_shipped_office_map_is_the_generated_one(tmp_path) -> None:
    """sim/maps/office.{yaml,pgm} equal a fresh `tb3nav sim make-map --kind office`; every
    free region of it is one connected area for the planner (all doorways passable)."""
    from tb3nav.runtime.global_planner import GridPlanner
    from tb3nav.core.mapfile import load_map_grid
    from tb3nav.sim.nav2map import make_office_map

    fresh = make_office_map(tmp_path / "office.yaml")
    assert fresh.read_text() == OFFICE_MAP.read_text()
    assert fresh.with_suffix(".pgm").read_bytes() == OFFICE_MAP.with_suffix(".pgm").read_bytes()
    g = load_map_grid(OFFICE_MAP)
    assert g.state.shape == (210, 330)  # 16.5 m x 10.5 m at 0.05 m
    p = GridPlanner(g)
    for a, b in (((1.0, 1.0), (14.5, 8.5)), ((15.5, 1.5), (1.0, 9.0)), ((9.0, 2.0), (11.0, 8.0))):
        path = p.plan(a, b)
        assert len(path) > 2
