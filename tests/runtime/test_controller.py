"""Controller core: goals, idle/reached/stale/error/stopped states, the pipeline, status."""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest

from tb3nav.core.contract import ROBOT_MODELS, ActionSpec, PolicyContract
from tb3nav.runtime.controller import (
    GOAL_DISTANCE_CLIPPED, GOAL_REFUSED, INTERNAL_ERROR, ZERO, Controller, ControllerConfig, Policy, parse_goal_arg,
)
from tb3nav.runtime.safety import SafetyConfig
from tb3nav.core.scan import ScanGeometry, ScanReducer
from tb3nav.core.state import build_state, goal_distance_heading

LDS = ScanGeometry.lds01()
CLEAR = np.full(360, 2.0, dtype=np.float32)


def running(policy, goal=(1.0, 0.0), pose=(0.0, 0.0, 0.0), t=0.0, **cfg) -> Controller:
    c = Controller(policy, ControllerConfig(**cfg))
    assert c.set_goal(*goal, frame_id="odom", now=t) is None
    c.on_odom(*pose, stamp=t)
    return c


def test_fake_policy_is_a_policy(fake_policy):
    assert isinstance(fake_policy(), Policy)


def test_idle_zero_once_then_silence(fake_policy):
    c = Controller(fake_policy())
    out = c.on_scan(CLEAR, LDS, 0.0)
    assert out.command == ZERO and out.status.state == "idle"
    assert c.on_scan(CLEAR, LDS, 0.2) is None
    assert c.tick(0.3) is None  # idle: the watchdog stays silent too


def test_pipeline_matches_reduce_state_policy_command(fake_policy):
    p = fake_policy()
    c = running(p, goal=(1.0, 1.0), pose=(0.2, -0.1, 0.3))
    ranges = np.random.default_rng(0).uniform(0.5, 3.0, 360).astype(np.float32)
    out = c.on_scan(ranges, LDS, 0.1)
    assert out.status.state == "driving"
    d, h = goal_distance_heading(0.2, -0.1, 0.3, 1.0, 1.0)
    beams = ScanReducer(p.contract.state).reduce(ranges, LDS)
    expected = build_state(beams, float(d), float(h), p.contract.state)
    np.testing.assert_array_equal(p.seen[-1], expected)
    v, w = p.contract.actions.command(out.status.action)
    assert (out.command.linear_m_s, out.command.angular_rad_s) == (v, w)
    assert out.status.distance_m == pytest.approx(float(d))
    assert out.status.heading_rad == pytest.approx(float(h))
    assert set(out.status.timings_us) == {"reduce", "rules", "state", "policy", "total"}
    assert out.status.counters["commands"] == 1


def test_turns_toward_goal_on_the_left(fake_policy):
    c = running(fake_policy(), goal=(0.0, 1.0))
    out = c.on_scan(CLEAR, LDS, 0.1)
    assert out.command.angular_rad_s > 0  # goal to the left -> CCW


def test_goal_reached_zero_then_silence(fake_policy):
    c = running(fake_policy(), goal=(1.0, 0.0))
    assert c.on_scan(CLEAR + 1e-4, LDS, 0.1).status.state == "driving"
    tol = c.contract.goal_tolerance_m
    c.on_odom(1.0 - 0.5 * tol, 0.0, 0.0, stamp=0.2)
    out = c.on_scan(CLEAR + 2e-4, LDS, 0.2)
    assert out.command == ZERO and out.status.state == "reached"
    assert c.on_scan(CLEAR + 3e-4, LDS, 0.3) is None and c.tick(5.0) is None
    # a new goal replaces the old one
    c.set_goal(-1.0, 0.0, "", now=0.3)
    c.on_odom(1.0 - 0.5 * tol, 0.0, 0.0, stamp=0.3)
    out = c.on_scan(CLEAR + 4e-4, LDS, 0.35)
    assert out.status.state == "driving" and out.status.goal == (-1.0, 0.0)


def test_goal_tolerance_override(fake_policy):
    c = running(fake_policy(), goal=(1.0, 0.0), pose=(0.6, 0.0, 0.0), goal_tolerance_m=0.5)
    assert c.on_scan(CLEAR, LDS, 0.1).status.state == "reached"


