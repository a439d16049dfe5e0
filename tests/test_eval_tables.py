"""Every evaluation table in the docs is the rendering of committed JSON (per-episode records):
the general table and the stage tables (docs/evaluation.md), the map table (docs/navigation.md).
A stale table fails here; regenerate with the ``--render`` / ``--render-json`` commands."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from tb3nav.benchmarks import eval_table, general_table, map_table
from tb3nav.training import baselines as B

REPO = Path(__file__).resolve().parents[1]
STAGE_JSON = REPO / "benchmarks" / "results" / "stage_tables.json"


def test_general_table_is_generated_from_its_json():
    block = general_table.block_of(REPO / "docs" / "evaluation.md")
    assert block is not None
    assert general_table.render_text() == block, "run `python benchmarks/general_table.py --render`"


def test_stage_tables_are_generated_from_their_json():
    text = (REPO / "docs" / "evaluation.md").read_text()
    assert eval_table.stage_block(text) == eval_table.markdown_text(eval_table.load_report(STAGE_JSON)), \
        "run `python benchmarks/eval_table.py --render-json benchmarks/results/stage_tables.json`"


def test_map_table_is_generated_from_its_json():
    assert map_table.render_text() == map_table.block_of(REPO / "docs" / "navigation.md"), \
        "run `python benchmarks/map_table.py --render`"


def test_a_changed_episode_makes_the_table_stale(tmp_path):
    """The table is recomputed from the episodes, not from a stored summary."""
    folder = tmp_path / "general"
    shutil.copytree(general_table.RESULTS, folder)
    f = folder / "model__stage1__nominal.json"
    d = json.loads(f.read_text())
    e = d["episodes"][0]
    e["outcome"], e["spl"], e["time_ratio"], e["time_efficiency"] = "timeout", 0.0, None, 0.0
    f.write_text(json.dumps(d))
    assert general_table.render_text(folder) != general_table.render_text()


def test_the_tables_ran_with_the_code_defaults():
    for f in sorted(general_table.RESULTS.glob("*.json")):
        s = json.loads(f.read_text())["summary"]
        if s["policy"] != "model":
            assert s["config"] == B.defaults(s["policy"]), f.name


def test_the_drove_into_it_column_counts_the_episodes_contacts(tmp_path):
    """A collision that was a mover striking the robot (forward speed 0 at the contact) turned into
    one it drove into moves the column, in the deployed table's row of that set only."""
    folder = tmp_path / "general"
    shutil.copytree(general_table.RESULTS, folder)
    f = folder / "model__stage4__deployed.json"
    d = json.loads(f.read_text())
    struck = [e for e in d["episodes"] if e["outcome"] == "collision" and e["contact_linear_m_s"] == 0.0]
    assert struck, "stage 4's collisions include a mover striking the robot"
    driven = sum(e["outcome"] == "collision" and e["contact_linear_m_s"] > 0 for e in d["episodes"])
    struck[0]["contact_linear_m_s"] = 0.15
    f.write_text(json.dumps(d))
    rows = general_table.render_text(folder).splitlines()
    row = next(x for x in rows if x.startswith("| stage4 | general (learned) |") and "->" in x)
    alone = json.loads((folder / "model__stage4__nominal.json").read_text())["episodes"]
    was = sum(e["outcome"] == "collision" and e["contact_linear_m_s"] > 0 for e in alone) / len(alone)
    assert row.split(" | ")[4] == f"{100 * was:.1f} % -> {100 * (driven + 1) / len(d['episodes']):.1f} %"


def test_the_teacher_rows_divide_the_models_success_by_the_teachers(tmp_path, monkeypatch):
    """Student / teacher per set, alone and as deployed, from a teacher file of the same episode
    count; a teacher file of another count is not compared."""
    rep = {"episodes": 200, "sets": {"stage2": {"success_rate": 0.8, "collision_rate": 0.1}}}
    (tmp_path / "t.json").write_text(json.dumps(rep))
    (tmp_path / "other.json").write_text(json.dumps({**rep, "episodes": 50}))
    monkeypatch.setattr(general_table, "TEACHERS", {"T": tmp_path / "t.json", "O": tmp_path / "other.json"})
    r = {("model", "stage2", "nominal"): {"episodes": 200, "success_rate": 0.6},
         ("model", "stage2", "deployed"): {"episodes": 200, "success_rate": 0.72}}
    rows = [x for x in general_table.teacher_lines(r) if x.startswith("| stage2")]
    assert rows == ["| stage2 | T | 80.0 % | 10.0 % | 60.0 % / 72.0 % | 0.75 | 0.90 |"]


def test_the_stored_records_reproduce_and_a_changed_record_is_found(tmp_path, monkeypatch):
    """``general_table.py --verify``: the model and DWA, alone and as deployed, on the first held-out
    moving worlds give exactly the stored per-episode records; one edited stored record differs."""
    lines = general_table.verify(["model", "dwa"], ["procedural_moving"], ["nominal", "deployed"], 3, 2027,
                                 str(REPO / "models" / "general.onnx"))
    assert len(lines) == 4 and all("reproduce" in ln for ln in lines), lines
    folder = tmp_path / "general"
    shutil.copytree(general_table.RESULTS, folder)
    f = folder / "dwa__procedural_moving__nominal.json"
    d = json.loads(f.read_text())
    d["episodes"][1]["steps"] += 1
    f.write_text(json.dumps(d))
    monkeypatch.setattr(general_table, "RESULTS", folder)
    lines = general_table.verify(["dwa"], ["procedural_moving"], ["nominal"], 3, 2027, str(REPO / "models" / "general.onnx"))
    assert lines == ["dwa procedural_moving nominal: 3 episodes differ from the stored records"]
