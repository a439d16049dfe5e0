import json
import math

import numpy as np
import pytest

from tb3nav.core.contract import (
    CONTRACT_VERSION,
    ActionSpec,
    ContractError,
    PolicyContract,
    StateSpec,
)


def test_defaults_are_the_paper():
    c = PolicyContract()
    assert c.state.num_beams == 24 and c.state.state_dim == 26
    assert c.state.beam_angles_deg == tuple(float(15 * i) for i in range(24))
    assert c.state.max_range_m == 3.5
    assert c.actions.omegas_rad_s == (-1.5, -0.75, 0.0, 0.75, 1.5)
    assert c.actions.linear_m_s == 0.15
    assert c.control_period_s == 0.2 and c.goal_tolerance_m == 0.2
    assert c.state.order == ("ranges", "goal_distance", "goal_heading")


def test_json_round_trip_for_both_modes():
    for mode in ("nearest", "sector_min"):
        c = PolicyContract(state=StateSpec(reduction=mode, goal_distance_clip_m=4.0), robot_model="waffle")
        text = c.to_json()
        json.loads(text)  # plain JSON
        assert PolicyContract.from_json(text) == c


def test_action_command():
    a = ActionSpec()
    assert a.command(0) == (0.15, -1.5)
    assert a.command(4) == (0.15, 1.5)
    with pytest.raises(ValueError, match="action"):
        a.command(5)


def test_the_action_table_is_the_commands_and_the_index_check_is_one():
    """ActionSpec.table(): index k -> command(k) for a v2 table (stop, turns in place); the one
    index check refuses what is out of range or not an integer, in any shape."""
    a = ActionSpec(omegas_rad_s=(-1.5, 0.0, 1.5, 0.0, 1.5), linears_m_s=(0.15, 0.15, 0.15, 0.0, 0.0))
    v, w = a.table()
    assert v.dtype == w.dtype == np.float64 and [(x, y) for x, y in zip(v, w)] == [a.command(k) for k in range(5)]
    assert list(v) == [0.15, 0.15, 0.15, 0.0, 0.0] and list(w) == [-1.5, 0.0, 1.5, 0.0, 1.5]
    assert a.check_indices(np.array([[0, 4], [2, 1]])).tolist() == [[0, 4], [2, 1]]
    assert a.check_indices(np.array([3.0])).dtype == np.int64
    for bad, what in (([0, 5], r"\[0, 4\], got 0..5"), ([-1], "got -1..-1"), ([1.5], "integer"), (5, "got 5..5")):
        with pytest.raises(ValueError, match=what):
            a.check_indices(np.asarray(bad))


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d.update(version=CONTRACT_VERSION + 1), "version"),
        (lambda d: d["state"].update(reduction="median"), "reduction"),
        (lambda d: d["state"].update(cleaning="other_rule"), "cleaning"),
        (lambda d: d["state"].update(order=["goal_distance", "ranges", "goal_heading"]), "order"),
        (lambda d: d["state"].update(extra=1), "unknown"),
        (lambda d: d["actions"].pop("linear_m_s"), "missing"),
        (lambda d: d.update(robot_model="roomba"), "robot_model"),
        (lambda d: d["state"].update(max_range_m=-1.0), "max_range_m"),
    ],
)
def test_contracts_we_cannot_honour_are_refused(mutate, field):
    d = PolicyContract().to_dict()
    mutate(d)
    with pytest.raises(ContractError, match=field):
        PolicyContract.from_dict(d)


def test_garbage_json_is_a_contract_error():
    with pytest.raises(ContractError, match="JSON"):
        PolicyContract.from_json("{not json")
    with pytest.raises(ContractError):
        PolicyContract.from_json("[1, 2]")


def test_robot_properties():
    c = PolicyContract(robot_model="burger")
    assert math.isclose(c.robot["radius_m"], 0.105)
    assert c.robot["max_angular_rad_s"] > max(abs(w) for w in c.actions.omegas_rad_s)