def test_goal_frames(fake_policy, caplog):
    c = Controller(fake_policy(), ControllerConfig(odom_frame="odom"))
    assert c.set_goal(1.0, 2.0, "odom") is None and c.goal == (1.0, 2.0)
    assert c.set_goal(1.0, 2.0, "/odom") is None
    assert c.set_goal(3.0, 2.0, "") is None
    c.on_odom(0.0, 0.0, 0.0, 0.0, frame_id="tb3_0/odom")  # namespaced odom frame is learnt
    assert c.set_goal(1.0, 1.0, "tb3_0/odom") is None
    with caplog.at_level(logging.WARNING, logger="tb3nav.runtime"):
        out = c.set_goal(5.0, 5.0, "map")
    assert out.command == ZERO and GOAL_REFUSED in out.status.interventions
    assert c.goal is None and out.status.state == "idle"
    assert "'map'" in caplog.text and "odom" in caplog.text


def test_parse_goal_arg():
    assert parse_goal_arg("1.5,-0.25") == (1.5, -0.25)
    assert parse_goal_arg(" 1 , 2 ") == (1.0, 2.0)
    for bad in ("1", "a,b", "1,2,3", "nan,1"):
        with pytest.raises(ValueError, match="goal"):
            parse_goal_arg(bad)


def test_stale_odom_and_watchdog(fake_policy):
    c = running(fake_policy(), t=0.0, safety=SafetyConfig(stale_timeout_s=0.5))
    assert c.on_scan(CLEAR, LDS, 0.2, now=0.2).status.state == "driving"
    assert c.tick(0.4) is None  # fresh
    out = c.tick(0.8)  # scan age 0.6 > 0.5, odom age 0.8
    assert out.command == ZERO and out.status.state == "stale"
    assert out.status.interventions == ["stale_scan", "stale_odom"]
    assert c.tick(0.9).command == ZERO  # keeps publishing zeros while stale
    out = c.on_scan(CLEAR, LDS, 0.9, now=0.9)  # scan fresh, odom still stale
    assert out.command == ZERO and out.status.interventions == ["stale_odom"]
    c.on_odom(0.0, 0.0, 0.0, stamp=0.95)
    assert c.on_scan(CLEAR, LDS, 1.0).status.state == "driving"


def test_no_odom_yet_is_stale(fake_policy):
    c = Controller(fake_policy())
    c.set_goal(1.0, 0.0)
    out = c.on_scan(CLEAR, LDS, 0.0)
    assert out.command == ZERO and out.status.interventions == ["no_odom"]
    assert c.tick(0.1).status.state == "stale"


def test_stale_timeout_is_a_parameter(fake_policy):
    c = running(fake_policy(), safety=SafetyConfig(stale_timeout_s=2.0, stale_timeout_max_s=2.0, odom_frozen_s=5.0))
    c.on_scan(CLEAR, LDS, 0.0)
    assert c.tick(1.5) is None
    assert c.tick(2.5).status.state == "stale"


def test_collision_stop_keeps_rotation(fake_policy):
    p = fake_policy(fixed=4)
    c = running(p, goal=(2.0, 0.0))
    ranges = CLEAR.copy()
    r = ROBOT_MODELS["burger"]["radius_m"]
    ranges[0] = r - ROBOT_MODELS["burger"]["lidar_x_m"] + 0.05  # 5 cm ahead of the body
    out = c.on_scan(ranges, LDS, 0.1)
    assert out.command.linear_m_s == 0.0
    assert out.command.angular_rad_s == p.contract.actions.omegas_rad_s[4]
    assert "collision_stop" in out.status.interventions
    out = c.on_scan(CLEAR, LDS, 0.2)
    assert out.command.linear_m_s == p.contract.actions.linear_m_s and out.status.interventions == []
    assert out.status.counters["collision_stops"] == 1


def test_robot_model_override_changes_limits(fake_policy):
    fast = PolicyContract(actions=ActionSpec(omegas_rad_s=(-2.5, 0.0, 2.5), linear_m_s=0.25))
    out = running(fake_policy(contract=fast, fixed=2)).on_scan(CLEAR, LDS, 0.1)
    assert out.command.angular_rad_s == 2.5 and out.command.linear_m_s == 0.22  # burger
    assert out.status.interventions == ["clamp_linear"]
    with pytest.raises(ValueError, match="allow-robot-model-mismatch"):  # trained for a burger
        running(fake_policy(contract=fast, fixed=2), robot_model="waffle")
    c = running(fake_policy(contract=fast, fixed=2), robot_model="waffle", allow_robot_model_mismatch=True)
    out = c.on_scan(CLEAR, LDS, 0.1)
    w = ROBOT_MODELS["waffle"]
    assert (out.command.linear_m_s, out.command.angular_rad_s) == (0.25, w["max_angular_rad_s"])
    assert out.status.robot_model == "waffle"
    with pytest.raises(ValueError, match="robot_model"):
        ControllerConfig(robot_model="kobuki")


