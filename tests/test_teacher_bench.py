"""``tb3nav bench teacher``: writes the teacher's scores with provenance, and the docs block
renders from them; bad arguments exit 2."""

from __future__ import annotations

import json

import pytest

from tb3nav.benchmarks import docs_numbers as D
from tb3nav.benchmarks import teacher_score


def test_scores_a_small_set_and_the_block_renders(tmp_path, bench_args):
    path = tmp_path / "teacher.json"
    args = bench_args(teacher_score, "--sets", "stage1", "--episodes", "3", "--json", str(path))
    assert teacher_score.main(args) == 0
    d = json.loads(path.read_text())
    row = d["sets"]["stage1"]
    assert row["episodes"] == 3
    assert row["success_rate"] + row["collision_rate"] + row["timeout_rate"] == pytest.approx(1.0)
    assert row["dwa"] is None  # the general table's DWA file has 200 scenarios, not 3: not compared
    assert d["provenance"]["benchmark"] == "teacher"
    text = D.render_teacher({"teacher": d})
    assert "| stage 1 |" in text and "3 scenarios per set" in text


def test_bad_arguments_exit_2(bench_args):
    assert teacher_score.main(bench_args(teacher_score, "--sets", "stage9", "--json", "-")) == 2
    assert teacher_score.main(bench_args(teacher_score, "--episodes", "0", "--json", "-")) == 2


def test_goals_out_of_reach_are_counted_on_stage_3_only_and_lie_across_the_ring():
    from tb3nav.sim.reach import find_ring
    from tb3nav.training.train_config import make_config
    from tb3nav.training.worldsets import named_set

    contract = make_config("general").contract
    ws = named_set("stage3", 200, 2027, contract=contract)
    n, limits = teacher_score.unreachable(ws, contract)
    assert 0 < n < 200
    ring = find_ring(ws.worlds[0], contract.robot["radius_m"])
    across = 0
    for _, scen in ws.pairs():
        for s in scen:
            inner = (s.start_x ** 2 + s.start_y ** 2) ** 0.5 < ring.radius_m - ring.rho_m
            outer = (s.start_x ** 2 + s.start_y ** 2) ** 0.5 > ring.radius_m + ring.rho_m
            g = (s.goal_x ** 2 + s.goal_y ** 2) ** 0.5
            across += (inner and g > ring.radius_m + ring.rho_m) or (outer and g < ring.radius_m - ring.rho_m)
    assert n <= across  # only goals across the ring can be out of reach
    a, b = ring.radius_m - ring.rho_m, ring.radius_m + ring.rho_m
    assert a < limits[1] < limits[0] < b
    assert teacher_score.unreachable(named_set("stage2", 200, 2027, contract=contract), contract) == (0, None)
    row = {"success_rate": 0.5, "collision_rate": 0.0, "timeout_rate": 0.5, "time_efficiency": 0.3,
           "p5_clearance_m": 0.1, "unsafe_at_start": 1, "unreachable": n, "ring_reach_m": limits, "dwa": None}
    text = D.render_teacher({"teacher": {"sets": {"stage3": row}, "episodes": 200, "seed": 2027,
                                         "contract": contract.to_dict(), "provenance": {}}})
    assert f"| stage 3 | 50.0 % | 0.0 % | 50.0 % | 0.300 | 0.100 | 1 | {n} | - | - |" in text
    assert f"farther than {limits[0]:.3f} m from its centre" in text and f"nearer than {limits[1]:.3f} m" in text


def test_a_knowledge_setting_is_scored_with_its_labels_per_second_and_has_its_own_file(tmp_path, bench_args):
    from tb3nav.benchmarks import results as R

    path = tmp_path / "seen.json"
    args = bench_args(teacher_score, "--sets", "stage1", "--episodes", "2", "--static-knowledge", "seen",
                      "--mover-knowledge", "constant_velocity", "--json", str(path))
    assert teacher_score.main(args) == 0
    d = json.loads(path.read_text())
    assert (d["teacher_config"]["static_knowledge"], d["teacher_config"]["mover_knowledge"]) == \
        ("seen", "constant_velocity")
    row = d["sets"]["stage1"]
    assert row["labels"] > 0 and row["labels_per_s"] > 0 and row["labels_per_cpu_s"] > 0
    assert row["map_changes"] > 0 and row["fields_computed"] > 0  # a seen map grew and fields followed it
    assert teacher_score.knowledge_path("map", "future") == R.default_path("teacher")
    assert teacher_score.knowledge_path("seen", "future").name == "seen__future.json"
    text = D.render_teacher_knowledge({"teacher": d, "teacher_knowledge": {("seen", "constant_velocity"): d}})
    assert (f"| stage 1 | seen | constant velocity | {100 * row['success_rate']:.1f} % | "
            f"{100 * row['collision_rate']:.1f} % | {100 * row['timeout_rate']:.1f} % | {row['labels_per_s']:,.0f} |") in text
    assert "- map / constant_velocity: not measured" in text and "- seen / future: not measured" in text
