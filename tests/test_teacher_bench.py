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