def test_goal_distance_clip_reported(fake_policy):
    p = fake_policy()
    clip = p.contract.state.goal_distance_clip_m
    c = running(p, goal=(clip + 2.0, 0.0))
    out = c.on_scan(CLEAR, LDS, 0.1)
    assert GOAL_DISTANCE_CLIPPED in out.status.interventions
    assert p.seen[-1][-2] == pytest.approx(clip)
    assert out.status.distance_m == pytest.approx(clip + 2.0)


@pytest.mark.parametrize("exc", [RuntimeError("boom"), ZeroDivisionError("x")])
def test_policy_exception_gives_zero_and_error(fake_policy, exc, caplog):
    c = running(fake_policy(raises=exc))
    with caplog.at_level(logging.WARNING, logger="tb3nav.runtime"):
        out = c.on_scan(CLEAR, LDS, 0.1)
    assert out.command == ZERO and out.status.state == "error"
    assert out.status.interventions == [INTERNAL_ERROR] and type(exc).__name__ in caplog.text
    c.policy.raises = None  # recovers on the next good scan
    assert c.on_scan(CLEAR, LDS, 0.2).status.state == "driving"


def test_policy_bad_action_index(fake_policy):
    out = running(fake_policy(fixed=99)).on_scan(CLEAR, LDS, 0.1)
    assert out.command == ZERO and out.status.state == "error" and "action" in out.status.message


def test_stop_publishes_zero_then_ignores(fake_policy):
    c = running(fake_policy())
    c.on_scan(CLEAR, LDS, 0.1)
    out = c.stop("SIGTERM", now=0.2)
    assert out.command == ZERO and out.status.state == "stopped" and out.status.message == "SIGTERM"
    assert c.on_scan(CLEAR, LDS, 0.3) is None and c.tick(9.0) is None
    assert c.on_odom(0, 0, 0, 0.4) is None


def test_clear_goal(fake_policy):
    c = running(fake_policy())
    out = c.clear_goal(0.1)
    assert out.command == ZERO and out.status.state == "idle" and c.goal is None
    assert c.on_scan(CLEAR, LDS, 0.2) is None


def test_status_json_is_strict(fake_policy):
    c = running(fake_policy())
    out = c.on_scan(CLEAR, LDS, 0.1)
    d = json.loads(json.dumps(out.status.to_dict(), allow_nan=False))
    assert d["state"] == "driving" and d["goal"] == [1.0, 0.0] and len(d["command"]) == 2
    for key in ("distance_m", "heading_rad", "action", "interventions", "timings_us", "counters", "robot_model"):
        assert key in d
    c.status.distance_m = math.nan
    assert c.status.to_dict()["distance_m"] is None


def test_states_list_covers_outputs(fake_policy):
    from tb3nav.runtime.controller import STATES

    assert set(STATES) == {"idle", "driving", "reached", "stale", "error", "stopped", "lidar_failed", "lidar_unproven",
                           "lidar_paused", "odom_frozen", "stuck"}


def test_scalar_fast_paths_match_array_paths():
    """The per-scan scalar paths of goal_distance_heading/build_state (used by the controller)
    give the batch (simulator) path's float32 state."""
    spec = PolicyContract().state
    rng = np.random.default_rng(5)
    n = 2000
    pose = rng.uniform(-4, 4, (n, 5))
    pose[:, 2] = rng.uniform(-7, 7, n)
    d_arr, h_arr = goal_distance_heading(*(pose[:, i] for i in range(5)))
    beams = rng.uniform(0, 3.5, (n, spec.num_beams)).astype(np.float32)
    batch = build_state(beams, d_arr, h_arr, spec)
    for i in range(n):
        d, h = goal_distance_heading(*(float(v) for v in pose[i]))
        assert abs(float(d) - d_arr[i]) <= 1e-12 and abs(float(h) - h_arr[i]) <= 1e-12
        np.testing.assert_array_equal(build_state(beams[i], float(d), float(h), spec), batch[i])


def test_controller_with_onnx_policy(onnx_policy_file):
    from tb3nav.runtime.policy import OnnxPolicy

    policy = OnnxPolicy.load(onnx_policy_file)
    assert isinstance(policy, Policy)
    c = running(policy, goal=(1.0, 0.5))
    ranges = np.random.default_rng(2).uniform(0.3, 3.0, 360).astype(np.float32)
    out = c.on_scan(ranges, LDS, 0.1)
    assert out.status.state == "driving" and 0 <= out.status.action < policy.contract.actions.num_actions
    beams = ScanReducer(policy.contract.state).reduce(ranges, LDS)
    d, h = goal_distance_heading(0.0, 0.0, 0.0, 1.0, 0.5)
    state = build_state(beams, float(d), float(h), policy.contract.state)
    assert out.status.action == int(policy.act_batch(state[None])[0])
