"""A grid of training runs (stages x targets x seeds x variants) as Ray tasks, resumably.

Each run writes its run folder ``ROOT/[VARIANT-]stage<S>-<target>-seed<N>`` plus ``sweep_job.json``
and, finished, the cached ``eval.json`` and ``qbias.json``. A rerun skips finished runs, resumes
interrupted ones and refuses a folder whose config differs; ``ROOT/sweep.json`` records every
run's status. One-env runs are packed into lockstep groups (:func:`pack_groups`), one Ray task
per group. Ray runs locally on 127.0.0.1 or on a cluster (``address``); only :func:`run_sweep`
imports it (docs/training.md, "Module notes")."""

from __future__ import annotations

import contextlib
import difflib
import json
import os
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

from tb3nav.provenance import atomic_write_text
from tb3nav.training.train_config import PRESETS, STAGES, ConfigError, TrainConfig, flat_dict, make_config, parse_set
from tb3nav.training.targets import TARGET_RULES

SPEC_KEYS = ("preset", "stages", "targets", "seeds", "set", "variants", "eval_episodes", "bias_episodes")
STOP_FIELDS = ("episodes", "minutes", "total_steps")


class SweepError(ValueError):
    """A bad sweep spec, or a run folder that holds a different run."""


@dataclass(frozen=True)
class SweepSpec:
    """The grid. ``set``: ``key=value`` overrides of every run; ``variants``: name -> overrides
    (a variant may also set ``preset``); ``{}`` = one unnamed variant. ``eval_episodes`` /
    ``bias_episodes``: greedy eval / value-bias episodes per finished run (0 = off)."""

    preset: str = "paper"
    stages: tuple[int, ...] = (1,)
    targets: tuple[str, ...] = ("double", "dqn")
    seeds: tuple[int, ...] = (0,)
    set: tuple[str, ...] = ()
    variants: dict = field(default_factory=dict)
    eval_episodes: int = 200
    bias_episodes: int = 100

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise SweepError(f"sweep preset: {self.preset!r} is not one of {list(PRESETS)}")
        for s in self.stages:
            if s not in STAGES:
                raise SweepError(f"sweep stages: {s!r} is not one of {list(STAGES)}")
        for t in self.targets:
            if t not in TARGET_RULES:
                raise SweepError(f"sweep targets: {t!r} is not one of {list(TARGET_RULES)}")
        if not (self.stages and self.targets and self.seeds):
            raise SweepError("sweep: stages, targets and seeds must each hold at least one value")
        for name in ("eval_episodes", "bias_episodes"):
            if getattr(self, name) < 0:
                raise SweepError(f"sweep {name}: must be >= 0")
        for name in self.variants:
            if not name or not all(c.isalnum() or c in "_." for c in name):
                raise SweepError(f"sweep variants: name {name!r} must be letters, digits, '_' or '.'")
        for job in self.jobs():  # every override key and value is checked before anything runs
            job.config()

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "SweepSpec":
        """From a mapping (a spec file); unknown keys raise :class:`SweepError` naming them."""
        if not isinstance(d, dict):
            raise SweepError(f"sweep spec: expected a mapping, got {type(d).__name__}")
        for k in d:
            if k not in SPEC_KEYS:
                close = difflib.get_close_matches(str(k), SPEC_KEYS, n=2)
                hint = f" (did you mean {', '.join(close)}?)" if close else ""
                raise SweepError(f"sweep spec: unknown key {k!r}{hint}; allowed: {list(SPEC_KEYS)}")
        out: dict[str, Any] = {}
        try:
            if "preset" in d:
                out["preset"] = str(d["preset"])
            if "stages" in d:
                out["stages"] = tuple(int(s) for s in _as_list(d["stages"]))
            if "targets" in d:
                out["targets"] = tuple(str(t) for t in _as_list(d["targets"]))
            if "seeds" in d:
                out["seeds"] = parse_seeds(d["seeds"])
            if "set" in d:
                out["set"] = tuple(overrides_list(d["set"], "set"))
            if "variants" in d:
                if not isinstance(d["variants"], dict):
                    raise SweepError("sweep variants: expected a mapping of name -> overrides")
                out["variants"] = {str(k): tuple(overrides_list(v, f"variants.{k}")) for k, v in d["variants"].items()}
            for k in ("eval_episodes", "bias_episodes"):
                if k in d:
                    out[k] = int(d[k])
        except (TypeError, ValueError) as exc:
            if isinstance(exc, SweepError):
                raise
            raise SweepError(f"sweep spec: {exc}") from None
        return cls(**out)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["variants"] = {k: list(v) for k, v in self.variants.items()}
        return d

    def jobs(self) -> list["Job"]:
        """Seed-major order, so a partial sweep holds every cell for its first seeds."""
        variants = self.variants or {"": ()}
        return [Job(stage, target, seed, name, self.preset, tuple(self.set) + tuple(over))
                for seed in self.seeds for name, over in variants.items()
                for stage in self.stages for target in self.targets]


