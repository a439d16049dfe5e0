"""Numba kernels: clearance/collision, sub-stepped unicycle motion, exact 2-D raycasting.

World frame (m, rad); arrays float64 except the scan output (float32). Each batched kernel has
a parallel (``prange`` over envs) and a serial version calling the same per-env functions.
Raycasting is exact against segments, circles and grid cells (DDA), primitive-first for
uniformly spaced rays; the rotating lidar (``scan_timed_*``) casts each ray from its own pose on
the motion record (:func:`pose_ago`, :func:`unicycle_arc`). Details: docs/sim.md, "Module notes"."""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from time import perf_counter as _perf_counter

TWO_PI = 2.0 * math.pi
# "No hit" sentinel. A finite value: the kernels are compiled with fast-math flags that
# exclude the no-NaN / no-Inf assumptions, but a finite sentinel keeps comparisons trivially
# well defined anyway.
INF = 1e30
# fastmath without 'nnan'/'ninf' (infinities and NaN stay IEEE, so input checks stay valid).
FM = {"nsz", "arcp", "contract", "afn", "reassoc"}


# ---------------------------------------------------------------- binary min-heap (grid searches)
@njit(cache=True)
def heap_push(hk, hv, size, key, val):
    """Push (key, val) onto the min-heap held in ``hk[:size]`` (keys) / ``hv[:size]`` (values);
    returns the new size (the arrays must have room)."""
    j = size
    while j > 0:
        p = (j - 1) // 2
        if hk[p] > key:
            hk[j] = hk[p]
            hv[j] = hv[p]
            j = p
        else:
            break
    hk[j] = key
    hv[j] = val
    return size + 1


@njit(cache=True)
def heap_pop(hk, hv, size):
    """Pop the smallest key of the min-heap: (key, value, new size); size must be > 0."""
    key = hk[0]
    val = hv[0]
    size -= 1
    lk = hk[size]
    lv = hv[size]
    i = 0
    while True:  # sift the last element down from the root
        child = 2 * i + 1
        if child >= size:
            break
        if child + 1 < size and hk[child + 1] < hk[child]:
            child += 1
        if hk[child] < lk:
            hk[i] = hk[child]
            hv[i] = hv[child]
            i = child
        else:
            break
    if size > 0:
        hk[i] = lk
        hv[i] = lv
    return key, val, size


# ---------------------------------------------------------------- moving obstacles
@njit(cache=True, fastmath=FM)
def moving_xy(k, tt, mkind, mparam, wp, wpcum):
    """Centre (x, y) of moving cylinder k at world time tt (see World.packed_moving)."""
    if mkind[k] == 0:
        a = mparam[k, 2] * tt
        c = math.cos(a)
        s = math.sin(a)
        bx = mparam[k, 0]
        by = mparam[k, 1]
        return c * bx - s * by, s * bx + c * by
    start = int(mparam[k, 0])
    cnt = int(mparam[k, 1])
    length = mparam[k, 3]
    d = (mparam[k, 2] * tt) % length
    if d < 0.0:
        d += length
    j = cnt - 1
    for i in range(1, cnt):
        if wpcum[start + i] > d:
            j = i - 1
            break
    nxt = j + 1
    seg_end = length if nxt == cnt else wpcum[start + nxt]
    if nxt == cnt:
        nxt = 0
    seg_len = seg_end - wpcum[start + j]
    f = (d - wpcum[start + j]) / seg_len if seg_len > 0.0 else 0.0
    x0 = wp[start + j, 0]
    y0 = wp[start + j, 1]
    return x0 + (wp[start + nxt, 0] - x0) * f, y0 + (wp[start + nxt, 1] - y0) * f


