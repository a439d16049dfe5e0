"""Training configuration: one frozen dataclass, presets, and checked overrides.

Precedence when a run is configured: preset (``fast`` | ``paper`` | ``paper_v0``) -> ``--config FILE``
(JSON or YAML mapping of fields) -> typed CLI flags (``--seed`` ...) -> ``--set key=value``.
Every field can be overridden; unknown keys and bad values raise :class:`ConfigError` naming
the key. The resolved config (including the full :class:`PolicyContract`) is saved as
``config.json`` in the run folder and as a JSON string in every checkpoint.

One home per setting: the observation's reduction lives in the contract
(``contract.state.reduction``); ``reduction`` is accepted in a layer as its alias (and in
config.json files written before the contract held it), and a layer giving both with different
values is refused. Settings the training config owns (``stage``, ``variant``, ``on_goal``,
``max_steps``, ``random_start``, ``contract``) are refused under ``sim.``. The contract is a
:class:`PolicyContract` (``contract`` mappings in layers are partial overrides, deep-merged).

Units: ``minutes`` wall clock; ``max_steps`` env steps (one per control period);
``target_update`` in gradient updates; ``epsilon_decay`` a factor per finished episode
(schedule ``episode``) while ``epsilon_decay_steps`` are env steps (schedule ``linear``).
"""

from __future__ import annotations

import difflib
import json
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping

from tb3nav.core.contract import REDUCTION_MODES, ContractError, PolicyContract
from tb3nav.training.envs import check_sim_overrides
from tb3nav.training.targets import TARGET_RULES

PRESETS = ("fast", "paper", "paper_v0", "general")
WORLD_SOURCES = ("stage", "mixture")
STAGES = (1, 2, 3, 4)
OPTIMIZERS = ("rmsprop", "adam")
LOSSES = ("mse", "huber")
EPSILON_SCHEDULES = ("episode", "linear")
ON_GOAL_MODES = ("reset", "new_goal")
VARIANTS = ("ros1", "jazzy")
TARGET_SYNCS = ("updates", "episode")
LOSS_OUTPUTS = ("taken", "all")
INITS = ("torch", "lecun_uniform")
DEVICES = ("auto", "cpu", "cuda")


class ConfigError(ValueError):
    """A bad training configuration (unknown key, wrong type or out-of-range value)."""


# The fields that make a run ask the privileged teacher (any of them > 0): demonstrations, its
# share of the agent's actions, its labels of the agent's states.
TEACHER_FIELDS = ("demo_steps", "teacher_explore_start", "teacher_label_share")
LABEL_WORLDS = ("all", "static")  # teacher_label_worlds: every world, or those without moving obstacles


