"""The training A/Bs (issue 22: DQfD, the state; issue 34: distillation) as results files.

An arm is one candidate checkpoint (or an average, ``tb3nav average``) scored by
``benchmarks/general_select.py`` on the VALIDATION sets; this script assembles its recipe (the
config's DQfD and learner keys, :func:`recipe`), state, cost (counters) and validation row, so the
``bench:dqfd`` / ``bench:state`` / ``bench:distill`` tables are generated, not typed. A gone run is
``--recorded LABEL=KEY`` with ``--recorded-note``. Usage: docs/results.md, "Module notes"::

    python benchmarks/dqfd_ab.py --validation V.json --arm "LABEL=CKPT" ... --reference models/general.pt"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import shlex
import sys
from pathlib import Path
from typing import Any

RECIPE_FIELDS = ("init_from", "minutes", "guard", "demo_steps", "pretrain_updates", "demo_share", "margin",
                 "margin_weight", "l2_weight", "teacher_explore_start", "teacher_explore_steps", "teacher_label_share",
                 "teacher_label_worlds", "prioritized", "per_alpha", "per_beta_start", "dueling", "teacher", "lr",
                 "n_step", "mixture", "sim")
OUT = Path("benchmarks/results/dqfd_ab.json")


# Sim keys a recipe leaves out: the worlds and contract every arm of one table shares.
_SHARED_SIM = ("stage", "variant", "on_goal", "max_steps", "contract", "dr.random_start")


def recipe(cfg: Any) -> dict[str, Any]:
    """The record's recipe of a TrainConfig: RECIPE_FIELDS by their flat names; ``teacher``,
    ``sim`` and ``mixture`` as the leaves that differ from the defaults (nested)."""
    from tb3nav.training.train_config import TrainConfig, flat_dict, resolve_key, unflatten

    now, default = flat_dict(cfg), flat_dict(TrainConfig())
    out: dict[str, Any] = {}
    for k in RECIPE_FIELDS:
        if k in ("teacher", "sim", "mixture"):
            head = "teacher.planner." if k == "teacher" else k + "."
            skip = _SHARED_SIM if k == "sim" else ()
            out[k] = unflatten({key[len(head):]: v for key, v in now.items() if key.startswith(head)
                                and v != default.get(key) and not key[len(head):].startswith(skip)})
        else:
            out[k] = now[resolve_key(k)]
    return out


def checkpoint_record(path: Path) -> dict[str, Any]:
    """The recipe (config fields), cost (counters) and provenance of one candidate checkpoint."""
    import torch

    ck = torch.load(path, map_location="cpu", weights_only=True)
    from tb3nav.training.train_config import TrainConfig

    cfg = TrainConfig.from_dict(json.loads(ck["config"]) if isinstance(ck["config"], str) else dict(ck["config"]))
    c = ck["counters"]
    rec = {"checkpoint": str(path), "command": ck.get("command", ""), "averaged_from": ck.get("averaged_from", []),
           "recipe": recipe(cfg)}
    if "contract" in ck:
        from tb3nav.core.contract import PolicyContract

        st = PolicyContract.from_json(ck["contract"]).state
        rec["state"] = {"beams": len(st.beam_angles_deg), "history_len": st.history_len, "state_dim": st.state_dim}
    if "distill" in ck:  # a tb3nav distill checkpoint: its DAgger recipe and the run's labelling + training cost
        return {**rec, **distill_record(path, ck, cfg)}
    return {**rec, "updates": int(c["updates"]),
            "env_steps": int(c["env_steps"]), "wall_min": round(float(c["wall_s"]) / 60, 1)}


def distill_record(path: Path, ck: dict[str, Any], cfg: Any) -> dict[str, Any]:
    """A distilled student's recipe (teacher knowledge, labels, rounds, network) and cost (the
    run's labels and labelling + training minutes, a final fit's included), from the checkpoint
    and its run folder's report.json."""
    dc = json.loads(ck["distill"])
    c = ck["counters"]
    run = path.parent.parent if path.parent.name == "rounds" else path.parent
    summary = json.loads((run / "report.json").read_text()) if (run / "report.json").exists() else {}
    fit = None
    if "refit_updates" in c:
        name = str(c["refit_updates"]) if path.stem == f"refit-{c['refit_updates']}" else path.stem[len("refit-"):]
        fit = summary.get("refits", {}).get(name)
    s = summary.get("summary", {})
    wall = float(s.get("label_wall_s", 0.0)) + float(s.get("train_wall_s", 0.0)) + float((fit or {}).get("train_wall_s", 0.0))
    teacher = cfg.teacher.planner
    return {"distill": {"label": dc["label"], "soft_temperature_m": dc.get("soft_temperature_m"),
                        "rounds": int(c.get("round", dc["rounds"])), "beta_p": dc["beta_p"],
                        "noise_prob": dc["noise_prob"], "final_fit_updates": c.get("refit_updates", 0),
                        "teacher": {k: getattr(teacher, k) for k in ("static_knowledge", "mover_knowledge")},
                        "conv_channels": list(cfg.conv_channels), "hidden": list(cfg.hidden),
                        "extras": list(json.loads(ck["contract"])["state"].get("extras", [])) if "contract" in ck else []},
            "labels": int(s.get("labels", 0)), "wall_min": round(wall / 60, 1)}


