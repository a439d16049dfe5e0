"""Matplotlib drawings of worlds, robots, goals, lidar rays and trajectories (Agg backend).

The only module of tb3nav.sim that imports matplotlib. World frame, m.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import patches, transforms  # noqa: E402

from tb3nav.sim.outcomes import (  # noqa: E402
    OUTCOME_COLLISION, OUTCOME_GOAL, OUTCOME_NAMES, OUTCOME_NONE, OUTCOME_STUCK, OUTCOME_TIMEOUT,
)
from tb3nav.sim.worlds import World  # noqa: E402

OUTCOME_COLOURS = {OUTCOME_NONE: "tab:gray", OUTCOME_GOAL: "tab:green", OUTCOME_COLLISION: "tab:red",
                   OUTCOME_TIMEOUT: "tab:orange", OUTCOME_STUCK: "tab:purple"}


def _draw_world(ax, world: World, obstacles: np.ndarray | None = None, t: float | None = None) -> None:
    g = world.grid
    if g is not None:
        img = np.full(g.state.shape + (3,), 0.75)
        img[g.state == 0] = 1.0
        img[g.state == 1] = 0.1
        h, w = g.state.shape
        ox, oy, oyaw = g.origin
        tr = transforms.Affine2D().rotate(oyaw).translate(ox, oy) + ax.transData
        ax.imshow(img, origin="lower", extent=(0, w * g.resolution, 0, h * g.resolution),
                  transform=tr, interpolation="nearest", zorder=0)
    for x1, y1, x2, y2 in world.segments:
        ax.plot([x1, x2], [y1, y2], color="0.15", lw=1.2, solid_capstyle="butt", zorder=2)
    for cx, cy, r in world.circles:
        ax.add_patch(patches.Circle((cx, cy), r, color="0.3", zorder=2))
    for m in world.moving:
        if m.kind == "rotate":
            ax.add_patch(patches.Circle((0, 0), math.hypot(*m.base), fill=False, ls=":", color="tab:purple", lw=0.8))
        else:
            p = np.asarray(m.waypoints + (m.waypoints[0],))
            ax.plot(p[:, 0], p[:, 1], ls=":", color="tab:purple", lw=0.8, zorder=1)
    if world.moving:
        pos = world.moving_positions(0.0 if t is None else t) if obstacles is None else np.asarray(obstacles)
        for (cx, cy), m in zip(pos.reshape(-1, 2), world.moving):
            ax.add_patch(patches.Circle((cx, cy), m.radius, color="tab:purple", alpha=0.8, zorder=3))


def _draw_robot(ax, pose, radius: float, colour: str = "tab:blue") -> None:
    x, y, yaw = pose
    ax.add_patch(patches.Circle((x, y), radius, fill=False, color=colour, lw=1.5, zorder=5))
    ax.plot([x, x + radius * math.cos(yaw)], [y, y + radius * math.sin(yaw)], color=colour, lw=1.5, zorder=5)


def render(world: World, path: str | Path | None = None, poses=None, trajectory=None, goal=None,
           rays=None, obstacles=None, title: str | None = None, t: float | None = None,
           robot_radius_m: float = 0.105, goal_tolerance_m: float = 0.2, ax=None):
    """Draw a world and optional extras; save a PNG to ``path`` if given; return the figure.

    Args:
        poses: (K, 3) robot poses (x, y, yaw) drawn as discs with a heading tick.
        trajectory: (T, 2) positions, or a list of them.
        goal: (x, y) or (K, 2); drawn with the goal tolerance circle.
        rays: ``(ranges (R,), angles (R,) laser frame, lidar pose (x, y, yaw))``; 0.0 = no return.
        obstacles: (M, 2) moving obstacle centres (default: at world time ``t``, or 0).
    """
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6, 6), dpi=120)
    else:
        fig = ax.figure
    _draw_world(ax, world, obstacles, t)
    if rays is not None:
        ranges, angles, (lx, ly, lyaw) = rays
        ranges = np.asarray(ranges, dtype=np.float64)
        ok = ranges > 0
        a = np.asarray(angles)[ok] + lyaw
        hx, hy = lx + ranges[ok] * np.cos(a), ly + ranges[ok] * np.sin(a)
        segs = np.stack([np.stack([np.full(hx.shape, lx), hx], 1), np.stack([np.full(hy.shape, ly), hy], 1)], 2)
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection(segs, colors="tab:red", linewidths=0.3, alpha=0.35, zorder=3))
        ax.scatter(hx, hy, s=2, color="tab:red", zorder=4)
    if trajectory is not None:
        trajs = trajectory if isinstance(trajectory, (list, tuple)) else [trajectory]
        for tr in trajs:
            tr = np.asarray(tr).reshape(-1, 2)
            ax.plot(tr[:, 0], tr[:, 1], color="tab:blue", lw=1.2, zorder=4)
    if goal is not None:
        for gx, gy in np.asarray(goal, dtype=np.float64).reshape(-1, 2):
            ax.add_patch(patches.Circle((gx, gy), goal_tolerance_m, fill=False, color="tab:green", ls="--", zorder=4))
            ax.plot(gx, gy, marker="*", color="tab:green", ms=12, zorder=6)
    if poses is not None:
        for p in np.asarray(poses, dtype=np.float64).reshape(-1, 3):
            _draw_robot(ax, p, robot_radius_m)
    _finish(ax, world, title)
    if path is not None and own:
        fig.savefig(path, bbox_inches="tight")
        plt.close(fig)
    return fig


def _finish(ax, world: World, title: str | None) -> None:
    xmin, xmax, ymin, ymax = world.bounds
    pad = 0.35
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.2)
    if title:
        ax.set_title(title, fontsize=10)


def draw_trajectories(ax, world: World, trajectories: Sequence[np.ndarray], outcomes: Sequence[int] | None = None,
                      starts=None, goals=None, paths: Sequence[np.ndarray] = (), title: str | None = None,
                      legend: bool = True) -> None:
    """The trajectory plot (every eval plot draws with it): the world, then per episode its
    (T, 2) trajectory coloured by outcome code (goal green, collision red, timeout orange),
    start o and goal * in that colour, an X where it collided and a square where it timed out;
    planned ``paths`` (K, 2) dashed grey; a legend with the counts per outcome."""
    _draw_world(ax, world)
    for p in paths:
        p = np.asarray(p).reshape(-1, 2)
        ax.plot(p[:, 0], p[:, 1], ls="--", color="0.55", lw=0.6, zorder=3)
    starts = None if starts is None else np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    goals = None if goals is None else np.asarray(goals, dtype=np.float64).reshape(-1, 2)
    for k, tr in enumerate(trajectories):
        tr = np.asarray(tr).reshape(-1, 2)
        oc = int(outcomes[k]) if outcomes is not None else None
        col = OUTCOME_COLOURS.get(oc, "tab:blue")
        if len(tr):
            ax.plot(tr[:, 0], tr[:, 1], color=col, lw=1.0, alpha=0.85, zorder=4)
            if oc == OUTCOME_COLLISION:
                ax.plot(tr[-1, 0], tr[-1, 1], "X", color="red", ms=8, mec="k", zorder=7)
            elif oc in (OUTCOME_TIMEOUT, OUTCOME_STUCK):
                ax.plot(tr[-1, 0], tr[-1, 1], "s", color="orange", ms=6, mec="k", zorder=7)
        if starts is not None and k < len(starts):
            ax.plot(starts[k, 0], starts[k, 1], "o", color=col, ms=4, mec="k", mew=0.4, zorder=5)
        elif len(tr):
            ax.plot(tr[0, 0], tr[0, 1], "o", color=col, ms=3, zorder=5)
        if goals is not None and k < len(goals):
            ax.plot(goals[k, 0], goals[k, 1], marker="*", color=col, ms=8, mec="k", mew=0.4, zorder=6)
    if outcomes is not None and legend:
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color=OUTCOME_COLOURS[c], label=f"{OUTCOME_NAMES[c]} ({sum(int(o) == c for o in outcomes)})")
                   for c in (OUTCOME_GOAL, OUTCOME_COLLISION, OUTCOME_TIMEOUT)]
        ax.legend(handles=handles, loc="upper right", fontsize=7)
    _finish(ax, world, title)


def render_trajectories(world: World, trajectories: Sequence[np.ndarray], path: str | Path | None = None,
                        goals=None, starts=None, outcomes: Sequence[int] | None = None,
                        title: str | None = None, goal_tolerance_m: float = 0.2, paths: Sequence[np.ndarray] = ()):
    """One figure of :func:`draw_trajectories`; saves a PNG to ``path`` if given; the figure."""
    fig, ax = plt.subplots(figsize=(6, 6), dpi=120)
    draw_trajectories(ax, world, trajectories, outcomes, starts=starts, goals=goals, paths=paths, title=title)
    if path is not None:
        fig.savefig(path, bbox_inches="tight")
        plt.close(fig)
    return fig


def render_sim(sim, env_index: int = 0, path: str | Path | None = None, trajectory=None,
               title: str | None = None, scan: np.ndarray | None = None):
    """Draw env ``env_index`` of a :class:`~tb3nav.sim.batch_sim.BatchSim`: robot, goal, rays, obstacles."""
    i = env_index
    if scan is None:
        scan = sim.scan()[i]
    c, s = math.cos(sim.yaw[i]), math.sin(sim.yaw[i])
    lidar = (sim.x[i] + sim.lidar_x_m * c, sim.y[i] + sim.lidar_x_m * s, sim.yaw[i])
    obstacles = sim.obstacle_positions()[i] if sim.world.moving else None
    return render(sim.world, path, poses=[(sim.x[i], sim.y[i], sim.yaw[i])], trajectory=trajectory,
                  goal=(sim.goal_x[i], sim.goal_y[i]), rays=(scan, sim.ray_angles, lidar),
                  obstacles=obstacles, title=title, robot_radius_m=sim.radius_m,
                  goal_tolerance_m=sim.contract.goal_tolerance_m)


def render_rgb(sim, env_index: int = 0, trajectory=None) -> np.ndarray:
    """(H, W, 3) uint8 image of :func:`render_sim` (gymnasium ``rgb_array``)."""
    fig = render_sim(sim, env_index, None, trajectory)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img
