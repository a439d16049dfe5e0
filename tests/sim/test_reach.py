"""Provable reach limits (tb3nav.sim.reach): stage 3's rotating ring cannot be crossed at 0.15 m/s."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tb3nav.core.contract import ROBOT_MODELS
from tb3nav.sim.kernels import moving_xy
from tb3nav.sim.reach import count_unreachable, find_ring, ring_reach, unreachable_goals
from tb3nav.sim.scenarios import Scenario
from tb3nav.sim.worlds import stage_world

V = 0.15  # the contract's speed, m/s
ROBOT = ROBOT_MODELS["burger"]["radius_m"]  # m


def first_hit_radius(world, steer, theta0_from_disc: float, dt: float = 2e-3, t_max: float = 30.0) -> float:
    """World radius (m) at which a holonomic robot at speed V, starting on the ring's inner
    edge ``theta0_from_disc`` rad behind (CW of) disc 0 as it passes (so the next disc comes
    after a whole gap), first comes within rho of a disc, moved
    by the simulator's own mover kinematics; ``steer(r)`` = lean angle from radial (rad, CCW +)."""
    ring = find_ring(world, ROBOT)
    kind, params, _, wp, wpcum = world.packed_moving()
    x0, y0 = moving_xy(0, 0.0, kind, params, wp, wpcum)
    phi = math.atan2(y0, x0) - theta0_from_disc
    r = ring.radius_m - ring.rho_m
    x, y = r * math.cos(phi), r * math.sin(phi)
    t = 0.0
    while t < t_max:
        r = math.hypot(x, y)
        beta = steer(r)
        ang = math.atan2(y, x)
        ux = V * (math.cos(beta) * math.cos(ang) - math.sin(beta) * math.sin(ang))
        uy = V * (math.cos(beta) * math.sin(ang) + math.sin(beta) * math.cos(ang))
        x, y, t = x + ux * dt, y + uy * dt, t + dt
        for k in range(len(kind)):
            cx, cy = moving_xy(k, t, kind, params, wp, wpcum)
            if math.hypot(x - cx, y - cy) < ring.rho_m:
                return math.hypot(x, y)
        if math.hypot(x, y) > ring.radius_m + ring.rho_m:
            return math.inf
    return math.inf


def test_stage_3_has_the_ring_and_the_other_stages_none():
    ring = find_ring(stage_world(3), ROBOT)
    assert ring is not None and ring.count == 4
    assert ring.radius_m == pytest.approx(0.6 * math.sqrt(2)) and ring.rho_m == pytest.approx(0.15 + ROBOT)
    assert all(find_ring(stage_world(s), ROBOT) is None for s in (1, 2, 4))


def test_no_robot_at_the_contract_speed_crosses_stage_3s_ring_either_way():
    ring = find_ring(stage_world(3), ROBOT)
    a, b = ring.radius_m - ring.rho_m, ring.radius_m + ring.rho_m
    r_out, r_in = ring_reach(ring, V)
    assert a < r_out < b and a < r_in < b
    # a robot at least as fast as the discs' inner edge crosses: no limit
    assert ring_reach(ring, 2 * V) == (math.inf, 0.0)
    # thinner discs leave gaps wide enough to cross
    assert ring_reach(dataclasses.replace(ring, rho_m=0.15), V) == (math.inf, 0.0)


def test_the_limit_is_where_the_best_path_in_the_simulators_kinematics_is_hit():
    """The bound is nearly tight: the extremal path (entering 0.1 rad behind a disc, which it
    must clear, leaning asin(V / (omega r)) into the rotation) is hit by the next disc within
    6 cm short of r_out (it assumes an entry right at the passing disc); a radial path sooner."""
    world = stage_world(3)
    ring = find_ring(world, ROBOT)
    r_out, _ = ring_reach(ring, V)
    best = first_hit_radius(world, lambda r: math.asin(V / (ring.omega_rad_s * r)), 0.1)
    assert r_out - 0.06 < best < r_out
    radial = first_hit_radius(world, lambda r: 0.0, 0.1)
    assert radial < best - 0.02
    against = first_hit_radius(world, lambda r: -math.asin(V / (ring.omega_rad_s * r)), 0.1)
    assert against < radial


def test_unreachable_goals_are_those_across_the_ring_beyond_the_tolerance():
    world = stage_world(3)
    ring = find_ring(world, ROBOT)
    r_out, r_in = ring_reach(ring, V)
    tol = 0.2
    starts = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [1.5, 0.0], [1.5, 0.0], [0.85, 0.0]])
    goals = np.array([[0.0, r_out + tol + 0.01], [0.0, r_out + tol - 0.01], [0.3, 0.0],
                      [r_in - tol - 0.01, 0.0], [r_in - tol + 0.01, 0.0], [0.0, 0.0]])
    got = unreachable_goals(world, starts, goals, V, ROBOT, tol)
    assert got.tolist() == [True, False, False, True, False, False]  # the start in the ring: unknown
    assert not unreachable_goals(stage_world(2), starts, goals, V, ROBOT, tol).any()
    scen = [Scenario(*s, 0.0, *g, 0.0) for s, g in zip(starts, goals)]
    assert count_unreachable(world, scen, V, ROBOT, tol) == 2
