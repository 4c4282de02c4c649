"""``mjnav experiment table3``: the paper's Table 3 and Fig. 13, OPTI & PID, A* & PID under d1
and d2, and ours, mjnav's rows beside the paper's (definitions: `mjnav.experiments.common`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mjnav.config import Config
from mjnav.disturbance import PRESETS
from mjnav.experiments import paper
from mjnav.experiments.common import (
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
from mjnav.study.plotting import pyplot, save_figure

DEFAULT_SEEDS = 20

T3_COLUMNS = (
    ("row", "method", "{}"),
    ("source", "source", "{}"),
    ("runs", "runs", "{}"),
    ("success_rate", "success", "{:.2f}"),
    ("success_rate_own_planner", "success, own planner", "{:.2f}"),
    ("fallback_plans", "fallback plans", "{:.1f}"),
    ("path_length_m", "distance [m]", "{:.3f}"),
    ("steps", "control steps", "{:.1f}"),
    ("plan_steps", "plan steps", "{:.1f}"),
    ("plan_time_s_total", "computation cost [s]", "{:.4f}"),
    ("terminal_error_m", "terminal error [m]", "{:.3f}"),
    ("tracking_error_m", "tracking error [m]", "{:.3f}"),
    ("min_clearance_m", "min clearance [m]", "{:.3f}"),
    ("fallbacks", "fallbacks", "{:.1f}"),
)
T3_KEYS = (
    "path_length_m",
    "steps",
    "plan_steps",
    "plan_time_s_total",
    "terminal_error_m",
    "tracking_error_m",
    "min_clearance_m",
    "fallbacks",
    "nlp_time_s_total",
)
T3_SETS = {  # key: (label, kinds)
    "opti_pid_d1": ("OPTI & PID (d1)", dict(planner="opti", tracker="pid", disturbance="d1")),
    "astar_pid_d1": ("A* & PID 1 (d1)", dict(planner="astar", tracker="pid", disturbance="d1")),
    "astar_pid_d2": ("A* & PID 2 (d2)", dict(planner="astar", tracker="pid", disturbance="d2")),
    "astar_ponly_d2": (
        "diagnostic: A* & P-only PID (d2, ki = 0)",
        dict(
            planner="astar",
            tracker="pid",
            disturbance="d2",
            set=("tracker.pid.ki_dist=0.0", "tracker.pid.ki_heading=0.0"),
        ),
    ),
    "ours_d1": (
        "ours: RFNN & NMPC + learning (d1)",
        dict(planner="rfnn", tracker="nmpc", disturbance="d1", learning=True),
    ),
    "ours_d2": (
        "ours: RFNN & NMPC + learning (d2)",
        dict(planner="rfnn", tracker="nmpc", disturbance="d2", learning=True),
    ),
}


def run_table3(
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
    """Table 3: OPTI & PID, A* & PID under d1 and d2, ours (d1; d2 beside it, see notes)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = list(overrides or [])
    cfgs = {
        k: row_config(scenario, base, plant=plant, **kinds) for k, (_, kinds) in T3_SETS.items()
    }
    rows, mine, result_sets, eps = run_sets(
        cfgs,
        {k: label for k, (label, _) in T3_SETS.items()},
        T3_KEYS,
        paper.rows("table3"),
        lambda p: {
            "path_length_m": p["distance_m"],
            "plan_steps": p["steps"],
            "plan_time_s_total": p["cost_s"],
            "terminal_error_m": p["terminal_error_m"],
            "tracking_error_m": p["tracking_error_m"],
        },
        seeds,
        out,
        video,
    )
    notes = table3_notes(mine, cfgs["astar_pid_d2"])
    md = header("table3", cfgs["ours_d1"], seeds, args_text)
    md += [
        "Static world. Computation cost = total planning wall time of a run (OPTI: A* warm "
        "start + NLP). Tracking error: mean |actual - planned position at the same time|. "
        "The paper's 'Step' is given under plan steps (as in its Table 2). The paper does "
        "not say which disturbance its 'ours' row ran under; we give d1 (beside the paper) and d2.",
        "",
        markdown_table(rows, T3_COLUMNS),
        "",
        *[f"- {n}" for n in notes],
        "",
    ]
    figs = [plot_table3(cfgs, eps, out / "fig13-paths.png")] if plot else []
    result = {"name": "table3", "seeds": seeds, "rows": rows, "notes": notes, "sets": result_sets}
    return finish(out, "table3", md, figs, result)