@dataclass(frozen=True)
class TrainConfig:
    """Everything that defines a training run (defaults = the ``fast`` preset base)."""

    preset: str = "fast"
    # --- task -----------------------------------------------------------------------
    stage: int = 1
    target: str = "double"  # double | dqn
    seed: int = 0
    # --- stop conditions (first reached wins; 0 = no limit) ------------------------------
    episodes: int = 2000
    minutes: float = 0.0
    total_steps: int = 0  # env steps summed over envs
    # --- simulator --------------------------------------------------------------------
    num_envs: int = 1
    variant: str = "ros1"
    on_goal: str = "reset"  # reset (paper) | new_goal (ROBOTIS ROS 1)
    max_steps: int = 500
    random_start: bool = False  # random free-space start pose and yaw
    goal_is_terminal: bool = True  # in new_goal mode, do not bootstrap across a goal switch
    sim: dict = field(default_factory=dict)  # extra SimConfig fields (e.g. domain randomisation)
    worlds: str = "stage"  # stage (one world: `stage`) | mixture (stages + procedural worlds)
    mixture: dict = field(default_factory=dict)  # tb3nav.sim.mixture.MixtureConfig fields
    contract: PolicyContract = field(default_factory=PolicyContract)  # a mapping = overrides of the default
    guard: bool = False  # train as deployed: the runtime's safety rules between policy and sim (as eval --guard)
    # --- network ----------------------------------------------------------------------
    hidden: tuple[int, ...] = (64, 64)
    dropout: float = 0.2
    activation: str = "relu"
    dueling: bool = False  # Q = V + A - mean(A) heads (Wang et al. 2016); init_from a plain net keeps its Q
    # a 1-D circular convolution over the beams of the state's scans before the MLP (network.ScanConv):
    # channels per layer (() = off), its odd kernel, and range-rate channels (newer - older scan)
    conv_channels: tuple[int, ...] = ()
    conv_kernel: int = 5
    conv_rates: bool = False
    # warm start from a narrower state: StateSpec fields (over this run's contract.state) of a state
    # that min-pools from this one, e.g. {"beam_angles_deg": [0, 15, ..., 345], "history_len": 3};
    # the network then reads that pooled view plus a zero-initialised layer on the whole state
    # (training/pooling.py, QNetwork; docs/training.md). {} = off
    pool_from: dict = field(default_factory=dict)
    # --- optimisation -----------------------------------------------------------------
    optimizer: str = "rmsprop"
    lr: float = 0.00025
    rms_alpha: float = 0.9
    opt_eps: float = 1e-6
    fused_optimizer: bool = True  # Adam as torch's fused kernel (same rule; see `tb3nav bench learner`)
    loss: str = "mse"
    huber_delta: float = 1.0
    grad_clip: float = 0.0  # max grad norm, 0 = off
    gamma: float = 0.99
    n_step: int = 1  # n-step returns (1 = the paper's one-step TD target); see replay.NStepFolder
    reward_scale: float = 1.0  # rewards are multiplied by this before learning
    batch_size: int = 64
    buffer_size: int = 1_000_000
    train_start: int = 64  # transitions in the buffer before the first update
    updates_per_step: int = 1  # gradient updates per vector-env step
    target_update: int = 2000  # hard update every N gradient updates (when tau == 1, target_sync updates)
    target_sync: str = "updates"  # updates: every target_update updates | episode: at every episode end (ROBOTIS)
    online_bootstrap_steps: int = 0  # bootstrap from the online net while ROBOTIS's global_step <= this
    loss_outputs: str = "taken"  # taken: loss on Q(s, a) only | all: Keras MSE over all outputs (ROBOTIS)
    terminal_rows: bool = False  # loss_outputs all: add ROBOTIS's row (s', [r]*A) per terminal transition
    keras_batches: bool = False  # loss_outputs all: fit the rows in shuffled batches of batch_size (Keras fit)
    tau: float = 1.0  # < 1: Polyak averaging after every update instead
    device: str = "auto"  # auto (cuda if torch sees a GPU, else cpu) | cpu | cuda: the learner's nets, replay, updates
    # --- learning from the privileged teacher (DQfD; tb3nav.sim.teacher, docs/training.md) --
    demo_steps: int = 0  # env steps (over all envs) of teacher demonstrations collected before training
    pretrain_updates: int = 0  # updates on the demonstrations alone before the agent acts
    demo_share: float = 0.0  # share of every later batch drawn from the demonstrations (replay.MixedReplay)
    margin: float = 0.05  # large-margin loss: Q units (reward x reward_scale) the teacher's action must lead by
    margin_weight: float = 0.0  # weight of the margin loss on rows with the teacher's action, 0 = off
    l2_weight: float = 0.0  # weight of the L2 penalty on the online net's weights (sum of squares), 0 = off
    teacher_explore_start: float = 0.0  # share of the agent's env actions the teacher takes at the start
    teacher_explore_steps: int = 1_000_000  # env steps over which that share decays linearly to 0
    teacher_label_share: float = 0.0  # share of the agent's own env steps the teacher labels (DAgger): margin loss
    teacher_label_worlds: str = "all"  # all | static: label only in worlds without moving obstacles
    teacher: dict = field(default_factory=dict)  # tb3nav.sim.teacher.TeacherConfig fields
    # --- prioritised replay (Schaul et al. 2016; training/priority.py; off by default) ------
    prioritized: bool = False  # draw batches by |TD error|^per_alpha, importance-weighted (else uniform)
    per_alpha: float = 0.6  # 0 = uniform, 1 = proportional to |TD error|
    per_beta_start: float = 0.4  # importance-weight exponent at the start, annealed linearly to 1
    per_beta_steps: int = 5_000_000  # env steps over which beta reaches 1
    # --- exploration ------------------------------------------------------------------
    epsilon_schedule: str = "episode"
    epsilon_start: float = 1.0
    epsilon_min: float = 0.05
    epsilon_decay: float = 0.99
    epsilon_decay_steps: int = 100_000
    # --- initialisation ---------------------------------------------------------------
    init_from: str = ""  # checkpoint whose weights start the run (curriculum), "" = random
    init: str = "torch"  # weight init of a fresh network: torch (nn.Linear default) | lecun_uniform (Keras)
    # --- bookkeeping ------------------------------------------------------------------
    checkpoint_every: int = 100  # episodes
    keep_checkpoints: bool = False  # also keep each checkpoint (weights) as checkpoints/ep<N>.pt
    # a resume continues exactly as the run would have: last.pt also holds the env's state and the
    # episode in flight, the replay buffer is saved beside it (replay-<step>.npz; docs/training.md)
    exact_resume: bool = False
    torch_threads: int = 1
    tensorboard: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        object.__setattr__(self, "conv_channels", tuple(int(c) for c in self.conv_channels))
        object.__setattr__(self, "sim", dict(self.sim))
        object.__setattr__(self, "mixture", dict(self.mixture))
        object.__setattr__(self, "teacher", dict(self.teacher))
        object.__setattr__(self, "pool_from", dict(self.pool_from))
        object.__setattr__(self, "contract", _contract(self.contract))
        _choice("preset", self.preset, PRESETS)
        _choice("stage", self.stage, STAGES)
        _choice("target", self.target, TARGET_RULES)
        _choice("variant", self.variant, VARIANTS)
        _choice("worlds", self.worlds, WORLD_SOURCES)
        _choice("on_goal", self.on_goal, ON_GOAL_MODES)
        _choice("optimizer", self.optimizer, OPTIMIZERS)
        _choice("loss", self.loss, LOSSES)
        _choice("epsilon_schedule", self.epsilon_schedule, EPSILON_SCHEDULES)
        _choice("activation", self.activation, ("relu", "tanh", "elu"))
        _choice("target_sync", self.target_sync, TARGET_SYNCS)
        _choice("loss_outputs", self.loss_outputs, LOSS_OUTPUTS)
        _choice("init", self.init, INITS)
        _choice("device", self.device, DEVICES)
        for name in ("episodes", "total_steps", "train_start", "checkpoint_every", "online_bootstrap_steps",
                     "demo_steps", "pretrain_updates"):
            _check(name, getattr(self, name) >= 0, "must be >= 0")
        for name in ("num_envs", "max_steps", "batch_size", "buffer_size", "target_update",
                     "torch_threads", "epsilon_decay_steps", "teacher_explore_steps", "per_beta_steps"):
            _check(name, getattr(self, name) >= 1, "must be >= 1")
        _check("updates_per_step", self.updates_per_step >= 0, "must be >= 0")
        _check("minutes", math.isfinite(self.minutes) and self.minutes >= 0, "must be >= 0")
        _check("lr", self.lr > 0 and math.isfinite(self.lr), "must be > 0")
        _check("gamma", 0.0 <= self.gamma <= 1.0, "must be in [0, 1]")
        _check("n_step", 1 <= self.n_step <= 20, "must be in 1..20")
        if self.n_step > 1 and self.loss_outputs == "all":
            raise ConfigError("n_step: > 1 needs loss_outputs=taken (ROBOTIS's Keras rows are one-step)")
        _check("tau", 0.0 < self.tau <= 1.0, "must be in (0, 1]")
        _check("dropout", 0.0 <= self.dropout < 1.0, "must be in [0, 1)")
        _check("rms_alpha", 0.0 < self.rms_alpha < 1.0, "must be in (0, 1)")
        _check("opt_eps", self.opt_eps > 0, "must be > 0")
        _check("huber_delta", self.huber_delta > 0, "must be > 0")
        _check("grad_clip", self.grad_clip >= 0, "must be >= 0")
        _check("reward_scale", self.reward_scale > 0 and math.isfinite(self.reward_scale), "must be > 0")
        _check("epsilon_start", 0.0 <= self.epsilon_start <= 1.0, "must be in [0, 1]")
        _check("epsilon_min", 0.0 <= self.epsilon_min <= self.epsilon_start, "must be in [0, epsilon_start]")
        _check("epsilon_decay", 0.0 < self.epsilon_decay <= 1.0, "must be in (0, 1]")
        _check("hidden", len(self.hidden) >= 1 and all(h >= 1 for h in self.hidden), "need >= 1 layer of width >= 1")
        if self.target_sync == "episode" and self.tau < 1.0:
            raise ConfigError("target_sync: 'episode' is a hard copy; it needs tau = 1")
        if self.loss_outputs == "taken" and (self.terminal_rows or self.keras_batches):
            raise ConfigError("terminal_rows/keras_batches: need loss_outputs=all (they shape the Keras rows)")
        self._check_teacher()
        self._check_prioritized()
        self._check_exact_resume()
        self.pool_groups()  # ConfigError if pool_from is not a pooling of this run's state
        if self.conv_channels:
            self.network_config()  # ConfigError on a bad conv (kernel, pooling)
        if self.episodes == 0 and self.minutes == 0 and self.total_steps == 0:
            raise ConfigError("episodes/minutes/total_steps: at least one stop condition must be > 0")
        try:
            check_sim_overrides(self.sim)
        except ValueError as exc:
            raise ConfigError(str(exc)) from None

    def _check_exact_resume(self) -> None:
        """exact_resume needs a run whose whole state a checkpoint can hold."""
        if not self.exact_resume:
            return
        rules = {"worlds": (self.worlds == "stage", "'mixture' (its envs cannot save their state)"),
                 "guard": (not self.guard, "true (the safety guard's state is not saved)"),
                 TEACHER_FIELDS[0]: (not self.uses_teacher, "".join(f"> 0 / {f} " for f in TEACHER_FIELDS[1:])
                                     + "> 0 (the teacher and its demonstrations are not saved)"),
                 "n_step": (self.n_step == 1, "> 1 (the n-step fold's pending steps are not saved)"),
                 "prioritized": (not self.prioritized, "true (the replay priorities are not saved)")}
        for name, (ok, why) in rules.items():
            if not ok:
                raise ConfigError(f"exact_resume: not with {name} {why}; set exact_resume=false")

    def _check_prioritized(self) -> None:
        """Prioritised replay: exponents in range, and a replay it can drive."""
        _check("per_alpha", 0.0 <= self.per_alpha <= 1.0, "must be in [0, 1]")
        _check("per_beta_start", 0.0 <= self.per_beta_start <= 1.0, "must be in [0, 1]")
        if self.prioritized and self.demo_share > 0:
            raise ConfigError("prioritized: not with demo_share > 0 (the demonstration share is drawn uniformly)")
        if self.prioritized and self.loss_outputs == "all":
            raise ConfigError("prioritized: needs loss_outputs=taken (a TD error per sampled transition)")

    @property
    def uses_teacher(self) -> bool:
        """Whether the run asks the privileged teacher (demonstrations, exploration share or labels)."""
        return any(getattr(self, name) for name in TEACHER_FIELDS)

    def _check_teacher(self) -> None:
        """The DQfD fields: ranges, and demonstrations where a setting needs them."""
        _check("demo_share", 0.0 <= self.demo_share < 1.0, "must be in [0, 1)")
        _check("teacher_explore_start", 0.0 <= self.teacher_explore_start <= 1.0, "must be in [0, 1]")
        _check("teacher_label_share", 0.0 <= self.teacher_label_share <= 1.0, "must be in [0, 1]")
        if self.teacher_label_share > 0 and self.margin_weight <= 0:
            raise ConfigError("teacher_label_share: the labels feed only the margin loss; set margin_weight > 0")
        if self.teacher_label_worlds not in LABEL_WORLDS:
            raise ConfigError(f"teacher_label_worlds: {self.teacher_label_worlds!r} is not one of {LABEL_WORLDS}")
        if self.teacher_label_worlds != "all" and not self.teacher_label_share:
            raise ConfigError("teacher_label_worlds: restricts the teacher's labels; set teacher_label_share > 0")
        for name in ("margin", "margin_weight", "l2_weight"):
            _check(name, math.isfinite(getattr(self, name)) and getattr(self, name) >= 0, "must be >= 0")
        if (self.pretrain_updates or self.demo_share) and not self.demo_steps:
            raise ConfigError("pretrain_updates/demo_share: need demonstrations (demo_steps > 0)")
        if self.uses_teacher and self.loss_outputs == "all":
            raise ConfigError(f"{'/'.join(TEACHER_FIELDS)}: need loss_outputs=taken (DQfD's losses)")
        if self.teacher:
            from tb3nav.sim.teacher import TeacherConfig

            try:
                TeacherConfig.from_dict(self.teacher)
            except (TypeError, ValueError) as exc:
                raise ConfigError(str(exc)) from None

    # ---- derived objects ----------------------------------------------------------------
    def policy_contract(self) -> PolicyContract:
        """The contract of this run (``self.contract``)."""
        return self.contract

    def pooled_contract(self) -> PolicyContract | None:
        """The narrower contract of ``pool_from``: this run's with those ``state`` fields; None if off."""
        if not self.pool_from:
            return None
        try:
            return PolicyContract.from_dict(deep_merge(self.contract.to_dict(), {"state": self.pool_from}))
        except ContractError as exc:
            raise ConfigError(f"pool_from: {exc}") from None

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
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["hidden"] = list(self.hidden)
        d["conv_channels"] = list(self.conv_channels)
        d["sim"], d["mixture"] = json.loads(json.dumps(self.sim)), json.loads(json.dumps(self.mixture))
        d["teacher"] = json.loads(json.dumps(self.teacher))
        d["pool_from"] = json.loads(json.dumps(self.pool_from))
        d["contract"] = self.contract.to_dict()
        return d

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrainConfig":
        if not isinstance(d, dict):
            raise ConfigError(f"config: expected a mapping, got {type(d).__name__}")
        return cls(**coerce_fields(d))


