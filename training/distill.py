"""Supervised DAgger: distil the privileged teacher into a student network (issue 34).

Round 0: the teacher drives every env of the training mixture with injected noise
(``noise_prob``); rounds 1..K: the student drives, the teacher in control of a share ``beta_p ** r``
(Ross et al. 2011). The teacher labels every visited state (its action, and per first action its
best primitive cost); after each round the student is trained on the aggregated dataset, warm.
Chunks are pure functions of (config, round, chunk, the student) run as Ray tasks, appended in
index order (the same bytes for any number of workers). The run folder and resume:
docs/training.md, "Distilling the teacher" and "Module notes"."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from tb3nav.provenance import atomic_write_text
from tb3nav.training.train_config import ConfigError, TrainConfig, deep_merge, make_config

LABEL_MODES = ("hard", "soft")


@dataclass(frozen=True)
class DistillConfig:
    """Everything that defines a distillation run (saved as config.json).

    preset / train: the TrainConfig (worlds, DR, contract, student network, ``teacher`` fields);
    its mixture gets ``envs_per_slot`` robots per slot. rounds: DAgger rounds after round 0, of
    chunks_round0 / chunks_per_round chunks of chunk_steps vector steps. noise_prob: round 0's
    share of random actions; beta_p: the teacher's share of control in round r is beta_p ** r.
    label: hard (CE on the teacher's action) | soft (on softmax(-cost / soft_temperature_m),
    cost in m). updates_per_round: AdamW updates (lr, weight_decay) of batch_size rows of the
    aggregated dataset after each round; checkpoint_every: updates between checkpoints.
    """

    preset: str = "general"
    train: dict = field(default_factory=dict)
    seed: int = 0
    rounds: int = 4
    chunks_round0: int = 8
    chunks_per_round: int = 4
    chunk_steps: int = 500
    envs_per_slot: int = 2
    noise_prob: float = 0.2
    beta_p: float = 0.5
    label: str = "hard"
    soft_temperature_m: float = 0.05
    updates_per_round: int = 4000
    batch_size: int = 1024
    lr: float = 1e-3
    weight_decay: float = 1e-4
    checkpoint_every: int = 500
    torch_threads: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "train", dict(self.train))
        for name in ("rounds", "updates_per_round"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"distill {name}: must be >= 0")
        for name in ("chunks_round0", "chunks_per_round", "chunk_steps", "envs_per_slot", "batch_size",
                     "checkpoint_every", "torch_threads"):
            if not getattr(self, name) >= 1:
                raise ConfigError(f"distill {name}: must be >= 1")
        if not 0.0 <= self.noise_prob <= 1.0:
            raise ConfigError("distill noise_prob: must be in [0, 1]")
        if not 0.0 <= self.beta_p <= 1.0:
            raise ConfigError("distill beta_p: must be in [0, 1]")
        if self.label not in LABEL_MODES:
            raise ConfigError(f"distill label: {self.label!r} is not one of {list(LABEL_MODES)}")
        if not (self.soft_temperature_m > 0 and self.lr > 0 and self.weight_decay >= 0):
            raise ConfigError("distill soft_temperature_m / lr: must be > 0; weight_decay >= 0")
        self.train_config()  # ConfigError on a bad TrainConfig layer

    def train_config(self) -> TrainConfig:
        """The resolved TrainConfig of the worlds, contract and network (mixture envs_per_slot set)."""
        layer = deep_merge(self.train, {"mixture": {"envs_per_slot": self.envs_per_slot}, "seed": self.seed})
        return make_config(self.preset, layer)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["train"] = json.loads(json.dumps(self.train))
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "DistillConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"distill: unknown field(s) {unknown}")
        return cls(**d)

    def chunks_in(self, r: int) -> int:
        return self.chunks_round0 if r == 0 else self.chunks_per_round


def teacher_share(r: int, beta_p: float) -> float:
    """The teacher's share of control in DAgger round ``r`` (0-based): ``beta_p ** r`` (1 in round 0)."""
    if r < 0:
        raise ValueError(f"teacher_share: round {r} < 0")
    return float(beta_p) ** int(r)