def table3_notes(m: dict[str, dict], pid_cfg: Config) -> list[str]:
    ours, opti, a1, a2 = m["ours_d1"], m["opti_pid_d1"], m["astar_pid_d1"], m["astar_pid_d2"]
    notes = []
    r = ratio(ours["path_length_m"], opti["path_length_m"])
    if r is not None:
        notes.append(
            f"distance ours / OPTI = {ours['path_length_m']:.3f} / {opti['path_length_m']:.3f} m"
            f" = {r:.3f} ({'within' if abs(r - 1) <= 0.03 else 'NOT within'} 3%); ours vs A*: "
            f"{ours['path_length_m']:.3f} vs {a1['path_length_m']:.3f} m "
            f"({'no longer' if ours['path_length_m'] <= a1['path_length_m'] else 'LONGER'})"
        )
    if ours.get("tracking_error_m") is not None:
        te = ours["tracking_error_m"]
        notes.append(f"ours tracking error {te:.3f} m ({'<=' if te <= 0.040 else '>'} 0.040 m)")
    r = ratio(opti["plan_time_s_total"], ours["plan_time_s_total"])
    if r is not None:
        notes.append(
            f"planning cost OPTI / ours = {opti['plan_time_s_total']:.4f} / "
            f"{ours['plan_time_s_total']:.4f} s = {r:.1f}x ({'>=' if r >= 50 else '<'} 50x; "
            f"OPTI here is CasADi+ipopt with expand=True warm-started from A*, not Matlab OPTI;"
            f" its NLP alone {cell(opti.get('nlp_time_s_total'), '{:.4f}')} s)"
        )
    seen = (
        "A* & PID under d2 vs d1: success "
        f"{a2['success_rate']:.2f} vs {a1['success_rate']:.2f}, terminal error "
        f"{cell(a2['terminal_error_m'], '{:.3f}')} vs {cell(a1['terminal_error_m'], '{:.3f}')} m,"
        f" tracking error {cell(a2['tracking_error_m'], '{:.3f}')} vs "
        f"{cell(a1['tracking_error_m'], '{:.3f}')} m (paper: 3.889 vs 0.402 m terminal, "
        "0.231 vs 0.059 m tracking)."
    )
    te1, te2 = a1.get("tracking_error_m"), a2.get("tracking_error_m")
    degraded = a2["success_rate"] < a1["success_rate"] or (
        te1 is not None and te2 is not None and te2 > 2 * te1
    )
    if degraded:
        notes.append(seen + " d2 degrades A* & PID, as in the paper.")
    else:
        pid = pid_cfg.tracker.pid
        (bv, bw), _ = PRESETS["d2"]
        notes.append(
            seen + " The paper's degradation does not appear here: d2's constant bias "
            f"({bv} m/s on v, {bw} rad/s on omega) meets our PID's heading loop "
            f"(kp_heading {pid.kp_heading} 1/s: a steady heading error of {bw}/"
            f"{pid.kp_heading} = {bw / pid.kp_heading:.3f} rad) and its along-track loop "
            f"(kp {pid.kp_dist} 1/s, ki {pid.ki_dist} 1/s^2, which removes the {bv} m/s bias"
            "); the paper's ref. [35] PID is not specified, so which of these it lacked is unknown."
        )
    po = m.get("astar_ponly_d2")
    if po is not None:
        notes.append(
            "diagnostic, the same A* & PID under d2 without integral action (ki = 0): success "
            f"{po['success_rate']:.2f}, terminal error {cell(po['terminal_error_m'], '{:.3f}')}"
            f" m, tracking error {cell(po['tracking_error_m'], '{:.3f}')} m"
        )
    return notes


def plot_table3(cfgs: dict[str, Config], eps: dict[str, list[Episode]], path: Path) -> Path:
    plt = pyplot()
    style = {
        "opti_pid_d1": ("tab:purple", "o"),
        "astar_pid_d1": ("tab:red", "s"),
        "astar_pid_d2": ("tab:red", "^"),
        "astar_ponly_d2": ("tab:olive", "v"),
        "ours_d1": ("tab:blue", None),
        "ours_d2": ("tab:cyan", None),
    }
    fig, ax = plt.subplots(figsize=(6.8, 6.8), dpi=110)
    first = next(iter(cfgs.values()))
    draw_world(ax, first)
    for k, runs in eps.items():
        color, marker = style[k]
        for j, ep in enumerate(runs):
            p = driven_path(cfgs[k], ep)
            ax.plot(*p.T, "-", color=color, lw=1.1 if j == 0 else 0.5, alpha=0.8 if j == 0 else 0.4,
                    marker=marker, markevery=15, ms=4,
                    label=T3_SETS[k][0] if j == 0 else None)  # fmt: skip
            if ep.outcome == "collided":
                ax.plot(*p[-1], "x", color=color, ms=9, mew=2)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Fig. 13: every method's paths (first seed bold; x: collision)", fontsize=9)
    save_figure(fig, path)
    return path
