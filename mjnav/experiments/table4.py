"""``mjnav experiment table4``: the paper's Table 4 and Figs. 14-17, the dynamic world, one row
per prediction, mjnav's beside the paper's.

Per prediction i: cost = its wall time; predicted steps = its steps; actual steps = control
steps driven under it, in plan steps (``x control_period / planner.dt``); predicted distance /
terminal error = the plan's length and |plan end - target as sensed at planning time|; actual
distance = path driven under it; actual terminal error = |position - target| when it was
replaced (or the run ended).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjnav.config import Config, config_to_dict
from mjnav.experiments import paper
from mjnav.experiments.common import (
    cell,
    draw_world,
    driven_path,
    finish,
    header,
    markdown_table,
    row_config,
    run_set,
)
from mjnav.loop import Episode
from mjnav.study.plotting import plot_planner, pyplot, save_figure
from mjnav.world import World

DEFAULT_SEEDS = 5
MAX_SNAPSHOTS = 12  # panels of Fig. 14

T4_COLUMNS = (
    ("i", "prediction", "{}"),
    ("planner", "planner", "{}"),
    ("ended_by", "ended by", "{}"),
    ("cost_s", "cost [s]", "{:.3f}"),
    ("predicted_steps", "pred. steps", "{}"),
    ("actual_steps", "actual steps", "{:.0f}"),
    ("predicted_distance_m", "pred. dist [m]", "{:.2f}"),
    ("actual_distance_m", "actual dist [m]", "{:.2f}"),
    ("predicted_terminal_error_m", "pred. term [m]", "{:.2f}"),
    ("actual_terminal_error_m", "actual term [m]", "{:.2f}"),
)


def prediction_rows(cfg: Config, ep: Episode) -> list[dict[str, Any]]:
    """One row per plan of the episode (Table 4)."""
    world = World(cfg.world)
    times = np.array(ep.times)
    poses = np.array(ep.poses) if ep.poses else np.zeros((0, 3))
    start = np.asarray(cfg.world.start, float)
    ends = [e for e in ep.events if e["event"] in ("replan",)]
    rows = []
    for i, plan in enumerate(ep.plans):
        t0 = plan.times[0]
        t1 = ep.plans[i + 1].times[0] if i + 1 < len(ep.plans) else np.inf
        sel = (times > t0 + 1e-9) & (times <= t1 + 1e-9)
        idx = np.flatnonzero(sel)
        prev = poses[idx[0] - 1, :2] if len(idx) and idx[0] > 0 else start[:2]
        pts = np.vstack([prev[None], poses[idx, :2]]) if len(idx) else prev[None]
        driven = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
        t_end = float(times[idx[-1]]) if len(idx) else t0
        p_end = pts[-1]
        actual_term = float(np.hypot(*(p_end - world.target_position(t_end))))
        reason = next((e["reason"] for e in ends if t0 < e["t"] <= t1 + 1e-9), ep.outcome)
        rows.append(
            {
                "i": i + 1,
                "planner": plan.planner,
                "ended_by": reason,
                "t_start_s": float(t0),
                "cost_s": plan.wall_time_s,
                "predicted_steps": plan.steps,
                "actual_steps": len(idx) * cfg.loop.control_period / cfg.planner.dt,
                "actual_control_steps": len(idx),
                "predicted_distance_m": plan.info.get("predicted_distance_m"),
                "actual_distance_m": driven,
                "predicted_terminal_error_m": plan.info.get("predicted_terminal_error_m"),
                "actual_terminal_error_m": actual_term,
            }
        )
    return rows


def run_table4(
    seeds: list[int],
    out: Path,
    *,
    scenario: str = "paper-dynamic",
    plant: str = "kinematic",
    disturbance: str = "d1",
    overrides: list[str] | None = None,
    plot: bool = True,
    video: bool = False,
    args_text: str = "",
) -> dict[str, Any]:
    """Table 4: the dynamic world, one row per prediction of the first seed's run."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = row_config(
        scenario,
        list(overrides or []),
        plant=plant,
        planner="rfnn",
        tracker="nmpc",
        disturbance=disturbance,
        learning=True,
    )
    summary, eps = run_set(cfg, seeds, out / "ours", video)
    per_seed = {s: prediction_rows(cfg, ep) for s, ep in zip(seeds, eps, strict=True)}
    rows = per_seed[seeds[0]]
    paper_rows = [
        {
            "i": i + 1,
            "planner": "rfnn",
            "ended_by": "-",
            **values,
        }
        for i, values in enumerate(paper.rows("table4").values())
    ]
    run = summary["runs"][0]
    md = header("table4", cfg, seeds, args_text)
    md += [
        f"Dynamic world (moving obstacles and target), RFNN + tube NMPC + learning, "
        f"disturbance {cfg.disturbance.model}. Rows: the predictions of seed {seeds[0]} "
        f"(outcome {run['outcome']}, {run['plans']} plans, distance "
        f"{run['path_length_m']:.2f} m, terminal error {run['terminal_error_m']:.3f} m). "
        f"Actual steps in plan steps (x {cfg.loop.control_period}/{cfg.planner.dt}).",
        "",
        "## mjnav",
        "",
        markdown_table(rows, T4_COLUMNS),
        "",
        "## paper (Table 4)",
        "",
        markdown_table(paper_rows, T4_COLUMNS),
        "",
    ]
    agg = summary["aggregate"]
    md += [
        f"Over {len(seeds)} seed(s): success {agg.get('success_rate', 0):.2f} (with every plan "
        f"by the configured planner: {agg.get('success_rate_own_planner', 0):.2f}; plans by "
        f"the fallback per run {cell(agg.get('fallback_plans_mean'), '{:.1f}')}), plans per run "
        f"{cell(agg.get('plans_mean'), '{:.1f}')} (paper: 6), distance "
        f"{cell(agg.get('path_length_m_mean'), '{:.2f}')} m, terminal error "
        f"{cell(agg.get('terminal_error_m_mean'), '{:.3f}')} m.",
        "",
    ]
    figs = plot_table4(cfg, eps[0], out) if plot else []
    result = {
        "name": "table4",
        "seeds": seeds,
        "rows": rows,
        "paper_rows": paper_rows,
        "per_seed": {str(k): v for k, v in per_seed.items()},
        "config": config_to_dict(cfg),
        "runs": summary["runs"],
        "aggregate": agg,
    }
    return finish(out, "table4", md, figs, result)


