"""Training configuration: typed sub-configs, presets and checked overrides.

Precedence: preset (``fast`` | ``paper`` | ``paper_v0`` | ``general``) -> ``--config FILE`` ->
typed CLI flags -> ``--set key=value``. Keys are dotted paths (``learner.lr``,
``sim.dr.random_start``, ``teacher.planner.horizon_s``); the flat names of config.json files
written before the sub-configs (``lr``, ``random_start``, ``teacher_label_share``) are aliases
(:data:`FLAT_ALIASES`). Errors name the dotted key. The resolved config is saved as config.json
and in every checkpoint; docs/training.md (CLI, "Configuration") has the layout.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from tb3nav.core.contract import REDUCTION_MODES, ContractError, PolicyContract, StateSpec
from tb3nav.sim.mixture import MixtureConfig
from tb3nav.sim.sim_config import DomainRandomization, SimConfig
from tb3nav.sim.reward import ProgressRewards
from tb3nav.sim.teacher import TeacherConfig
from tb3nav.training.targets import TARGET_RULES

PRESETS = ("fast", "paper", "paper_v0", "general")
STAGES = (1, 2, 3, 4)
WORLD_SOURCES = ("stage", "mixture")
OPTIMIZERS = ("rmsprop", "adam")
LOSSES = ("mse", "huber")
EPSILON_SCHEDULES = ("episode", "linear")
TARGET_SYNCS = ("updates", "episode")
LOSS_OUTPUTS = ("taken", "all")
INITS = ("torch", "lecun_uniform")
DEVICES = ("auto", "cpu", "cuda")
LABEL_WORLDS = ("all", "static")  # teacher.label_worlds: every world, or those without moving obstacles


class ConfigError(ValueError):
    """A bad training configuration (unknown key, wrong type or out-of-range value)."""


def _choice(name: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        raise ConfigError(f"{name}: {value!r} is not one of {list(allowed)}")


def _check(name: str, ok: bool, why: str) -> None:
    if not ok:
        raise ConfigError(f"{name}: {why}")


@dataclass(frozen=True)
class LearnerConfig:
    """The DQN learner: optimiser, loss, TD target and update schedule.

    ``target_update`` counts gradient updates; ``updates_per_step`` is per vector-env step;
    ``reward_scale`` multiplies rewards before learning; ``device`` holds nets, replay, updates.
    """

    optimizer: str = "rmsprop"
    lr: float = 0.00025
    rms_alpha: float = 0.9
    opt_eps: float = 1e-6
    fused_optimizer: bool = True  # Adam as torch's fused kernel (same rule; see `tb3nav bench learner`)
    loss: str = "mse"
    huber_delta: float = 1.0
    grad_clip: float = 0.0  # max grad norm, 0 = off
    l2_weight: float = 0.0  # weight of the L2 penalty on the online net's weights (sum of squares)
    gamma: float = 0.99
    n_step: int = 1  # n-step returns (1 = the paper's one-step TD target); see replay.NStepFolder
    reward_scale: float = 1.0
    goal_is_terminal: bool = True  # in new_goal mode, do not bootstrap across a goal switch
    batch_size: int = 64
    updates_per_step: int = 1
    target_update: int = 2000  # hard update every N updates (tau == 1, robotis_compat.target_sync updates)
    tau: float = 1.0  # < 1: Polyak averaging after every update instead
    device: str = "auto"  # auto (cuda if torch sees a GPU, else cpu) | cpu | cuda
    torch_threads: int = 1

    def __post_init__(self) -> None:
        _choice("learner.optimizer", self.optimizer, OPTIMIZERS)
        _choice("learner.loss", self.loss, LOSSES)
        _choice("learner.device", self.device, DEVICES)
        for name in ("batch_size", "target_update", "torch_threads"):
            _check(f"learner.{name}", getattr(self, name) >= 1, "must be >= 1")
        _check("learner.updates_per_step", self.updates_per_step >= 0, "must be >= 0")
        _check("learner.lr", self.lr > 0 and math.isfinite(self.lr), "must be > 0")
        _check("learner.gamma", 0.0 <= self.gamma <= 1.0, "must be in [0, 1]")
        _check("learner.n_step", 1 <= self.n_step <= 20, "must be in 1..20")
        _check("learner.tau", 0.0 < self.tau <= 1.0, "must be in (0, 1]")
        _check("learner.rms_alpha", 0.0 < self.rms_alpha < 1.0, "must be in (0, 1)")
        _check("learner.opt_eps", self.opt_eps > 0, "must be > 0")
        _check("learner.huber_delta", self.huber_delta > 0, "must be > 0")
        _check("learner.grad_clip", self.grad_clip >= 0, "must be >= 0")
        _check("learner.l2_weight", math.isfinite(self.l2_weight) and self.l2_weight >= 0, "must be >= 0")
        _check("learner.reward_scale", self.reward_scale > 0 and math.isfinite(self.reward_scale), "must be > 0")


@dataclass(frozen=True)
class ReplayConfig:
    """The replay buffer: size, warm-up, and prioritised sampling (Schaul et al. 2016; off)."""

    buffer_size: int = 1_000_000
    train_start: int = 64  # transitions in the buffer before the first update
    prioritized: bool = False  # draw batches by |TD error|^per_alpha, importance-weighted (else uniform)
    per_alpha: float = 0.6  # 0 = uniform, 1 = proportional to |TD error|
    per_beta_start: float = 0.4  # importance-weight exponent at the start, annealed linearly to 1
    per_beta_steps: int = 5_000_000  # env steps over which beta reaches 1

    def __post_init__(self) -> None:
        _check("replay.buffer_size", self.buffer_size >= 1, "must be >= 1")
        _check("replay.per_beta_steps", self.per_beta_steps >= 1, "must be >= 1")
        _check("replay.train_start", self.train_start >= 0, "must be >= 0")
        _check("replay.per_alpha", 0.0 <= self.per_alpha <= 1.0, "must be in [0, 1]")
        _check("replay.per_beta_start", 0.0 <= self.per_beta_start <= 1.0, "must be in [0, 1]")


@dataclass(frozen=True)
class ExplorationConfig:
    """Epsilon-greedy exploration: ``epsilon_decay`` is a factor per finished episode (schedule
    ``episode``), ``epsilon_decay_steps`` env steps of a linear decay (schedule ``linear``)."""

    epsilon_schedule: str = "episode"
    epsilon_start: float = 1.0
    epsilon_min: float = 0.05
    epsilon_decay: float = 0.99
    epsilon_decay_steps: int = 100_000

    def __post_init__(self) -> None:
        _choice("exploration.epsilon_schedule", self.epsilon_schedule, EPSILON_SCHEDULES)
        _check("exploration.epsilon_decay_steps", self.epsilon_decay_steps >= 1, "must be >= 1")
        _check("exploration.epsilon_start", 0.0 <= self.epsilon_start <= 1.0, "must be in [0, 1]")
        _check("exploration.epsilon_min", 0.0 <= self.epsilon_min <= self.epsilon_start,
               "must be in [0, epsilon_start]")
        _check("exploration.epsilon_decay", 0.0 < self.epsilon_decay <= 1.0, "must be in (0, 1]")


@dataclass(frozen=True)
class TeacherUse:
    """Learning from the privileged teacher (DQfD; docs/training.md): demonstrations, its share of
    the agent's actions, its labels of the agent's states (DAgger), and the planner's parameters.

    ``margin`` is in Q units (reward x learner.reward_scale); ``*_steps`` count env steps over
    all envs; ``demo_share`` is the share of every later batch drawn from the demonstrations.
    """

    demo_steps: int = 0
    pretrain_updates: int = 0  # updates on the demonstrations alone before the agent acts
    demo_share: float = 0.0
    margin: float = 0.05
    margin_weight: float = 0.0  # weight of the large-margin loss, 0 = off
    explore_start: float = 0.0  # share of the agent's env actions the teacher takes at the start
    explore_steps: int = 1_000_000  # env steps over which that share decays linearly to 0
    label_share: float = 0.0  # share of the agent's own env steps the teacher labels (margin loss)
    label_worlds: str = "all"  # all | static: label only in worlds without moving obstacles
    planner: TeacherConfig = field(default_factory=TeacherConfig)

    def __post_init__(self) -> None:
        for name in ("demo_steps", "pretrain_updates"):
            _check(f"teacher.{name}", getattr(self, name) >= 0, "must be >= 0")
        _check("teacher.explore_steps", self.explore_steps >= 1, "must be >= 1")
        _check("teacher.demo_share", 0.0 <= self.demo_share < 1.0, "must be in [0, 1)")
        _check("teacher.explore_start", 0.0 <= self.explore_start <= 1.0, "must be in [0, 1]")
        _check("teacher.label_share", 0.0 <= self.label_share <= 1.0, "must be in [0, 1]")
        _choice("teacher.label_worlds", self.label_worlds, LABEL_WORLDS)
        for name in ("margin", "margin_weight"):
            _check(f"teacher.{name}", math.isfinite(getattr(self, name)) and getattr(self, name) >= 0, "must be >= 0")
        if self.label_share > 0 and self.margin_weight <= 0:
            raise ConfigError("teacher.label_share: the labels feed only the margin loss; "
                              "set teacher.margin_weight > 0")
        if self.label_worlds != "all" and not self.label_share:
            raise ConfigError("teacher.label_worlds: restricts the teacher's labels; set teacher.label_share > 0")
        if (self.pretrain_updates or self.demo_share) and not self.demo_steps:
            raise ConfigError("teacher.pretrain_updates/demo_share: need demonstrations (teacher.demo_steps > 0)")

    @property
    def asked(self) -> bool:
        """Whether the run asks the teacher (any of :data:`TEACHER_FIELDS` > 0)."""
        return any(getattr(self, key.split(".")[1]) for key in TEACHER_FIELDS)


# The teacher fields that make a run ask the teacher (any of them > 0): demonstrations, its
# share of the agent's actions, its labels of the agent's states.
TEACHER_FIELDS = ("teacher.demo_steps", "teacher.explore_start", "teacher.label_share")


@dataclass(frozen=True)
class Bookkeeping:
    """Checkpoints and logs. ``checkpoint_every`` counts episodes; with ``exact_resume`` last.pt
    also holds the env's state and the episode in flight, and the replay is saved beside it."""

    checkpoint_every: int = 100
    keep_checkpoints: bool = False  # also keep each checkpoint (weights) as checkpoints/ep<N>.pt
    exact_resume: bool = False
    tensorboard: bool = True

    def __post_init__(self) -> None:
        _check("bookkeeping.checkpoint_every", self.checkpoint_every >= 0, "must be >= 0")


