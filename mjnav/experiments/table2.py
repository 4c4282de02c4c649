"""``mjnav experiment table2``: the paper's Table 2 and Figs. 7-12, the static world under d1
and d2 with learning and d2 without, mjnav's rows beside the paper's (definitions:
`mjnav.experiments.common`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjnav.config import Config
from mjnav.experiments import paper
from mjnav.experiments.common import (
    bias_per_step,
    cell,
    draw_world,
    driven_path,
    finish,
    header,
    markdown_table,
    ratio,
    row_config,
    run_sets,
)
from mjnav.loop import Episode
from mjnav.study.plotting import plot_tracking, pyplot, save_figure

DEFAULT_SEEDS = 20  # the paper's 20 trajectories

T2_COLUMNS = (
    ("row", "trajectories", "{}"),
    ("source", "source", "{}"),
    ("runs", "runs", "{}"),
    ("success_rate", "success", "{:.2f}"),
    ("success_rate_own_planner", "success, own planner", "{:.2f}"),
    ("fallback_plans", "fallback plans", "{:.1f}"),
    ("prediction_cost_s", "prediction cost [s]", "{:.3f}"),
    ("plan_steps", "plan steps", "{:.1f}"),
    ("steps", "control steps", "{:.1f}"),
    ("path_length_m", "average distance [m]", "{:.3f}"),
    ("terminal_error_m", "terminal error [m]", "{:.3f}"),
    ("predicted_terminal_error_m", "plan's terminal error [m]", "{:.3f}"),
    ("bias_m", "bias [m]", "{:.3f}"),
    ("bias_max_m", "max bias [m]", "{:.3f}"),
    ("tube_exits", "tube exits", "{:.1f}"),
)
T2_KEYS = (
    "prediction_cost_s",
    "plan_steps",
    "steps",
    "path_length_m",
    "terminal_error_m",
    "predicted_terminal_error_m",
    "bias_m",
    "bias_max_m",
    "tube_exits",
)


def run_table2(
    seeds: list[int],
    out: Path,
    *,
    scenario: str = "paper-static",
    plant: str = "kinematic",
    overrides: list[str] | None = None,
    plot: bool = True,
    video: bool = False,
    args_text: str = "",
) -> dict[str, Any]:
    """Table 2: the static world under d1 and d2 with learning, and d2 without learning."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = list(overrides or [])
    sets = {
        "d1": dict(disturbance="d1", learning=True),
        "d2": dict(disturbance="d2", learning=True),
        "d2_no_learning": dict(disturbance="d2", learning=False),
    }
    labels = {"d1": "disturbance 1", "d2": "disturbance 2", "d2_no_learning": "d2, no learning"}
    cfgs = {
        k: row_config(scenario, base, plant=plant, planner="rfnn", tracker="nmpc", **v)
        for k, v in sets.items()
    }
    rows, mine, result_sets, eps = run_sets(
        cfgs,
        labels,
        T2_KEYS,
        paper.rows("table2"),
        lambda p: {
            "runs": 20,
            "prediction_cost_s": p["prediction_cost_s"],
            "plan_steps": p["plan_steps"],
            "path_length_m": p["distance_m"],
            "terminal_error_m": p["terminal_error_m"],
            "bias_m": p["bias_m"],
        },
        seeds,
        out,
        video,
    )
    d1, d2, nl = (mine[k] for k in sets)
    notes = table2_notes(d1, d2, nl)
    md = header("table2", cfgs["d1"], seeds, args_text)
    md += [
        "Static world, RFNN + tube NMPC; learning = the iterative learner of eqs. 26-33.",
        "Bias = tracking error: mean over control steps of |actual - planned position at the "
        "same time|; max bias: its largest step value. Plan steps at planner.dt = "
        f"{cfgs['d1'].planner.dt} s, control steps at {cfgs['d1'].loop.control_period} s.",
        "",
        markdown_table(rows, T2_COLUMNS),
        "",
        *[f"- {n}" for n in notes],
        "",
    ]
    figs = plot_table2(cfgs, eps, seeds, out) if plot else []
    result = {"name": "table2", "seeds": seeds, "rows": rows, "notes": notes, "sets": result_sets}
    return finish(out, "table2", md, figs, result)


