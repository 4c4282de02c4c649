"""Plots of a run. matplotlib is imported here only, with the Agg backend (no display)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjnav.config import Config
from mjnav.loop import Episode
from mjnav.world import Shape, World


def pyplot():
    """matplotlib.pyplot on the Agg backend (no display), imported only when plotting."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path) -> Path:
    """Lay out, write and close a figure; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    fig.savefig(path)
    plt.close(fig)
    return path


def draw_shape(ax, sh: Shape, **kw) -> None:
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
    plt = pyplot()

    world = World(cfg.world)
    fig, ax = plt.subplots(figsize=(6.4, 6.4), dpi=110)
    xmin, xmax, ymin, ymax = world.bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1.5)
    t_end = ep.final_t
    for i, sh in enumerate(world.obstacles_at(0.0)):
        ob = cfg.world.obstacles[i]
        if ob.path is None:
            draw_shape(ax, sh, color="0.45", alpha=0.8)
            continue
        wp = np.array(ob.path.waypoints)
        ax.plot(wp[:, 0], wp[:, 1], ":", color="tab:orange", lw=1)
        draw_shape(ax, sh, color="tab:orange", alpha=0.25)
        draw_shape(ax, world.obstacles_at(t_end)[i], fill=False, ec="tab:orange", lw=1.2)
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
    return save_figure(fig, path)


def injected_mean(cfg: Config) -> np.ndarray:
    """[m/s, rad/s] (or [m, m] with ``enters = "state"``) mean of the injected disturbance."""
    from mjnav.disturbance import PRESETS

    d = cfg.disturbance
    return np.asarray(d.mean if d.model == "custom" else PRESETS[d.model][0], dtype=float)


def plot_tracking(
    cfg: Config,
    episodes: list[Episode],
    path: Path,
    title: str = "",
    seeds: list[int] | None = None,
) -> Path:
    """Tube NMPC over several runs: the position error band (Fig. 8a), the learned disturbance
    estimate against the injected mean (Fig. 11), and J_min against the tube level (eq. 24)."""
    plt = pyplot()

    fig, axes = plt.subplots(3, 1, figsize=(7.0, 8.0), dpi=110, sharex=True)
    ax_err, ax_est, ax_j = axes
    bias = injected_mean(cfg)
    space = cfg.tracker.learning.space
    errs = []
    for i, ep in enumerate(episodes):
        if not ep.poses:
            continue
        t = np.array(ep.times)
        p, r = np.array(ep.poses), np.array(ep.references)
        e = np.hypot(p[:, 0] - r[:, 0], p[:, 1] - r[:, 1])
        errs.append(e)
        ax_err.plot(t, e, lw=0.6, alpha=0.6, color="tab:blue")
        est = [x.get("estimate") for x in ep.tracker_info]
        if est and est[0] is not None:
            est = np.array(est, dtype=float)
            labels = ("v", "omega") if space == "velocity" else ("x", "y", "theta")
            for j in range(est.shape[1]):
                ax_est.plot(
                    t,
                    est[:, j],
                    lw=0.6,
                    alpha=0.6,
                    color=f"C{j}",
                    label=f"estimate {labels[j]}" if i == 0 else None,
                )
        jmin = [x.get("J_min") for x in ep.tracker_info]
        jmin = np.array([np.nan if v is None else v for v in jmin], dtype=float)
        ax_j.semilogy(t, np.maximum(jmin, 1e-6), lw=0.6, alpha=0.6, color="tab:purple")
        if i == 0 and ep.tracker_info and "tube_level" in ep.tracker_info[0]:
            ax_j.axhline(ep.tracker_info[0]["tube_level"], color="k", ls="--", lw=1, label="d")
    if errs:
        n = min(len(e) for e in errs)
        stack = np.array([e[:n] for e in errs])
        t = np.array(next(ep.times for ep in episodes if ep.poses))[:n]
        ax_err.fill_between(t, stack.min(axis=0), stack.max(axis=0), color="tab:blue", alpha=0.2)
        ax_err.plot(t, stack.mean(axis=0), color="tab:red", lw=1.2, label="mean")
    ax_err.axhline(cfg.tracker.nmpc.tube_radius, color="k", ls=":", lw=1, label="tube radius")
    ax_err.set_ylabel("position error [m]")
    ax_err.legend(loc="upper right", fontsize=8)
    if space == "velocity" and cfg.disturbance.enters == "velocity":
        ax_est.axhline(bias[0], color="C0", ls="--", lw=1.2, label="injected mean v")
        ax_est.axhline(bias[1], color="C1", ls="--", lw=1.2, label="injected mean omega")
    ax_est.set_ylabel(
        "estimate [m/s, rad/s]" if space == "velocity" else "estimate [m/s, m/s, rad/s]"
    )
    ax_est.legend(loc="upper right", fontsize=8)
    ax_j.set_ylabel("J_min")
    ax_j.set_xlabel("t [s]")
    ax_j.legend(loc="upper right", fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    runs = f" ({len(episodes)} runs)" if seeds is None else f" (seeds {seeds[0]}..{seeds[-1]})"
    fig.suptitle((title or cfg.scenario.name) + runs, fontsize=10)
    return save_figure(fig, path)


def plot_planner(cfg: Config, ep: Episode, path: Path) -> Path:
    """The RFNN weights along each plan (Figs. 6 and 16) and Delta over time (Figs. 15, 20)."""
    plt = pyplot()

    fig, (ax_w, ax_d) = plt.subplots(2, 1, figsize=(7.5, 6.4), dpi=110)
    cmap = plt.get_cmap("tab20")
    for plan in ep.plans:
        w = plan.info.get("weights")
        if w is None:
            continue
        w = np.asarray(w)
        for j in range(w.shape[1]):
            ax_w.plot(plan.times[: len(w)], w[:, j], color=cmap(j % 20), lw=0.8)
        ax_w.axvline(plan.times[0], color="k", lw=0.5, ls=":")
    ax_w.set_ylabel("RFNN weights a")
    ax_w.set_title("weights along each plan (eq. 12; dotted: a new plan)", fontsize=9)
    ax_w.grid(alpha=0.3)
    if ep.deltas:
        ax_d.plot(ep.times, ep.deltas, "-", color="tab:blue", lw=1, label="Delta (eq. 18)")
    ax_d.axhline(cfg.loop.delta_bound, color="tab:red", ls="--", lw=1, label="Delta_bound")
    for e in ep.events:
        if e["event"] == "replan":
            ax_d.axvline(e["t"], color="0.6", lw=0.6, ls=":")
    ax_d.set_xlabel("t [s]")
    ax_d.set_ylabel("Delta")
    ax_d.set_yscale("symlog", linthresh=1e-3)
    ax_d.set_ylim(bottom=0.0)
    ax_d.legend(fontsize=8, loc="upper right")
    ax_d.grid(alpha=0.3)
    return save_figure(fig, path)


def plot_localization(cfg: Config, ep: Episode, path: Path) -> Path:
    """The sensing's pose estimate against the true pose: paths, and the position and heading
    errors over time with their RMS (M5)."""
    plt = pyplot()

    from mjnav.types import wrap_angle

    fig, (ax_p, ax_e) = plt.subplots(1, 2, figsize=(11, 4.6), dpi=110)
    if ep.poses and ep.estimates:
        truth, est = np.array(ep.poses), np.array(ep.estimates)
        ax_p.plot(truth[:, 0], truth[:, 1], "-", color="tab:red", lw=2, label="true")
        ax_p.plot(est[:, 0], est[:, 1], "--", color="tab:blue", lw=1.2, label="estimate")
        err = np.hypot(*(est[:, :2] - truth[:, :2]).T)
        herr = np.abs(wrap_angle(est[:, 2] - truth[:, 2]))
        rms = float(np.sqrt(np.mean(err**2)))
        ax_e.plot(ep.times, err, color="tab:blue", lw=1, label=f"position (RMS {rms:.3f} m)")
        ax_h = ax_e.twinx()
        ax_h.plot(ep.times, herr, color="tab:orange", lw=0.8, label="heading")
        ax_h.set_ylabel("|heading error| [rad]")
        ax_h.legend(loc="upper right", fontsize=8)
    for sh in World(cfg.world).static_obstacles():
        draw_shape(ax_p, sh, color="0.6", alpha=0.7)
    ax_p.set_aspect("equal")
    ax_p.set_xlabel("x [m]")
    ax_p.set_ylabel("y [m]")
    ax_p.legend(fontsize=8)
    ax_p.set_title("estimate vs truth", fontsize=9)
    ax_e.set_xlabel("t [s]")
    ax_e.set_ylabel("|position error| [m]")
    ax_e.legend(loc="upper left", fontsize=8)
    ax_e.grid(alpha=0.3)
    return save_figure(fig, path)
