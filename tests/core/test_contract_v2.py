"""Contract v2 (scan history, previous command, per-action speeds): round trip, refusals, and
the history built identically by the simulator and the robot's controller."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tb3nav.core.contract import ActionSpec, ContractError, PolicyContract, StateSpec
from tb3nav.runtime.controller import Controller, ControllerConfig
from tb3nav.runtime.safety import SafetyConfig
from tb3nav.core.scan import ScanGeometry
from tb3nav.core.state import ScanHistory, build_state, build_state_v2

V2 = PolicyContract(
    state=StateSpec(history_len=3, extras=("prev_linear", "prev_angular")),
    actions=ActionSpec(omegas_rad_s=(-1.5, 0.0, 1.5, 0.0), linears_m_s=(0.15, 0.15, 0.15, 0.0)),
    version=2,
)
# The candidate that sees motion (issue 22, item 3): 72 beams every 5 deg x 8 scans, sector minima.
WIDE = PolicyContract(
    state=StateSpec(beam_angles_deg=tuple(5.0 * i for i in range(72)), reduction="sector_min", history_len=8,
                    extras=("prev_linear", "prev_angular")),
    actions=V2.actions,
    version=2,
)


def test_v2_round_trip_and_layout():
    assert PolicyContract.from_json(V2.to_json()) == V2
    assert V2.state.state_dim == 3 * 24 + 2 + 2
    layout = V2.state.layout()
    assert [p["name"] for p in layout] == ["ranges", "ranges_t-1", "ranges_t-2", "goal_distance",
                                           "goal_heading", "prev_linear", "prev_angular"]
    assert layout[-1]["stop"] == V2.state.state_dim
    assert V2.actions.command(3) == (0.0, 0.0)
    assert V2.actions.command(2) == (0.15, 1.5)


def test_v1_json_is_unchanged():
    d = PolicyContract().to_dict()
    assert "history_len" not in d["state"] and "extras" not in d["state"]
    assert "linears_m_s" not in d["actions"]
    assert d["version"] == 1 and PolicyContract().state.state_dim == 26


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d["state"].update(history_len=2), "unknown field"),          # v2 key in a v1 contract
    (lambda d: d["actions"].update(linears_m_s=[0.1] * 5), "unknown field"),
])
def test_v1_refuses_v2_fields(mutate, match):
    d = PolicyContract().to_dict()
    mutate(d)
    with pytest.raises(ContractError, match=match):
        PolicyContract.from_dict(d)


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d["state"].pop("history_len"), "missing"),
    (lambda d: d["state"].update(history_len=0), "history_len"),
    (lambda d: d["state"].update(extras=["prev_yaw"]), "extras"),
    (lambda d: d["state"].update(extras=["prev_angular", "prev_linear"]), "order"),
    (lambda d: d["actions"].update(linears_m_s=[0.15, 0.3, 0.0, 0.0]), "linears_m_s"),
    (lambda d: d["actions"].update(linears_m_s=[0.15]), "linears_m_s"),
])
def test_v2_refusals(mutate, match):
    d = json.loads(V2.to_json())
    mutate(d)
    with pytest.raises(ContractError, match=match):
        PolicyContract.from_dict(d)


def test_history_needs_version_2():
    with pytest.raises(ContractError, match="version 2"):
        PolicyContract(state=StateSpec(history_len=3))


def test_history_fill_and_shift():
    spec = V2.state
    h = ScanHistory(spec, 2)
    a, b, c = (np.full((2, 24), v, dtype=np.float32) for v in (1.0, 2.0, 3.0))
    out = h.push(a)
    assert np.all(out == 1.0)                       # start-up: every slot is the first scan
    h.push(b)
    out = h.push(c)
    assert out[:, 0].max() == 3.0 and out[:, 1].max() == 2.0 and out[:, 2].max() == 1.0
    h.reset(np.array([1]))
    out = h.push(a)
    assert np.all(out[1] == 1.0) and out[0, 0, 0] == 1.0 and out[0, 1, 0] == 3.0


def test_v2_state_equals_v1_for_history_one():
    spec = StateSpec()
    beams = np.linspace(0.2, 3.5, 24, dtype=np.float32)
    v1 = build_state(beams, 1.0, 0.5, spec)
    v2 = build_state_v2(beams[None], 1.0, 0.5, None, spec)
    assert np.array_equal(v1, v2)


class _Recorder:
    def __init__(self, contract, actions):
        self.contract = contract
        self.states: list[np.ndarray] = []
        self.actions = list(actions)

    def act(self, state):
        self.states.append(np.array(state, copy=True))
        return self.actions[len(self.states) - 1]


@pytest.mark.parametrize("contract", [V2, WIDE], ids=["24x3", "72x8"])
def test_sim_and_controller_build_the_same_v2_states(contract):
    """Same scans, poses and goal: the controller's states equal the simulator's observations,
    bit for bit (today's 24 beams x 3 scans and the 72 x 8 candidate)."""
    from tb3nav.sim.sim_config import SimConfig
    from tb3nav.sim.batch_sim import BatchSim
    from tb3nav.sim.worlds import stage_world

    sim = BatchSim(stage_world(2), 1, config=SimConfig(contract=contract), seed=3)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, contract.actions.num_actions, 12)
    policy = _Recorder(contract, actions)
    ctl = Controller(policy, ControllerConfig(safety=SafetyConfig(enabled=False)))
    period = contract.control_period_s
    ctl.set_goal(float(sim.goal_x[0]), float(sim.goal_y[0]), "odom", 0.0)
    sim_states = []
    for k, a in enumerate(actions):
        t = 1.0 + k * period
        ranges = sim.scan()
        ctl.on_odom(float(sim.x[0]), float(sim.y[0]), float(sim.yaw[0]), t, t)
        out = ctl.on_scan(ranges[0], ScanGeometry.lds01(), t, t)
        if out is None or ctl.status.state != "driving":
            break
        sim_states.append(sim.observe(scan=ranges)[0].copy())
        v, w = contract.actions.command(int(a))
        sim.prev_cmd[0] = (v, w)
        sim.step_velocity(v, w)
    assert len(sim_states) >= contract.state.history_len + 2  # the history filled, then shifted
    np.testing.assert_array_equal(np.stack(policy.states[: len(sim_states)]), np.stack(sim_states))