@dataclass(frozen=True)
class RobotisCompat:
    """The ROBOTIS ROS 1 loop's choices (the ``paper`` preset; each cited in docs/training.md)."""

    target_sync: str = "updates"  # updates: every learner.target_update updates | episode: at every episode end
    online_bootstrap_steps: int = 0  # bootstrap from the online net while ROBOTIS's global_step <= this
    loss_outputs: str = "taken"  # taken: loss on Q(s, a) only | all: Keras MSE over all outputs
    terminal_rows: bool = False  # loss_outputs all: add ROBOTIS's row (s', [r]*A) per terminal transition
    keras_batches: bool = False  # loss_outputs all: fit the rows in shuffled batches (Keras fit)
    init: str = "torch"  # weight init of a fresh network: torch (nn.Linear default) | lecun_uniform (Keras)

    def __post_init__(self) -> None:
        _choice("robotis_compat.target_sync", self.target_sync, TARGET_SYNCS)
        _choice("robotis_compat.loss_outputs", self.loss_outputs, LOSS_OUTPUTS)
        _choice("robotis_compat.init", self.init, INITS)
        _check("robotis_compat.online_bootstrap_steps", self.online_bootstrap_steps >= 0, "must be >= 0")
        if self.loss_outputs == "taken" and (self.terminal_rows or self.keras_batches):
            raise ConfigError("robotis_compat.terminal_rows/keras_batches: need robotis_compat.loss_outputs=all "
                              "(they shape the Keras rows)")


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run (defaults = the ``fast`` preset's base).

    The simulator (stage, contract, episode length, domain randomisation, reward) is ``sim``;
    ``worlds="mixture"`` trains on ``mixture``'s worlds instead of ``sim.stage``'s.
    """

    preset: str = "fast"
    target: str = "double"  # double | dqn
    seed: int = 0
    # stop conditions (first reached wins; 0 = no limit); minutes are wall clock
    episodes: int = 2000
    minutes: float = 0.0
    total_steps: int = 0  # env steps summed over envs
    num_envs: int = 1
    worlds: str = "stage"  # stage (one world: sim.stage) | mixture (stages + procedural worlds)
    guard: bool = False  # train as deployed: the runtime's safety rules between policy and sim
    init_from: str = ""  # checkpoint whose weights start the run (curriculum), "" = random
    # network (training.network.NetworkConfig): MLP, dueling heads, a circular conv over the beams
    hidden: tuple[int, ...] = (64, 64)
    dropout: float = 0.2
    activation: str = "relu"
    dueling: bool = False
    conv_channels: tuple[int, ...] = ()
    conv_kernel: int = 5
    conv_rates: bool = False
    # warm start from a narrower state this one min-pools to (training/pooling.py); None = off
    pool_from: StateSpec | None = None
    sim: SimConfig = field(default_factory=SimConfig)
    mixture: MixtureConfig = field(default_factory=MixtureConfig)
    learner: LearnerConfig = field(default_factory=LearnerConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)
    exploration: ExplorationConfig = field(default_factory=ExplorationConfig)
    teacher: TeacherUse = field(default_factory=TeacherUse)
    bookkeeping: Bookkeeping = field(default_factory=Bookkeeping)
    robotis_compat: RobotisCompat = field(default_factory=RobotisCompat)

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "conv_channels", tuple(int(c) for c in self.conv_channels))
        for (owner, name), klass in _NODES.items():
            if owner is TrainConfig and not isinstance(getattr(self, name), klass):
                raise ConfigError(f"{name}: expected a {klass.__name__}, got {type(getattr(self, name)).__name__} "
                                  f"(TrainConfig.from_dict takes mappings)")
        if self.pool_from is not None and not isinstance(self.pool_from, StateSpec):
            raise ConfigError(f"pool_from: expected a StateSpec or None, got {type(self.pool_from).__name__}")
        _choice("preset", self.preset, PRESETS)
        _choice("target", self.target, TARGET_RULES)
        _choice("worlds", self.worlds, WORLD_SOURCES)
        _choice("activation", self.activation, ("relu", "tanh", "elu"))
        _check("episodes", self.episodes >= 0, "must be >= 0")
        _check("total_steps", self.total_steps >= 0, "must be >= 0")
        _check("num_envs", self.num_envs >= 1, "must be >= 1")
        _check("minutes", math.isfinite(self.minutes) and self.minutes >= 0, "must be >= 0")
        _check("dropout", 0.0 <= self.dropout < 1.0, "must be in [0, 1)")
        _check("hidden", len(self.hidden) >= 1 and all(h >= 1 for h in self.hidden), "need >= 1 layer of width >= 1")
        if self.episodes == 0 and self.minutes == 0 and self.total_steps == 0:
            raise ConfigError("episodes/minutes/total_steps: at least one stop condition must be > 0")
        self._check_across()
        self.pool_groups()  # ConfigError if pool_from is not a pooling of this run's state
        if self.conv_channels:
            self.network_config()  # ConfigError on a bad conv (kernel, pooling)

    def _check_across(self) -> None:
        """Settings of one sub-config that another's rule out."""
        ln, rc, rp, te = self.learner, self.robotis_compat, self.replay, self.teacher
        if ln.n_step > 1 and rc.loss_outputs == "all":
            raise ConfigError("learner.n_step: > 1 needs robotis_compat.loss_outputs=taken "
                              "(ROBOTIS's Keras rows are one-step)")
        if rc.target_sync == "episode" and ln.tau < 1.0:
            raise ConfigError("robotis_compat.target_sync: 'episode' is a hard copy; it needs learner.tau = 1")
        if rp.prioritized and te.demo_share > 0:
            raise ConfigError("replay.prioritized: not with teacher.demo_share > 0 (the demonstration share is "
                              "drawn uniformly)")
        if rp.prioritized and rc.loss_outputs == "all":
            raise ConfigError("replay.prioritized: needs robotis_compat.loss_outputs=taken (a TD error per "
                              "sampled transition)")
        if te.asked and rc.loss_outputs == "all":
            raise ConfigError(f"{'/'.join(TEACHER_FIELDS)}: need robotis_compat.loss_outputs=taken (DQfD's losses)")
        if self.bookkeeping.exact_resume:
            rules = {"worlds": (self.worlds == "stage", "'mixture' (its envs cannot save their state)"),
                     "guard": (not self.guard, "true (the safety guard's state is not saved)"),
                     TEACHER_FIELDS[0]: (not te.asked, "".join(f"> 0 / {f} " for f in TEACHER_FIELDS[1:])
                                         + "> 0 (the teacher and its demonstrations are not saved)"),
                     "learner.n_step": (ln.n_step == 1, "> 1 (the n-step fold's pending steps are not saved)"),
                     "replay.prioritized": (not rp.prioritized, "true (the replay priorities are not saved)")}
            for name, (ok, why) in rules.items():
                if not ok:
                    raise ConfigError(f"bookkeeping.exact_resume: not with {name} {why}; "
                                      f"set bookkeeping.exact_resume=false")

    # ---- derived objects ----------------------------------------------------------------
    @property
    def contract(self) -> PolicyContract:
        """The run's policy contract (its one home is ``sim.contract``)."""
        return self.sim.contract

    @property
    def uses_teacher(self) -> bool:
        """Whether the run asks the privileged teacher (demonstrations, exploration share or labels)."""
        return self.teacher.asked

    def pooled_contract(self) -> PolicyContract | None:
        """The narrower contract of ``pool_from``: this run's with that state; None if off."""
        return None if self.pool_from is None else dataclasses.replace(self.contract, state=self.pool_from)

    def pool_groups(self) -> tuple[tuple[int, ...], ...]:
        """The network's min-pool groups from ``pool_from`` (() if off); ConfigError if not a pooling."""
        narrow = self.pooled_contract()
        if narrow is None:
            return ()
        from tb3nav.training.pooling import PoolingError, pool_groups

        try:
            return pool_groups(self.contract.state, narrow.state)
        except PoolingError as exc:
            raise ConfigError(f"pool_from: not a min-pooling of this run's state: {exc}") from None

    def network_config(self):  # -> NetworkConfig (import torch lazily)
        from tb3nav.training.network import NetworkConfig

        st = self.contract.state
        conv = dict(conv_channels=self.conv_channels, conv_kernel=self.conv_kernel, conv_rates=self.conv_rates,
                    scan_shape=(st.history_len, st.num_beams)) if self.conv_channels else {}
        try:
            return NetworkConfig(hidden=self.hidden, dropout=self.dropout, activation=self.activation,
                                 pool_groups=self.pool_groups(), dueling=self.dueling, **conv)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    # ---- serialisation ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The nested JSON-ready mapping (config.json): every sub-config in full."""
        d: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "sim":
                v = v.to_dict()
            elif f.name == "pool_from":
                v = None if v is None else self.pooled_contract().to_dict()["state"]
            elif dataclasses.is_dataclass(v):
                v = dataclasses.asdict(v)
            d[f.name] = v
        return json.loads(json.dumps(d))  # tuples -> lists

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        """From a config.json mapping, nested (this layout) or flat (files written before it)."""
        if not isinstance(d, Mapping):
            raise ConfigError(f"config: expected a mapping, got {type(d).__name__}")
        return _build(flatten(d))

    def get(self, key: str) -> Any:
        """The value at a dotted key or flat alias, as in config.json (``cfg.get("lr")``)."""
        flat = flat_dict(self)
        path = resolve_key(key)
        if path in flat:
            return flat[path]
        sub = {k[len(path) + 1:]: v for k, v in flat.items() if k.startswith(path + ".")}
        if not sub:
            raise _unknown(key)
        return unflatten(sub)


# ---- keys: dotted paths, flat aliases ---------------------------------------------------------
# The sub-config class of each field that holds one (walked by key resolution and coercion).
_NODES: dict[tuple[type, str], type] = {
    (TrainConfig, "sim"): SimConfig, (TrainConfig, "mixture"): MixtureConfig,
    (TrainConfig, "learner"): LearnerConfig, (TrainConfig, "replay"): ReplayConfig,
    (TrainConfig, "exploration"): ExplorationConfig, (TrainConfig, "teacher"): TeacherUse,
    (TrainConfig, "bookkeeping"): Bookkeeping, (TrainConfig, "robotis_compat"): RobotisCompat,
    (TeacherUse, "planner"): TeacherConfig, (SimConfig, "dr"): DomainRandomization,
    (SimConfig, "progress"): ProgressRewards,
}
# Mappings checked by their own class, not walked here (partial mappings of their fields).
_OPAQUE = {(SimConfig, "contract"), (TrainConfig, "pool_from")}

# Flat keys of config.json files written before the sub-configs -> their dotted home.
FLAT_ALIASES: dict[str, str] = {
    **{k: f"sim.{k}" for k in ("stage", "variant", "on_goal", "max_steps", "contract")},
    "random_start": "sim.dr.random_start",
    **{f.name: f"learner.{f.name}" for f in fields(LearnerConfig)},
    **{f.name: f"replay.{f.name}" for f in fields(ReplayConfig)},
    **{f.name: f"exploration.{f.name}" for f in fields(ExplorationConfig)},
    **{f.name: f"bookkeeping.{f.name}" for f in fields(Bookkeeping)},
    **{f.name: f"robotis_compat.{f.name}" for f in fields(RobotisCompat)},
    **{k: f"teacher.{k}" for k in ("demo_steps", "pretrain_updates", "demo_share", "margin", "margin_weight")},
    **{f"teacher_{k}": f"teacher.{k}" for k in ("explore_start", "explore_steps", "label_share", "label_worlds")},
    "reduction": "sim.contract.state.reduction",  # a field before the contract held it
}
_TEACHER_USE_FIELDS = {f.name for f in fields(TeacherUse)}
_PLANNER_FIELDS = {f.name for f in fields(TeacherConfig)}


def _known_keys() -> list[str]:
    """Every dotted leaf key of the walked sub-configs, plus the flat aliases."""
    out: list[str] = []

    def walk(klass: type, prefix: str) -> None:
        for f in fields(klass):
            if (klass, f.name) in _NODES:
                walk(_NODES[klass, f.name], prefix + f.name + ".")
            else:
                out.append(prefix + f.name)

    walk(TrainConfig, "")
    return out + list(FLAT_ALIASES)


def _unknown(key: str) -> ConfigError:
    """ConfigError for an unknown key, suggesting the dotted homes of the nearest known keys."""
    scored = sorted(((difflib.SequenceMatcher(None, key, k).ratio(), k) for k in _known_keys()), reverse=True)
    best = scored[0][0]
    close = [FLAT_ALIASES.get(k, k) for r, k in scored[:6] if r >= max(0.6, best - 0.05)]
    close = list(dict.fromkeys(close))[:3]
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    return ConfigError(f"config: unknown key {key!r}{hint}")


def resolve_key(key: str) -> str:
    """The dotted home of a key (``lr`` -> ``learner.lr``; ``teacher.horizon_s`` ->
    ``teacher.planner.horizon_s``, as written before the teacher sub-config); ConfigError with
    suggestions for a key that names no field."""
    parts = key.strip().split(".")
    if parts[0] in FLAT_ALIASES:
        parts = FLAT_ALIASES[parts[0]].split(".") + parts[1:]
    if parts[0] == "teacher" and len(parts) > 1 and parts[1] not in _TEACHER_USE_FIELDS and parts[1] in _PLANNER_FIELDS:
        parts.insert(1, "planner")
    klass: type | None = TrainConfig
    for i, part in enumerate(parts):
        if klass is None:
            break  # inside a mapping its own class checks (the contract, pool_from)
        names = {f.name for f in fields(klass)}
        if part not in names:
            raise _unknown(key)
        node = (klass, part)
        klass = _NODES.get(node)
        if klass is None and node not in _OPAQUE and i < len(parts) - 1:
            raise ConfigError(f"config: {'.'.join(parts[:i + 1])} is not a mapping (key {key!r})")
    return ".".join(parts)


def _field_type(path: str) -> str | type | None:
    """The annotation of a dotted leaf (a string), the sub-config class of a node, or None inside
    an opaque mapping (contract, pool_from)."""
    klass: type | None = TrainConfig
    parts = path.split(".")
    for i, part in enumerate(parts):
        f = {f.name: f for f in fields(klass)}[part]
        if (klass, part) in _OPAQUE:
            return "mapping" if i == len(parts) - 1 else None
        if (klass, part) in _NODES:
            klass = _NODES[klass, part]
            if i == len(parts) - 1:
                return klass
            continue
        return f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    raise AssertionError(path)  # pragma: no cover (resolve_key checked the path)


def _coerce(path: str, value: Any) -> Any:
    """``value`` (maybe a string from the CLI) as the type of the leaf ``path``; ConfigError naming it."""
    kind = _field_type(path)
    try:
        if kind == "bool":
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in ("1", "true", "yes", "on"):
                return True
            if isinstance(value, str) and value.lower() in ("0", "false", "no", "off"):
                return False
            if isinstance(value, int) and value in (0, 1):
                return bool(value)
            raise ValueError("expected true/false")
        if kind == "int":
            if isinstance(value, bool):
                raise ValueError("expected an integer")
            if isinstance(value, str):
                f = float(value.replace("_", ""))
                if not f.is_integer():
                    raise ValueError("expected an integer")
                return int(f)
            if isinstance(value, float) and not value.is_integer():
                raise ValueError("expected an integer")
            return int(value)
        if kind == "float":
            if isinstance(value, bool):
                raise ValueError("expected a number")
            v = float(value)
            if not math.isfinite(v):
                raise ValueError("expected a finite number")
            return v
        if kind == "str":
            if not isinstance(value, str):
                raise ValueError("expected a string")
            return value
        if isinstance(kind, str) and kind.startswith("tuple[int"):
            if isinstance(value, str):
                s = value.strip().strip("[]()")
                value = [p for p in s.replace(" ", "").split(",") if p]
            return [int(v) for v in value]
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: bad value {value!r} ({exc})") from None
    return value


# ---- layers: flat {dotted key: value} mappings ------------------------------------------------
def _put(flat: dict[str, Any], key: str, value: Any) -> None:
    """Set ``key`` in a flat layer, dropping what it replaces (its children, or a parent leaf)."""
    for k in [k for k in flat if k.startswith(key + ".")]:
        del flat[k]
    parts = key.split(".")
    for i in range(1, len(parts)):
        flat.pop(".".join(parts[:i]), None)
    flat[key] = value


def flatten(layer: Mapping[str, Any] | list[tuple[str, Any]]) -> dict[str, Any]:
    """A layer (nested or flat keys, aliases, sub-config objects; a mapping or (key, value)
    pairs) as ``{dotted key: value}``: keys checked, leaves coerced. Two keys of one layer that
    set one home to different values (``lr`` and ``learner.lr``) are a ConfigError."""
    out: dict[str, Any] = {}
    origin: dict[str, str] = {}

    def visit(key: str, value: Any) -> None:
        path = resolve_key(key)
        kind = _field_type(path)  # a leaf's annotation | a sub-config class | "mapping" | None (inside one)
        if isinstance(value, PolicyContract) or (dataclasses.is_dataclass(value) and not isinstance(value, type)):
            value = value.to_dict() if hasattr(value, "to_dict") else dataclasses.asdict(value)
        if isinstance(kind, str) and kind != "mapping":
            value = _coerce(path, value)
        else:
            if kind is not None and isinstance(value, str):  # JSON text of a mapping (--set contract={...})
                try:
                    value = json.loads(value)
                except json.JSONDecodeError as exc:
                    raise ConfigError(f"{path}: bad value {value!r} (expected a mapping: {exc})") from None
            if isinstance(value, Mapping) and value:
                for k, v in value.items():
                    visit(f"{key}.{k}", v)
                return
            if path == "pool_from" and value in (None, {}):
                value = None  # off
            elif kind is not None:
                if value == {}:
                    return  # no overrides
                raise ConfigError(f"{path}: expected a mapping, got {type(value).__name__}")
        if path in out and out[path] != value and origin[path] != key:
            raise ConfigError(f"{key}: {value!r} conflicts with {origin[path]} {out[path]!r} "
                              f"(both set {path}; set one)")
        _put(out, path, value)
        origin[path] = key

    for k, v in (layer.items() if isinstance(layer, Mapping) else layer):
        if k == "reduction":
            _choice("reduction", v, REDUCTION_MODES)
        visit(str(k), v)
    return out


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{"a.b": 1}`` -> ``{"a": {"b": 1}}``."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        node = out
        *heads, last = key.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[last] = value
    return out


def flat_dict(cfg: TrainConfig) -> dict[str, Any]:
    """Every leaf of ``cfg`` as ``{dotted key: JSON value}`` (for diffs and lookups)."""
    out: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, dict) and value:
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else k, v)
        else:
            out[prefix] = value

    walk("", cfg.to_dict())
    return out


