"""A narrower state as a fixed min-pooling of a wider one (pure logic, no torch).

With ``sector_min``, when the M-beam sectors tile each N-beam sector exactly (72 beams every
5 deg inside 24 every 15 deg), a narrow beam is the minimum of its wide beams (cleaning is per
ray; an empty sector is max range; a minimum is exact in float32); the narrow history is the
wide one's first scans; goal and extras are copied. :func:`pool_groups` gives the index groups
``narrow[j] == min(wide[i] for i in groups[j])`` from two :class:`StateSpec` s (exact by sector
boundaries in degrees; docs/training.md, "Module notes")."""

from __future__ import annotations

from tb3nav.core.contract import StateSpec

_TOL_DEG = 1e-6  # sector boundaries given in degrees: equal within this


class PoolingError(ValueError):
    """The narrow state is not a min-pooling of the wide one (the reason in the message)."""


def beam_groups(wide_deg: tuple[float, ...], narrow_deg: tuple[float, ...]) -> tuple[tuple[int, ...], ...]:
    """For each narrow beam, the wide beams (indices, ascending by angle from the sector's start)
    whose ``sector_min`` sectors tile its sector exactly; PoolingError if one does not."""
    n_w, n_n = len(wide_deg), len(narrow_deg)
    half_w, half_n = 180.0 / n_w, 180.0 / n_n
    groups: list[list[tuple[float, int]]] = [[] for _ in range(n_n)]
    for i, b in enumerate(wide_deg):
        home = None
        for j, a in enumerate(narrow_deg):
            off = ((b - half_w) - (a - half_n)) % 360.0  # wide sector start, from the narrow start
            if off > 360.0 - _TOL_DEG:
                off -= 360.0
            if off >= -_TOL_DEG and off + 2 * half_w <= 2 * half_n + _TOL_DEG:
                home = (j, off)
                break
        if home is None:
            raise PoolingError(f"wide beam {b:g} deg (sector +-{half_w:g} deg) lies in no narrow beam's "
                               f"sector (+-{half_n:g} deg): the narrow beams are not a pooling of the wide ones")
        groups[home[0]].append((home[1], i))
    out = []
    for j, a in enumerate(narrow_deg):
        edge = 0.0
        for off, i in sorted(groups[j]):
            if abs(off - edge) > _TOL_DEG:
                raise PoolingError(f"narrow beam {a:g} deg: its sector is not tiled by wide sectors "
                                   f"(gap or overlap at {a - half_n + edge:g} deg)")
            edge = off + 2 * half_w
        if abs(edge - 2 * half_n) > _TOL_DEG:
            raise PoolingError(f"narrow beam {a:g} deg: its sector is not tiled by wide sectors "
                               f"(covered {edge:g} of {2 * half_n:g} deg)")
        out.append(tuple(i for _, i in sorted(groups[j])))
    return tuple(out)


def pool_groups(wide: StateSpec, narrow: StateSpec) -> tuple[tuple[int, ...], ...]:
    """Index groups of ``wide``'s state whose minima are ``narrow``'s state, one per narrow index.

    PoolingError naming the reason if ``narrow`` is not derivable: different max range, goal
    clip, cleaning or extras; a longer history; beams that are not unions of wide sectors; or
    a reduction other than ``sector_min`` where the beams differ.
    """
    for name in ("max_range_m", "cleaning", "goal_distance_clip_m", "order", "extras"):
        if getattr(wide, name) != getattr(narrow, name):
            raise PoolingError(f"{name}: {getattr(narrow, name)!r} differs from the wide state's "
                               f"{getattr(wide, name)!r}")
    if narrow.history_len > wide.history_len:
        raise PoolingError(f"history_len: {narrow.history_len} scans cannot come from the wide state's "
                           f"{wide.history_len}")
    if wide.beam_angles_deg == narrow.beam_angles_deg and wide.reduction == narrow.reduction:
        beams = tuple((i,) for i in range(wide.num_beams))
    elif wide.reduction != "sector_min" or narrow.reduction != "sector_min":
        raise PoolingError(f"reduction: pooling needs sector_min on both states (wide {wide.reduction!r}, "
                           f"narrow {narrow.reduction!r})")
    else:
        beams = beam_groups(wide.beam_angles_deg, narrow.beam_angles_deg)
    wide_parts = {p["name"]: p for p in wide.layout()}
    groups: list[tuple[int, ...]] = []
    for part in narrow.layout():
        src = wide_parts[part["name"]]
        if "age_periods" in part:  # one scan of the history: pooled beams
            groups += [tuple(src["start"] + i for i in g) for g in beams]
        else:
            groups.append((src["start"],))
    return tuple(groups)
