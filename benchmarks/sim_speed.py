"""Simulator speed: env-steps/s of the vector env (full 360-ray LDS model, stage 2) vs ir-sim.

    python benchmarks/sim_speed.py [--num-envs 1 64 1024] [--seconds 3] [--json FILE]
    tb3nav bench sim [--json FILE | --update-results]   (default: out/bench/sim.json)

Our ``Tb3NavVectorEnv`` (random actions, autoreset) per batch size and, in the same run, the same
world in ir-sim (installed with pip if missing; skipped with a message if it cannot be), with
the ratio ours / ir-sim. Nothing heavy is imported at module level."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tb3nav.benchmarks import results as results_io


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 64, 1024],
                        help="batch sizes to time (default: 1 64 1024)")
    parser.add_argument("--seconds", type=float, default=3.0, help="measuring time per batch size")
    parser.add_argument("--stage", type=int, default=2, help="ROBOTIS stage world (default: 2)")
    parser.add_argument("--no-irsim", action="store_true", help="skip the ir-sim comparison")
    parser.add_argument("--irsim-steps", type=int, default=300, help="steps of the ir-sim baseline (default: 300)")
    results_io.add_json_argument(parser, "sim")


def bench_ours(num_envs: int, seconds: float, stage: int) -> dict:
    import numpy as np

    from tb3nav.sim.env import SimConfig, Tb3NavVectorEnv

    env = Tb3NavVectorEnv(num_envs=num_envs, config=SimConfig(stage=stage))
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    n_act = env.single_action_space.n
    pool = rng.integers(0, n_act, (64, num_envs))
    for k in range(20):  # warm-up (numba compile or cache load)
        env.step(pool[k % 64])
    steps = 0
    dones = 0
    t0 = time.perf_counter()
    while True:
        for k in range(8):
            _, _, term, trunc, _ = env.step(pool[(steps + k) % 64])
            dones += int(term.sum() + trunc.sum())
        steps += 8
        dt = time.perf_counter() - t0
        if dt >= seconds:
            break
    return {"num_envs": num_envs, "batch_steps": steps, "seconds": dt,
            "env_steps_per_s": steps * num_envs / dt, "episodes_done": dones}


IRSIM_WORLD = """\
world:
  height: 4.2
  width: 4.2
  step_time: {dt}
  sample_time: {dt}
  offset: [-2.1, -2.1]
  collision_mode: 'stop'
  control_mode: 'auto'

robot:
  - kinematics: {{name: 'diff'}}
    shape: {{name: 'circle', radius: {radius}}}
    state: [0, 0, 0]
    goal: [0.6, 0, 0]
    vel_max: [0.22, 2.84]
    sensors:
      - type: 'lidar2d'
        range_min: {rmin}
        range_max: {rmax}
        angle_range: 6.283185307179586
        number: {rays}
        noise: True
        std: {sigma}
        offset: [{lidar_x}, 0, 0]

obstacle:
{obstacles}
"""


def _irsim_world_yaml(stage: int) -> str:
    import math

    from tb3nav.core.contract import PolicyContract
    from tb3nav.core.scan import ScanGeometry
    from tb3nav.sim.sim_config import SimConfig
    from tb3nav.sim.worlds import STAGE4_INNER_WALLS, WALL_THICKNESS_M, stage_world

    world = stage_world(stage)
    c = PolicyContract()
    g = ScanGeometry.lds01()
    centre = world.bounds[1] + WALL_THICKNESS_M / 2
    length = 2 * centre + WALL_THICKNESS_M
    obs = []
    for x, y, yaw in ((centre, 0, math.pi / 2), (-centre, 0, math.pi / 2), (0, centre, 0), (0, -centre, 0)):
        obs.append((x, y, yaw, length))
    if stage == 4:
        obs += [(x, y, yaw, 1.0) for x, y, yaw in STAGE4_INNER_WALLS]
    lines = [
        f"  - shape: {{name: 'rectangle', length: {ln}, width: {WALL_THICKNESS_M}}}\n    state: [{x}, {y}, {yaw}]\n    static: true"
        for x, y, yaw, ln in obs
    ]
    lines += [f"  - shape: {{name: 'circle', radius: {r}}}\n    state: [{x}, {y}, 0]\n    static: true"
              for x, y, r in world.circles]
    return IRSIM_WORLD.format(dt=c.control_period_s, radius=c.robot["radius_m"], rmin=g.range_min,
                              rmax=g.range_max, rays=g.num_ranges, sigma=SimConfig().lidar_noise_sigma_m,
                              lidar_x=c.robot["lidar_x_m"], obstacles="\n".join(lines))


def ensure_irsim() -> tuple[bool, str]:
    """Import ir-sim, installing it with pip into this interpreter's environment if missing."""
    try:
        import irsim  # noqa: F401

        return True, "already installed"
    except ImportError:
        pass
    print("ir-sim not installed: installing it with pip (benchmark baseline only) ...", flush=True)
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "ir-sim"], capture_output=True, text=True)
    if r.returncode != 0:
        return False, f"pip install ir-sim failed: {(r.stderr or r.stdout).strip().splitlines()[-1:]}"
    try:
        import irsim  # noqa: F401

        return True, "installed now"
    except ImportError as exc:
        return False, f"ir-sim installed but does not import ({exc})"