def table2_notes(d1: dict, d2: dict, nl: dict) -> list[str]:
    notes = []
    for key, what in (("terminal_error_m", "terminal error"), ("bias_m", "bias")):
        r = ratio(d2.get(key), d1.get(key))
        if r is not None:
            ok = "within" if abs(r - 1) <= 0.25 else "NOT within"
            notes.append(
                f"d2 with learning vs d1, {what}: {d2[key]:.3f} / {d1[key]:.3f} m = {r:.2f} "
                f"({ok} 25%)"
            )
        r2 = ratio(nl.get(key), d2.get(key))
        if r2 is not None:
            notes.append(
                f"d2 without learning vs with, {what}: {nl[key]:.3f} / {d2[key]:.3f} m = {r2:.2f}"
            )
    if nl.get("tube_exits") is not None and d2.get("tube_exits") is not None:
        notes.append(
            f"steps outside the tube (eq. 24) per run: d2 without learning {nl['tube_exits']:.1f}"
            f", with {d2['tube_exits']:.1f}, d1 {cell(d1.get('tube_exits'), '{:.1f}')}"
        )
    te_nl, te_d2 = nl.get("terminal_error_m"), d2.get("terminal_error_m")
    if te_nl is not None and te_d2 is not None and te_nl < te_d2:
        notes.append(
            "terminal error is set where the plan ends (the loop brakes at the plan's end, "
            "Algorithm 1; the plan's own terminal error is "
            f"{cell(d2.get('predicted_terminal_error_m'), '{:.3f}')} m): without learning the "
            "robot runs ahead of its plan under d2's forward bias and stops nearer the target "
            f"({te_nl:.3f} vs {te_d2:.3f} m), i.e. it does not track the plan; the bias and tube "
            "columns show that."
        )
    return notes


def plot_table2(
    cfgs: dict[str, Config], eps: dict[str, list[Episode]], seeds: list[int], out: Path
) -> list[Path]:
    plt = pyplot()
    colors = {"d1": "tab:blue", "d2": "tab:cyan", "d2_no_learning": "tab:pink"}
    figs = []
    # Figs. 7 and 10: the bundles of trajectories
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.4), dpi=100)
    for ax, keys in zip(axes, (("d1",), ("d2", "d2_no_learning")), strict=True):
        draw_world(ax, cfgs[keys[0]])
        for k in keys:
            for j, ep in enumerate(eps[k]):
                p = driven_path(cfgs[k], ep)
                ax.plot(*p.T, "-", color=colors[k], lw=0.8, alpha=0.7, label=k if j == 0 else None)
            if eps[k] and eps[k][0].plans:
                z = eps[k][0].plans[0].states
                ax.plot(z[:, 0], z[:, 1], "--", color="tab:red", lw=1, label=None)
        ax.legend(loc="upper left", fontsize=8)
        ax.set_title(
            f"Figs. 7/10: {', '.join(keys)} ({len(seeds)} seeds; dashed: a plan)", fontsize=9
        )
    figs.append(out / "fig7-10-trajectories.png")
    save_figure(fig, figs[-1])
    # Figs. 8a and 11: error band, disturbance estimate, J_min (the NMPC's tracking figure)
    for k in eps:
        figs.append(
            plot_tracking(cfgs[k], eps[k], out / f"fig8-11-tracking-{k}.png", f"table2 {k}", seeds)
        )
    # Figs. 8b-c: velocities; Fig. 9: computation cost per step with its mean
    fig, axes = plt.subplots(3, 1, figsize=(7.5, 8), dpi=100, sharex=True)
    for k in ("d1", "d2"):
        for j, ep in enumerate(eps[k]):
            if not ep.poses:
                continue
            t, vel = np.array(ep.times), np.array(ep.velocities)
            lab = k if j == 0 else None
            axes[0].plot(t, vel[:, 0], color=colors[k], lw=0.5, alpha=0.6, label=lab)
            axes[1].plot(t, vel[:, 1], color=colors[k], lw=0.5, alpha=0.6, label=lab)
            axes[2].plot(t, ep.control_ms, color=colors[k], lw=0.5, alpha=0.5, label=lab)
        ms = [m for ep in eps[k] for m in ep.control_ms]
        if ms:
            axes[2].axhline(np.mean(ms), color="tab:red" if k == "d1" else "darkred", lw=1.2,
                            label=f"mean {k} {np.mean(ms):.2f} ms")  # fmt: skip
    axes[0].set_ylabel("v [m/s]")
    axes[1].set_ylabel("omega [rad/s]")
    axes[2].set_ylabel("control cost [ms]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
    fig.suptitle(
        "Figs. 8b-c and 9: applied velocities and control computation per step", fontsize=9
    )
    figs.append(out / "fig8-9-velocities-cost.png")
    save_figure(fig, figs[-1])
    # Fig. 12: largest bias at each step over the seeds
    fig, ax = plt.subplots(figsize=(7.5, 3.8), dpi=100)
    for k in eps:
        b = [bias_per_step(ep) for ep in eps[k] if ep.poses]
        if not b:
            continue
        n = max(len(x) for x in b)
        stack = np.full((len(b), n), np.nan)
        for i, x in enumerate(b):
            stack[i, : len(x)] = x
        ax.plot(np.arange(n), np.nanmax(stack, axis=0), color=colors[k], lw=1, label=k)
    ax.set_xlabel("control step")
    ax.set_ylabel("largest bias [m]")
    ax.set_title("Fig. 12: largest |actual - planned| at each step over the seeds", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figs.append(out / "fig12-largest-bias.png")
    save_figure(fig, figs[-1])
    return figs
