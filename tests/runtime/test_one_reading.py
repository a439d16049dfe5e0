"""One reading per scan: the controller's decisions equal the pre-refactor path's.

Before issue 14 the safety guard and the sparse-scan rule re-read every scan (their own valid
mask, ray directions, cleaning, and the swept points twice when a command was blocked). Now
the reducer reads a scan once (:class:`tb3nav.runtime.scan.ScanReading`) and everything
downstream uses that reading. ``data/guard_decisions.json.gz`` holds what the old path decided on
the seeded scenarios below (recorded with commit f5d2f9b, before the change): the state the
policy saw, the command, the interventions, the collision guard's clearance and escape side.
The scenarios cover obstacles at stop/shield/escape distances, dropouts (0/NaN/inf), sparse,
blind and vanished-return scans, decimated 10 Hz scans, an LDS-02-like varying geometry, a
240 degree partial scan, a sensor range_max beyond the contract's and the waffle's lidar offset.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from tb3nav.runtime.contract import PolicyContract
from tb3nav.runtime.controller import Controller, ControllerConfig
from tb3nav.runtime.safety import SafetyConfig
from tb3nav.runtime.scan import ScanGeometry

GOLDEN = Path(__file__).parent / "data" / "guard_decisions.json.gz"


class StatePolicy:
    """Deterministic function of the state (so a changed beam changes the action)."""

    def __init__(self) -> None:
        self.contract = PolicyContract()
        self.seen: list[np.ndarray] = []

    def act(self, state: np.ndarray) -> int:
        self.seen.append(np.array(state, copy=True))
        n = self.contract.actions.num_actions
        nb = self.contract.state.num_beams
        # mostly "straight" (index n // 2), else the beam index of the nearest return
        k = int(np.argmin(state[:nb]))
        return n // 2 if k % 3 else k % n


SCENARIOS = {
    "lds01_default": dict(model=None, safety={}, geometry="lds01", rate_hz=5.0),
    "lds01_10hz_decimated": dict(model=None, safety={}, geometry="lds01", rate_hz=10.0),
    "waffle_offset": dict(model="waffle", safety={}, geometry="lds01", rate_hz=5.0),
    "no_shield": dict(model=None, safety={"shield": False}, geometry="lds01", rate_hz=5.0),
    "no_escape": dict(model=None, safety={"escape_turn": False, "shield": False}, geometry="lds01", rate_hz=5.0),
    "lds02_varying": dict(model=None, safety={}, geometry="lds02", rate_hz=5.0),
    "hokuyo_240_long_range": dict(model=None, safety={"release_distance_m": 4.0, "stop_distance_m": 0.05},
                                  geometry="hokuyo", rate_hz=5.0),
}


def _geometry(kind: str, rng: np.random.Generator) -> ScanGeometry:
    if kind == "lds01":
        return ScanGeometry.lds01()
    if kind == "lds02":
        k = int(rng.integers(375, 396))
        return ScanGeometry(float(rng.uniform(-0.02, 0.02)), 2 * math.pi / k, k, 0.02, 8.0)
    return ScanGeometry(math.radians(-120), math.radians(240) / 681, 682, 0.02, 5.6)


def _scan(g: ScanGeometry, step: int, rng: np.random.Generator) -> np.ndarray:
    """A wall at a random bearing and distance (near enough to stop), dropouts and noise."""
    a = g.angle_min + g.angle_increment * np.arange(g.num_ranges)
    mode = step % 17
    if mode == 5:  # blind
        return np.zeros(g.num_ranges, np.float32)
    if mode in (6, 7):  # sparse: a handful of returns
        r = np.zeros(g.num_ranges, np.float32)
        pick = rng.choice(g.num_ranges, size=int(rng.integers(1, 8)), replace=False)
        r[pick] = rng.uniform(0.15, 3.0, pick.size)
        return r
    phi = rng.uniform(-1.2, 1.2)
    d = rng.uniform(0.12, 1.2)
    c = np.cos(a - phi)
    r = np.where(c > 0.3, d / np.maximum(c, 1e-3), rng.uniform(0.5, 6.0, g.num_ranges))
    r = r + rng.normal(0.0, 0.005, g.num_ranges)
    u = rng.random(g.num_ranges)
    r[u < 0.25] = 0.0
    r[(u >= 0.25) & (u < 0.27)] = np.nan
    r[(u >= 0.27) & (u < 0.28)] = np.inf
    return r.astype(np.float32)


def run_scenario(name: str, steps: int = 240) -> list[dict]:
    spec = SCENARIOS[name]
    rng = np.random.default_rng(sorted(SCENARIOS).index(name) + 14)
    policy = StatePolicy()
    cfg = ControllerConfig(robot_model=spec["model"], safety=SafetyConfig(**spec["safety"]),
                           allow_robot_model_mismatch=True)
    c = Controller(policy, cfg)
    x, y, yaw = 0.0, 0.0, 0.0
    c.set_goal(5.0, 2.0, "odom", now=0.0)
    dt = 1.0 / spec["rate_hz"]
    v = w = 0.0
    out_rows = []
    for i in range(steps):
        t = 1.0 + i * dt
        x += v * dt * math.cos(yaw)
        y += v * dt * math.sin(yaw)
        yaw += w * dt
        c.on_odom(x, y, yaw, t, t)
        g = _geometry(spec["geometry"], rng)
        seen = len(policy.seen)
        out = c.on_scan(_scan(g, i, rng), g, t, t)
        row = {"step": i, "out": out is not None}
        if out is not None:
            v, w = out.command.linear_m_s, out.command.angular_rad_s
            row.update(state=out.status.state, command=[v, w], interventions=list(out.status.interventions),
                       action=out.status.action)
        # the float32 state the policy saw, as a digest of its bytes (equal means bit for bit)
        row["policy_state"] = (hashlib.sha1(policy.seen[-1].astype(np.float32).tobytes()).hexdigest()[:16]
                               if len(policy.seen) > seen else None)
        row["clearance_m"] = c.guard.clearance_m
        row["escape_sign"] = c.guard.escape_sign
        row["collision_active"] = c.guard.collision_active
        out_rows.append(row)
    return out_rows


def record() -> None:
    """Write the golden file (run once on the pre-refactor commit)."""
    data = json.dumps({name: run_scenario(name) for name in SCENARIOS}, separators=(",", ":"))
    GOLDEN.write_bytes(gzip.compress(data.encode(), mtime=0))


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(gzip.decompress(GOLDEN.read_bytes()))


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_decisions_equal_the_old_path(name, golden):
    old = golden[name]
    new = run_scenario(name)
    assert len(new) == len(old)
    exercised = set()
    for a, b in zip(new, old):
        where = f"{name} step {a['step']}"
        assert a["out"] == b["out"], where
        if a["out"]:
            assert (a["state"], a["action"], a["interventions"]) == (b["state"], b["action"], b["interventions"]), where
            assert a["command"] == pytest.approx(b["command"], rel=1e-9, abs=1e-12), where
            exercised.update(a["interventions"])
        assert a["policy_state"] == b["policy_state"], f"{where}: the policy saw another state"
        assert (a["escape_sign"], a["collision_active"]) == (b["escape_sign"], b["collision_active"]), where
        if b["clearance_m"] is None:
            assert a["clearance_m"] is None, where
        else:
            # float64 ray directions now (float32 before): the same clearance to well under 1 um
            assert a["clearance_m"] == pytest.approx(b["clearance_m"], rel=0, abs=1e-6), where
    assert exercised, f"{name}: no intervention exercised"


def test_scenarios_exercise_every_guard():
    """The golden data covers the stop, shield, escape and sparse-scan paths (not a vacuous check)."""
    seen = set()
    for rows in json.loads(gzip.decompress(GOLDEN.read_bytes())).values():
        for r in rows:
            seen.update(r.get("interventions") or ())
    for name in ("collision_stop", "collision_shield", "collision_escape", "sparse_scan_slow",
                 "vanished_returns", "blind_scan"):
        assert name in seen, name


if __name__ == "__main__":
    record()