def candidate_row(cands: dict[str, Any], key: str) -> dict[str, Any]:
    """The validation row (``[success, collision]`` per set and ``score``) of candidate ``key``."""
    if key not in cands:
        raise SystemExit(f"dqfd_ab: candidate {key!r} is not in the validation file (have: {sorted(cands)})")
    return cands[key]


def _split(spec: str, what: str) -> tuple[str, str]:
    label, sep, rest = spec.partition("=")
    if not sep or not label or not rest:
        raise SystemExit(f"dqfd_ab: {what} {spec!r}: expected LABEL=VALUE")
    return label, rest


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--validation", action="append", required=True,
                   help="general_select.py output(s); later files win on equal keys")
    p.add_argument("--arm", action="append", default=[], metavar="LABEL=CHECKPOINT",
                   help="an arm: its candidate checkpoint (scored in a validation file)")
    p.add_argument("--deployed-arm", action="append", default=[], metavar="LABEL=CHECKPOINT",
                   help="an arm scored as deployed (general_select.py --guard)")
    p.add_argument("--episodes", type=int, default=200, help="scenarios per set of the scores to read")
    p.add_argument("--recorded", action="append", default=[], metavar="LABEL=CANDIDATE_KEY",
                   help="an arm whose run folder is gone: only its validation row")
    p.add_argument("--recorded-note", action="append", default=[], metavar="LABEL=TEXT",
                   help="how a recorded arm was trained")
    p.add_argument("--reference", required=True, metavar="CHECKPOINT", help="the shipped model, scored in the same call")
    p.add_argument("--note", default="")
    p.add_argument("--out", default=str(OUT))
    args = p.parse_args(argv)
    from tb3nav.benchmarks.results import machine
    from tb3nav.provenance import atomic_write_text, git_revision

    cands: dict[str, Any] = {}  # validation rows by key, later files winning
    for f in args.validation:
        cands.update(json.loads(Path(f).read_text()).get("candidates", {}))
    notes = dict(_split(s, "--recorded-note") for s in args.recorded_note)
    arms = []
    for spec in args.recorded:  # the earlier arms first
        label, key = _split(spec, "--recorded")
        arms.append({"label": label, "candidate": key, "recorded": notes.get(label, ""),
                     "validation": candidate_row(cands, key)})
    suffix = {False: f" ({args.episodes}/set)", True: f" ({args.episodes}/set, as deployed)"}
    for deployed, specs in ((False, args.arm), (True, args.deployed_arm)):
        for spec in specs:
            label, ck = _split(spec, "--arm")
            arms.append({"label": label, "deployed": deployed, **checkpoint_record(Path(ck)),
                         "validation": candidate_row(cands, ck + suffix[deployed])})
    reference = {"checkpoint": args.reference, "validation": candidate_row(cands, args.reference + suffix[False])}
    if args.deployed_arm:  # deployed arms are compared with the shipped model as deployed
        reference["validation_deployed"] = candidate_row(cands, args.reference + suffix[True])
    out = {"arms": arms, "episodes": args.episodes, "reference": reference,
           "note": args.note,
           "provenance": {"command": "python benchmarks/dqfd_ab.py " + " ".join(shlex.quote(a) for a in sys.argv[1:]),
                          "measured_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                          "git_revision": git_revision(), "machine": machine()}}
    atomic_write_text(Path(args.out), json.dumps(out, indent=2, sort_keys=True) + "\n")
    print(f"wrote {args.out}: {len(arms)} arms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