def test_controller_resets_history_after_stale_input():
    from tb3nav.sim.sim_config import SimConfig
    from tb3nav.sim.batch_sim import BatchSim
    from tb3nav.sim.worlds import stage_world

    sim = BatchSim(stage_world(1), 1, config=SimConfig(contract=V2), seed=1)
    policy = _Recorder(V2, [0] * 10)
    ctl = Controller(policy, ControllerConfig(safety=SafetyConfig(enabled=False)))
    ctl.set_goal(1.5, 1.5, "odom", 0.0)
    g = ScanGeometry.lds01()
    for t in (1.0, 1.2):
        ctl.on_odom(0.0, 0.0, 0.0, t, t)
        ctl.on_scan(sim.scan()[0], g, t, t)
    assert policy.states[-1][-2] == pytest.approx(0.15)  # previous command in the state
    ctl.tick(5.0)                                       # both inputs stale -> zero, history reset
    sim.step_velocity(0.15, 0.5, 1.0)
    ctl.on_odom(float(sim.x[0]), float(sim.y[0]), float(sim.yaw[0]), 5.1, 5.1)
    ctl.on_scan(sim.scan()[0], g, 5.1, 5.1)
    s = policy.states[-1]
    assert np.array_equal(s[:24], s[24:48]) and np.array_equal(s[:24], s[48:72])
    assert s[-2] == 0.0 and s[-1] == 0.0