# ---------------------------------------------------------------- clearance
@njit(cache=True, fastmath=FM)
def _grid_clearance(px, py, grid, gp, max_r):
    """min(distance (m) from (px, py) to the nearest blocked cell, max_r); 0 if inside one."""
    res = gp[0]
    dx = px - gp[1]
    dy = py - gp[2]
    lx = (gp[3] * dx + gp[4] * dy) / res  # grid frame, cell units
    ly = (-gp[4] * dx + gp[3] * dy) / res
    rows = grid.shape[0]
    cols = grid.shape[1]
    rc = max_r / res
    best2 = rc * rc
    c0 = max(int(math.floor(lx - rc)), 0)
    c1 = min(int(math.floor(lx + rc)), cols - 1)
    r0 = max(int(math.floor(ly - rc)), 0)
    r1 = min(int(math.floor(ly + rc)), rows - 1)
    for r in range(r0, r1 + 1):
        ddy = 0.0
        if ly < r:
            ddy = r - ly
        elif ly > r + 1:
            ddy = ly - (r + 1)
        if ddy * ddy >= best2:
            continue
        for c in range(c0, c1 + 1):
            if grid[r, c] == 0:
                continue
            ddx = 0.0
            if lx < c:
                ddx = c - lx
            elif lx > c + 1:
                ddx = lx - (c + 1)
            d2 = ddx * ddx + ddy * ddy
            if d2 < best2:
                best2 = d2
    return math.sqrt(best2) * res


@njit(cache=True, fastmath=FM)
def clearance(px, py, tt, seg, circ, mkind, mparam, mrad, wp, wpcum, grid, gp, grid_max_r):
    """Distance (m) from point (px, py) to the nearest obstacle at world time tt.

    Grid distances are capped at ``grid_max_r``; geometric ones are exact. Negative values
    mean the point is inside a cylinder.
    """
    best = INF
    for s in range(seg.shape[0]):
        x1 = seg[s, 0]
        y1 = seg[s, 1]
        ex = seg[s, 2] - x1
        ey = seg[s, 3] - y1
        wx = px - x1
        wy = py - y1
        l2 = ex * ex + ey * ey
        u = (wx * ex + wy * ey) / l2 if l2 > 0.0 else 0.0
        if u < 0.0:
            u = 0.0
        elif u > 1.0:
            u = 1.0
        qx = wx - u * ex
        qy = wy - u * ey
        d = math.sqrt(qx * qx + qy * qy)
        if d < best:
            best = d
    for c in range(circ.shape[0]):
        d = math.sqrt((px - circ[c, 0]) ** 2 + (py - circ[c, 1]) ** 2) - circ[c, 2]
        if d < best:
            best = d
    for k in range(mkind.shape[0]):
        mx, my = moving_xy(k, tt, mkind, mparam, wp, wpcum)
        d = math.sqrt((px - mx) ** 2 + (py - my) ** 2) - mrad[k]
        if d < best:
            best = d
    if grid.shape[0] > 0:
        d = _grid_clearance(px, py, grid, gp, grid_max_r)
        if d < best:
            best = d
    return best


@njit(cache=True, fastmath=FM)
def clearance_points(px, py, tt, seg, circ, mkind, mparam, mrad, wp, wpcum, grid, gp, grid_max_r, out):
    for i in range(px.shape[0]):
        out[i] = clearance(px[i], py[i], tt[i], seg, circ, mkind, mparam, mrad, wp, wpcum, grid, gp, grid_max_r)


# ---------------------------------------------------------------- motion
MAX_SUBSTEPS = 100_000


@njit(cache=True, fastmath=FM)
def unicycle_arc(x, y, th, v, w, h):
    """The pose (x, y, yaw unwrapped) after driving (v m/s, w rad/s) for h s from (x, y, th): the
    exact arc (a straight line for |w| <= 1e-9). The motion model of every kernel here."""
    if abs(w) > 1e-9:
        th1 = th + w * h
        return x + v / w * (math.sin(th1) - math.sin(th)), y - v / w * (math.cos(th1) - math.cos(th)), th1
    return x + v * h * math.cos(th), y + v * h * math.sin(th), th