def chunk_seed(seed: int, r: int, chunk: int) -> int:
    """The mixture's reset seed of chunk ``chunk`` of round ``r`` (independent of any worker)."""
    return int(np.random.SeedSequence([int(seed), int(r), int(chunk)]).generate_state(1)[0] & 0x7FFFFFFF)


def parse_distill_set(items: list[str]) -> dict[str, Any]:
    """``["rounds=3", "train.hidden=[128,128]", "train.teacher.horizon_s=4.8"]`` -> overrides (JSON
    values where they parse, else strings); ``train.X`` keys nest into the TrainConfig layer."""
    out: dict[str, Any] = {}
    types = {f.name: f.type for f in dataclasses.fields(DistillConfig)}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, value = (s.strip() for s in item.split("=", 1))
        try:
            parsed: Any = json.loads(value)
        except json.JSONDecodeError:
            parsed = value
        head, *rest = key.split(".")
        if head not in types:
            raise ConfigError(f"distill: unknown key {key!r} (fields: {sorted(types)})")
        if rest:
            if head != "train":
                raise ConfigError(f"--set {key}: only train.* keys nest")
            node = out.setdefault("train", {})
            for part in rest[:-1]:
                node = node.setdefault(part, {})
            node[rest[-1]] = parsed
        else:
            out[head] = parsed
    return out


# ---- the dataset --------------------------------------------------------------------------
class Dataset:
    """The aggregated DAgger dataset under ``root``: raw little-endian arrays appended chunk by
    chunk in (round, chunk) order, and ``meta.json`` naming the chunks written (atomic; the
    files are truncated to it when opened, so a torn append is dropped).

    Arrays per row: ``obs`` float32 (state_dim), ``label`` int8 (the teacher's action),
    ``action`` int8 (the action executed), ``cost`` float32 (num_actions; the teacher's best
    primitive cost per first action, m).
    """

    def __init__(self, root: str | os.PathLike, state_dim: int, num_actions: int) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.cols = {"obs": (np.float32, (int(state_dim),)), "label": (np.int8, ()), "action": (np.int8, ()),
                     "cost": (np.float32, (int(num_actions),))}
        meta_path = self.root / "meta.json"
        self.meta: dict[str, Any] = json.loads(meta_path.read_text()) if meta_path.exists() else {"rows": 0, "chunks": []}
        for name, (dt, shape) in self.cols.items():
            p = self._path(name)
            nbytes = self.meta["rows"] * int(np.prod(shape, dtype=np.int64)) * np.dtype(dt).itemsize
            with open(p, "ab") as f:
                f.truncate(nbytes)

    def _path(self, name: str) -> Path:
        return self.root / f"{name}.bin"

    @property
    def rows(self) -> int:
        return int(self.meta["rows"])

    def chunks_done(self, r: int) -> int:
        return sum(1 for c in self.meta["chunks"] if c["round"] == r)

    def append(self, r: int, chunk: int, data: dict[str, Any]) -> None:
        """Append one chunk's arrays (the next chunk of round ``r`` in index order)."""
        if chunk != self.chunks_done(r):
            raise ValueError(f"Dataset.append: chunk {chunk} of round {r}, expected {self.chunks_done(r)}")
        n = len(data["label"])
        for name, (dt, shape) in self.cols.items():
            arr = np.ascontiguousarray(data[name], dtype=np.dtype(dt).newbyteorder("<"))
            if arr.shape != (n, *shape):
                raise ValueError(f"Dataset.append: {name} of shape {arr.shape}, expected {(n, *shape)}")
            with open(self._path(name), "ab") as f:
                f.write(arr.tobytes())
                f.flush()
                os.fsync(f.fileno())
        self.meta["chunks"].append({"round": r, "chunk": chunk, "start": self.rows, "rows": n,
                                    "stats": data.get("stats", {})})
        self.meta["rows"] = self.rows + n
        atomic_write_text(self.root / "meta.json", json.dumps(self.meta, indent=1) + "\n")

    def rows_through(self, r: int) -> int:
        """Rows of rounds 0..r (the aggregated dataset the student is trained on after round r)."""
        return sum(c["rows"] for c in self.meta["chunks"] if c["round"] <= r)

    def array(self, name: str, rows: int | None = None) -> np.ndarray:
        """A read-only memory map of column ``name`` (its first ``rows`` rows)."""
        dt, shape = self.cols[name]
        n = self.rows if rows is None else int(rows)
        if n == 0:
            return np.zeros((0, *shape), dtype=dt)
        return np.memmap(self._path(name), dtype=np.dtype(dt).newbyteorder("<"), mode="r", shape=(n, *shape))

    def nbytes(self) -> int:
        return sum(self._path(name).stat().st_size for name in self.cols)


