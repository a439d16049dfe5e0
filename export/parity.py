"""Parity of an exported model: onnxruntime (through the runtime's OnnxPolicy) vs torch.

States: random ones within the StateSpec's ranges plus the corner states, and states recorded
from the simulator under a uniform random policy. Pass (:data:`MAX_ABS_DQ`): the graph's
``action`` equals ``torch.argmax`` on every state, and max |Q_onnx - Q_torch| <= 1e-4 x
max(1, max |Q_torch|) (:func:`q_tolerance`; why relative: docs/export.md, "Module notes")."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from tb3nav.core.contract import PolicyContract, StateSpec

MAX_ABS_DQ = 1e-4  # onnxruntime's MLAS tanh/GEMM differ from torch by up to ~4e-5 on small nets (seen on this CPU)


def q_tolerance(q_torch: np.ndarray, tolerance: float = MAX_ABS_DQ) -> float:
    """The |dQ| bound for these Q-values: ``tolerance`` relative to the Q scale (absolute below 1)."""
    q = np.asarray(q_torch, dtype=np.float64)
    scale = float(np.abs(q).max()) if q.size else 1.0
    return float(tolerance) * max(1.0, scale)


def random_states(spec: StateSpec, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` float32 states uniformly within the spec's valid ranges, corners first.

    Ranges (every scan of a v2 history) in [0, max_range_m], goal distance in [0, clip],
    heading in (-pi, pi]; v2 extras: previous linear in [0, 0.26] m/s, angular in +-2.84 rad/s
    (the TurtleBot3 limits).
    """
    if n < 0:
        raise ValueError(f"n: must be >= 0, got {n}")
    b = spec.goal_distance_index  # all beams of the history
    x = np.empty((n, spec.state_dim), dtype=np.float64)
    x[:, :b] = rng.uniform(0.0, spec.max_range_m, size=(n, b))
    x[:, b] = rng.uniform(0.0, spec.goal_distance_clip_m, size=n)
    x[:, b + 1] = math.pi - rng.uniform(0.0, 2.0 * math.pi, size=n)  # (-pi, pi]
    for j, name in enumerate(spec.extras):
        lo, hi = (0.0, 0.26) if name == "prev_linear" else (-2.84, 2.84)
        x[:, b + 2 + j] = rng.uniform(lo, hi, size=n)
    tail = [0.0] * len(spec.extras)
    corners = [
        [0.0] * b + [0.0, 0.0] + tail,
        [spec.max_range_m] * b + [spec.goal_distance_clip_m, math.pi] + tail,
        [spec.max_range_m] * b + [0.0, math.pi] + tail,
        [0.0] * b + [spec.goal_distance_clip_m, -math.pi / 2] + tail,
    ]
    k = min(n, len(corners))
    x[:k] = np.asarray(corners[:k])
    out = x.astype(np.float32)
    # float32 rounding may push a value just past a bound; keep every state valid
    out[:, :b] = np.clip(out[:, :b], 0.0, np.float32(spec.max_range_m))
    out[:, b] = np.clip(out[:, b], 0.0, np.float32(spec.goal_distance_clip_m))
    out[:, b + 1] = np.clip(out[:, b + 1], np.nextafter(np.float32(-math.pi), np.float32(0)), np.float32(math.pi))
    return out


def sim_available() -> bool:
    """True if ``tb3nav.sim`` provides the gymnasium vector envs."""
    try:
        import tb3nav.sim.sim_config  # noqa: F401
        import tb3nav.sim.env  # noqa: F401
    except ImportError:
        return False
    return True


def recorded_sim_states(contract: PolicyContract, n: int, *, seed: int = 0, stage: int = 1, num_envs: int = 16) -> np.ndarray:
    """``n`` observations recorded from the simulator under a uniform random policy.

    The env is built from ``contract`` (the model's), on ``stage``. Raises ImportError if
    the simulator is not installed.
    """
    import gymnasium as gym

    import tb3nav.sim  # noqa: F401  (registers the envs)
    from tb3nav.sim.sim_config import SimConfig

    config = SimConfig(stage=int(stage), contract=contract)
    envs = gym.make_vec(f"tb3nav/Stage{int(stage)}-v0", num_envs=int(num_envs), config=config)
    try:
        rng = np.random.default_rng(seed)
        obs, _ = envs.reset(seed=seed)
        rows = [np.asarray(obs, dtype=np.float32)]
        total = rows[0].shape[0]
        while total < n:
            actions = rng.integers(0, contract.actions.num_actions, size=int(num_envs))
            obs, *_ = envs.step(actions)
            rows.append(np.asarray(obs, dtype=np.float32))
            total += rows[-1].shape[0]
    finally:
        envs.close()
    return np.concatenate(rows)[:n]