def bench_irsim(stage: int, steps: int) -> dict:
    import numpy as np

    os.environ.setdefault("MPLBACKEND", "Agg")
    import irsim

    from tb3nav.core.contract import PolicyContract

    c = PolicyContract()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "stage.yaml"
        path.write_text(_irsim_world_yaml(stage))
        try:
            env = irsim.make(str(path), display=False, headless=True, log_level="ERROR", seed=0)
        except TypeError:
            env = irsim.make(str(path), display=False, disable_all_plot=True)
    rng = np.random.default_rng(0)
    omegas = np.asarray(c.actions.omegas_rad_s)
    v = c.actions.linear_m_s
    beams = len(env.robot.get_lidar_scan()["ranges"])

    def run(n: int) -> tuple[int, int]:
        resets = 0
        for _ in range(n):
            env.step(np.array([[v], [omegas[rng.integers(0, len(omegas))]]]))
            env.robot.get_lidar_scan()
            if env.done():
                env.reset()
                resets += 1
        return n, resets

    run(20)
    t0 = time.perf_counter()
    n, resets = run(steps)
    dt = time.perf_counter() - t0
    env.end(0) if hasattr(env, "end") else None
    return {"env_steps_per_s": n / dt, "steps": n, "seconds": dt, "lidar_beams": beams, "resets": resets,
            "version": getattr(irsim, "__version__", "?")}


def main(args: argparse.Namespace) -> int:
    import platform

    results: dict = {"benchmark": "sim_speed", "stage": args.stage, "lidar_rays": 360,
                     "cpu_count": os.cpu_count(), "python": platform.python_version(), "ours": []}
    print(f"tb3nav sim speed: stage {args.stage}, 360-ray LDS-01 model, random actions, autoreset "
          f"({os.cpu_count()} CPUs; other load on the machine affects these numbers)", flush=True)
    for n in args.num_envs:
        r = bench_ours(n, args.seconds, args.stage)
        results["ours"].append(r)
        print(f"  ours  num_envs={n:>5}: {r['env_steps_per_s']:>12,.0f} env-steps/s "
              f"({r['batch_steps']} batch steps in {r['seconds']:.2f} s)", flush=True)
    irs = None
    if args.no_irsim:
        results["irsim"] = {"skipped": "--no-irsim"}
    else:
        ok, why = ensure_irsim()
        if not ok:
            print(f"  ir-sim comparison skipped: {why}")
            results["irsim"] = {"skipped": why}
        else:
            try:
                irs = bench_irsim(args.stage, args.irsim_steps)
                results["irsim"] = irs
            except Exception as exc:  # a baseline failing must not hide our numbers
                print(f"  ir-sim comparison skipped: it failed to run ({type(exc).__name__}: {exc})")
                results["irsim"] = {"skipped": f"{type(exc).__name__}: {exc}"}
    print()
    print(f"  {'simulator':<28}{'envs':>6}{'env-steps/s':>16}")
    for r in results["ours"]:
        print(f"  {'tb3nav (numba, 360 rays)':<28}{r['num_envs']:>6}{r['env_steps_per_s']:>16,.0f}")
    if irs:
        label = f"ir-sim {irs['version']} ({irs['lidar_beams']} beams)"
        print(f"  {label:<28}{1:>6}{irs['env_steps_per_s']:>16,.0f}")
        best = results["ours"][-1]
        ratio = best["env_steps_per_s"] / irs["env_steps_per_s"]
        results["ratio_ours_largest_batch_vs_irsim"] = ratio
        one = [r for r in results["ours"] if r["num_envs"] == 1]
        if one:
            results["ratio_ours_1env_vs_irsim"] = one[0]["env_steps_per_s"] / irs["env_steps_per_s"]
        print(f"\n  ratio ours ({best['num_envs']} envs) / ir-sim: {ratio:,.0f}x"
              + (f"; ours (1 env) / ir-sim: {results['ratio_ours_1env_vs_irsim']:,.1f}x" if one else ""))
    results_io.save("sim", results, args.json)
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