def _as_list(v: Any) -> list:
    if isinstance(v, str):
        return [p.strip() for p in v.split(",") if p.strip()]
    if isinstance(v, (list, tuple)):
        return list(v)
    return [v]


def overrides_list(v: Any, where: str) -> list[str]:
    """``["k=v", ...]``, ``"k=v;k=v"`` or ``{k: v}`` -> ``["k=v", ...]``."""
    if isinstance(v, dict):
        return [f"{k}={json.dumps(x) if isinstance(x, (list, dict, bool)) else x}" for k, x in v.items()]
    if isinstance(v, str):
        return [p.strip() for p in v.split(";") if p.strip()]
    if isinstance(v, (list, tuple)) and all(isinstance(x, str) for x in v):
        return list(v)
    raise SweepError(f"sweep {where}: expected key=value strings or a mapping")


def parse_seeds(v: Any) -> tuple[int, ...]:
    """``"0-9"`` -> 0..9 (inclusive), ``"0,3,5"`` / ``[0, 3]`` / ``3`` -> those seeds."""
    out: list[int] = []
    for part in _as_list(v):
        if isinstance(part, str) and "-" in part.strip("-"):
            lo, hi = part.split("-", 1)
            out += range(int(lo), int(hi) + 1)
        else:
            out.append(int(part))
    if not out or len(set(out)) != len(out) or min(out) < 0:
        raise SweepError(f"sweep seeds: {v!r} must be distinct integers >= 0")
    return tuple(out)


def parse_variant(text: str) -> tuple[str, tuple[str, ...]]:
    """``"NAME:k=v;k=v"`` (the CLI's ``--variant``) -> (NAME, ("k=v", ...))."""
    name, sep, rest = text.partition(":")
    if not sep or not name.strip():
        raise SweepError(f"--variant {text!r}: expected NAME:key=value[;key=value...]")
    return name.strip(), tuple(overrides_list(rest, f"variants.{name}"))


