"""The stage 2 specialists on worlds they never saw: the test sets of ``general_table.py``
(stage 2 seed 2027, held-out procedural worlds), for the robot image's model choice. Writes
``benchmarks/results/stage_models_unseen.json``. Usage: ``python benchmarks/stage_models_unseen.py``.
"""

from __future__ import annotations

import json
from pathlib import Path

MODELS = ("models/stage2.onnx", "models/stage2_dr.onnx")
SETS = ("stage2", "procedural_static", "procedural_moving")
KEYS = ("success_rate", "collision_rate", "timeout_rate", "p5_clearance_m", "time_efficiency")


def main() -> int:
    from tb3nav.training.evaluate import load_policy
    from tb3nav.training.rollout import RolloutConfig, run_set
    from tb3nav.training.worldsets import named_set

    out: dict[str, dict] = {}
    for m in MODELS:
        pol = load_policy(m)
        for s in SETS:
            r = run_set(pol, named_set(s, 200, 2027, contract=pol.contract), RolloutConfig(seed=2027)).summary
            out[f"{m} {s}"] = {k: r[k] for k in KEYS}
            print(m, s, out[f"{m} {s}"], flush=True)
    Path("benchmarks/results/stage_models_unseen.json").write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