# ---- labelling ----------------------------------------------------------------------------
def teacher_costs(vteacher: Any) -> np.ndarray:
    """(num_envs, A) each env's best primitive cost per first action (m) after ``vteacher.act()``
    (the per-slot :attr:`Teacher.cost`)."""
    return vteacher.costs()


def student_actions(net: Any, obs: np.ndarray) -> np.ndarray:
    """Greedy actions of a torch network on states (N, state_dim)."""
    import torch

    with torch.no_grad():
        return net(torch.from_numpy(np.array(obs, dtype=np.float32))).argmax(dim=1).numpy()


def drive_and_label(env: Any, teacher: Any, obs: np.ndarray, steps: int, rng: np.random.Generator,
                    share: float, noise_prob: float, student: Callable[[np.ndarray], np.ndarray] | None
                    ) -> dict[str, Any]:
    """``steps`` vector steps of ``env`` from ``obs``; the teacher labels every state.

    Per env and step: with probability ``share`` the teacher's action is executed, else the
    student's (``student(obs)``; None: the teacher's); then with probability ``noise_prob`` a
    uniformly random action replaces it. Two uniform draws and one integer draw per env and
    step, whatever is on. Returns the rows (obs, label, action, cost) and outcome counts.
    """
    from tb3nav.sim.outcomes import OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_TIMEOUT

    n = int(env.num_envs)
    na = int(env.single_action_space.n)
    dim = obs.shape[1]
    out = {"obs": np.empty((steps, n, dim), np.float32), "label": np.empty((steps, n), np.int8),
           "action": np.empty((steps, n), np.int8), "cost": np.empty((steps, n, na), np.float32)}
    goals = collisions = timeouts = 0
    for t in range(steps):
        label = teacher.act().copy()
        cost = teacher_costs(teacher)
        u_share, u_noise, rand = rng.random(n), rng.random(n), rng.integers(0, na, size=n)
        own = label if student is None else np.asarray(student(obs), dtype=np.int64)
        act = np.where(u_share < share, label, own)
        act = np.where(u_noise < noise_prob, rand, act).astype(np.int64)
        out["obs"][t], out["label"][t], out["action"][t], out["cost"][t] = obs, label, act, cost
        obs, _, _, _, info = env.step(act)
        outcome = np.asarray(info["outcome"])
        goals += int((outcome == OUTCOME_GOAL).sum())
        collisions += int((outcome == OUTCOME_COLLISION).sum())
        timeouts += int((outcome == OUTCOME_TIMEOUT).sum())
    rows = {k: v.reshape(steps * n, *v.shape[2:]) for k, v in out.items()}
    rows["stats"] = {"goals": goals, "collisions": collisions, "timeouts": timeouts,
                     "teacher_executed": float((rows["action"] == rows["label"]).mean())}
    rows["last_obs"] = obs
    return rows