# The motion record of a BatchSim (``lidar_rotating`` / ``odom_lag_s``): per env the last K motion
# segments, newest first, each (x0, y0, yaw0, v, w, duration, x1, y1, yaw1, collided): the start
# pose, the command, how long it drove (s), the end pose and whether it stopped on a contact.
REC_FIELDS = 10


@njit(cache=True, fastmath=FM)
def pose_ago(rec, count, i, age, x, y, yaw):
    """Env i's true pose (x, y, yaw wrapped) and command (v, w) ``age`` s before now (x, y, yaw: its
    pose now), from its motion record: the arc of the segment driving then; a segment that ended
    on a contact gives its end pose; before the record the robot stood at the oldest start pose."""
    rem = age
    n = count[i]
    if rem <= 0.0:
        if n > 0 and rec[i, 0, 9] == 0.0:
            return x, y, yaw, rec[i, 0, 3], rec[i, 0, 4]
        return x, y, yaw, 0.0, 0.0
    for j in range(n):
        r = rec[i, j]
        dur = r[5]
        if rem <= dur:
            if r[9] != 0.0:
                return r[6], r[7], r[8], 0.0, 0.0
            px, py, th = unicycle_arc(r[0], r[1], r[2], r[3], r[4], dur - rem)
            return px, py, math.atan2(math.sin(th), math.cos(th)), r[3], r[4]
        rem -= dur
    if n > 0:
        return rec[i, n - 1, 0], rec[i, n - 1, 1], rec[i, n - 1, 2], 0.0, 0.0
    return x, y, yaw, 0.0, 0.0


@njit(cache=True, fastmath=FM)
def poses_ago(rec, count, x, y, yaw, ages, out):
    """out[i, m] = (x, y, yaw, v, w) of env i ages[i, m] s before now (:func:`pose_ago`)."""
    for i in range(ages.shape[0]):
        for m in range(ages.shape[1]):
            px, py, th, v, w = pose_ago(rec, count, i, ages[i, m], x[i], y[i], yaw[i])
            out[i, m, 0] = px
            out[i, m, 1] = py
            out[i, m, 2] = th
            out[i, m, 3] = v
            out[i, m, 4] = w


@njit(cache=True, fastmath=FM)
def _step_env(i, x, y, yaw, t, path, v, w, dt, max_disp, obst_speed, radius, seg, circ, mkind,
              mparam, mrad, wp, wpcum, grid, gp, active, collided):
    """Advance env i by dt (exact unicycle arcs) in sub-steps that move robot + obstacles at most
    ``max_disp`` (m) each; stop at the first contact.

    On contact the pose stays at the last contact-free sub-step and collided[i] is set; the
    world clock still advances by the full dt.
    """
    collided[i] = False
    if not active[i]:
        return
    vi = v[i]
    wi = w[i]
    dti = dt[i]
    nsub = int(math.ceil((abs(vi) + obst_speed) * dti / max_disp))
    if nsub < 1:
        nsub = 1
    elif nsub > MAX_SUBSTEPS:
        nsub = MAX_SUBSTEPS
    h = dti / nsub
    xi = x[i]
    yi = y[i]
    th = yaw[i]
    ti = t[i]
    gmax = radius + 1e-9
    for _ in range(nsub):
        nx, ny, th1 = unicycle_arc(xi, yi, th, vi, wi, h)
        ti += h
        if clearance(nx, ny, ti, seg, circ, mkind, mparam, mrad, wp, wpcum, grid, gp, gmax) < radius:
            collided[i] = True
            break
        path[i] += math.sqrt((nx - xi) ** 2 + (ny - yi) ** 2)
        xi = nx
        yi = ny
        th = th1
    x[i] = xi
    y[i] = yi
    yaw[i] = math.atan2(math.sin(th), math.cos(th))
    t[i] = t[i] + dti


