"""Plots of a run. matplotlib is imported here only, with the Agg backend (no display)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjnav.config import Config
from mjnav.loop import Episode
from mjnav.world import Shape, World


def _draw_shape(ax, sh: Shape, **kw) -> None:
    from matplotlib.patches import Circle, Polygon

    if sh.kind == "circle":
        ax.add_patch(Circle((sh.cx, sh.cy), sh.radius, **kw))
        return
    c, s = np.cos(sh.yaw), np.sin(sh.yaw)
    corners = np.array([[-sh.hx, -sh.hy], [sh.hx, -sh.hy], [sh.hx, sh.hy], [-sh.hx, sh.hy]])
    rot = corners @ np.array([[c, s], [-s, c]]) + [sh.cx, sh.cy]
    ax.add_patch(Polygon(rot, closed=True, **kw))


def plot_trajectory(cfg: Config, ep: Episode, path: Path, title: str = "") -> Path:
    """World, obstacles (moving ones with their paths and final place), plans, actual path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    world = World(cfg.world)
    fig, ax = plt.subplots(figsize=(6.4, 6.4), dpi=110)
    xmin, xmax, ymin, ymax = world.bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1.5)
    t_end = ep.final_t
    for i, sh in enumerate(world.obstacles_at(0.0)):
        ob = cfg.world.obstacles[i]
        if ob.path is None:
            _draw_shape(ax, sh, color="0.45", alpha=0.8)
            continue
        wp = np.array(ob.path.waypoints)
        ax.plot(wp[:, 0], wp[:, 1], ":", color="tab:orange", lw=1)
        _draw_shape(ax, sh, color="tab:orange", alpha=0.25)
        _draw_shape(ax, world.obstacles_at(t_end)[i], fill=False, ec="tab:orange", lw=1.2)
    tgt0, tgt1 = world.target_position(0.0), world.target_position(t_end)
    if cfg.world.target.path is not None:
        wp = np.array(cfg.world.target.path.waypoints)
        ax.plot(wp[:, 0], wp[:, 1], ":", color="tab:green", lw=1)
    ax.add_patch(plt.Circle(tgt1, cfg.loop.beta, color="tab:green", alpha=0.15))
    ax.plot(*tgt1, "*", color="tab:green", ms=14, label="target")
    if cfg.world.target.path is not None:
        ax.plot(*tgt0, "*", color="tab:green", ms=9, alpha=0.4)
    for k, plan in enumerate(ep.plans):
        ax.plot(
            plan.states[:, 0],
            plan.states[:, 1],
            "--",
            color="tab:blue",
            lw=1.2,
            alpha=0.9,
            zorder=3,
            label="plans" if k == 0 else None,
        )
    if ep.poses:
        p = np.vstack([np.asarray(cfg.world.start)[None], np.array(ep.poses)])
        ax.plot(p[:, 0], p[:, 1], "-", color="tab:red", lw=2, label="actual")
    ax.plot(cfg.world.start[0], cfg.world.start[1], "o", color="k", label="start")
    for e in ep.events:
        if e["event"] == "collision":
            ax.plot(e["pose"][0], e["pose"][1], "x", color="k", ms=12, mew=2, label="collision")
    ax.set_aspect("equal")
    ax.set_xlim(xmin - 0.3, xmax + 0.3)
    ax.set_ylim(ymin - 0.3, ymax + 0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or cfg.scenario.name, fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path