def label_chunk(dcfg_dict: dict[str, Any], r: int, chunk: int, weights: dict[str, Any] | None) -> dict[str, Any]:
    """Chunk ``chunk`` of round ``r``: a fresh training mixture reset from :func:`chunk_seed`, driven
    ``chunk_steps`` vector steps (round 0: the teacher with noise; later: the student, ``weights``,
    with the teacher's share :func:`teacher_share`), every state labelled. A pure function of its
    arguments (torch on one thread while it runs). Runs in a Ray worker or in-process."""
    import torch

    from tb3nav.training.envs import make_teacher, make_train_env

    t0 = time.perf_counter()
    dcfg = DistillConfig.from_dict(dcfg_dict)
    cfg = dcfg.train_config()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        student = None
        if r > 0:
            if weights is None:
                raise ValueError(f"label_chunk: round {r} needs the student's weights")
            from tb3nav.training.network import QNetwork

            net = QNetwork(cfg.contract.state.state_dim, cfg.contract.actions.num_actions, cfg.network_config())
            net.load_state_dict({k: torch.as_tensor(v) for k, v in weights.items()})
            net.eval()
            student = lambda o: student_actions(net, o)  # noqa: E731
        env = make_train_env(cfg)
        obs, _ = env.reset(seed=chunk_seed(dcfg.seed, r, chunk))
        teacher = make_teacher(cfg, env)
        rng = np.random.default_rng([dcfg.seed, r, chunk, 1])
        rows = drive_and_label(env, teacher, obs, dcfg.chunk_steps, rng, teacher_share(r, dcfg.beta_p),
                               dcfg.noise_prob if r == 0 else 0.0, student)
        env.close()
    finally:
        torch.set_num_threads(threads)
    rows.pop("last_obs")
    rows["stats"]["wall_s"] = round(time.perf_counter() - t0, 3)
    return rows


# ---- training -----------------------------------------------------------------------------
def distill_loss(logits: Any, label: Any, cost: Any, mode: str, temperature_m: float) -> Any:
    """Mean cross-entropy of ``logits`` (B, A) against the teacher: its action ``label`` (B,)
    (hard) or softmax(-(cost - min cost) / temperature) over its primitive costs (B, A; soft)."""
    import torch
    import torch.nn.functional as F

    if mode == "hard":
        return F.cross_entropy(logits, label)
    c = cost - cost.min(dim=1, keepdim=True).values
    target = torch.softmax(-c / temperature_m, dim=1)
    return -(target * torch.log_softmax(logits, dim=1)).sum(dim=1).mean()


def _update(net: Any, opt: Any, obs: np.ndarray, label: np.ndarray, cost: np.ndarray, rows: np.ndarray,
            dc: "DistillConfig") -> float:
    """One supervised update on dataset ``rows`` (sorted); returns the loss."""
    import torch

    x = torch.from_numpy(np.asarray(obs[rows]))
    y = torch.from_numpy(np.asarray(label[rows]).astype(np.int64))
    cst = torch.from_numpy(np.asarray(cost[rows])) if dc.label == "soft" else None
    loss = distill_loss(net(x), y, cst, dc.label, dc.soft_temperature_m)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return float(loss.item())


def batch_indices(seed: int, r: int, segment: int, updates: int, batch: int, rows: int) -> np.ndarray:
    """(updates, batch) uniform row indices of one training segment of round ``r`` (seeded)."""
    return np.random.default_rng([int(seed), int(r), int(segment), 2]).integers(0, rows, size=(updates, batch))


def _checkpoint(dcfg: DistillConfig, cfg: TrainConfig, net: Any, opt: Any, counters: dict[str, Any]) -> dict:
    """A tb3nav checkpoint (training/checkpoint.py layout) of the student."""
    from tb3nav.provenance import git_revision
    from tb3nav.training.checkpoint import CKPT_FORMAT

    c = cfg.contract
    sd = {k: v.detach().clone() for k, v in net.state_dict().items()}
    return {"format": CKPT_FORMAT, "model": sd, "target_model": sd, "network": net.config.to_dict(),
            "state_dim": c.state.state_dim, "num_actions": c.actions.num_actions, "contract": c.to_json(),
            "config": cfg.to_json(), "stage": cfg.sim.stage, "target_rule": cfg.target, "counters": dict(counters),
            "optimizer": opt.state_dict(), "distill": json.dumps(dcfg.to_dict(), sort_keys=True),
            "git_revision": git_revision() or ""}