_RENAMES = (("SimConfig.", "sim."), ("DomainRandomization.", "sim.dr."), ("MixtureConfig.", "mixture."),
            ("TeacherConfig.", "teacher.planner."), ("ProgressRewards.", "sim.progress."))


def _sub_error(where: str, exc: Exception) -> ConfigError:
    """A sub-config's own error, with its class name replaced by the dotted key."""
    text = str(exc)
    for old, new in _RENAMES:
        text = text.replace(old, new)
    return ConfigError(text if any(new in text for _, new in _RENAMES) else f"{where}: {text}")


def _contract(value: Mapping[str, Any]) -> PolicyContract:
    """A PolicyContract from a mapping of overrides of the default contract."""
    try:
        return PolicyContract.from_dict(deep_merge(PolicyContract().to_dict(), value))
    except ContractError as exc:
        raise ConfigError(f"sim.contract: {exc}") from None


def _build(flat: Mapping[str, Any]) -> TrainConfig:
    """The TrainConfig of a flat layer over the defaults (sub-configs from their partial mappings)."""
    nested = unflatten(flat)

    def make(klass: type, m: Mapping[str, Any], where: str) -> Any:
        kw: dict[str, Any] = {}
        for name, value in m.items():
            if (klass, name) in _NODES:
                kw[name] = make(_NODES[klass, name], value, f"{where}.{name}" if where else name)
            elif (klass, name) == (SimConfig, "contract"):
                kw[name] = _contract(value)
            elif (klass, name) != (TrainConfig, "pool_from"):
                kw[name] = tuple(value) if isinstance(value, list) else value
        if klass is TrainConfig:
            pool = m.get("pool_from")
            if pool is not None:
                contract = kw.get("sim", SimConfig()).contract
                try:
                    kw["pool_from"] = PolicyContract.from_dict(
                        deep_merge(contract.to_dict(), {"state": pool})).state
                except ContractError as exc:
                    raise ConfigError(f"pool_from: {exc}") from None
            return TrainConfig(**kw)
        try:
            return klass(**kw)
        except ConfigError:
            raise
        except (TypeError, ValueError) as exc:
            raise _sub_error(where, exc) from None

    return make(TrainConfig, nested, "")


