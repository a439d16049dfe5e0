"""Provable reach limits: goals that no robot at the contract's speed can reach.

A ring of ``n`` discs on a circle of radius ``R``, rotating at ``omega`` (stage 3), sweeps the
annulus ``R - rho < r < R + rho``. Where ``|omega| r > V`` a robot at speed ``<= V`` falls behind
the discs by at least ``g(r) = sqrt((omega r)^2 - V^2) / (V r)`` rad per metre of radial progress,
inside one gap of angular width ``2 pi / n - 2 alpha(r)``: a radius with ``int g + alpha(r) >= 2 pi
/ n`` cannot be reached, for any path and steering (the proof: docs/sim.md, "Module notes")."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from tb3nav.sim.worlds import World


@dataclass(frozen=True)
class Ring:
    """``count`` discs of centre-distance threshold ``rho_m`` on a circle of ``radius_m`` about
    the origin, rotating at ``omega_rad_s`` (rad/s, either sign)."""

    radius_m: float
    omega_rad_s: float
    count: int
    rho_m: float


def find_ring(world: World, robot_radius_m: float) -> Ring | None:
    """The ring of ``world``'s movers if they all rotate about the origin on one circle at one
    rate, evenly spaced and of one radius (stage 3); None otherwise."""
    movers = list(world.moving)
    if len(movers) < 2 or any(m.kind != "rotate" for m in movers):
        return None
    radii = [math.hypot(*m.base) for m in movers]
    if (max(radii) - min(radii) > 1e-9 or len({m.omega for m in movers}) != 1
            or len({m.radius for m in movers}) != 1 or movers[0].omega == 0.0):
        return None
    angles = np.sort(np.mod([math.atan2(m.base[1], m.base[0]) for m in movers], 2 * math.pi))
    gaps = np.diff(np.append(angles, angles[0] + 2 * math.pi))
    if np.max(np.abs(gaps - 2 * math.pi / len(movers))) > 1e-9:
        return None
    return Ring(radii[0], movers[0].omega, len(movers), movers[0].radius + robot_radius_m)


def ring_reach(ring: Ring, speed_m_s: float, resolution_m: float = 2.5e-4) -> tuple[float, float]:
    """(r_out, r_in) in m: a robot at <= ``speed_m_s`` that starts inside the swept annulus
    (r <= R - rho) never reaches radius ``r_out``; one that starts outside it (r >= R + rho)
    never reaches ``r_in``. Without a provable limit: ``r_out = inf``, ``r_in = 0``.
    ``resolution_m``: the radial step of the search (the limits are conservative to it)."""
    R, rho, w, V = ring.radius_m, ring.rho_m, abs(ring.omega_rad_s), float(speed_m_s)
    a, b = R - rho, R + rho
    if not (V > 0 and math.isfinite(V)):
        raise ValueError(f"speed_m_s: must be > 0, got {speed_m_s!r}")
    if a <= V / w:  # the robot can keep pace with the discs somewhere in the annulus
        return math.inf, 0.0
    gap = 2 * math.pi / ring.count
    rs = np.arange(a + resolution_m, b, resolution_m)

    def drift(r: np.ndarray) -> np.ndarray:  # an antiderivative of g
        return (np.sqrt((w * r) ** 2 - V * V) - V * np.arccos(V / (w * r))) / V

    alpha = np.arccos(np.clip((rs * rs + R * R - rho * rho) / (2 * rs * R), -1.0, 1.0))
    out = np.flatnonzero(drift(rs) - drift(np.array(a)) + alpha >= gap)
    inw = np.flatnonzero(drift(np.array(b)) - drift(rs) + alpha >= gap)
    r_out = float(rs[out[0]]) if len(out) else math.inf  # the first radius the drift makes unreachable
    r_in = float(rs[inw[-1]]) if len(inw) else 0.0
    return r_out, r_in


def unreachable_goals(world: World, starts_xy: np.ndarray, goals_xy: np.ndarray, speed_m_s: float,
                      robot_radius_m: float, goal_tolerance_m: float) -> np.ndarray:
    """(N,) bool: goal i (odom = world frame, m) is provably out of reach from start i, i.e. the
    robot would have to cross ``world``'s rotating ring to come within ``goal_tolerance_m``."""
    starts = np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2)
    goals = np.asarray(goals_xy, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(starts), dtype=bool)
    ring = find_ring(world, robot_radius_m)
    if ring is None:
        return out
    r_out, r_in = ring_reach(ring, speed_m_s)
    rs, rg = np.hypot(*starts.T), np.hypot(*goals.T)
    inside = rs <= ring.radius_m - ring.rho_m
    outside = rs >= ring.radius_m + ring.rho_m
    return (inside & (rg - goal_tolerance_m >= r_out)) | (outside & (rg + goal_tolerance_m <= r_in))


def count_unreachable(world: World, scenarios: Sequence, speed_m_s: float, robot_radius_m: float,
                      goal_tolerance_m: float) -> int:
    """How many of ``scenarios`` (with start_x/y, goal_x/y) have a provably unreachable goal."""
    if not scenarios:
        return 0
    starts = np.array([(s.start_x, s.start_y) for s in scenarios])
    goals = np.array([(s.goal_x, s.goal_y) for s in scenarios])
    return int(unreachable_goals(world, starts, goals, speed_m_s, robot_radius_m, goal_tolerance_m).sum())