def q_head_checkpoint(src: str | os.PathLike, dst: str | os.PathLike, scale: float, offset: float) -> Path:
    """A distilled student as a Q-network's start (``tb3nav train --set init_from=DST``): its output
    layer mapped onto the reward scale, Q(s, a) = scale x logit(s, a) + offset (scale > 0 keeps the
    greedy action; the trunk is unchanged). Writes ``dst`` (a tb3nav checkpoint)."""
    import torch

    from tb3nav.training.checkpoint import load_checkpoint, save_checkpoint

    if not (math.isfinite(scale) and scale > 0 and math.isfinite(offset)):
        raise ConfigError(f"q head: scale must be > 0 and offset finite, got {scale}, {offset}")
    ck = load_checkpoint(src)
    sd = dict(ck["model"])
    heads = sorted({k.rsplit(".", 1)[0] for k in sd if k.startswith("net.") and k.endswith(".weight")},
                   key=lambda k: int(k.split(".")[1]))
    last = heads[-1]  # the output Linear (QNetwork.net[-1])
    sd[f"{last}.weight"] = sd[f"{last}.weight"] * scale
    sd[f"{last}.bias"] = sd[f"{last}.bias"] * scale + offset
    out = {**ck, "model": {k: v.clone() if isinstance(v, torch.Tensor) else v for k, v in sd.items()},
           "counters": {**dict(ck.get("counters", {})), "q_head": {"from": str(src), "scale": scale, "offset": offset}}}
    out["target_model"] = out["model"]
    out.pop("optimizer", None)
    save_checkpoint(Path(dst), out)
    return Path(dst)


class RunFolderExists(RuntimeError):
    """--out already holds a run (resume it or choose another folder)."""


def extends_rounds(old: dict[str, Any], new: dict[str, Any]) -> bool:
    """True when ``new`` is ``old`` with more DAgger rounds (nothing else changed): a resumed run
    keeps rounds 0..old's and labels the rest, the bytes a run started with ``new`` writes."""
    same = {k: v for k, v in old.items() if k != "rounds"} == {k: v for k, v in new.items() if k != "rounds"}
    return same and int(new.get("rounds", 0)) > int(old.get("rounds", 0))


def refit_config(dcfg: DistillConfig, label: str | None = None,
                 temperature_m: float | None = None) -> tuple[DistillConfig, str]:
    """A final fit's config with another label mode and soft-label temperature (m; None: the
    run's), and its file name before the update count ("", "soft-", "soft-t0.2-"); ConfigError
    on a mode it does not know, a temperature <= 0, or a temperature for hard labels."""
    dc = dcfg if label in (None, dcfg.label) else dataclasses.replace(dcfg, label=label)
    if dc.label not in LABEL_MODES:
        raise ConfigError(f"refit label: {dc.label!r} is not one of {list(LABEL_MODES)}")
    if temperature_m is None or float(temperature_m) == dc.soft_temperature_m:
        return dc, "" if dc.label == dcfg.label else f"{dc.label}-"
    if not (float(temperature_m) > 0 and math.isfinite(float(temperature_m))):
        raise ConfigError(f"refit temperature: must be > 0 m, got {temperature_m!r}")
    if dc.label != "soft":
        raise ConfigError("refit temperature: only soft labels have one (--refit-label soft)")
    dc = dataclasses.replace(dc, soft_temperature_m=float(temperature_m))
    return dc, f"{dc.label}-t{dc.soft_temperature_m:g}-"


