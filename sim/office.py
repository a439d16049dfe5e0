"""The shipped example floor plan: a 16 m x 10 m office (rooms, a corridor, a hall), as a World.

Made for evaluating and demonstrating path following on a map far larger than the 4-5 m
training arenas. Walls are 0.15 m boxes with 1.0 m doorways; the rooms hold tables and
cabinets (boxes) and the hall pillars (cylinders); every free region is connected. Frames: the
world frame is the map (= odom) frame, x in [0, 16], y in [0, 10] (m).
:func:`tb3nav.sim.nav2map.make_office_map` rasterises it into ``sim/maps/office.{yaml,pgm}``.
"""

from __future__ import annotations

import numpy as np

from tb3nav.sim.worlds import WALL_THICKNESS_M, GoalRule, World, box_faces

WIDTH_M, HEIGHT_M = 16.0, 10.0
DOOR_M = 1.0
CORRIDOR_Y = (4.2, 5.8)

# (y, x0, x1, door centres) horizontal walls; (x, y0, y1, door centres) vertical walls.
H_WALLS = (
    (CORRIDOR_Y[0], 0.0, WIDTH_M, (2.0, 6.0, 10.0, 14.0)),
    (CORRIDOR_Y[1], 0.0, WIDTH_M, (2.5, 7.5, 13.0)),
)
V_WALLS = (
    (4.0, 0.0, CORRIDOR_Y[0], ()),
    (8.0, 0.0, CORRIDOR_Y[0], (1.2,)),
    (12.0, 0.0, CORRIDOR_Y[0], ()),
    (5.0, CORRIDOR_Y[1], HEIGHT_M, (8.5,)),
    (10.0, CORRIDOR_Y[1], HEIGHT_M, ()),
)
# (cx, cy, yaw, length, width) furniture boxes.
FURNITURE = (
    (2.0, 1.6, 0.0, 1.4, 0.7), (0.45, 3.2, 0.0, 0.6, 0.9),     # room 1: table, cabinet
    (6.0, 2.6, 0.0, 0.7, 1.6),                                   # room 2: table
    (10.0, 1.0, 0.0, 1.8, 0.6), (11.5, 3.5, 0.0, 0.6, 0.6),      # room 3: bench, box
    (14.0, 2.2, 0.0, 1.0, 1.0), (15.6, 0.6, 0.0, 0.5, 0.9),      # room 4: table, cabinet
    (2.5, 8.0, 0.0, 2.0, 0.8),                                   # north room 1: table
    (7.5, 7.6, 0.0, 0.8, 1.8), (9.3, 9.55, 0.0, 1.2, 0.6),       # north room 2: table, shelf
    (15.4, 9.4, 0.0, 0.9, 0.9),                                  # hall: cabinet
)
PILLARS = ((12.0, 7.4, 0.2), (14.0, 7.4, 0.2), (13.0, 8.9, 0.15), (11.2, 9.0, 0.15))


def _wall_pieces(a0: float, a1: float, doors: tuple[float, ...]) -> list[tuple[float, float]]:
    """Solid [start, end] pieces of a wall from a0 to a1 with doorways of DOOR_M at ``doors``."""
    cuts = sorted((d - DOOR_M / 2, d + DOOR_M / 2) for d in doors)
    out, cur = [], a0
    for lo, hi in cuts:
        if lo > cur:
            out.append((cur, lo))
        cur = max(cur, hi)
    if a1 > cur:
        out.append((cur, a1))
    return out


def office_world() -> World:
    """The office floor plan (see the module docstring)."""
    t = WALL_THICKNESS_M
    faces = [
        box_faces(WIDTH_M / 2, -t / 2, 0.0, WIDTH_M + 2 * t, t),
        box_faces(WIDTH_M / 2, HEIGHT_M + t / 2, 0.0, WIDTH_M + 2 * t, t),
        box_faces(-t / 2, HEIGHT_M / 2, 0.0, t, HEIGHT_M),
        box_faces(WIDTH_M + t / 2, HEIGHT_M / 2, 0.0, t, HEIGHT_M),
    ]
    for y, x0, x1, doors in H_WALLS:
        for a, b in _wall_pieces(x0, x1, doors):
            faces.append(box_faces((a + b) / 2, y, 0.0, b - a, t))
    for x, y0, y1, doors in V_WALLS:
        for a, b in _wall_pieces(y0, y1, doors):
            faces.append(box_faces(x, (a + b) / 2, 0.0, t, b - a))
    for cx, cy, yaw, length, width in FURNITURE:
        faces.append(box_faces(cx, cy, yaw, length, width))
    seg = np.concatenate(faces, axis=0)
    return World(
        name="office",
        segments=seg,
        segment_one_sided=np.ones(len(seg), dtype=bool),
        circles=np.asarray(PILLARS, dtype=np.float64),
        moving=(),
        bounds=(0.0, WIDTH_M, 0.0, HEIGHT_M),
        start=(1.0, 5.0, 0.0),
        goal_rule=GoalRule("free_space", clearance_m=0.3, min_distance_m=0.5),
    )