def _choice(name: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        raise ConfigError(f"{name}: {value!r} is not one of {list(allowed)}")


def _check(name: str, ok: bool, why: str) -> None:
    if not ok:
        raise ConfigError(f"{name}: {why}")


def deep_merge(base: Mapping, over: Mapping) -> dict:
    """``base`` with ``over`` on top; nested mappings merge key by key (the one merge of tb3nav
    configs: preset/file/flag layers, contract overrides, sim overrides)."""
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) else v
    return out


def _contract(value: Any) -> PolicyContract:
    """A PolicyContract from a contract or a mapping of overrides of the default contract."""
    if isinstance(value, PolicyContract):
        return value
    if not isinstance(value, Mapping):
        raise ConfigError(f"contract: expected a mapping or a PolicyContract, got {type(value).__name__}")
    try:
        return PolicyContract.from_dict(deep_merge(PolicyContract().to_dict(), value))
    except ContractError as exc:
        raise ConfigError(f"contract: {exc}") from None


# ``reduction`` (a TrainConfig field before the contract held it) -> contract.state.reduction.
REDUCTION_ALIAS = "reduction"


def _resolve_alias(layer: dict[str, Any]) -> dict[str, Any]:
    """Move the ``reduction`` alias of one layer into ``contract.state.reduction``; ConfigError
    naming both keys when the layer also sets that key to another value."""
    if REDUCTION_ALIAS not in layer:
        return layer
    out = dict(layer)
    value = out.pop(REDUCTION_ALIAS)
    _choice(REDUCTION_ALIAS, value, REDUCTION_MODES)
    contract = out.get("contract", {})
    if isinstance(contract, PolicyContract):
        contract = contract.to_dict()
    if not isinstance(contract, Mapping):
        raise ConfigError(f"contract: expected a mapping, got {type(contract).__name__}")
    state = contract.get("state", {})
    if isinstance(state, Mapping) and state.get("reduction", value) != value:
        raise ConfigError(
            f"reduction: {value!r} conflicts with contract.state.reduction {state['reduction']!r} "
            f"(reduction is an alias of contract.state.reduction; set one)")
    out["contract"] = deep_merge(contract, {"state": {"reduction": value}})
    return out


