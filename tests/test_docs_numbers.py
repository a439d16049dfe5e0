"""One source of truth for measured numbers: the README and docs speed tables are the rendering
of ``benchmarks/results/*.json`` (regenerate with ``tb3nav bench docs`` after a benchmark run)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tb3nav.benchmarks import doc_blocks
from tb3nav.benchmarks import docs_numbers as D
from tb3nav.benchmarks import results as R

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def res() -> dict:
    return D.load_results(REPO / "benchmarks" / "results")


def test_every_benchmark_has_a_results_file_with_provenance(res):
    for name in D.RESULT_FILES:
        p = res[name]["provenance"]
        assert p["benchmark"] == name and p["command"].startswith(f"tb3nav bench {name}")
        assert p["measured_utc"] and p["machine"]["cpus"] >= 1


@pytest.mark.parametrize("doc", D.DOC_FILES)
def test_doc_blocks_equal_the_measured_files(doc, res):
    text = (REPO / doc).read_text()
    assert D.blocks(text), f"{doc}: no bench block"
    assert D.render_file(text, res) == text, f"{doc}: numbers differ from benchmarks/results/*.json; run `tb3nav bench docs`"


def test_every_block_is_used_and_readme_and_docs_agree(res):
    ids = [bid for doc in D.DOC_FILES for bid, _ in D.blocks((REPO / doc).read_text())]
    assert sorted(ids) == sorted(D.RENDERERS)
    # the README's summary and the per-benchmark docs quote the same measurement
    readme = dict(D.blocks((REPO / "README.md").read_text()))["speed"]
    runtime = dict(D.blocks((REPO / "docs/runtime.md").read_text()))["runtime"]
    p99 = f"{res['runtime']['onnxruntime']['p99_us']:.1f}"
    assert f"p99 {p99} us" in readme and f"| {p99} |" in runtime
    big = max(r["num_envs"] for r in res["sim"]["ours"])
    steps = f"{max(res['sim']['ours'], key=lambda r: r['num_envs'])['env_steps_per_s']:,.0f}"
    assert f"{big} envs {steps}" in readme and f"| {big} | {steps} |" in dict(D.blocks((REPO / "docs/sim.md").read_text()))["sim"]


def test_the_old_disagreeing_numbers_are_gone():
    """Issue 14: README vs docs quoted 307,820 vs 173,564 env-steps/s, p99 'missed' vs 'met',
    policy p99 17.9 vs 15.3 us; outside the generated blocks no measured number remains."""
    for doc in D.DOC_FILES:
        text = (REPO / doc).read_text()
        outside = doc_blocks.replace_blocks(text, lambda _id: "", D.PREFIX)
        for old in ("307,820", "173,564", "17.9 us", "| 15.3 |", "107-146"):
            assert old not in outside, f"{doc}: {old!r} typed outside a generated block"


def test_render_replaces_block_bodies_only_and_rejects_unknown_ids(res):
    text = "intro\n<!-- bench:runtime:begin -->\nstale\n<!-- bench:runtime:end -->\noutro\n"
    out = D.render_file(text, res)
    assert out.startswith("intro\n<!-- bench:runtime:begin -->\n| pipeline |") and out.endswith("<!-- bench:runtime:end -->\noutro\n")
    assert D.render_file(out, res) == out
    with pytest.raises(ValueError, match="nonsense"):
        D.render_file("<!-- bench:nonsense:begin -->\n<!-- bench:nonsense:end -->", res)


def test_save_adds_provenance_and_dash_skips(tmp_path):
    path = R.save("runtime", {"x": 1.5}, tmp_path / "sub" / "r.json")
    data = json.loads(path.read_text())
    assert data["x"] == 1.5 and data["provenance"]["benchmark"] == "runtime"
    assert set(data["provenance"]) >= {"command", "measured_utc", "git_revision", "machine"}
    assert R.save("runtime", {"x": 1}, "-") is None
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["r.json"]  # no temp file left


def test_the_study_tables_follow_the_summary_json(res):
    """docs/results.md's study tables are the summary's (training.study's formatter), not typed."""
    import copy

    summary = copy.deepcopy(res["study100"])
    cell = summary["cells"][0]
    cell["metrics"]["final_success"]["mean"] = 0.123
    cell["metrics"]["final_success"]["per_seed"][0] = 0.987
    text = D.render_study(summary)
    row = next(ln for ln in text.splitlines() if ln.startswith(f"| - | {cell['stage']} | {cell['target']} | 10 |"))
    assert row.split(" | ")[4].startswith("0.123 [")
    assert f"| - | {cell['stage']} | {cell['target']} | {cell['seeds'][0]} | 100 | 0.987 |" in text