def deep_merge(base: Mapping, over: Mapping) -> dict:
    """``base`` with ``over`` on top; nested mappings merge key by key (contract overrides, the
    distill run's train layer)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def parse_set(items: list[str]) -> dict[str, Any]:
    """``["lr=1e-3", "sim.lidar_noise_sigma_m=0.02", "hidden=128,128"]`` -> a checked flat layer.

    Keys are dotted paths or flat aliases. A value is coerced to its field's type; a mapping
    field takes JSON; inside the contract and pool_from values parse as JSON where they can.
    """
    pairs: list[tuple[str, Any]] = []
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, value = item.split("=", 1)
        key = key.strip()
        parsed: Any = value
        if _field_type(resolve_key(key)) is None:  # inside the contract or pool_from: JSON where it parses
            try:
                parsed = json.loads(value)
            except json.JSONDecodeError:
                pass
        pairs.append((key, parsed))
    return flatten(pairs)


def preset_overrides(preset: str) -> dict[str, Any]:
    """The layer of a preset (on top of the dataclass defaults)."""
    if preset == "paper":
        # Table IV and the ROBOTIS ROS 1 loop (turtlebot3_dqn_stage_1 at 71ed1f9; each choice
        # cited in docs/training.md): the paper_v0 values plus the target synced at every
        # episode end, online-net targets for the first 2000 steps, Keras MSE over all 5
        # outputs with ROBOTIS's terminal rows and fit batches, lecun_uniform init, t >= 500.
        return deep_merge(preset_overrides("paper_v0"), {
            "preset": "paper", "sim": {"max_steps": 501},
            "robotis_compat": dict(target_sync="episode", online_bootstrap_steps=2000, loss_outputs="all",
                                   terminal_rows=True, keras_batches=True, init="lecun_uniform")})
    if preset == "paper_v0":
        # The first paper preset (kept to measure each ROBOTIS difference): Table IV + the
        # ROBOTIS network/optimiser: one env, one update per step, hard target update every
        # 2000 updates, target net from the first step, MSE on the taken action, torch init,
        # 500-step episodes, per-episode epsilon decay, reset on goal, 24-sample sensor.
        return {
            "preset": "paper_v0", "num_envs": 1, "episodes": 2000, "hidden": (64, 64), "dropout": 0.2,
            "activation": "relu",
            "sim": {"on_goal": "reset", "max_steps": 500, "contract": NEAREST_CONTRACT, "dr": {"random_start": False}},
            "learner": dict(optimizer="rmsprop", lr=0.00025, rms_alpha=0.9, opt_eps=1e-6, loss="mse", grad_clip=0.0,
                            gamma=0.99, reward_scale=1.0, batch_size=64, updates_per_step=1, target_update=2000,
                            tau=1.0),
            "replay": dict(buffer_size=1_000_000, train_start=64),
            "exploration": dict(epsilon_schedule="episode", epsilon_start=1.0, epsilon_min=0.05, epsilon_decay=0.99),
            "bookkeeping": dict(checkpoint_every=100, exact_resume=True),
            "robotis_compat": dict(target_sync="updates", online_bootstrap_steps=0, loss_outputs="taken",
                                   terminal_rows=False, keras_batches=False, init="torch"),
        }
    if preset == "fast":
        # Tuned by measurement on stage 1 (see docs/training.md for what was tried).
        return {
            "preset": "fast", "num_envs": 32, "episodes": 0, "minutes": 5.0, "hidden": (128, 128), "dropout": 0.0,
            "activation": "relu",
            "sim": {"on_goal": "new_goal", "contract": SECTOR_MIN_CONTRACT, "dr": {"random_start": True}},
            "learner": dict(optimizer="adam", lr=1e-3, opt_eps=1e-8, loss="huber", huber_delta=1.0, grad_clip=10.0,
                            gamma=0.98, reward_scale=0.01, batch_size=256, updates_per_step=2, target_update=500,
                            tau=1.0),
            "replay": dict(buffer_size=300_000, train_start=5_000),
            "exploration": dict(epsilon_schedule="linear", epsilon_start=1.0, epsilon_min=0.02,
                                epsilon_decay_steps=300_000),
            "bookkeeping": dict(checkpoint_every=500),
        }
    if preset == "general":
        # One policy for every world: the fast preset's learner on a mixture of the ROBOTIS
        # stages and procedural worlds with domain randomisation, contract v2 (3 scans,
        # previous command; the paper's five turns at 0.15 m/s plus stop and turns in place)
        # and the progress + clearance reward (docs/training.md).
        return {
            "preset": "general", "worlds": "mixture", "num_envs": 96, "episodes": 0, "minutes": 100.0,
            "hidden": (256, 256), "dropout": 0.0, "activation": "relu",
            "sim": {"on_goal": "new_goal", "max_steps": 800, "dr": {"random_start": True}, "reward": "progress",
                    "contract": deep_merge(GENERAL_CONTRACT, SECTOR_MIN_CONTRACT)},
            "learner": dict(optimizer="adam", lr=5e-4, opt_eps=1e-8, loss="huber", huber_delta=1.0, grad_clip=10.0,
                            gamma=0.99, reward_scale=0.01, batch_size=256, updates_per_step=4, target_update=1000,
                            tau=1.0, torch_threads=1),
            "replay": dict(buffer_size=1_000_000, train_start=20_000),
            "exploration": dict(epsilon_schedule="linear", epsilon_start=1.0, epsilon_min=0.02,
                                epsilon_decay_steps=3_000_000),
            "bookkeeping": dict(checkpoint_every=2000),
        }
    raise ConfigError(f"preset: {preset!r} is not one of {list(PRESETS)}")


# Contract overrides of the presets (see PolicyContract / StateSpec docs).
NEAREST_CONTRACT: dict[str, Any] = {"state": {"reduction": "nearest"}}
SECTOR_MIN_CONTRACT: dict[str, Any] = {"state": {"reduction": "sector_min"}}
# The general preset's (v2)
GENERAL_CONTRACT: dict[str, Any] = {
    "version": 2,
    "state": {"history_len": 3, "extras": ["prev_linear", "prev_angular"]},
    "actions": {
        "omegas_rad_s": [-1.5, -0.75, 0.0, 0.75, 1.5, 0.0, -1.5, 1.5],
        "linears_m_s": [0.15, 0.15, 0.15, 0.15, 0.15, 0.0, 0.0, 0.0],
        "linear_m_s": 0.15,
    },
}


def read_mapping_file(path: str | Path, flag: str, error: type[Exception] = ConfigError,
                      what: str = "a mapping") -> dict[str, Any]:
    """The mapping in a JSON or YAML file (by suffix); ``error`` naming ``flag`` and the file when it
    cannot be read or parsed or is not ``what``."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f"{flag} {path}: cannot read ({exc.strerror or exc})") from None
    try:
        if path.suffix.lower() in (".yaml", ".yml"):
            import yaml

            data = yaml.safe_load(text)
        else:
            data = json.loads(text)
    except Exception as exc:
        raise error(f"{flag} {path}: cannot parse ({exc})") from None
    if not isinstance(data, dict):
        raise error(f"{flag} {path}: expected {what}")
    return data


def load_config_file(path: str | Path) -> dict[str, Any]:
    """A flat layer of config fields from a JSON or YAML file (checked keys)."""
    data = read_mapping_file(path, "--config", what="a mapping of config fields")
    try:
        return flatten(data)
    except ConfigError as exc:
        raise ConfigError(f"--config {path}: {exc}") from None


def make_config(preset: str = "fast", *layers: Mapping[str, Any]) -> TrainConfig:
    """Preset, then each layer in order (later wins key by key), checked."""
    flat = flatten(preset_overrides(preset))
    for layer in layers:
        for k, v in flatten(layer).items():
            _put(flat, k, v)
    return _build(flat)


def with_changes(cfg: TrainConfig, **changes: Any) -> TrainConfig:
    """``cfg`` with keys replaced (flat aliases or ``**{"learner.lr": x}``; mappings merge), checked."""
    flat = flatten(cfg.to_dict())
    for k, v in flatten(changes).items():
        _put(flat, k, v)
    return _build(flat)