@dataclass(frozen=True)
class Job:
    """One run of the grid."""

    stage: int
    target: str
    seed: int
    variant: str
    preset: str
    overrides: tuple[str, ...]

    @property
    def name(self) -> str:
        base = f"stage{self.stage}-{self.target}-seed{self.seed}"
        return f"{self.variant}-{base}" if self.variant else base

    def config(self) -> TrainConfig:
        """The run's TrainConfig; SweepError naming the job for a bad override."""
        try:
            over = parse_set(list(self.overrides))
            preset = over.pop("preset", self.preset)
            for k in ("sim.stage", "target", "seed"):
                if k in over:
                    raise ConfigError(f"{k}: set by the sweep grid, not by an override")
            return make_config(preset, over, {"stage": self.stage, "target": self.target, "seed": self.seed})
        except ConfigError as exc:
            where = f" (variant {self.variant!r})" if self.variant else ""
            raise SweepError(f"sweep run {self.name}{where}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["overrides"] = list(self.overrides)
        d["name"] = self.name
        return d


def _same_run(saved: dict[str, Any], cfg: TrainConfig) -> list[str]:
    """Fields (other than the stop conditions) where a saved config.json differs from ``cfg``."""
    try:
        old = flat_dict(TrainConfig.from_dict(saved))
    except (ConfigError, TypeError) as exc:
        return [f"config.json unreadable ({exc})"]
    new = flat_dict(cfg)
    return sorted(k for k in set(old) | set(new) if k not in STOP_FIELDS and old.get(k) != new.get(k))


def job_state(folder: Path, cfg: TrainConfig) -> str:
    """``done`` (final.pt with these stop conditions), ``resume`` (a checkpoint to continue) or
    ``new``; SweepError if the folder holds a run with another config."""
    cfg_path = folder / "config.json"
    if not cfg_path.exists():
        return "new"
    try:
        saved = json.loads(cfg_path.read_text())
    except (OSError, json.JSONDecodeError):
        saved = None
    if saved is not None:
        diff = _same_run(saved, cfg)
        if diff:
            raise SweepError(f"run folder {folder}: holds a run whose config differs in {diff}; "
                             f"use another sweep --out or remove the folder")
    if not (folder / "last.pt").exists():
        return "new"  # killed before its first checkpoint: start again
    if (folder / "final.pt").exists() and saved is not None and all(saved.get(k) == getattr(cfg, k) for k in STOP_FIELDS):
        return "done"
    return "resume"


def plan(spec: SweepSpec, root: Path) -> list[tuple[Job, str]]:
    """Every job with its state (raises SweepError before anything runs)."""
    return [(job, job_state(root / job.name, job.config())) for job in spec.jobs()]


def _prepare_job_folder(out: Path, cfg: TrainConfig, state: str, job_record: dict[str, Any]) -> None:
    """A job's run folder before training: resumed (stale model and evaluations dropped, config
    with the new stop conditions) or started afresh; ``sweep_job.json`` records the job."""
    from tb3nav.training.trainer import prepare_run_folder

    out.mkdir(parents=True, exist_ok=True)
    if state == "resume":
        # stale once the run trains on: the model, its greedy eval and its value bias
        for stale in ("final.pt", "eval.json", "qbias.json"):
            (out / stale).unlink(missing_ok=True)
        prepare_run_folder(out, resume=True, force=False)
        (out / "config.json").write_text(cfg.to_json() + "\n")
    else:
        prepare_run_folder(out, resume=False, force=True)
    (out / "sweep_job.json").write_text(json.dumps(job_record, indent=2) + "\n")


def run_job(job_d: dict[str, Any], root: str, eval_episodes: int = 200, bias_episodes: int = 100) -> dict[str, Any]:
    """Train (new or resumed), then evaluate one job; the body of a Ray task. Output of the
    trainer goes to ``RUN/train.log``. Returns the job's status record."""
    from tb3nav.training.trainer import Trainer

    job = Job(**{k: (tuple(v) if k == "overrides" else v) for k, v in job_d.items() if k != "name"})
    cfg = job.config()
    out = Path(root) / job.name
    t0 = time.time()
    rec: dict[str, Any] = {**job.to_dict(), "host": os.uname().nodename}
    try:
        state = job_state(out, cfg)
        rec["state_before"] = state
        if state != "done":
            out.mkdir(parents=True, exist_ok=True)
            with open(out / "train.log", "a") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                _prepare_job_folder(out, cfg, state, job.to_dict())
                print(f"tb3nav sweep: {job.name} ({state}) on {rec['host']}", flush=True)
                res = Trainer(cfg, out, resume=state == "resume", progress=False,
                              command=f"tb3nav sweep job {job.name}").run()
            rec["stop_reason"] = res["stop_reason"]
            if res["interrupted"]:
                rec.update(status="interrupted", wall_s=time.time() - t0)
                return rec
        if (out / "final.pt").exists():
            evaluate_run(out, cfg, eval_episodes, bias_episodes)
        rec.update(status="finished", wall_s=time.time() - t0)
    except Exception as exc:  # a failed run must not take the sweep down: it is reported
        rec.update(status="error", error=f"{type(exc).__name__}: {exc}", wall_s=time.time() - t0)
    return rec


def lockstep_key(job: Job) -> str | None:
    """The lockstep group key of a job (``training/lockstep.group_key``), or None if the lockstep
    trainer cannot batch its run (it then runs as a task of its own)."""
    from tb3nav.training.lockstep import LockstepError, check_supported, group_key

    cfg = job.config()
    try:
        check_supported(cfg)
    except LockstepError:
        return None
    return group_key(cfg)


def pack_groups(jobs: list[Job], workers: int, group_size: int = 40) -> list[list[Job]]:
    """Jobs packed into lockstep groups: jobs that share a :func:`lockstep_key` (same stage,
    network, optimiser, sim) in grid order, at most ``group_size`` per group, and split further
    (largest first) until there are at least ``workers`` groups where the jobs allow. A job the
    lockstep trainer cannot batch is a group of one."""
    if group_size < 1:
        raise SweepError(f"sweep group size: must be >= 1, got {group_size}")
    by_key: dict[str, list[Job]] = {}
    groups: list[list[Job]] = []
    for job in jobs:
        key = lockstep_key(job)
        if key is None:
            groups.append([job])
        else:
            by_key.setdefault(key, []).append(job)
    for members in by_key.values():
        n = -(-len(members) // group_size)
        size = -(-len(members) // n)
        groups += [members[i:i + size] for i in range(0, len(members), size)]
    while len(groups) < workers:
        big = max(range(len(groups)), key=lambda i: len(groups[i]), default=None)
        if big is None or len(groups[big]) < 2:
            break
        g = groups.pop(big)
        half = (len(g) + 1) // 2
        groups[big:big] = [g[:half], g[half:]]
    return groups


def run_group(jobs_d: list[dict[str, Any]], root: str, eval_episodes: int = 200,
              bias_episodes: int = 100) -> list[dict[str, Any]]:
    """Train a lockstep group (``training/lockstep.py``: every run new or resumed from its own
    ``last.pt``, finished runs skipped), then evaluate each finished run; the body of a Ray task.
    Trainer output goes to ``ROOT/groups/<first run>.log``. Returns the jobs' status records."""
    from tb3nav.training.lockstep import LockstepTrainer

    jobs = [Job(**{k: (tuple(v) if k == "overrides" else v) for k, v in d.items() if k != "name"}) for d in jobs_d]
    t0 = time.time()
    host = os.uname().nodename
    recs = {j.name: {**j.to_dict(), "host": host, "group": [x.name for x in jobs]} for j in jobs}
    try:
        train = []
        for job in jobs:
            cfg, out = job.config(), Path(root) / job.name
            state = job_state(out, cfg)
            recs[job.name]["state_before"] = state
            if state == "done":
                continue
            _prepare_job_folder(out, cfg, state, {**job.to_dict(), "group": recs[job.name]["group"]})
            train.append((job, cfg, out, state == "resume"))
        if train:
            log_path = Path(root) / "groups" / f"{jobs[0].name}.log"
            log_path.parent.mkdir(parents=True, exist_ok=True)
            with open(log_path, "a") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                print(f"tb3nav sweep: lockstep group of {len(train)} on {host}: "
                      f"{', '.join(j.name for j, *_ in train)}", flush=True)
                res = LockstepTrainer([(c, o) for _, c, o, _ in train], resume=[r for *_, r in train],
                                      commands=[f"tb3nav sweep job {j.name} (lockstep)" for j, *_ in train]).run()
            for (job, *_), r in zip(train, res):
                recs[job.name]["stop_reason"] = r["stop_reason"]
                if r["interrupted"]:
                    recs[job.name]["status"] = "interrupted"
        for job in jobs:
            if "status" in recs[job.name]:
                continue
            out = Path(root) / job.name
            if (out / "final.pt").exists():
                evaluate_run(out, job.config(), eval_episodes, bias_episodes)
            recs[job.name]["status"] = "finished"
    except Exception as exc:  # a failed group must not take the sweep down: its runs are reported
        for r in recs.values():
            r.setdefault("status", "error")
            if r["status"] != "finished":
                r.update(status="error", error=f"{type(exc).__name__}: {exc}")
    for r in recs.values():
        r["wall_s"] = time.time() - t0
    return [recs[j.name] for j in jobs]


def evaluate_run(out: Path, cfg: TrainConfig, eval_episodes: int, bias_episodes: int) -> None:
    """Cache ``eval.json`` (greedy eval, seed 0) and ``qbias.json`` (max-Q minus the realised
    discounted return on greedy episodes) of a finished run."""
    from tb3nav.training.evaluate import TorchPolicy, value_bias
    from tb3nav.training.rollout import run_set
    from tb3nav.training.worldsets import stage_set

    policy = None
    ev = out / "eval.json"
    if eval_episodes and not (ev.exists() and json.loads(ev.read_text()).get("episodes") == eval_episodes):
        policy = TorchPolicy(out / "final.pt")
        summary = run_set(policy, stage_set(cfg.sim.stage, eval_episodes, 0, policy.contract, cfg.sim.variant)).summary
        _write_json(ev, summary)
    qb = out / "qbias.json"
    if bias_episodes and not (qb.exists() and json.loads(qb.read_text()).get("episodes") == bias_episodes):
        policy = policy or TorchPolicy(out / "final.pt")
        d = value_bias(policy, cfg.sim.stage, episodes=bias_episodes, seed=0, gamma=cfg.learner.gamma, variant=cfg.sim.variant)
        _write_json(qb, {**d, "episodes": bias_episodes, "gamma": cfg.learner.gamma})


def _write_json(path: Path, d: dict[str, Any]) -> None:
    atomic_write_text(path, json.dumps(d, indent=2, sort_keys=True, default=str) + "\n")


def init_ray(address: str | None, workers: int | None):
    """Connect to ``address`` (or ``RAY_ADDRESS``) or start a local Ray on 127.0.0.1 with one
    worker per core (``workers`` overrides), no dashboard, no usage stats."""
    address = address or os.environ.get("RAY_ADDRESS") or None
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if not address:
        # Ray's switch for a single-machine "cluster": its node IP becomes the loopback address,
        # and every Ray server (GCS, raylet, workers, object manager) binds 127.0.0.1 only. Read
        # when ray is imported, hence set before the import.
        os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    try:
        import ray
    except ImportError as exc:
        raise SweepError(f"tb3nav sweep needs Ray: pip install 'tb3nav[sweep]' ({exc})") from None
    if address:
        ray.init(address=address, log_to_driver=False)
        return ray
    ray.init(num_cpus=int(workers or os.cpu_count() or 1), include_dashboard=False, log_to_driver=False)
    host = ray.get_runtime_context().gcs_address.rsplit(":", 1)[0]
    if host not in ("127.0.0.1", "localhost", "::1"):
        ray.shutdown()
        raise SweepError(f"local Ray started on {host}, not on 127.0.0.1 (ray was imported before tb3nav sweep "
                         f"set RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0); start it in a fresh process")
    return ray


def run_sweep(
    spec: SweepSpec,
    root: str | os.PathLike,
    address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    lockstep: bool = True,
    group_size: int = 40,
) -> list[dict[str, Any]]:
    """Run every job that is not finished as a Ray task (1 CPU each); with ``lockstep`` the jobs
    are packed into lockstep groups (:func:`pack_groups`, at least one per Ray CPU where the grid
    allows), one task per group. Returns the status records (also written to ``ROOT/sweep.json``)."""
    root = Path(root).resolve()
    root.mkdir(parents=True, exist_ok=True)
    jobs = plan(spec, root)
    records = {job.name: {**job.to_dict(), "status": "finished", "state_before": "done"}
               for job, state in jobs if state == "done"}
    todo = [(job, state) for job, state in jobs if state != "done" or spec.eval_episodes or spec.bias_episodes]
    todo = [(j, s) for j, s in todo if s != "done" or not _evaluated(root / j.name, spec)]
    _write_sweep_json(root, spec, jobs, records)
    if not todo:
        return [records[j.name] for j, _ in jobs]
    ray = init_ray(address, workers)
    bar = None
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(run_job)
        group_task = ray.remote(num_cpus=1, max_retries=0)(run_group)
        args = (str(root), spec.eval_episodes, spec.bias_episodes)
        if lockstep:
            cpus = int(ray.cluster_resources().get("CPU", 1))
            groups = pack_groups([j for j, _ in todo], cpus, group_size)
        else:
            groups = [[j] for j, _ in todo]
        pending = {(task.remote(g[0].to_dict(), *args) if len(g) == 1 else
                    group_task.remote([j.to_dict() for j in g], *args)): g for g in groups}
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), unit="run", dynamic_ncols=True, file=sys.stderr,
                       desc="sweep")
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                group = pending.pop(ref)
                try:
                    got = ray.get(ref)
                    recs = got if isinstance(got, list) else [got]
                except Exception as exc:  # the worker died (killed, out of memory)
                    recs = [{**job.to_dict(), "status": "error", "error": f"{type(exc).__name__}: {exc}"}
                            for job in group]
                for rec in recs:
                    records[rec["name"]] = rec
                    if on_result is not None:
                        on_result(rec)
                    if bar is not None:
                        bar.set_postfix_str(f"{rec['name']}: {rec['status']}", refresh=False)
                        bar.update(1)
                _write_sweep_json(root, spec, jobs, records)
    finally:
        if bar is not None:
            bar.close()
        if not address and not os.environ.get("RAY_ADDRESS"):
            ray.shutdown()
    return [records.get(j.name, {**j.to_dict(), "status": "not run"}) for j, _ in jobs]


def _evaluated(folder: Path, spec: SweepSpec) -> bool:
    def ok(name: str, n: int) -> bool:
        if not n:
            return True
        try:
            return json.loads((folder / name).read_text()).get("episodes") == n
        except (OSError, json.JSONDecodeError):
            return False

    return ok("eval.json", spec.eval_episodes) and ok("qbias.json", spec.bias_episodes)


def _write_sweep_json(root: Path, spec: SweepSpec, jobs: list[tuple[Job, str]], records: dict[str, dict]) -> None:
    runs = [records.get(j.name, {**j.to_dict(), "status": "pending", "state_before": s}) for j, s in jobs]
    _write_json(root / "sweep.json", {"spec": spec.to_dict(), "runs": runs})
