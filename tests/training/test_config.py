"""Training config: typed sub-configs, presets, overrides, flat aliases, files, errors."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from tb3nav.core.contract import PolicyContract
from tb3nav.training.train_config import (FLAT_ALIASES, ConfigError, TrainConfig, flat_dict, load_config_file,
                                          make_config, parse_set, with_changes)

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_paper_preset_is_table_iv_and_robotis():
    c = make_config("paper", {"stage": 2})
    ln, ex = c.learner, c.exploration
    assert (ln.target_update, ln.gamma, ln.lr, ex.epsilon_start, ex.epsilon_decay, ex.epsilon_min) == (
        2000, 0.99, 0.00025, 1.0, 0.99, 0.05)
    assert (ln.batch_size, c.replay.train_start, c.replay.buffer_size, c.episodes) == (64, 64, 1_000_000, 2000)
    assert (ln.optimizer, ln.rms_alpha, ln.opt_eps, ln.loss) == ("rmsprop", 0.9, 1e-6, "mse")
    assert (c.hidden, c.dropout, c.activation, c.num_envs, ln.updates_per_step, ln.tau) == (
        (64, 64), 0.2, "relu", 1, 1, 1.0)
    assert c.sim.on_goal == "reset" and ex.epsilon_schedule == "episode" and c.sim.max_steps == 501
    assert c.robotis_compat == dataclasses.replace(c.robotis_compat, target_sync="episode", online_bootstrap_steps=2000,
                                                   loss_outputs="all", terminal_rows=True, keras_batches=True,
                                                   init="lecun_uniform")
    assert c.contract.state.reduction == "nearest" and c.sim.stage == 2
    from tb3nav.training.network import NetworkConfig

    assert c.network_config() == NetworkConfig()


def test_no_untyped_mapping_fields():
    """Every field is a scalar, a tuple, a sub-config dataclass or the pooled StateSpec."""
    def walk(klass: type) -> None:
        for f in dataclasses.fields(klass):
            assert "dict" not in str(f.type) and "Mapping" not in str(f.type), f"{klass.__name__}.{f.name}"
    for name in ("learner", "replay", "exploration", "teacher", "bookkeeping", "robotis_compat", "sim", "mixture"):
        sub = getattr(TrainConfig(), name)
        assert dataclasses.is_dataclass(sub), name
        walk(type(sub))
    walk(TrainConfig)


def test_overrides_and_roundtrip():
    c = make_config("fast", {"stage": 3}, parse_set(["lr=1e-3", "hidden=32,32", "random_start=false",
                                                     "sim.lidar_noise_sigma_m=0.02", "contract.goal_tolerance_m=0.25"]))
    assert c.learner.lr == 1e-3 and c.hidden == (32, 32) and c.sim.dr.random_start is False
    assert c.sim.lidar_noise_sigma_m == 0.02 and c.sim.stage == 3
    assert c.contract.goal_tolerance_m == 0.25 and c.contract is c.sim.contract
    again = TrainConfig.from_dict(json.loads(c.to_json()))
    assert again == c
    assert PolicyContract.from_dict(again.to_dict()["sim"]["contract"]) == c.contract


@pytest.mark.parametrize("flat,dotted,value", [
    ("lr", "learner.lr", "0.002"), ("stage", "sim.stage", "3"), ("random_start", "sim.dr.random_start", "false"),
    ("max_steps", "sim.max_steps", "77"), ("epsilon_min", "exploration.epsilon_min", "0.1"),
    ("buffer_size", "replay.buffer_size", "1000"), ("checkpoint_every", "bookkeeping.checkpoint_every", "7"),
    ("target_sync", "robotis_compat.target_sync", "episode"), ("teacher_label_worlds", "teacher.label_worlds", "all"),
    ("teacher.horizon_s", "teacher.planner.horizon_s", "2.4"), ("margin", "teacher.margin", "0.1"),
])
def test_a_flat_name_and_its_dotted_key_set_one_home(flat, dotted, value):
    assert parse_set([f"{flat}={value}"]) == parse_set([f"{dotted}={value}"])
    a = make_config("fast", {"stage": 1}, parse_set([f"{flat}={value}"]))
    b = make_config("fast", {"stage": 1}, parse_set([f"{dotted}={value}"]))
    assert a == b
    assert a.get(flat) == a.get(dotted) == flat_dict(a)[dotted]
    other = "1" if value != "1" else "2"
    with pytest.raises(ConfigError, match=rf"conflicts with {flat}.*both set {dotted}"):
        parse_set([f"{flat}={value}", f"{dotted}={other}"])


def test_every_alias_names_a_field():
    for flat, dotted in FLAT_ALIASES.items():
        if flat not in ("contract", "reduction"):
            assert dotted in flat_dict(TrainConfig()), flat


@pytest.mark.parametrize("item,match", [
    ("lrr=1", r"unknown key 'lrr'.*\blr\b"),
    ("learner.lrr=1", r"unknown key 'learner.lrr'.*learner.lr"),
    ("lr=abc", "learner.lr: bad value"),
    ("lr=-1", "learner.lr: must be > 0"),
    ("learner.lr=-1", "learner.lr: must be > 0"),
    ("stage=7", "sim.stage: must be 1-4"),
    ("episodes=1.5", "episodes: bad value"),
    ("target=triple", "target"),
    ("random_start=maybe", "sim.dr.random_start: bad value"),
    ("sim.dr.beam_dropout_prob=x", "sim.dr.beam_dropout_prob: bad value"),
    ("sim.noise_sigma=0.02", "unknown key 'sim.noise_sigma'"),
    ("teacher.horizon_s=-1", "teacher.planner.horizon_s: must be > 0"),
    ("mixture.regenerate_steps=0", "mixture.regenerate_steps: must be >= 1"),
    ("teacher_label_share=0.5", "teacher.label_share: .*teacher.margin_weight > 0"),
    ("lr.x=1", "learner.lr is not a mapping"),
    ("contract.robot_model=tank", "robot_model"),
    ("noequals", "key=value"),
])
def test_bad_overrides_name_the_dotted_key(item, match):
    with pytest.raises(ConfigError, match=match):
        make_config("fast", {"stage": 1}, parse_set([item]))


def test_config_files(tmp_path):
    j = tmp_path / "c.json"
    j.write_text(json.dumps({"lr": 0.002, "num_envs": 4}))
    y = tmp_path / "c.yaml"
    y.write_text("learner:\n  lr: 0.003\nhidden: [16, 16]\n")
    assert make_config("fast", {"stage": 1}, load_config_file(j)).learner.lr == 0.002
    c = make_config("fast", {"stage": 1}, load_config_file(y))
    assert c.hidden == (16, 16) and c.learner.lr == 0.003 and c.learner.batch_size == 256  # the rest: the preset's
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"learning_rate": 1}))
    with pytest.raises(ConfigError, match="bad.json.*learning_rate"):
        load_config_file(bad)
    with pytest.raises(ConfigError, match="missing.json"):
        load_config_file(tmp_path / "missing.json")


@pytest.mark.parametrize("name", ["stage1", "stage2", "stage2_dr", "stage3", "stage4", "general", "general_distilled"])
def test_a_shipped_models_flat_config_loads_with_every_value_in_its_home(name):
    import torch

    raw = json.loads(torch.load(MODELS / f"{name}.pt", map_location="cpu", weights_only=True)["config"])
    cfg = TrainConfig.from_dict(raw)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    for key, old in raw.items():
        if key in ("sim", "mixture", "teacher", "contract", "pool_from"):
            continue
        assert cfg.get(key) == (list(old) if isinstance(old, tuple) else old), key
    assert cfg.contract == PolicyContract.from_dict(raw["contract"])
    for key, value in raw["sim"].items():  # the partial sim / teacher / mixture mappings, in full now
        assert cfg.get(f"sim.{key}") == value or isinstance(value, dict), key
    for key, value in raw.get("teacher", {}).items():
        assert cfg.get(f"teacher.planner.{key}") == value, key
    for key, value in raw.get("mixture", {}).items():
        assert cfg.get(f"mixture.{key}") == value, key
    assert (cfg.pool_from is None) == (not raw.get("pool_from"))


def test_reduction_has_one_home_the_contract():
    fast = make_config("fast", {"stage": 1})
    assert fast.contract.state.reduction == "sector_min" and isinstance(fast.contract, PolicyContract)
    assert "reduction" not in fast.to_dict()
    for item in ("contract.state.reduction=nearest", "reduction=nearest", "sim.contract.state.reduction=nearest"):
        assert make_config("fast", {"stage": 1}, parse_set([item])).contract.state.reduction == "nearest"
    # a later layer overrides an earlier one, whichever key each uses
    c = make_config("fast", {"stage": 1}, parse_set(["reduction=nearest"]),
                    parse_set(["contract.state.reduction=sector_min"]))
    assert c.contract.state.reduction == "sector_min"
    # both keys with different values in one layer: refused, naming both
    with pytest.raises(ConfigError, match=r"contract.state.reduction: 'sector_min' conflicts with reduction 'nearest'"):
        parse_set(["reduction=nearest", "contract.state.reduction=sector_min"])
    assert parse_set(["reduction=nearest", "contract.state.reduction=nearest"]) == {
        "sim.contract.state.reduction": "nearest"}
    with pytest.raises(ConfigError, match="reduction: 'mean' is not one of"):
        parse_set(["reduction=mean"])


def test_config_json_written_with_a_reduction_field_still_loads():
    c = make_config("paper", {"stage": 2})
    old = json.loads(c.to_json())
    old["reduction"] = "nearest"  # config.json files before the contract held the reduction
    assert TrainConfig.from_dict(old) == c
    old["reduction"] = "sector_min"
    with pytest.raises(ConfigError, match="conflicts with sim.contract.state.reduction"):
        TrainConfig.from_dict(old)


def test_contract_is_typed_and_layers_merge():
    from tb3nav.core.contract import StateSpec

    g = make_config("general")
    assert g.contract.version == 2 and g.contract.state.history_len == 3
    c = make_config("general", parse_set(["contract.goal_tolerance_m=0.3"]))
    assert c.contract.goal_tolerance_m == 0.3 and c.contract.state == g.contract.state
    typed = PolicyContract(state=StateSpec(reduction="nearest"))
    assert make_config("fast", {"stage": 1, "contract": typed}).contract == typed
    assert with_changes(g, reduction="nearest").contract.state.history_len == 3
    assert with_changes(g, **{"learner.lr": 0.01}).learner.lr == 0.01 == with_changes(g, lr=0.01).learner.lr
    with pytest.raises(ConfigError, match="sim.contract: expected a mapping"):
        TrainConfig.from_dict({"contract": 3})
    with pytest.raises(ConfigError, match="learner: expected a mapping"):
        TrainConfig.from_dict({"learner": 3})