_FIELDS = {f.name: f for f in fields(TrainConfig)}
_KINDS = {
    f.name: {"int": int, "float": float, "str": str, "bool": bool, "dict": dict, "PolicyContract": dict}.get(
        str(f.type), tuple if str(f.type).startswith("tuple") else None)
    for f in fields(TrainConfig)
}
_KEYS = [*_FIELDS, REDUCTION_ALIAS]


def _unknown(key: str) -> ConfigError:
    head, dot, rest = key.partition(".")  # a dotted key: suggest for its first part, keep the rest
    close = [c + dot + rest for c in difflib.get_close_matches(head, _KEYS, n=3)] if dot else \
        difflib.get_close_matches(key, _KEYS, n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    return ConfigError(f"config: unknown key {key!r}{hint}")


def _coerce(name: str, value: Any) -> Any:
    """Convert ``value`` (maybe a string from the CLI) to the type of field ``name``."""
    kind = _KINDS[name]
    try:
        if kind is bool:
            if isinstance(value, bool):
                return value
            if isinstance(value, str) and value.lower() in ("1", "true", "yes", "on"):
                return True
            if isinstance(value, str) and value.lower() in ("0", "false", "no", "off"):
                return False
            if isinstance(value, int) and value in (0, 1):
                return bool(value)
            raise ValueError("expected true/false")
        if kind is int:
            if isinstance(value, bool):
                raise ValueError("expected an integer")
            if isinstance(value, str):
                value = value.replace("_", "")
                f = float(value)
                if not f.is_integer():
                    raise ValueError("expected an integer")
                return int(f)
            if isinstance(value, float) and not value.is_integer():
                raise ValueError("expected an integer")
            return int(value)
        if kind is float:
            if isinstance(value, bool):
                raise ValueError("expected a number")
            v = float(value)
            if not math.isfinite(v):
                raise ValueError("expected a finite number")
            return v
        if kind is str:
            if not isinstance(value, str):
                raise ValueError("expected a string")
            return value
        if kind is tuple:
            if isinstance(value, str):
                s = value.strip().strip("[]()")
                value = [p for p in s.replace(" ", "").split(",") if p]
            return tuple(int(v) for v in value)
        if kind is dict:
            if isinstance(value, PolicyContract):
                return value
            if isinstance(value, str):
                value = json.loads(value)
            if not isinstance(value, dict):
                raise ValueError("expected a mapping")
            return dict(value)
    except (TypeError, ValueError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{name}: bad value {value!r} ({exc})") from None
    return value


def coerce_fields(d: dict[str, Any]) -> dict[str, Any]:
    """Check keys and coerce values of a (partial) config mapping (``reduction`` -> the contract)."""
    out = {}
    for k, v in d.items():
        if k == REDUCTION_ALIAS:
            out[k] = v  # checked by _resolve_alias
        elif k not in _FIELDS:
            raise _unknown(k)
        else:
            out[k] = _coerce(k, v)
    return _resolve_alias(out)


def parse_set(items: list[str]) -> dict[str, Any]:
    """``["lr=1e-3", "sim.lidar_noise_sigma_m=0.02", "hidden=128,128"]`` -> checked overrides.

    Dotted keys ``sim.X`` / ``contract.a.b`` / ``mixture.X`` set entries of the mapping fields
    (values parsed as JSON where possible, else kept as strings). ``reduction=X`` is the alias of
    ``contract.state.reduction=X`` (both with different values: ConfigError).
    """
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, value = item.split("=", 1)
        key = key.strip()
        if "." in key:
            head, *rest = key.split(".")
            if head not in ("sim", "contract", "mixture", "teacher"):
                raise _unknown(key) if head not in _FIELDS else ConfigError(f"--set {key}: {head} is not a mapping")
            try:
                parsed: Any = json.loads(value)
            except json.JSONDecodeError:
                parsed = value
            node = out.setdefault(head, {})
            for part in rest[:-1]:
                node = node.setdefault(part, {})
            node[rest[-1]] = parsed
        elif key == REDUCTION_ALIAS:
            out[key] = value
        else:
            if key not in _FIELDS:
                raise _unknown(key)
            out[key] = _coerce(key, value)
    return _resolve_alias(out)


def preset_overrides(preset: str) -> dict[str, Any]:
    """Field values of a preset (on top of the dataclass defaults)."""
    if preset == "paper":
        # Table IV and the ROBOTIS ROS 1 loop (turtlebot3_dqn_stage_1 at 71ed1f9; each choice
        # cited in docs/training.md): the paper_v0 values plus the target synced at every
        # episode end, online-net targets for the first 2000 steps, Keras MSE over all 5
        # outputs with ROBOTIS's terminal rows and fit batches, lecun_uniform init, t >= 500.
        return dict(
            preset_overrides("paper_v0"), preset="paper", target_sync="episode",
            online_bootstrap_steps=2000, loss_outputs="all", terminal_rows=True, keras_batches=True,
            init="lecun_uniform", max_steps=501,
        )
    if preset == "paper_v0":
        # The first paper preset (kept to measure each ROBOTIS difference): Table IV + the
        # ROBOTIS network/optimiser: one env, one update per step, hard target update every
        # 2000 updates, target net from the first step, MSE on the taken action, torch init,
        # 500-step episodes, per-episode epsilon decay, reset on goal, 24-sample sensor.
        return dict(
            preset="paper_v0", num_envs=1, episodes=2000, on_goal="reset", contract=NEAREST_CONTRACT,
            random_start=False, hidden=(64, 64), dropout=0.2, activation="relu",
            optimizer="rmsprop", lr=0.00025, rms_alpha=0.9, opt_eps=1e-6, loss="mse",
            grad_clip=0.0, gamma=0.99, reward_scale=1.0, batch_size=64,
            buffer_size=1_000_000, train_start=64, updates_per_step=1, target_update=2000,
            tau=1.0, epsilon_schedule="episode", epsilon_start=1.0, epsilon_min=0.05,
            epsilon_decay=0.99, checkpoint_every=100, max_steps=500, target_sync="updates",
            online_bootstrap_steps=0, loss_outputs="taken", terminal_rows=False, keras_batches=False,
            init="torch", exact_resume=True,
        )
    if preset == "fast":
        # Tuned by measurement on stage 1 (see docs/training.md for what was tried).
        return dict(
            preset="fast", num_envs=32, episodes=0, minutes=5.0, on_goal="new_goal",
            contract=SECTOR_MIN_CONTRACT, random_start=True, hidden=(128, 128), dropout=0.0,
            activation="relu", optimizer="adam", lr=1e-3, opt_eps=1e-8, loss="huber",
            huber_delta=1.0, grad_clip=10.0, gamma=0.98, reward_scale=0.01,
            batch_size=256, buffer_size=300_000, train_start=5_000, updates_per_step=2,
            target_update=500, tau=1.0, epsilon_schedule="linear", epsilon_start=1.0,
            epsilon_min=0.02, epsilon_decay_steps=300_000, checkpoint_every=500,
        )
    if preset == "general":
        # One policy for every world: the fast preset's learner on a mixture of the ROBOTIS
        # stages and procedural worlds with domain randomisation, contract v2 (3 scans,
        # previous command; the paper's five turns at 0.15 m/s plus stop and turns in place)
        # and the progress + clearance reward (docs/training.md).
        return dict(
            preset="general", worlds="mixture", num_envs=96, episodes=0, minutes=100.0,
            on_goal="new_goal", max_steps=800, random_start=True,
            hidden=(256, 256), dropout=0.0, activation="relu", optimizer="adam", lr=5e-4,
            opt_eps=1e-8, loss="huber", huber_delta=1.0, grad_clip=10.0, gamma=0.99,
            reward_scale=0.01, batch_size=256, buffer_size=1_000_000, train_start=20_000,
            updates_per_step=4, target_update=1000, tau=1.0, epsilon_schedule="linear",
            epsilon_start=1.0, epsilon_min=0.02, epsilon_decay_steps=3_000_000,
            checkpoint_every=2000, torch_threads=1,
            sim={"reward": "progress"},
            contract=deep_merge(GENERAL_CONTRACT, SECTOR_MIN_CONTRACT),
        )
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
    """A mapping of config fields from a JSON or YAML file (checked keys)."""
    data = read_mapping_file(path, "--config", what="a mapping of config fields")
    try:
        return coerce_fields(data)
    except ConfigError as exc:
        raise ConfigError(f"--config {path}: {exc}") from None


def make_config(preset: str = "fast", *layers: dict[str, Any]) -> TrainConfig:
    """Preset, then each mapping in ``layers`` in order (later wins; mappings of ``sim``,
    ``contract`` and ``mixture`` merge key by key), checked."""
    d: dict[str, Any] = preset_overrides(preset)
    for layer in layers:
        for k, v in _resolve_alias(dict(layer)).items():
            if k == "contract" and isinstance(v, PolicyContract):
                d[k] = v.to_dict()
            elif k in ("sim", "contract", "mixture", "teacher") and isinstance(v, Mapping):
                d[k] = deep_merge(d.get(k, {}), v)
            else:
                d[k] = v
    d["preset"] = preset if "preset" not in d else d["preset"]
    try:
        return TrainConfig.from_dict(d)
    except TypeError as exc:
        raise ConfigError(f"config: {exc}") from None


def with_changes(cfg: TrainConfig, **changes: Any) -> TrainConfig:
    """``cfg`` with fields replaced (a ``contract`` mapping overrides ``cfg.contract``), checked."""
    d = coerce_fields(changes)
    if isinstance(d.get("contract"), Mapping):
        d["contract"] = deep_merge(cfg.contract.to_dict(), d["contract"])
    return replace(cfg, **d)