@njit(cache=True, fastmath=FM, parallel=True)
def step_parallel(x, y, yaw, t, path, v, w, dt, max_disp, obst_speed, radius, seg, circ, mkind,
                  mparam, mrad, wp, wpcum, grid, gp, active, collided):
    for i in prange(x.shape[0]):
        _step_env(i, x, y, yaw, t, path, v, w, dt, max_disp, obst_speed, radius, seg, circ, mkind,
                  mparam, mrad, wp, wpcum, grid, gp, active, collided)


@njit(cache=True, fastmath=FM)
def step_serial(x, y, yaw, t, path, v, w, dt, max_disp, obst_speed, radius, seg, circ, mkind,
                mparam, mrad, wp, wpcum, grid, gp, active, collided):
    for i in range(x.shape[0]):
        _step_env(i, x, y, yaw, t, path, v, w, dt, max_disp, obst_speed, radius, seg, circ, mkind,
                  mparam, mrad, wp, wpcum, grid, gp, active, collided)


class Dispatch:
    """Calls the serial or the parallel variant of a kernel, whichever is faster here.

    Both give identical results (same per-env code), so the choice never changes outcomes.
    Batches below ``min_parallel`` always run serially. In ``mode="auto"`` the two variants
    are timed against each other for a few calls (of batch size ``probe_n``) every ``period``
    calls (threads that spin
    while a core is busy with another process can make the parallel one several times slower
    on a shared machine) and the faster one is used until the next probe.
    """

    def __init__(self, serial, parallel, min_parallel: int, mode: str = "auto",
                 period: int = 2000, probes: int = 4, probe_n: int | None = None) -> None:
        if mode not in ("auto", "serial", "parallel"):
            raise ValueError(f"kernel dispatch mode: {mode!r} is not auto, serial or parallel")
        self.fns = (serial, parallel)
        self.min_parallel = min_parallel
        self.mode = mode
        self.period = period
        self.probes = probes
        self.probe_n = probe_n
        self.calls = 0
        self.choice = 1
        self._times: tuple[list, list] = ([], [])

    def __call__(self, n: int, *args) -> None:
        if n < self.min_parallel or self.mode == "serial":
            self.fns[0](*args)
            return
        if self.mode == "parallel":
            self.fns[1](*args)
            return
        if self.probe_n is not None and n != self.probe_n:  # only full batches are timed
            self.fns[self.choice](*args)
            return
        phase = self.calls % self.period
        self.calls += 1
        if phase >= 2 * self.probes:
            self.fns[self.choice](*args)
            return
        k = phase % 2
        t0 = _perf_counter()
        self.fns[k](*args)
        self._times[k].append(_perf_counter() - t0)
        if phase == 2 * self.probes - 1:
            med = [sorted(ts)[len(ts) // 2] for ts in self._times]
            self.choice = 0 if med[0] < med[1] else 1
            self._times = ([], [])


# ---------------------------------------------------------------- raycasting
@njit(cache=True, fastmath=FM)
def _ray_span(lo, width, amin, inc, nrays, uniform):
    """(a0, a1, rays per turn) in ray-index units for the angle interval [lo, lo + width]
    (relative to the lidar heading); rays k with a0 - 1 <= k + m * turn <= a1 + 1 may hit."""
    if not uniform:
        return 0.0, nrays - 1.0, 0.0
    base = (lo - amin) % TWO_PI
    a0 = base / inc
    return a0, a0 + width / inc, TWO_PI / inc


@njit(cache=True, fastmath=FM)
def _k_range(a0, a1, turn, m, nrays, uniform):
    """Inclusive ray index range of shift m (m in -1, 0, 1; only m = 0 if not uniform)."""
    if not uniform:
        if m == 0:
            return 0, nrays - 1
        return 0, -1
    k0 = int(math.floor(a0 + m * turn)) - 1
    k1 = int(math.ceil(a1 + m * turn)) + 1
    if k0 < 0:
        k0 = 0
    if k1 > nrays - 1:
        k1 = nrays - 1
    return k0, k1


@njit(cache=True, fastmath=FM)
def _segment_rays(ox, oy, cy, sy, yaw, x1, y1, x2, y2, one_sided, cull, co, so, amin, inc, uniform, best):
    wx = x1 - ox
    wy = y1 - oy
    ex = x2 - x1
    ey = y2 - y1
    cwe = wx * ey - wy * ex  # < 0 when a CCW (one-sided) face looks at the origin
    if one_sided and cwe >= 0.0:
        return
    l2 = ex * ex + ey * ey
    if l2 <= 0.0 or abs(cwe) < 1e-12 * math.sqrt(l2):
        return  # degenerate, or seen exactly edge-on (no ray can hit its interior)
    # distance from o to the segment, for range culling
    u = -(wx * ex + wy * ey) / l2
    if u < 0.0:
        u = 0.0
    elif u > 1.0:
        u = 1.0
    qx = wx + u * ex
    qy = wy + u * ey
    if qx * qx + qy * qy > cull * cull:
        return
    nrays = co.shape[0]
    # angular extent relative to the lidar heading: the shorter arc between the endpoints
    a1 = math.atan2(wy, wx)
    a2 = math.atan2(y2 - oy, x2 - ox)
    d = a2 - a1
    d = d - TWO_PI * math.floor((d + math.pi) / TWO_PI)
    lo = (a1 if d >= 0.0 else a1 + d) - yaw
    s0, s1, turn = _ray_span(lo, abs(d), amin, inc, nrays, uniform)
    # Branch-free per ray (so the loop vectorises): with den = d x e, t = cwe / den and
    # s = (w x d) / den; signs are normalised so that den <= 0; a hit needs t > 0 (c < 0),
    # 0 <= s <= 1 (den <= num <= 0) and den < 0.
    for m in range(-1, 2):
        k0, k1 = _k_range(s0, s1, turn, m, nrays, uniform)
        for k in range(k0, k1 + 1):
            dx = cy * co[k] - sy * so[k]
            dy = sy * co[k] + cy * so[k]
            den = dx * ey - dy * ex
            num = wx * dy - wy * dx
            f = -1.0 if den > 0.0 else 1.0
            den *= f
            num *= f
            c = cwe * f
            hit = (den < 0.0) & (c < 0.0) & (num <= 0.0) & (num >= den)
            t = c / den if hit else INF
            best[k] = min(best[k], t)


@njit(cache=True, fastmath=FM)
def _circle_rays(ox, oy, cy, sy, yaw, cx, ccy, r, cull, co, so, amin, inc, uniform, best):
    ocx = cx - ox
    ocy = ccy - oy
    d2 = ocx * ocx + ocy * ocy
    cterm = d2 - r * r
    if cterm <= 0.0:
        return  # lidar inside the cylinder (only when already collided)
    dist = math.sqrt(d2)
    if dist - r > cull:
        return
    nrays = co.shape[0]
    half = math.asin(min(r / dist, 1.0))
    lo = math.atan2(ocy, ocx) - yaw - half
    s0, s1, turn = _ray_span(lo, 2.0 * half, amin, inc, nrays, uniform)
    for m in range(-1, 2):
        k0, k1 = _k_range(s0, s1, turn, m, nrays, uniform)
        for k in range(k0, k1 + 1):
            dx = cy * co[k] - sy * so[k]
            dy = sy * co[k] + cy * so[k]
            b = ocx * dx + ocy * dy
            disc = b * b - cterm
            hit = (b > 0.0) & (disc >= 0.0)
            t = b - math.sqrt(disc) if hit else INF
            best[k] = min(best[k], t)


@njit(cache=True, fastmath=FM)
def _grid_rays(ox, oy, cy, sy, co, so, grid, gp, cull, best):
    """DDA through the grid for every ray; exact distance to the first blocked cell boundary."""
    res = gp[0]
    rows = grid.shape[0]
    cols = grid.shape[1]
    ddx0 = ox - gp[1]
    ddy0 = oy - gp[2]
    gx = (gp[3] * ddx0 + gp[4] * ddy0) / res
    gy = (-gp[4] * ddx0 + gp[3] * ddy0) / res
    tmax_cells = cull / res
    ix0 = int(math.floor(gx))
    iy0 = int(math.floor(gy))
    if ix0 < 0 or iy0 < 0 or ix0 >= cols or iy0 >= rows:
        return
    if grid[iy0, ix0] != 0:
        for k in range(co.shape[0]):
            best[k] = 0.0
        return
    for k in range(co.shape[0]):
        wdx = cy * co[k] - sy * so[k]
        wdy = sy * co[k] + cy * so[k]
        dx = gp[3] * wdx + gp[4] * wdy  # into the grid frame
        dy = -gp[4] * wdx + gp[3] * wdy
        ix = ix0
        iy = iy0
        if dx > 0.0:
            stx = 1
            tdx = 1.0 / dx
            tmx = (ix + 1 - gx) * tdx
        elif dx < 0.0:
            stx = -1
            tdx = -1.0 / dx
            tmx = (gx - ix) * tdx
        else:
            stx = 0
            tdx = INF
            tmx = INF
        if dy > 0.0:
            sty = 1
            tdy = 1.0 / dy
            tmy = (iy + 1 - gy) * tdy
        elif dy < 0.0:
            sty = -1
            tdy = -1.0 / dy
            tmy = (gy - iy) * tdy
        else:
            sty = 0
            tdy = INF
            tmy = INF
        limit = min(best[k] / res, tmax_cells)
        while True:
            if tmx < tmy:
                tc = tmx
                ix += stx
                tmx += tdx
            else:
                tc = tmy
                iy += sty
                tmy += tdy
            if tc > limit:
                break
            if ix < 0 or iy < 0 or ix >= cols or iy >= rows:
                break
            if grid[iy, ix] != 0:
                best[k] = tc * res
                break


@njit(cache=True, fastmath=FM)
def _cast(px, py, th, tt, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum, grid, gp,
          co, so, amin, inc, uniform, cull, b):
    """Exact hit distances (m; INF = none) into ``b`` of the rays (co, so) (laser frame) of a lidar
    on a robot at (px, py, th) (world frame), moving cylinders at world time tt."""
    c = math.cos(th)
    s = math.sin(th)
    ox = px + lidar_x * c
    oy = py + lidar_x * s
    for k in range(co.shape[0]):
        b[k] = INF
    for q in range(seg.shape[0]):
        _segment_rays(ox, oy, c, s, th, seg[q, 0], seg[q, 1], seg[q, 2], seg[q, 3], one_sided[q], cull,
                      co, so, amin, inc, uniform, b)
    for q in range(circ.shape[0]):
        _circle_rays(ox, oy, c, s, th, circ[q, 0], circ[q, 1], circ[q, 2], cull, co, so, amin, inc, uniform, b)
    for q in range(mkind.shape[0]):
        mx, my = moving_xy(q, tt, mkind, mparam, wp, wpcum)
        _circle_rays(ox, oy, c, s, th, mx, my, mrad[q], cull, co, so, amin, inc, uniform, b)
    if grid.shape[0] > 0:
        _grid_rays(ox, oy, c, s, co, so, grid, gp, cull, b)


@njit(cache=True, fastmath=FM)
def _scan_env(i, x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
              grid, gp, co, so, amin, inc, uniform, rmin, rmax, cull, sigma, noise, noff,
              p_drop, unif, uoff, best, out):
    b = best[i]
    _cast(x[i], y[i], yaw[i], t[i], lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum, grid, gp,
          co, so, amin, inc, uniform, cull, b)
    _ranges(i, co.shape[0], rmin, rmax, sigma, noise, noff, p_drop, unif, uoff, b, out)


@njit(cache=True, fastmath=FM)
def _ranges(i, nrays, rmin, rmax, sigma, noise, noff, p_drop, unif, uoff, b, out):
    """Env i's LDS ranges from its hit distances ``b``: + noise, 0.0 outside [rmin, rmax], dropout."""
    mask = noise.shape[0] - 1
    umask = unif.shape[0] - 1
    sg = sigma[i]
    no = noff[i]
    uo = uoff[i]
    o = out[i]
    if no + nrays <= noise.shape[0]:  # contiguous window: a vectorisable loop
        for k in range(nrays):
            r = b[k] + sg * noise[no + k]
            o[k] = r if (r >= rmin) & (r <= rmax) else 0.0
    else:
        for k in range(nrays):
            r = b[k] + sg * noise[(no + k) & mask]
            o[k] = r if (r >= rmin) & (r <= rmax) else 0.0
    if p_drop > 0.0:
        for k in range(nrays):
            if unif[(uo + k) & umask] < p_drop:
                o[k] = 0.0


@njit(cache=True, fastmath=FM, parallel=True)
def scan_parallel(x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                  grid, gp, co, so, amin, inc, uniform, rmin, rmax, cull, sigma, noise, noff,
                  p_drop, unif, uoff, best, out):
    for i in prange(x.shape[0]):
        _scan_env(i, x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                  grid, gp, co, so, amin, inc, uniform, rmin, rmax, cull, sigma, noise, noff,
                  p_drop, unif, uoff, best, out)


@njit(cache=True, fastmath=FM)
def scan_serial(x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                grid, gp, co, so, amin, inc, uniform, rmin, rmax, cull, sigma, noise, noff,
                p_drop, unif, uoff, best, out):
    for i in range(x.shape[0]):
        _scan_env(i, x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                  grid, gp, co, so, amin, inc, uniform, rmin, rmax, cull, sigma, noise, noff,
                  p_drop, unif, uoff, best, out)


# ---------------------------------------------------------------- rotating lidar
@njit(cache=True, fastmath=FM)
def _scan_env_timed(i, x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                    grid, gp, co, so, ages, rec, count, rmin, rmax, cull, sigma, noise, noff,
                    p_drop, unif, uoff, best, out):
    """Env i's scan with ray k cast from the pose (and the movers) of ``ages[k]`` s before now."""
    b = best[i]
    for k in range(co.shape[0]):
        px, py, th, _v, _w = pose_ago(rec, count, i, ages[k], x[i], y[i], yaw[i])
        _cast(px, py, th, t[i] - ages[k], lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum, grid,
              gp, co[k:k + 1], so[k:k + 1], 0.0, 1.0, False, cull, b[k:k + 1])
    _ranges(i, co.shape[0], rmin, rmax, sigma, noise, noff, p_drop, unif, uoff, b, out)


@njit(cache=True, fastmath=FM, parallel=True)
def scan_timed_parallel(x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                        grid, gp, co, so, ages, rec, count, rmin, rmax, cull, sigma, noise, noff,
                        p_drop, unif, uoff, best, out):
    for i in prange(x.shape[0]):
        _scan_env_timed(i, x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                        grid, gp, co, so, ages, rec, count, rmin, rmax, cull, sigma, noise, noff,
                        p_drop, unif, uoff, best, out)


@njit(cache=True, fastmath=FM)
def scan_timed_serial(x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                      grid, gp, co, so, ages, rec, count, rmin, rmax, cull, sigma, noise, noff,
                      p_drop, unif, uoff, best, out):
    for i in range(x.shape[0]):
        _scan_env_timed(i, x, y, yaw, t, lidar_x, seg, one_sided, circ, mkind, mparam, mrad, wp, wpcum,
                        grid, gp, co, so, ages, rec, count, rmin, rmax, cull, sigma, noise, noff,
                        p_drop, unif, uoff, best, out)
