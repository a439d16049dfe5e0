"""Model choice for the general preset: checkpoints scored on VALIDATION sets only.

The test sets of ``benchmarks/general_table.py`` are never used to choose a model. Validation
seeds: stage scenarios from 999, procedural worlds from 300,000 (static) and 800,000 (moving),
below the training range. Each candidate's (success, collision) per set is merged into
``benchmarks/results/general_validation.json``; score = mean success - mean collision. Usage::

    python benchmarks/general_select.py runs/general2_snaps/*.pt --episodes 100"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

OUT = Path("benchmarks/results/general_validation.json")
STAGE_SEED = 999
PROCEDURAL_OFFSETS = {"procedural_static": 300_000, "procedural_moving": 800_000}
SETS = ("stage1", "stage2", "stage3", "stage4", "procedural_static", "procedural_moving")


def validation_set(name: str, episodes: int, contract=None):
    """One validation set (the baselines are tuned on exactly these: benchmarks/tune_baselines.py)."""
    from tb3nav.training.worldsets import named_set

    return named_set(name, episodes, STAGE_SEED, PROCEDURAL_OFFSETS.get(name), contract=contract)


def score(row: dict[str, list[float]]) -> float:
    """Mean success minus mean collision rate over the sets of one candidate."""
    vals = list(row.values())
    return sum(s for s, _ in vals) / len(vals) - sum(c for _, c in vals) / len(vals)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoints", nargs="+", help=".pt or .onnx files")
    p.add_argument("--episodes", type=int, default=100, help="scenarios per validation set")
    p.add_argument("--sets", default=",".join(SETS))
    p.add_argument("--guard", action="store_true",
                   help="as deployed: the runtime's safety rules between policy and sim (key suffix ', as deployed')")
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    from tb3nav.provenance import atomic_write_text
    from tb3nav.training.evaluate import load_policy
    from tb3nav.training.rollout import RolloutConfig, run_set

    out = Path(args.out)
    data = json.loads(out.read_text()) if out.exists() else {}
    data["note"] = (f"general-model choice on validation sets disjoint from the test sets (stage scenario seed "
                    f"{STAGE_SEED}; procedural held-out seeds from {PROCEDURAL_OFFSETS['procedural_static']:,} static "
                    f"/ {PROCEDURAL_OFFSETS['procedural_moving']:,} moving); [success, collision] per set; "
                    f"score = mean success - mean collision")
    cands = data.setdefault("candidates", {})
    sets = [s for s in args.sets.split(",") if s]
    cache = {s: validation_set(s, args.episodes) for s in sets}
    from tb3nav.training.deployed import guard_factory

    guard = guard_factory(args.guard)
    for ck in args.checkpoints:
        policy = load_policy(ck)
        row: dict[str, list[float]] = {}
        t0 = time.perf_counter()
        for s in sets:
            res = run_set(policy, cache[s], RolloutConfig(seed=STAGE_SEED), guard=guard).summary
            row[s] = [round(res["success_rate"], 4), round(res["collision_rate"], 4)]
        key = f"{ck} ({args.episodes}/set{', as deployed' if args.guard else ''})"
        if out.exists():  # merge with what other selections wrote meanwhile (they may run in parallel)
            data["candidates"] = {**json.loads(out.read_text()).get("candidates", {}), **cands}
            cands = data["candidates"]
        cands[key] = dict(row, score=round(score(row), 4))
        print(f"{key}: score {cands[key]['score']:.3f} " + " ".join(f"{s} {v[0]:.2f}/{v[1]:.2f}" for s, v in row.items())
              + f"  [{time.perf_counter() - t0:.0f} s]", flush=True)
        atomic_write_text(out, json.dumps(data, indent=1, sort_keys=True) + "\n")
    scored = [k for k in cands if "score" in cands[k]]  # earlier entries without a score: other sets
    best = max(scored, key=lambda k: cands[k]["score"])
    print(f"best on validation: {best} (score {cands[best]['score']:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
