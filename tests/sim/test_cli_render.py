"""tb3nav sim render / info / make-map, the render helpers, and the benchmark's CLI wiring."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from tb3nav.cli import main as tb3nav_main


def test_sim_render_png(tmp_path: Path):
    out = tmp_path / "world.png"
    assert tb3nav_main(["sim", "render", "--stage", "2", "-o", str(out), "--steps", "30"]) == 0
    from PIL import Image

    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert (img.std(axis=2) > 30).mean() > 0.001  # coloured pixels: rays, robot, goal


def test_sim_render_map_and_info(tmp_path: Path, capsys):
    from tb3nav.sim.nav2map import EXAMPLE_MAP

    out = tmp_path / "map.png"
    assert tb3nav_main(["sim", "render", "--map", str(EXAMPLE_MAP), "-o", str(out), "--steps", "5"]) == 0
    assert out.stat().st_size > 10_000
    assert tb3nav_main(["sim", "info", "--stage", "4"]) == 0
    text = capsys.readouterr().out
    assert "stage4" in text and "loop cylinder" in text and '"max_steps": 500' in text
    assert tb3nav_main(["sim", "info", "--map", str(tmp_path / "missing.yaml")]) == 2


def test_make_map_roundtrip(tmp_path: Path):
    from tb3nav.sim.nav2map import EXAMPLE_MAP, load_nav2_map

    y = tmp_path / "plaza.yaml"
    assert tb3nav_main(["sim", "make-map", "-o", str(y)]) == 0
    a, b = load_nav2_map(y), load_nav2_map(EXAMPLE_MAP)
    np.testing.assert_array_equal(a.grid.state, b.grid.state)  # the shipped map is the generated one


def test_render_trajectories(tmp_path: Path):
    from tb3nav.sim.render import render_trajectories
    from tb3nav.sim.worlds import stage_world

    trajs = [np.array([[0, 0], [0.5, 0.2], [1.0, 0.1]]), np.array([[0, 0], [-0.5, -0.5]])]
    render_trajectories(stage_world(3), trajs, tmp_path / "t.png", goals=[[1.0, 0.1], [-1, -1]],
                        outcomes=[1, 2], title="eval")
    assert (tmp_path / "t.png").stat().st_size > 5000


def test_bench_module_is_light_and_wired(tmp_path: Path):
    code = ("import sys, tb3nav.benchmarks.sim_speed as m; "
            "bad = [k for k in ('numpy', 'numba', 'gymnasium', 'torch', 'matplotlib') if k in sys.modules]; "
            "print(bad)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"
    out = tmp_path / "b.json"
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "sim_speed.py"
    subprocess.run([sys.executable, str(script), "--num-envs", "1", "4", "--seconds", "0.2", "--no-irsim",
                    "--json", str(out)], check=True, capture_output=True, text=True)
    res = json.loads(out.read_text())
    assert [r["num_envs"] for r in res["ours"]] == [1, 4]
    assert all(r["env_steps_per_s"] > 0 for r in res["ours"])
