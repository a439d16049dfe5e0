"""Training config: presets, overrides, files, errors."""

from __future__ import annotations

import json

import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.training.train_config import ConfigError, TrainConfig, load_config_file, make_config, parse_set


def test_paper_preset_is_table_iv_and_robotis():
    c = make_config("paper", {"stage": 2})
    assert (c.target_update, c.gamma, c.lr, c.epsilon_start, c.epsilon_decay, c.epsilon_min) == (
        2000, 0.99, 0.00025, 1.0, 0.99, 0.05)
    assert (c.batch_size, c.train_start, c.buffer_size, c.episodes) == (64, 64, 1_000_000, 2000)
    assert (c.optimizer, c.rms_alpha, c.opt_eps, c.loss) == ("rmsprop", 0.9, 1e-6, "mse")
    assert (c.hidden, c.dropout, c.activation, c.num_envs, c.updates_per_step, c.tau) == (
        (64, 64), 0.2, "relu", 1, 1, 1.0)
    assert c.on_goal == "reset" and c.epsilon_schedule == "episode"
    assert c.policy_contract().state.reduction == "nearest"
    from tb3nav.training.network import NetworkConfig

    assert c.network_config() == NetworkConfig()


def test_overrides_and_roundtrip():
    c = make_config("fast", {"stage": 3}, parse_set(["lr=1e-3", "hidden=32,32", "random_start=false",
                                                     "sim.noise_sigma=0.02", "contract.goal_tolerance_m=0.25"]))
    assert c.lr == 1e-3 and c.hidden == (32, 32) and c.random_start is False
    assert c.sim == {"noise_sigma": 0.02}
    assert c.policy_contract().goal_tolerance_m == 0.25
    again = TrainConfig.from_dict(json.loads(c.to_json()))
    assert again == c
    assert PolicyContract.from_dict(again.to_dict()["contract"]) == c.policy_contract()


@pytest.mark.parametrize("item,match", [
    ("lrr=1", "unknown key 'lrr'.*lr"),
    ("lr=abc", "lr: bad value"),
    ("lr=-1", "lr: must be > 0"),
    ("stage=7", "stage: 7 is not one of"),
    ("episodes=1.5", "episodes: bad value"),
    ("target=triple", "target"),
    ("random_start=maybe", "random_start"),
    ("contract.robot_model=tank", "robot_model"),
    ("noequals", "key=value"),
])
def test_bad_overrides(item, match):
    with pytest.raises(ConfigError, match=match):
        make_config("fast", {"stage": 1}, parse_set([item]))


def test_config_files(tmp_path):
    j = tmp_path / "c.json"
    j.write_text(json.dumps({"lr": 0.002, "num_envs": 4}))
    y = tmp_path / "c.yaml"
    y.write_text("lr: 0.003\nhidden: [16, 16]\n")
    assert make_config("fast", {"stage": 1}, load_config_file(j)).lr == 0.002
    assert make_config("fast", {"stage": 1}, load_config_file(y)).hidden == (16, 16)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"learning_rate": 1}))
    with pytest.raises(ConfigError, match="bad.json.*learning_rate"):
        load_config_file(bad)
    with pytest.raises(ConfigError, match="missing.json"):
        load_config_file(tmp_path / "missing.json")


def test_reduction_has_one_home_the_contract():
    fast = make_config("fast", {"stage": 1})
    assert fast.contract.state.reduction == "sector_min" and isinstance(fast.contract, PolicyContract)
    assert "reduction" not in fast.to_dict()
    # the contract key is honoured over the preset (it was ignored before), and the alias works
    for item in ("contract.state.reduction=nearest", "reduction=nearest"):
        assert make_config("fast", {"stage": 1}, parse_set([item])).contract.state.reduction == "nearest"
    # a later layer overrides an earlier one, whichever key each uses
    c = make_config("fast", {"stage": 1}, parse_set(["reduction=nearest"]),
                    parse_set(["contract.state.reduction=sector_min"]))
    assert c.contract.state.reduction == "sector_min"
    # both keys with different values in one layer: refused, naming both
    with pytest.raises(ConfigError, match=r"reduction: 'nearest' conflicts with contract.state.reduction 'sector_min'"):
        parse_set(["reduction=nearest", "contract.state.reduction=sector_min"])
    assert parse_set(["reduction=nearest", "contract.state.reduction=nearest"]) == {
        "contract": {"state": {"reduction": "nearest"}}}
    with pytest.raises(ConfigError, match="reduction: 'mean' is not one of"):
        parse_set(["reduction=mean"])


def test_config_json_written_with_a_reduction_field_still_loads():
    c = make_config("paper", {"stage": 2})
    old = json.loads(c.to_json())
    old["reduction"] = "nearest"  # config.json files before the contract held the reduction
    assert TrainConfig.from_dict(old) == c
    old["reduction"] = "sector_min"
    with pytest.raises(ConfigError, match="conflicts with contract.state.reduction"):
        TrainConfig.from_dict(old)


@pytest.mark.parametrize("item,owner", [("sim.max_steps=9", "max_steps"), ("sim.on_goal=reset", "on_goal"),
                                        ("sim.variant=jazzy", "variant"), ("sim.stage=2", "stage"),
                                        ("sim.dr.random_start=false", "random_start"),
                                        ('sim.contract={"version": 1}', "contract")])
def test_sim_overrides_of_training_fields_are_refused(item, owner):
    key = item.split("=")[0]
    with pytest.raises(ConfigError, match=rf"{key}: conflicts with the training config's {owner}; set {owner}"):
        make_config("fast", {"stage": 1}, parse_set([item]))


def test_contract_is_typed_and_layers_merge():
    from tb3nav.core.contract import StateSpec
    from tb3nav.training.train_config import with_changes

    g = make_config("general")
    assert g.contract.version == 2 and g.contract.state.history_len == 3
    c = make_config("general", parse_set(["contract.goal_tolerance_m=0.3"]))
    assert c.contract.goal_tolerance_m == 0.3 and c.contract.state == g.contract.state
    typed = PolicyContract(state=StateSpec(reduction="nearest"))
    assert make_config("fast", {"stage": 1, "contract": typed}).contract == typed
    assert with_changes(g, reduction="nearest").contract.state.history_len == 3
    with pytest.raises(ConfigError, match="contract: expected a mapping"):
        TrainConfig(contract=3)