@dataclass(frozen=True)
class ParityResult:
    """Outcome of one parity check.

    ``max_abs_dq`` / ``argmax_mismatches`` cover both paths the runtime uses: one batched run
    over all states and the single-state path (``q_values`` of a (1, D) batch and ``act``) for
    every state; ``*_batch1`` give the single-state part on its own. onnxruntime's batch-1
    Gemm kernel can round differently from the batched one, so both are checked.
    ``min_top2_gap`` is the smallest gap between the best and second-best torch Q-value (an
    argmax flip needs a |dQ| of about that size).
    """

    n_states: int
    n_random: int
    n_sim: int
    max_abs_dq: float
    mean_abs_dq: float
    argmax_agreement: float  # fraction of (state, path) pairs where the action == torch argmax
    argmax_mismatches: int
    max_abs_dq_batch1: float = float("nan")
    argmax_mismatches_batch1: int = 0
    min_top2_gap: float = float("nan")
    tolerance: float = MAX_ABS_DQ
    q_scale: float = 1.0  # max(1, max |Q_torch|): the bound is tolerance x q_scale

    @property
    def passed(self) -> bool:
        return (self.n_states > 0 and self.max_abs_dq <= self.tolerance * self.q_scale
                and self.argmax_mismatches == 0)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["passed"] = self.passed
        return d

    def line(self) -> str:
        return (
            f"parity over {self.n_states} states ({self.n_random} random, {self.n_sim} from the sim), "
            f"batched and one by one: max |dQ| = {self.max_abs_dq:.3g} (tolerance {self.tolerance:g} x Q scale "
            f"{self.q_scale:.3g}; "
            f"batch-1 path {self.max_abs_dq_batch1:.3g}), mean |dQ| = {self.mean_abs_dq:.3g}, argmax "
            f"agreement {100.0 * self.argmax_agreement:.3f} % ({self.argmax_mismatches} mismatches; "
            f"smallest top-2 Q gap {self.min_top2_gap:.3g}) -> {'PASS' if self.passed else 'FAIL'}"
        )


def torch_q_values(qnet, states: np.ndarray) -> np.ndarray:
    """Q-values of the torch network (eval mode, no grad) as float32 numpy."""
    import torch

    qnet.eval()
    with torch.no_grad():
        return qnet(torch.from_numpy(np.ascontiguousarray(states, dtype=np.float32))).numpy()


def _top2_gap(q: np.ndarray) -> float:
    if q.shape[0] == 0 or q.shape[1] < 2:
        return float("nan")
    s = np.sort(q.astype(np.float64), axis=1)
    return float((s[:, -1] - s[:, -2]).min())


def compare(q_torch: np.ndarray, q_onnx: np.ndarray, a_onnx: np.ndarray, *, n_random: int, n_sim: int,
            tolerance: float = MAX_ABS_DQ, q_onnx_batch1: np.ndarray | None = None,
            a_onnx_batch1: np.ndarray | None = None) -> ParityResult:
    """Parity numbers from torch Q-values and the ONNX model's outputs (batched and, if given,
    single-state)."""
    if q_torch.shape != q_onnx.shape:
        raise ValueError(f"q shapes differ: torch {q_torch.shape} vs onnx {q_onnx.shape}")
    n = q_torch.shape[0]
    ref = q_torch.astype(np.float64)
    greedy = np.argmax(q_torch, axis=1)
    dq = np.abs(ref - q_onnx.astype(np.float64))
    mismatches = int(np.count_nonzero(np.asarray(a_onnx) != greedy))
    checks = n
    dq1_max, mm1 = float("nan"), 0
    if q_onnx_batch1 is not None and a_onnx_batch1 is not None:
        dq1 = np.abs(ref - q_onnx_batch1.astype(np.float64))
        dq1_max = float(dq1.max()) if n else float("nan")
        mm1 = int(np.count_nonzero(np.asarray(a_onnx_batch1) != greedy))
        dq = np.concatenate([dq, dq1])
        checks += n
    total_mm = mismatches + mm1
    return ParityResult(
        n_states=int(n),
        n_random=int(n_random),
        n_sim=int(n_sim),
        max_abs_dq=float(dq.max()) if n else float("nan"),
        mean_abs_dq=float(dq.mean()) if n else float("nan"),
        argmax_agreement=float(1.0 - total_mm / checks) if n else 0.0,
        argmax_mismatches=total_mm,
        max_abs_dq_batch1=dq1_max,
        argmax_mismatches_batch1=mm1,
        min_top2_gap=_top2_gap(q_torch),
        tolerance=float(tolerance),
        q_scale=q_tolerance(q_torch, 1.0),
    )


def single_state_outputs(policy, states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(q (N, A) from N batch-1 runs, actions (N,) from ``policy.act``): the robot's path."""
    n = states.shape[0]
    q = np.empty((n, policy.num_actions), dtype=np.float32)
    a = np.empty(n, dtype=np.int64)
    for i in range(n):
        q[i] = policy.q_values(states[i:i + 1])[0]
        a[i] = policy.act(states[i])
    return q, a


def check_parity(qnet, policy, random_part: np.ndarray, sim_part: np.ndarray | None = None,
                 tolerance: float = MAX_ABS_DQ) -> tuple[ParityResult, np.ndarray, np.ndarray]:
    """Run torch and the ONNX policy (batched and one state at a time) on the same states;
    returns (result, batched q_onnx, batched a_onnx)."""
    parts = [random_part] + ([sim_part] if sim_part is not None and len(sim_part) else [])
    states = np.concatenate(parts).astype(np.float32, copy=False)
    q_t = torch_q_values(qnet, states)
    q_o, a_o = policy.run_all(states)
    q_1, a_1 = single_state_outputs(policy, states)
    result = compare(q_t, q_o, a_o, n_random=len(random_part),
                     n_sim=0 if sim_part is None else len(sim_part), tolerance=tolerance,
                     q_onnx_batch1=q_1, a_onnx_batch1=a_1)
    return result, q_o, a_o