class Distiller:
    """One distillation run in ``out`` (see the module docstring)."""

    def __init__(self, dcfg: DistillConfig, out: str | os.PathLike, workers: int = 0, address: str | None = None,
                 resume: bool = False, log: Callable[[str], None] | None = None) -> None:
        self.dcfg, self.out, self.workers, self.address = dcfg, Path(out), int(workers), address
        self.cfg = dcfg.train_config()
        self.out.mkdir(parents=True, exist_ok=True)
        cfg_path = self.out / "config.json"
        saved = {"distill": dcfg.to_dict(), "train": self.cfg.to_dict()}
        extended = False
        if cfg_path.exists():
            if not resume:
                raise RunFolderExists(f"{self.out}: already holds a run (config.json); resume it or use another --out")
            old = json.loads(cfg_path.read_text())
            extended = extends_rounds(old["distill"], saved["distill"])
            if old["distill"] != saved["distill"] and not extended:
                raise ConfigError(f"{self.out}: resume with a different config (saved {old['distill']}); only "
                                  f"rounds may grow (more DAgger rounds on the kept ones)")
        else:
            atomic_write_text(cfg_path, json.dumps(saved, indent=2, sort_keys=True) + "\n")
        c = self.cfg.contract
        self.data = Dataset(self.out / "dataset", c.state.state_dim, c.actions.num_actions)
        (self.out / "rounds").mkdir(exist_ok=True)
        self._log = log
        self._ray = None
        self.report: dict[str, Any] = {"rounds": []}
        rp = self.out / "report.json"
        if resume and rp.exists():
            self.report = json.loads(rp.read_text())
        if extended:  # the earlier length's final fits stay on record; then the config grows
            self.report.setdefault("extended", []).append(
                {"from_rounds": int(old["distill"]["rounds"]), "to_rounds": dcfg.rounds,
                 "refits_before": self.report.pop("refits", {})})
            self._write_report()
            atomic_write_text(cfg_path, json.dumps(saved, indent=2, sort_keys=True) + "\n")

    def log(self, msg: str) -> None:
        line = f"[{time.strftime('%H:%M:%S')}] {msg}"
        with open(self.out / "log.txt", "a") as f:
            f.write(line + "\n")
        (self._log or (lambda s: print(s, file=sys.stderr, flush=True)))(line)

    # ---- labelling ----------------------------------------------------------------------
    def _weights_for(self, r: int) -> dict[str, np.ndarray] | None:
        if r == 0:
            return None
        from tb3nav.training.checkpoint import load_checkpoint

        ck = load_checkpoint(self.out / "rounds" / f"student-r{r - 1}.pt")
        return {k: v.numpy() for k, v in ck["model"].items()}

    def label_round(self, r: int) -> dict[str, Any]:
        """Label the chunks of round ``r`` not in the dataset yet (Ray or in-process), in order."""
        todo = list(range(self.data.chunks_done(r), self.dcfg.chunks_in(r)))
        if not todo:
            return {}
        weights = self._weights_for(r)
        d = self.dcfg.to_dict()
        t0 = time.perf_counter()
        rows0 = self.data.rows
        if self.workers <= 0:
            for c in todo:
                self.data.append(r, c, label_chunk(d, r, c, weights))
        else:
            ray = self._init_ray()
            task = ray.remote(num_cpus=1, max_retries=0)(label_chunk)
            wref = ray.put(weights)
            refs = {task.remote(d, r, c, wref): c for c in todo}
            held: dict[int, dict] = {}
            nxt = todo[0]
            pending = list(refs)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    held[refs[ref]] = ray.get(ref)
                while nxt in held:  # written in index order as soon as the prefix is complete
                    self.data.append(r, nxt, held.pop(nxt))
                    nxt += 1
        wall = time.perf_counter() - t0
        labels = self.data.rows - rows0
        return {"labels": labels, "label_wall_s": round(wall, 1), "labels_per_s": round(labels / max(wall, 1e-9), 1)}

    def _init_ray(self):
        if self._ray is None:
            from tb3nav.training.sweep import init_ray

            self._ray = init_ray(self.address, self.workers)
        return self._ray

    # ---- training -----------------------------------------------------------------------
    def _net_and_opt(self):
        import torch

        from tb3nav.training.network import QNetwork

        c = self.cfg.contract
        torch.manual_seed(self.dcfg.seed)
        net = QNetwork(c.state.state_dim, c.actions.num_actions, self.cfg.network_config())
        opt = torch.optim.AdamW(net.parameters(), lr=self.dcfg.lr, weight_decay=self.dcfg.weight_decay)
        return net, opt

    def _load_into(self, path: Path, net: Any, opt: Any) -> dict[str, Any]:
        from tb3nav.training.checkpoint import load_checkpoint

        ck = load_checkpoint(path)
        net.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        return dict(ck["counters"])

    def train_round(self, r: int, net: Any, opt: Any) -> dict[str, Any]:
        """``updates_per_round`` updates on rounds 0..r's rows; resumes from last.pt inside round r."""
        import torch

        from tb3nav.training.checkpoint import save_checkpoint

        dc = self.dcfg
        rows = self.data.rows_through(r)
        seg_len = dc.checkpoint_every
        nseg = -(-dc.updates_per_round // seg_len)
        start_seg = 0
        last = self.out / "last.pt"
        if last.exists():
            from tb3nav.training.checkpoint import load_checkpoint

            ck = load_checkpoint(last)
            if ck["counters"].get("round") == r:
                self._load_into(last, net, opt)
                start_seg = int(ck["counters"]["segments_done"])
        obs, label, cost = self.data.array("obs", rows), self.data.array("label", rows), self.data.array("cost", rows)
        net.train()
        t0 = time.perf_counter()
        losses: list[float] = []
        for seg in range(start_seg, nseg):
            n_up = min(seg_len, dc.updates_per_round - seg * seg_len)
            idx = batch_indices(dc.seed, r, seg, n_up, dc.batch_size, rows)
            for u in range(n_up):
                losses.append(_update(net, opt, obs, label, cost, np.sort(idx[u]), dc))  # sorted memory-map reads
            counters = {"round": r, "segments_done": seg + 1, "rows": rows}
            save_checkpoint(last, _checkpoint(dc, self.cfg, net, opt, counters))
        wall = time.perf_counter() - t0
        acc = self.accuracy(net, r)
        return {"train_rows": rows, "train_wall_s": round(wall, 1), "updates": dc.updates_per_round,
                "mean_loss_last_segment": round(float(np.mean(losses[-seg_len:])), 4) if losses else None,
                "label_accuracy_round": acc}

    def accuracy(self, net: Any, r: int) -> float:
        """The student's agreement with the teacher's labels on round ``r``'s rows (greedy)."""
        chunks = [c for c in self.data.meta["chunks"] if c["round"] == r]
        lo, hi = chunks[0]["start"], chunks[-1]["start"] + chunks[-1]["rows"]
        obs = self.data.array("obs", hi)[lo:hi]
        label = self.data.array("label", hi)[lo:hi]
        net.eval()
        pred = np.concatenate([student_actions(net, obs[i:i + 65536]) for i in range(0, hi - lo, 65536)])
        net.train()
        return round(float((pred == label).mean()), 4)

    # ---- the run ------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        import torch

        from tb3nav.training.checkpoint import save_checkpoint

        dc = self.dcfg
        torch.set_num_threads(dc.torch_threads)
        net, opt = self._net_and_opt()
        done_rounds = {int(x["round"]) for x in self.report["rounds"] if "train_wall_s" in x}
        try:
            for r in range(dc.rounds + 1):
                student_path = self.out / "rounds" / f"student-r{r}.pt"
                if student_path.exists() and r in done_rounds:
                    self._load_into(student_path, net, opt)
                    continue
                entry = {"round": r, "teacher_share": teacher_share(r, dc.beta_p),
                         "noise_prob": dc.noise_prob if r == 0 else 0.0}
                earlier = [x for x in self.report["rounds"] if x["round"] == r]  # labelled before a resume
                if earlier:
                    entry.update({k: earlier[0][k] for k in ("labels", "label_wall_s", "labels_per_s")
                                  if k in earlier[0]})
                self.log(f"round {r}: labelling {dc.chunks_in(r)} chunks (teacher share {entry['teacher_share']:.3f})")
                done = self.label_round(r)
                if done:  # labels/s over all of this round's labelling (a resumed round adds its parts)
                    entry["labels"] = entry.get("labels", 0) + done["labels"]
                    entry["label_wall_s"] = round(entry.get("label_wall_s", 0.0) + done["label_wall_s"], 1)
                    entry["labels_per_s"] = round(entry["labels"] / max(entry["label_wall_s"], 1e-9), 1)
                chunks = [c for c in self.data.meta["chunks"] if c["round"] == r]
                entry["round_labels"] = sum(c["rows"] for c in chunks)
                entry["driven"] = {k: sum(c["stats"][k] for c in chunks) for k in ("goals", "collisions", "timeouts")}
                entry["teacher_executed"] = round(float(np.mean([c["stats"]["teacher_executed"] for c in chunks])), 4)
                entry["chunk_wall_s_sum"] = round(sum(c["stats"]["wall_s"] for c in chunks), 1)
                self.log(f"round {r}: {entry}")
                self.report["rounds"] = [x for x in self.report["rounds"] if x["round"] != r] + [dict(entry)]
                self._write_report()  # the labelling's numbers survive a kill during training
                entry.update(self.train_round(r, net, opt))
                save_checkpoint(student_path, _checkpoint(dc, self.cfg, net, opt, {"round": r, "rows": entry["train_rows"]}))
                self.report["rounds"] = [x for x in self.report["rounds"] if x["round"] != r] + [entry]
                self._write_report()
                self.log(f"round {r}: trained {entry['updates']} updates in {entry['train_wall_s']} s, "
                         f"accuracy on round {r} {entry['label_accuracy_round']}")
            save_checkpoint(self.out / "final.pt", _checkpoint(dc, self.cfg, net, opt, {"round": dc.rounds}))
        finally:
            if self._ray is not None:
                self._ray.shutdown()
        rs = self.report["rounds"]
        self.report["summary"] = {
            "labels": self.data.rows, "dataset_bytes": self.data.nbytes(),
            "label_wall_s": round(sum(x.get("label_wall_s", 0.0) for x in rs), 1),
            "train_wall_s": round(sum(x.get("train_wall_s", 0.0) for x in rs), 1),
        }
        s = self.report["summary"]
        s["labels_per_s"] = round(s["labels"] / max(s["label_wall_s"], 1e-9), 1)
        self._write_report()
        self.log(f"done: {s}")
        return self.report

    def refit(self, updates: int, label: str | None = None, temperature_m: float | None = None) -> Path:
        """After the run: ``updates`` more updates of ``final.pt`` on the whole aggregated dataset
        with the learning rate decayed on a cosine from ``lr`` to 0 (DAgger's last fit on the
        aggregate); seeded (round index ``rounds + 1``). ``label`` / ``temperature_m``: the loss's
        label mode and soft-label temperature (None: the run's; the stored costs give any soft
        label without relabelling). Writes ``refit-<updates>.pt``, ``refit-<label>-<updates>.pt``
        for another mode, ``refit-<label>-t<temperature>-<updates>.pt`` for another temperature."""
        import torch

        from tb3nav.training.checkpoint import save_checkpoint

        dc, prefix = refit_config(self.dcfg, label, temperature_m)
        if not (self.out / "final.pt").exists():
            raise RuntimeError(f"{self.out}: no final.pt to refit (finish the run first)")
        torch.set_num_threads(dc.torch_threads)
        net, opt = self._net_and_opt()
        self._load_into(self.out / "final.pt", net, opt)
        rows = self.data.rows
        obs, label, cost = self.data.array("obs"), self.data.array("label"), self.data.array("cost")
        t0 = time.perf_counter()
        net.train()
        r = dc.rounds + 1
        losses = []
        seg_len = dc.checkpoint_every
        for seg in range(-(-updates // seg_len)):
            n_up = min(seg_len, updates - seg * seg_len)
            idx = batch_indices(dc.seed, r, seg, n_up, dc.batch_size, rows)
            for u in range(n_up):
                k = seg * seg_len + u
                for g in opt.param_groups:
                    g["lr"] = dc.lr * 0.5 * (1.0 + math.cos(math.pi * k / updates))
                losses.append(_update(net, opt, obs, label, cost, np.sort(idx[u]), dc))
        wall = time.perf_counter() - t0
        for g in opt.param_groups:
            g["lr"] = dc.lr
        name = f"{prefix}{updates}"
        path = self.out / f"refit-{name}.pt"
        save_checkpoint(path, _checkpoint(dc, self.cfg, net, opt, {"round": dc.rounds, "refit_updates": updates}))
        acc = [self.accuracy(net, q) for q in range(dc.rounds + 1)]
        self.report.setdefault("refits", {})[name] = {
            "train_wall_s": round(wall, 1), "mean_loss_last_segment": round(float(np.mean(losses[-seg_len:])), 4),
            "label_accuracy_per_round": acc}
        self._write_report()
        self.log(f"refit: {updates} updates in {wall:.1f} s -> {path.name}, accuracy per round {acc}")
        return path

    def _write_report(self) -> None:
        atomic_write_text(self.out / "report.json", json.dumps(self.report, indent=1, sort_keys=True) + "\n")
