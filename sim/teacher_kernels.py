"""Numba kernels of the privileged teacher (:mod:`tb3nav.sim.teacher`).

:func:`distance_field` (Dijkstra over an 8-connected grid: the weighted cost-to-go, m),
:func:`score_actions` (every primitive of every env rolled out against the static clearance and
the predicted movers, :func:`predict_movers`; each first action's best cost and the choice) and
:func:`stamp_hits` (a ``seen`` teacher's map grown by one scan per env). Grid convention:
``MapGrid``'s (cell centres at ``x0 + (col + 0.5) res``); world frame, m, rad."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from tb3nav.sim.kernels import FM, INF, heap_pop, heap_push, moving_xy

SQRT2 = math.sqrt(2.0)
# Costs of a primitive (see score_actions): reaching the goal < any free rollout < any collision.
GOAL_COST = -1.0e3
COLLISION_COST = 1.0e6
# What the teacher knows of the movers (TeacherConfig.mover_knowledge): their true future, or
# their current position and velocity extrapolated at constant velocity.
MOVERS_FUTURE = 0
MOVERS_CONSTANT_VELOCITY = 1
# A mover's velocity: its displacement over this last stretch of time (s), divided by it (a
# tracker's estimate from past positions: causal, it never looks ahead).
VELOCITY_DT_S = 1.0e-3


@njit(cache=True, fastmath=FM)
def mover_velocity(m, tt, mkind, mparam, wp, wpcum):
    """(vx, vy) m/s of mover m at world time tt (s): its displacement over the last
    ``VELOCITY_DT_S`` s divided by it (world frame)."""
    x1, y1 = moving_xy(m, tt, mkind, mparam, wp, wpcum)
    x0, y0 = moving_xy(m, tt - VELOCITY_DT_S, mkind, mparam, wp, wpcum)
    return (x1 - x0) / VELOCITY_DT_S, (y1 - y0) / VELOCITY_DT_S


@njit(cache=True, fastmath=FM)
def predict_movers(ti, sample_dt, mode, mkind, mparam, wp, wpcum, mx, my):
    """The movers' centres (m, world frame) the teacher plans against, at times ti + (k + 1)
    sample_dt (s) into ``mx`` / ``my`` (S, >= M): with ``mode`` MOVERS_FUTURE their true
    positions (the simulator's kinematics), with MOVERS_CONSTANT_VELOCITY their position at ti
    plus :func:`mover_velocity` x (k + 1) sample_dt."""
    ns = mx.shape[0]
    for m in range(mkind.shape[0]):
        if mode == MOVERS_FUTURE:
            for k in range(ns):
                mx[k, m], my[k, m] = moving_xy(m, ti + (k + 1) * sample_dt, mkind, mparam, wp, wpcum)
        else:
            x0, y0 = moving_xy(m, ti, mkind, mparam, wp, wpcum)
            vx, vy = mover_velocity(m, ti, mkind, mparam, wp, wpcum)
            for k in range(ns):
                tau = (k + 1) * sample_dt
                mx[k, m] = x0 + vx * tau
                my[k, m] = y0 + vy * tau


@njit(cache=True)
def distance_field(cost, passable, gr, gc, res, out, r0=0, r1=-1, c0=0, c1=-1):
    """Cheapest path cost (m) from every cell to cell (gr, gc); ``INF`` where unreachable.

    A step from cell a to a neighbour b costs ``res * length (1 or sqrt 2) * (cost[a] +
    cost[b]) / 2``; impassable cells are never entered (the goal cell is the source even if
    impassable); a diagonal step needs both orthogonal neighbours passable. With a window (rows
    r0..r1, cols c0..c1 inclusive; -1: the last) the search stops once every passable cell in it
    is settled: those are exact, cells outside may hold larger (not final) values.
    """
    h, w = passable.shape
    n = h * w
    r1 = h - 1 if r1 < 0 else min(r1, h - 1)
    c1 = w - 1 if c1 < 0 else min(c1, w - 1)
    r0 = max(r0, 0)
    c0 = max(c0, 0)
    left = 0  # passable window cells not settled yet
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            if passable[r, c]:
                left += 1
    for r in range(h):
        for c in range(w):
            out[r, c] = INF
    cap = 8 * n + 16
    hk = np.empty(cap)
    hv = np.empty(cap, dtype=np.int64)
    done = np.zeros(n, dtype=np.bool_)
    dr = (-1, -1, -1, 0, 0, 1, 1, 1)
    dc = (-1, 0, 1, -1, 1, -1, 0, 1)
    out[gr, gc] = 0.0
    size = heap_push(hk, hv, 0, 0.0, gr * w + gc)
    while size > 0:
        key, cur, size = heap_pop(hk, hv, size)
        if done[cur]:
            continue
        done[cur] = True
        ra = cur // w
        ca = cur - ra * w
        if r0 <= ra <= r1 and c0 <= ca <= c1 and passable[ra, ca]:
            left -= 1
            if left == 0:
                break
        for k in range(8):
            rb = ra + dr[k]
            cb = ca + dc[k]
            if rb < 0 or rb >= h or cb < 0 or cb >= w or not passable[rb, cb]:
                continue
            diag = dr[k] != 0 and dc[k] != 0
            if diag and not (passable[ra, cb] and passable[rb, ca]):
                continue
            nb = rb * w + cb
            if done[nb]:
                continue
            step = (SQRT2 if diag else 1.0) * res * 0.5 * (cost[ra, ca] + cost[rb, cb])
            nk = key + step
            if nk < out[rb, cb]:
                out[rb, cb] = nk
                size = heap_push(hk, hv, size, nk, nb)
    return out


@njit(cache=True, fastmath=FM)
def field_at(field, x0, y0, res, px, py):
    """Cost-to-go (m) at a point: the min over the 3x3 nearest cells of field + distance to the
    cell centre (continuous, finite next to any reachable cell); INF if none is reachable."""
    h, w = field.shape
    c = int(math.floor((px - x0) / res))
    r = int(math.floor((py - y0) / res))
    best = INF
    for rr in range(r - 1, r + 2):
        if rr < 0 or rr >= h:
            continue
        for cc in range(c - 1, c + 2):
            if cc < 0 or cc >= w:
                continue
            f = field[rr, cc]
            if f >= INF:
                continue
            d = math.sqrt((px - (x0 + (cc + 0.5) * res)) ** 2 + (py - (y0 + (rr + 0.5) * res)) ** 2)
            if f + d < best:
                best = f + d
    return best


@njit(cache=True, fastmath=FM)
def descent_heading(field, x0, y0, res, px, py, fallback):
    """Direction (rad, world frame) of steepest descent of the cost-to-go at a point (central
    differences of :func:`field_at` 1.5 cells apart); ``fallback`` where a neighbour is
    unreachable or the field is flat."""
    h = 1.5 * res
    fxp = field_at(field, x0, y0, res, px + h, py)
    fxm = field_at(field, x0, y0, res, px - h, py)
    fyp = field_at(field, x0, y0, res, px, py + h)
    fym = field_at(field, x0, y0, res, px, py - h)
    if fxp >= INF or fxm >= INF or fyp >= INF or fym >= INF:
        return fallback
    gx = fxp - fxm
    gy = fyp - fym
    if gx * gx + gy * gy < 1e-12:
        return fallback
    return math.atan2(-gy, -gx)


@njit(cache=True, fastmath=FM)
def descent_field(field, x0, y0, res, out, r0=0, r1=-1, c0=0, c1=-1):
    """:func:`descent_heading` at every cell centre (rad; NaN where it has no direction), so a
    rollout looks the heading up in O(1); with a window (rows r0..r1, cols c0..c1 inclusive; -1:
    the last) only there, NaN elsewhere."""
    h, w = field.shape
    r1 = h - 1 if r1 < 0 else min(r1, h - 1)
    c1 = w - 1 if c1 < 0 else min(c1, w - 1)
    for r in range(h):
        for c in range(w):
            if r0 <= r <= r1 and c0 <= c <= c1:
                out[r, c] = descent_heading(field, x0, y0, res, x0 + (c + 0.5) * res, y0 + (r + 0.5) * res, np.nan)
            else:
                out[r, c] = np.nan
    return out


@njit(cache=True, fastmath=FM)
def heading_at(headings, x0, y0, res, px, py, fallback):
    """The descent heading of the cell holding the point; ``fallback`` where it has none."""
    h, w = headings.shape
    c = int(math.floor((px - x0) / res))
    r = int(math.floor((py - y0) / res))
    if r < 0 or r >= h or c < 0 or c >= w:
        return fallback
    a = headings[r, c]
    return fallback if math.isnan(a) else a


@njit(cache=True, fastmath=FM)
def static_clearance(clear, x0, y0, res, px, py):
    """A lower bound (m) of the distance from a point to the static obstacles: the nearest cell
    centre's exact clearance minus the distance to that centre (clearance is 1-Lipschitz);
    0 outside the grid."""
    h, w = clear.shape
    c = int(math.floor((px - x0) / res))
    r = int(math.floor((py - y0) / res))
    if r < 0 or r >= h or c < 0 or c >= w:
        return 0.0
    d = math.sqrt((px - (x0 + (c + 0.5) * res)) ** 2 + (py - (y0 + (r + 0.5) * res)) ** 2)
    return clear[r, c] - d


@njit(cache=True, fastmath=FM)
def score_actions(x, y, yaw, t, gx, gy, fields, headings, clears, clear_of, x0, y0, res, prim_first, px, py, pth,
                  sample_dt, sps, mkind, mparam, mrad, wp, wpcum, mover_mode, radius, static_margin, mover_margin, goal_tol,
                  turn_m_per_rad, time_m_per_s, mover_band, band_weight, omegas, prev_omega, reversal_m,
                  active, cost, action):
    """Best cost per first action (``cost`` (N, A), m) and the chosen action (``action`` (N,)) of
    every env with ``active[i]``; other rows are left as they were.

    Primitive p starts with ``prim_first[p]``; its poses (px, py, pth)[p, k] are in the start's robot
    frame; ``fields`` / ``headings`` (N, H, W) are each env's cost-to-go and descent; the static
    clearance is ``clears[clear_of[i]]``; movers where :func:`predict_movers` puts them. Cost: a goal
    reached < collision-free (best point: time + cost-to-go + heading error + mover band) < colliding;
    a turn against ``prev_omega`` costs ``reversal_m`` more; ties to the lower index (docs/sim.md,
    "Module notes")."""
    n = x.shape[0]
    num_p, ns = px.shape
    nm = mkind.shape[0]
    na = cost.shape[1]
    mx = np.empty((ns, max(nm, 1)))
    my = np.empty((ns, max(nm, 1)))
    for i in range(n):
        if not active[i]:
            continue
        for a in range(na):
            cost[i, a] = INF
        predict_movers(t[i], sample_dt, mover_mode, mkind, mparam, wp, wpcum, mx, my)
        clear = clears[clear_of[i]]
        field = fields[i]
        heads = headings[i]
        c = math.cos(yaw[i])
        s = math.sin(yaw[i])
        xi = x[i]
        yi = y[i]
        for p in range(num_p):
            hit = -1
            reached = -1
            worst = INF  # closest mover surface distance beyond the robot (m)
            best = INF
            wx = xi
            wy = yi
            for k in range(ns):
                wx = xi + c * px[p, k] - s * py[p, k]
                wy = yi + s * px[p, k] + c * py[p, k]
                end = (k + 1) % sps == 0
                if end and (wx - gx[i]) ** 2 + (wy - gy[i]) ** 2 < goal_tol * goal_tol:
                    reached = (k + 1) // sps
                    break
                if static_clearance(clear, x0, y0, res, wx, wy) - radius < static_margin:
                    hit = k
                    break
                for m in range(nm):
                    d = math.sqrt((wx - mx[k, m]) ** 2 + (wy - my[k, m]) ** 2) - mrad[m] - radius
                    if d < worst:
                        worst = d
                if worst < mover_margin:
                    hit = k
                    break
                if end:
                    f = field_at(field, x0, y0, res, wx, wy)
                    if f < INF:
                        want = heading_at(heads, x0, y0, res, wx, wy, math.atan2(gy[i] - wy, gx[i] - wx))
                        err = yaw[i] + pth[p, k] - want
                        err = abs(err - 2.0 * math.pi * math.floor((err + math.pi) / (2.0 * math.pi)))
                        jk = time_m_per_s * (k + 1) * sample_dt + f + turn_m_per_rad * err
                        if jk < best:
                            best = jk
            if reached >= 0:
                j = GOAL_COST + reached
            elif hit >= 0:
                j = COLLISION_COST + (ns - hit) * 1.0e3 + min(field_at(field, x0, y0, res, wx, wy), 1.0e3 - 1.0)
            else:
                j = min(best, 1.0e5)
                if worst < mover_band:
                    j += band_weight * (mover_band - worst)
            a = prim_first[p]
            if j < cost[i, a]:
                cost[i, a] = j
        for a in range(na):
            if omegas[a] * prev_omega[i] < 0.0:
                cost[i, a] += reversal_m
        best_a = 0
        for a in range(1, na):
            if cost[i, a] < cost[i, best_a]:
                best_a = a
        action[i] = best_a


@njit(cache=True, fastmath=FM)
def stamp_hits(x, y, yaw, lidar_x, co, so, best_static, best_all, rmin, rmax, x0, y0, res, cap, radius,
               near_band, near_weight, clears, costs, passables, seen, changed, fields, boxes, changed_min_f):
    """Grow each env's seen map (``clears`` / ``costs`` / ``passables`` (N, H, W)) by its scan.

    ``best_static`` / ``best_all`` (N, R): each ray's range (m) to the static obstacles / to all; a
    static hit returns in range with no mover nearer (by > 1 um). A hit lowers the clearance (capped
    at ``cap``) of the cell centres within ``cap``; cost and passability follow as in the teacher.
    ``changed[i]``: env i's map changed; ``changed_min_f[i]``: the smallest field value over the
    changed cells (-1 inside ``boxes[i]``, INF if none); docs/sim.md, "Module notes"."""
    n = x.shape[0]
    h = clears.shape[1]
    w = clears.shape[2]
    win = int(math.ceil(cap / res)) + 1
    pad = (seen.shape[1] - h) // 2  # seen reaches pad cells beyond the grid: hits just outside it count
    band = max(near_band, 1e-9)
    for i in range(n):
        changed[i] = False
        changed_min_f[i] = INF
        b0, b1, b2, b3 = boxes[i, 0], boxes[i, 1], boxes[i, 2], boxes[i, 3]
        c = math.cos(yaw[i])
        s = math.sin(yaw[i])
        ox = x[i] + lidar_x * c
        oy = y[i] + lidar_x * s
        for k in range(co.shape[0]):
            r = best_static[i, k]
            if r < rmin or r > rmax or best_all[i, k] < r - 1e-6:
                continue
            hx = ox + r * (c * co[k] - s * so[k])
            hy = oy + r * (s * co[k] + c * so[k])
            cc = int(math.floor((hx - x0) / res))
            rr = int(math.floor((hy - y0) / res))
            if rr < -pad or rr >= h + pad or cc < -pad or cc >= w + pad or seen[i, rr + pad, cc + pad]:
                continue
            seen[i, rr + pad, cc + pad] = True
            for r2 in range(max(0, rr - win), min(h, rr + win + 1)):
                py = y0 + (r2 + 0.5) * res
                for c2 in range(max(0, cc - win), min(w, cc + win + 1)):
                    d = math.sqrt((hx - (x0 + (c2 + 0.5) * res)) ** 2 + (hy - py) ** 2)
                    if d >= clears[i, r2, c2]:
                        continue
                    clears[i, r2, c2] = d
                    surface = d - radius
                    cost = 1.0 + near_weight * min(max((near_band - surface) / band, 0.0), 1.0)
                    ok = surface >= 0.0
                    if cost != costs[i, r2, c2] or ok != passables[i, r2, c2]:
                        costs[i, r2, c2] = cost
                        passables[i, r2, c2] = ok
                        changed[i] = True
                        if b0 <= r2 <= b1 and b2 <= c2 <= b3:
                            changed_min_f[i] = -1.0
                        elif fields[i, r2, c2] < changed_min_f[i]:
                            changed_min_f[i] = fields[i, r2, c2]
