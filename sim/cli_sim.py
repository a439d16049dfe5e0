"""``tb3nav sim``: render a world (PNG), print a world and its config, write the example map.

    tb3nav sim render --stage 2 -o world.png [--variant jazzy] [--map MAP.yaml] [--steps 150]
    tb3nav sim info --stage 4
    tb3nav sim make-map -o maps/plaza.yaml
"""

from __future__ import annotations

import argparse
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="sim_command", metavar="ACTION", required=True)
    for name, help_text in (("render", "draw the world, robot, goal, rays and a trajectory to a PNG"),
                            ("info", "print the world and the simulator config")):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("--stage", type=int, default=1, choices=(1, 2, 3, 4), help="ROBOTIS stage world")
        p.add_argument("--variant", default="ros1", choices=("ros1", "jazzy"), help="stage geometry")
        p.add_argument("--map", dest="map_yaml", default=None, help="Nav2 map YAML (instead of a stage)")
        p.add_argument("--seed", type=int, default=0, help="seed of the start pose, goal and obstacle phase")
        if name == "render":
            p.add_argument("-o", "--out", default="world.png", help="output PNG")
            p.add_argument("--steps", type=int, default=150,
                           help="steps of the built-in goal-seeking demo policy for the trajectory")
            p.add_argument("--random-start", action="store_true", help="random free start pose")
    p = sub.add_parser("make-map", help="write an example Nav2 map (stage 4 plaza, or the 16 x 10 m office)")
    p.add_argument("-o", "--out", default=None, help="YAML path (default: the shipped sim/maps/<kind>.yaml)")
    p.add_argument("--kind", choices=("plaza", "office"), default="plaza", help="which map")
    p.add_argument("--resolution", type=float, default=0.05, help="map cell size (m)")


def _config(args):
    from tb3nav.sim.sim_config import DomainRandomization, SimConfig

    dr = DomainRandomization(random_start=bool(getattr(args, "random_start", False)))
    return SimConfig(stage=args.stage, variant=args.variant, map_yaml=args.map_yaml, dr=dr)


def greedy_action(obs, dpsi, num_beams: int):
    """A simple demo policy: the action whose yaw reward is best, unless an obstacle is close
    ahead, then turn toward the more open side. Only for pictures, not a baseline."""
    import numpy as np

    from tb3nav.sim.reward import yaw_reward

    beams = obs[:num_beams]
    heading = obs[num_beams + 1]
    k = num_beams
    front = np.concatenate([beams[: max(1, k // 12) + 1], beams[-max(1, k // 12):]]).min()
    if front < 0.45:
        left = beams[1: k // 4].mean()
        right = beams[3 * k // 4:].mean()
        return int(np.argmax(dpsi)) if left >= right else int(np.argmin(dpsi))
    return int(np.argmax(yaw_reward(heading, dpsi)))


def main(args: argparse.Namespace) -> int:
    if args.sim_command == "make-map":
        from tb3nav.sim.nav2map import EXAMPLE_MAP, OFFICE_MAP, make_example_map, make_office_map

        if args.kind == "office":
            path = make_office_map(args.out or OFFICE_MAP, args.resolution)
        else:
            path = make_example_map(args.out or EXAMPLE_MAP, args.resolution)
        print(f"wrote {path} and {path.with_suffix('.pgm')}")
        return 0
    try:
        cfg = _config(args)
    except ValueError as exc:
        print(f"tb3nav sim: {exc}")
        return 2
    from tb3nav.sim.nav2map import world_from_config

    try:
        world = world_from_config(cfg.stage, cfg.variant, cfg.map_yaml)
    except ValueError as exc:
        print(f"tb3nav sim: {exc}")
        return 2
    if args.sim_command == "info":
        print(world.describe())
        print("config:", json.dumps(cfg.to_dict(), indent=2, sort_keys=True))
        return 0
    import numpy as np

    from tb3nav.sim.env import OUTCOME_NAMES, Tb3NavEnv
    from tb3nav.sim.render import render_sim

    env = Tb3NavEnv(config=cfg)
    obs, _ = env.reset(seed=args.seed)
    sim = env.sim
    traj = [(sim.x[0], sim.y[0])]
    outcome = "running"
    nb = cfg.contract.state.num_beams
    for _ in range(args.steps):
        obs, r, term, trunc, info = env.step(greedy_action(obs, env.task.dpsi, nb))
        traj.append((sim.x[0], sim.y[0]))
        if term or trunc:
            outcome = OUTCOME_NAMES[info["outcome"]]
            break
    title = f"{world.name}: {len(traj) - 1} steps, {outcome}, t = {sim.t[0]:.1f} s"
    render_sim(sim, 0, args.out, trajectory=np.asarray(traj), title=title)
    print(f"wrote {args.out} ({title})")
    return 0
