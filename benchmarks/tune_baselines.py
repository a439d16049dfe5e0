"""Grid search of the baselines on exactly the validation sets the general model is chosen on
(``benchmarks/general_select.py``: stage scenario seed 999, procedural held-out seeds from
300,000 / 800,000), on the general model's observation and action table. Score = mean success
minus mean collision over the sets (general_select's score); ties keep the earlier grid point.
Writes ``benchmarks/results/baseline_tuning.json`` (the grid, every point, the winner): the
code defaults of ``training/baselines.py`` must equal the winners (a test checks it), and
``make_baseline`` applies them. ``dwa_continuous`` shares DWA's scores. Usage::

    python benchmarks/tune_baselines.py --episodes 40
"""

from __future__ import annotations

import argparse
import itertools
import json
import shlex
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

GRIDS: dict[str, dict[str, tuple]] = {
    "dwa": {"horizon_s": (1.5, 2.5), "safety_m": (0.08, 0.12), "w_clearance": (0.2, 0.5)},
    "apf": {"k_rep": (0.05, 0.1, 0.2, 0.4), "k_w": (1.0, 2.0)},
    "astar": {"margin_m": (0.02, 0.05), "lookahead_m": (0.2, 0.3)},
}


def main(argv: list[str] | None = None) -> int:
    import general_select as GS

    from tb3nav.provenance import atomic_write_text, git_revision
    from tb3nav.training.baselines import TUNING_FILE, defaults, make_baseline
    from tb3nav.training.evaluate import load_policy
    from tb3nav.training.rollout import RolloutConfig, run_set

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=30, help="scenarios per validation set and grid point")
    p.add_argument("--model", default="models/general.onnx", help="whose contract (observation, action table)")
    p.add_argument("--baselines", default=",".join(GRIDS))
    p.add_argument("--out", type=Path, default=TUNING_FILE)
    args = p.parse_args(argv)
    contract = load_policy(args.model).contract
    sets = {s: GS.validation_set(s, args.episodes, contract) for s in GS.SETS}
    data = json.loads(args.out.read_text()) if args.out.exists() else {"baselines": {}}
    t0 = time.perf_counter()
    for name in [b for b in args.baselines.split(",") if b]:
        grid = GRIDS[name]
        base = defaults(name)
        rows = []
        for values in itertools.product(*grid.values()):
            params = dict(zip(grid, values))
            full = {**base, **params}
            per = {}
            for s, ws in sets.items():
                r = run_set(make_baseline(name, contract, **full), ws, RolloutConfig(seed=GS.STAGE_SEED)).summary
                per[s] = [round(r["success_rate"], 4), round(r["collision_rate"], 4)]
            rows.append({"params": full, "score": round(GS.score(per), 4), "per_set": per})
            print(f"[{time.perf_counter() - t0:5.0f} s] {name} {params}: score {rows[-1]['score']:.3f}", flush=True)
        order = sorted(range(len(rows)), key=lambda i: (-rows[i]["score"], i))
        data["baselines"][name] = {"grid": {k: list(v) for k, v in grid.items()}, "best": rows[order[0]]["params"],
                                   "rows": [rows[i] for i in order]}
    data.update(command="python benchmarks/tune_baselines.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:])),
                note=(f"{args.episodes} scenarios per validation set (general_select.py: stage seed {GS.STAGE_SEED}, "
                      f"procedural offsets {GS.PROCEDURAL_OFFSETS}), contract of {args.model}; score = mean success "
                      "- mean collision over the sets; the other parameters at the code defaults"),
                model=args.model, episodes_per_set=args.episodes, sets=list(sets), git_revision=git_revision(),
                wall_s=round(time.perf_counter() - t0, 1))
    atomic_write_text(args.out, json.dumps(data, indent=1, sort_keys=True) + "\n")
    for name, t in data["baselines"].items():
        print(f"{name}: best {t['best']} (score {t['rows'][0]['score']:.3f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
