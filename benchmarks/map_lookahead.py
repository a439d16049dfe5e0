"""Map success against the path follower's lookahead: each model on the office map's 50
scenarios with the global planner (``guidance="path"``, docs/navigation.md), once per
``lookahead_m`` (m ahead on the path that the policy gets as its goal). Usage::

    python benchmarks/map_lookahead.py --model models/general_distilled.onnx --model models/general.onnx \\
        --lookahead 0.8 1.2 1.5 2.0 3.0 --out benchmarks/results/map_lookahead.json
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import shlex
import sys
from pathlib import Path

from tb3nav.benchmarks.map_table import MAP, SCENARIOS


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", action="append", required=True, help="a model (.onnx or .pt); repeatable")
    p.add_argument("--lookahead", type=float, nargs="+", default=[0.8], help="lookahead distances (m)")
    p.add_argument("--out", default=None, help="results JSON")
    args = p.parse_args(argv)
    from tb3nav.benchmarks.results import machine
    from tb3nav.provenance import atomic_write_text, git_revision
    from tb3nav.training.evaluate import load_policy
    from tb3nav.training.rollout import RolloutConfig, run_set
    from tb3nav.training.worldsets import map_set

    rows = []
    for path in args.model:
        model = load_policy(path)
        ws = map_set(MAP, SCENARIOS, robot_radius_m=float(model.contract.robot["radius_m"]))
        for la in args.lookahead:
            s = run_set(model, ws, RolloutConfig(lookahead_m=float(la))).summary
            row = {"model": path, "lookahead_m": float(la), "episodes": int(s["episodes"]),
                   **{k: float(s[k]) for k in ("success_rate", "collision_rate", "timeout_rate", "spl")}}
            rows.append(row)
            print(f"{path} lookahead {la:g} m: success {row['success_rate']:.2f} collision "
                  f"{row['collision_rate']:.2f} timeout {row['timeout_rate']:.2f}", flush=True)
    res = {"map": MAP, "scenarios": SCENARIOS, "rows": rows,
           "provenance": {"command": "python benchmarks/map_lookahead.py " + " ".join(shlex.quote(x) for x in
                                                                                      (argv or sys.argv[1:])),
                          "measured_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                          "git_revision": git_revision(), "machine": machine()}}
    if args.out:
        atomic_write_text(Path(args.out), json.dumps(res, indent=2, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