def plot_table4(cfg: Config, ep: Episode, out: Path) -> list[Path]:
    plt = pyplot()
    figs = []
    # Fig. 14: a snapshot at each (re)plan: the world then, the plan, the path so far
    shown = list(range(len(ep.plans)))
    if len(shown) > MAX_SNAPSHOTS:  # many replans (e.g. lidar): an even selection of them
        shown = sorted(set(np.linspace(0, len(shown) - 1, MAX_SNAPSHOTS).round().astype(int)))
    n = max(1, len(shown))
    cols = min(3, n)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), dpi=90, squeeze=False)
    path = driven_path(cfg, ep)
    times = np.concatenate([[0.0], np.array(ep.times)])
    for k, ax in enumerate(axes.ravel()):
        if k >= len(shown):
            ax.axis("off")
            continue
        i = shown[k]
        plan = ep.plans[i]
        t0 = float(plan.times[0])
        draw_world(ax, cfg, t0)
        upto = path[times <= t0 + 1e-9]
        ax.plot(*upto.T, "-", color="tab:blue", lw=1.2)
        ax.plot(plan.states[:, 0], plan.states[:, 1], "--", color="tab:red", lw=1)
        ax.set_title(f"({chr(97 + k)}) prediction {i + 1} at t = {t0:.1f} s", fontsize=8)
    fig.suptitle(
        "Fig. 14: world, plan (red dashed) and path so far (blue) at each plan", fontsize=9
    )
    figs.append(out / "fig14-snapshots.png")
    save_figure(fig, figs[-1])
    # Figs. 15-16: Delta over time and the RFNN weights
    figs.append(plot_planner(cfg, ep, out / "fig15-16-delta-weights.png"))
    # Fig. 17: distance to the target, velocities
    world = World(cfg.world)
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 7.5), dpi=100, sharex=True)
    if ep.poses:
        t, p, vel = np.array(ep.times), np.array(ep.poses), np.array(ep.velocities)
        d = [np.hypot(*(q[:2] - world.target_position(s))) for q, s in zip(p, t, strict=True)]
        axes[0].plot(t, d, color="tab:blue")
        axes[1].plot(t, vel[:, 0], color="tab:blue")
        axes[2].plot(t, vel[:, 1], color="tab:blue")
    for plan in ep.plans:
        for ax in axes:
            ax.axvline(plan.times[0], color="0.6", ls=":", lw=0.7)
    axes[0].set_ylabel("|p - target| [m]")
    axes[1].set_ylabel("v [m/s]")
    axes[2].set_ylabel("omega [rad/s]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle("Fig. 17: position error to the moving target and velocities (dotted: plans)",
                 fontsize=9)  # fmt: skip
    figs.append(out / "fig17-error-velocities.png")
    save_figure(fig, figs[-1])
    return figs
