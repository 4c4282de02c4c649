"""``mjnav experiment table2 | table3 | table4 | all``: the paper's Tables 2-4 and their
figures, mjnav's numbers beside the paper's (method notes, last section; paper Table 4).

Each writes under ``--out`` (default ``runs/<name>-<date>-<time>``):
  <name>.md     the table: mjnav's rows with the paper's beside them, notes, configuration
                and versions
  <name>.json   the same numbers, every run's metrics, the configuration
  *.png         the figures (below)
  <set>/seed-<S>/   the usual run records (`mjnav.batch.run_seeds`), one set per table row

Definitions (ours where the paper gives none):
- prediction cost [s]: wall time of the run's first plan (the one plan of the static world);
  computation cost [s] (Table 3): the run's total planning wall time. OPTI's includes its A*
  warm start.
- plan steps: steps of the first plan at ``planner.dt``; control steps: steps of the control
  loop at ``loop.control_period`` (the robot's actual steps).
- distance: the driven path length; terminal error: |final position - target|.
- tracking error = bias: the mean over control steps of |actual position - planned position
  at the same time| (against the plan active then). The largest bias per step (Fig. 12) is
  the maximum of that distance over the seeds at each step.
- Table 4, per prediction i: cost = its wall time; predicted steps = its steps; actual steps
  = control steps driven under it, in plan steps (``x control_period / planner.dt``);
  predicted distance / terminal error = the plan's length and |plan end - target as sensed
  at planning time|; actual distance = path driven under it; actual terminal error =
  |position - target| when it was replaced (or the run ended).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mjnav.batch import run_seeds, summary_header
from mjnav.build import check_available
from mjnav.config import Config, config_to_dict, load_config
from mjnav.errors import UserError
from mjnav.loop import Episode
from mjnav.plotting import draw_shape, pyplot, save_figure
from mjnav.record import write_json
from mjnav.world import World

NAMES = ("table2", "table3", "table4")
MAX_SNAPSHOTS = 12  # panels of Fig. 14
DEFAULT_SEEDS = {"table2": 20, "table3": 20, "table4": 5}  # table2: the paper's 20 trajectories

# The paper's values (../shared/design/method-notes.md, last section; Table 4 from the paper).
PAPER_TABLE2 = {
    "d1": {"prediction_cost_s": 4.13, "plan_steps": 63, "distance_m": 9.82,
           "terminal_error_m": 0.36, "bias_m": 0.061},
    "d2": {"prediction_cost_s": 4.13, "plan_steps": 63, "distance_m": 9.86,
           "terminal_error_m": 0.35, "bias_m": 0.067},
}  # fmt: skip
PAPER_TABLE3 = {
    "opti_pid_d1": {"distance_m": 10.132, "steps": 60, "cost_s": 37.891,
                    "terminal_error_m": 0.289, "tracking_error_m": 0.048},
    "astar_pid_d1": {"distance_m": 10.389, "steps": 62, "cost_s": 0.512,
                     "terminal_error_m": 0.402, "tracking_error_m": 0.059},
    "astar_pid_d2": {"distance_m": 6.209, "steps": 37, "cost_s": 0.512,
                     "terminal_error_m": 3.889, "tracking_error_m": 0.231},
    "ours_d1": {"distance_m": 10.090, "steps": 62, "cost_s": 3.142,
                "terminal_error_m": 0.251, "tracking_error_m": 0.040},
}  # fmt: skip
PAPER_TABLE4 = {  # paper Table 4, trajectories 1-6
    "cost_s": (4.13, 1.47, 1.25, 0.38, 0.02, 0.003),
    "predicted_steps": (63, 49, 42, 51, 29, 27),
    "actual_steps": (9, 8, 37, 42, 29, 27),
    "predicted_distance_m": (9.72, 5.11, 4.93, 2.08, 2.06, 1.54),
    "actual_distance_m": (2.16, 1.87, 5.27, 2.37, 2.30, 1.59),
    "predicted_terminal_error_m": (0.36, 0.41, 0.38, 0.41, 0.42, 0.37),
    "actual_terminal_error_m": (7.45, 5.40, 1.87, 2.55, 1.92, 0.37),
}


# --------------------------------------------------------------------------- running


def _config(scenario: str, base: list[str], **kinds: Any) -> Config:
    fixed = list(kinds.pop("set", ()))  # a table row's own overrides, before the user's
    keys = {
        "plant": "plant.kind",
        "planner": "planner.kind",
        "tracker": "tracker.kind",
        "disturbance": "disturbance.model",
        "learning": "tracker.learning.enabled",
    }
    extra = [
        f"{keys[k]}={str(v).lower()}" if isinstance(v, bool) else f'{keys[k]}="{v}"'
        for k, v in kinds.items()
    ]
    cfg = load_config(scenario, [*extra, *fixed, *base])  # the user's --set wins
    check_available(cfg)
    return cfg


def _run_set(
    cfg: Config, seeds: list[int], out: Path, video: bool
) -> tuple[dict[str, Any], list[Episode]]:
    """`run_seeds` with the in-memory episodes kept; adds the experiments' per-run keys."""
    episodes: list[Episode] = []
    summary = run_seeds(
        cfg,
        seeds,
        out,
        plot=False,
        video=video,
        on_episode=lambda _seed, ep: episodes.append(ep),
    )
    for run, ep in zip(summary["runs"], episodes, strict=True):
        run.update(extra_metrics(cfg, ep))
    write_json(out / "summary.json", summary)
    return summary, episodes


def extra_metrics(cfg: Config, ep: Episode) -> dict[str, Any]:
    first = ep.plans[0] if ep.plans else None
    bias = bias_per_step(ep)
    return {
        "prediction_cost_s": first.wall_time_s if first else None,
        "plan_steps": first.steps if first else None,
        "predicted_distance_m": first.info.get("predicted_distance_m") if first else None,
        "predicted_terminal_error_m": (
            first.info.get("predicted_terminal_error_m") if first else None
        ),
        "bias_m": float(bias.mean()) if len(bias) else None,
        "bias_max_m": float(bias.max()) if len(bias) else None,
        "fallbacks": sum(e["event"] == "fallback" for e in ep.events),
        "nlp_time_s_total": sum(float(p.info.get("nlp_time_s", 0.0)) for p in ep.plans),
        "plan_failures": sum(e["event"] == "plan_failure" for e in ep.events),
    }


def bias_per_step(ep: Episode) -> np.ndarray:
    """[m] |actual - planned position at the same time| per control step."""
    if not ep.poses:
        return np.zeros(0)
    p, r = np.array(ep.poses), np.array(ep.references)
    return np.hypot(p[:, 0] - r[:, 0], p[:, 1] - r[:, 1])


def _mean(runs: list[dict[str, Any]], key: str) -> float | None:
    vals = [r[key] for r in runs if r.get(key) is not None and np.isfinite(r[key])]
    return float(np.mean(vals)) if vals else None


def _row(label: str, runs: list[dict[str, Any]], keys: tuple[str, ...]) -> dict[str, Any]:
    row: dict[str, Any] = {"row": label, "runs": len(runs)}
    row["success_rate"] = float(np.mean([r["success"] for r in runs])) if runs else None
    for k in keys:
        row[k] = _mean(runs, k)
    return row


# --------------------------------------------------------------------------- tables


def _cell(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "-"
    return spec.format(v)


def markdown_table(rows: list[dict[str, Any]], columns: tuple[tuple[str, str, str], ...]) -> str:
    lines = ["| " + " | ".join(h for _, h, _ in columns) + " |"]
    lines.append("|" + "|".join(" --- " for _ in columns) + "|")
    for row in rows:
        lines.append("| " + " | ".join(_cell(row.get(k), s) for k, _, s in columns) + " |")
    return "\n".join(lines)


def _header(name: str, cfg: Config, seeds: list[int], args_text: str) -> list[str]:
    import casadi

    import mjnav

    h = summary_header(cfg)
    return [
        f"# {name}: mjnav beside the paper (Zhu et al. 2018)",
        "",
        f"- command: `mjnav experiment {name} {args_text}`".rstrip(),
        f"- scenario {h['scenario']}, plant **{h['plant']}**, sensing **{h['sensing']}**, "
        f"seeds {seeds[0]}..{seeds[-1]} ({len(seeds)})",
        f"- mjnav {mjnav.__version__}, casadi {casadi.__version__}, numpy {np.__version__}, "
        f"Python {sys.version.split()[0]}",
        "- paper values: ../shared/design/method-notes.md (last section) and the paper's "
        "Table 4; the paper's runs were Matlab on a 2.3 GHz i5, ours on this machine",
        "",
    ]


def _run_sets(
    cfgs: dict[str, Config],
    labels: dict[str, str],
    keys: tuple[str, ...],
    paper: dict[str, dict],
    paper_row: Callable[[dict], dict[str, Any]],
    seeds: list[int],
    out: Path,
    video: bool,
) -> tuple[list[dict], dict[str, dict], dict[str, dict], dict[str, list[Episode]]]:
    """Each set's runs under ``out/<key>``: its row (source mjnav), the paper's row beside it
    where the paper has one (``paper_row`` maps the paper's values to our columns), and what
    the JSON keeps. Returns (rows, our row per key, sets for the JSON, episodes per key)."""
    rows, mine, result_sets, eps = [], {}, {}, {}
    for key, cfg in cfgs.items():
        summary, eps[key] = _run_set(cfg, seeds, out / key, video)
        row = {**_row(labels[key], summary["runs"], keys), "source": "mjnav"}
        rows.append(row)
        mine[key] = row
        if key in paper:
            rows.append({"row": labels[key], "source": "paper", **paper_row(paper[key])})
        result_sets[key] = {"config": config_to_dict(cfg), "runs": summary["runs"], "row": row}
    return rows, mine, result_sets, eps


def _finish(out: Path, name: str, md: list[str], figs: list[Path], result: dict) -> dict:
    """Write ``<name>.md`` (with the figures' names) and ``<name>.json``; returns ``result``."""
    if figs:
        md = [*md, "Figures: " + ", ".join(f"`{f.name}`" for f in figs), ""]
    (out / f"{name}.md").write_text("\n".join(md))
    write_json(out / f"{name}.json", result)
    return result


T2_COLUMNS = (
    ("row", "trajectories", "{}"),
    ("source", "source", "{}"),
    ("runs", "runs", "{}"),
    ("success_rate", "success", "{:.2f}"),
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
        k: _config(scenario, base, plant=plant, planner="rfnn", tracker="nmpc", **v)
        for k, v in sets.items()
    }
    rows, mine, result_sets, eps = _run_sets(
        cfgs,
        labels,
        T2_KEYS,
        PAPER_TABLE2,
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
    notes = _table2_notes(d1, d2, nl)
    md = _header("table2", cfgs["d1"], seeds, args_text)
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
    return _finish(out, "table2", md, figs, result)


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b == 0 else a / b


def _table2_notes(d1: dict, d2: dict, nl: dict) -> list[str]:
    notes = []
    for key, what in (("terminal_error_m", "terminal error"), ("bias_m", "bias")):
        r = _ratio(d2.get(key), d1.get(key))
        if r is not None:
            ok = "within" if abs(r - 1) <= 0.25 else "NOT within"
            notes.append(
                f"d2 with learning vs d1, {what}: {d2[key]:.3f} / {d1[key]:.3f} m = {r:.2f} "
                f"({ok} 25%)"
            )
        r2 = _ratio(nl.get(key), d2.get(key))
        if r2 is not None:
            notes.append(
                f"d2 without learning vs with, {what}: {nl[key]:.3f} / {d2[key]:.3f} m = {r2:.2f}"
            )
    if nl.get("tube_exits") is not None and d2.get("tube_exits") is not None:
        notes.append(
            f"steps outside the tube (eq. 24) per run: d2 without learning {nl['tube_exits']:.1f}"
            f", with {d2['tube_exits']:.1f}, d1 {_cell(d1.get('tube_exits'), '{:.1f}')}"
        )
    te_nl, te_d2 = nl.get("terminal_error_m"), d2.get("terminal_error_m")
    if te_nl is not None and te_d2 is not None and te_nl < te_d2:
        notes.append(
            "terminal error is set where the plan ends (the loop brakes at the plan's end, "
            "Algorithm 1; the plan's own terminal error is "
            f"{_cell(d2.get('predicted_terminal_error_m'), '{:.3f}')} m): without learning the "
            "robot runs ahead of its plan under d2's forward bias and stops nearer the target "
            f"({te_nl:.3f} vs {te_d2:.3f} m), i.e. it does not track the plan; the bias and tube "
            "columns show that."
        )
    return notes


T3_COLUMNS = (
    ("row", "method", "{}"),
    ("source", "source", "{}"),
    ("runs", "runs", "{}"),
    ("success_rate", "success", "{:.2f}"),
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
    cfgs = {k: _config(scenario, base, plant=plant, **kinds) for k, (_, kinds) in T3_SETS.items()}
    rows, mine, result_sets, eps = _run_sets(
        cfgs,
        {k: label for k, (label, _) in T3_SETS.items()},
        T3_KEYS,
        PAPER_TABLE3,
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
    notes = _table3_notes(mine, cfgs["astar_pid_d2"])
    md = _header("table3", cfgs["ours_d1"], seeds, args_text)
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
    return _finish(out, "table3", md, figs, result)


def _table3_notes(m: dict[str, dict], pid_cfg: Config) -> list[str]:
    ours, opti, a1, a2 = m["ours_d1"], m["opti_pid_d1"], m["astar_pid_d1"], m["astar_pid_d2"]
    notes = []
    r = _ratio(ours["path_length_m"], opti["path_length_m"])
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
    r = _ratio(opti["plan_time_s_total"], ours["plan_time_s_total"])
    if r is not None:
        notes.append(
            f"planning cost OPTI / ours = {opti['plan_time_s_total']:.4f} / "
            f"{ours['plan_time_s_total']:.4f} s = {r:.1f}x ({'>=' if r >= 50 else '<'} 50x; "
            f"OPTI here is CasADi+ipopt with expand=True warm-started from A*, not Matlab OPTI;"
            f" its NLP alone {_cell(opti.get('nlp_time_s_total'), '{:.4f}')} s)"
        )
    seen = (
        "A* & PID under d2 vs d1: success "
        f"{a2['success_rate']:.2f} vs {a1['success_rate']:.2f}, terminal error "
        f"{_cell(a2['terminal_error_m'], '{:.3f}')} vs {_cell(a1['terminal_error_m'], '{:.3f}')} m,"
        f" tracking error {_cell(a2['tracking_error_m'], '{:.3f}')} vs "
        f"{_cell(a1['tracking_error_m'], '{:.3f}')} m (paper: 3.889 vs 0.402 m terminal, "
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
        from mjnav.disturbance import PRESETS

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
            f"{po['success_rate']:.2f}, terminal error {_cell(po['terminal_error_m'], '{:.3f}')}"
            f" m, tracking error {_cell(po['tracking_error_m'], '{:.3f}')} m"
        )
    return notes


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
    cfg = _config(
        scenario,
        list(overrides or []),
        plant=plant,
        planner="rfnn",
        tracker="nmpc",
        disturbance=disturbance,
        learning=True,
    )
    summary, eps = _run_set(cfg, seeds, out / "ours", video)
    per_seed = {s: prediction_rows(cfg, ep) for s, ep in zip(seeds, eps, strict=True)}
    rows = per_seed[seeds[0]]
    paper_rows = [
        {
            "i": i + 1,
            "planner": "rfnn",
            "ended_by": "-",
            **{k: v[i] for k, v in PAPER_TABLE4.items()},
        }
        for i in range(len(PAPER_TABLE4["cost_s"]))
    ]
    run = summary["runs"][0]
    md = _header("table4", cfg, seeds, args_text)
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
        f"Over {len(seeds)} seed(s): success {agg.get('success_rate', 0):.2f}, plans per run "
        f"{_cell(agg.get('plans_mean'), '{:.1f}')} (paper: 6), distance "
        f"{_cell(agg.get('path_length_m_mean'), '{:.2f}')} m, terminal error "
        f"{_cell(agg.get('terminal_error_m_mean'), '{:.3f}')} m.",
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
    return _finish(out, "table4", md, figs, result)


# --------------------------------------------------------------------------- figures


def _world(ax, cfg: Config, t: float = 0.0) -> None:
    world = World(cfg.world)
    xmin, xmax, ymin, ymax = world.bounds
    ax.plot([xmin, xmax, xmax, xmin, xmin], [ymin, ymin, ymax, ymax, ymin], "k-", lw=1.2)
    for i, sh in enumerate(world.obstacles_at(t)):
        moving = cfg.world.obstacles[i].path is not None
        draw_shape(ax, sh, color="tab:orange" if moving else "0.45", alpha=0.4)
    tgt = world.target_position(t)
    ax.add_patch(_circle(tgt, cfg.loop.beta))
    ax.plot(*tgt, "*", color="tab:green", ms=12)
    ax.plot(*cfg.world.start[:2], "ko", ms=5)
    ax.set_aspect("equal")
    ax.set_xlim(xmin - 0.3, xmax + 0.3)
    ax.set_ylim(ymin - 0.3, ymax + 0.3)
    ax.grid(alpha=0.3)


def _circle(c, r):
    from matplotlib.patches import Circle

    return Circle(c, r, color="tab:green", alpha=0.12)


def _path(cfg: Config, ep: Episode) -> np.ndarray:
    start = np.asarray(cfg.world.start, float)[None, :2]
    return np.vstack([start, np.array(ep.poses)[:, :2]]) if ep.poses else start


def plot_table2(
    cfgs: dict[str, Config], eps: dict[str, list[Episode]], seeds: list[int], out: Path
) -> list[Path]:
    from mjnav.plotting import plot_tracking

    plt = pyplot()
    colors = {"d1": "tab:blue", "d2": "tab:cyan", "d2_no_learning": "tab:pink"}
    figs = []
    # Figs. 7 and 10: the bundles of trajectories
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.4), dpi=100)
    for ax, keys in zip(axes, (("d1",), ("d2", "d2_no_learning")), strict=True):
        _world(ax, cfgs[keys[0]])
        for k in keys:
            for j, ep in enumerate(eps[k]):
                p = _path(cfgs[k], ep)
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
    _world(ax, first)
    for k, runs in eps.items():
        color, marker = style[k]
        for j, ep in enumerate(runs):
            p = _path(cfgs[k], ep)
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


def plot_table4(cfg: Config, ep: Episode, out: Path) -> list[Path]:
    from mjnav.plotting import plot_planner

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
    path = _path(cfg, ep)
    times = np.concatenate([[0.0], np.array(ep.times)])
    for k, ax in enumerate(axes.ravel()):
        if k >= len(shown):
            ax.axis("off")
            continue
        i = shown[k]
        plan = ep.plans[i]
        t0 = float(plan.times[0])
        _world(ax, cfg, t0)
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


# --------------------------------------------------------------------------- CLI


def _video(args: argparse.Namespace, plant: str) -> bool:
    """Video only when asked for (``--video``), and only the MuJoCo plant renders it."""
    if not getattr(args, "video", None):
        return False
    if plant != "mujoco":
        raise UserError("--video: needs --plant mujoco (the kinematic plant renders nothing)")
    from mjnav.cli import _video_wanted

    return _video_wanted(True, plant)


def main(args: argparse.Namespace) -> int:
    """``mjnav experiment table2|table3|table4|all [--seeds N] [--seed S] [--out DIR]
    [--plant P] [--set K=V ...]``; the plant defaults to kinematic here."""
    if args.seeds is not None and args.seeds < 1:
        raise UserError(f"--seeds {args.seeds}: need at least 1")
    names = NAMES if args.name == "all" else (args.name,)
    plant = getattr(args, "plant", None) or "kinematic"
    stamp = time.strftime("%Y%m%d-%H%M%S")
    root = args.out or Path("runs") / f"{args.name}-{stamp}"
    video = _video(args, plant)
    overrides = list(args.overrides)
    if getattr(args, "sensing", None):
        overrides.insert(0, f'sensing.kind="{args.sensing}"')
    scen = list(args.scenario or [])
    if len(scen) > 1:
        raise UserError(f"experiment {args.name}: one --scenario at most")
    for name in names:
        n_seeds = args.seeds if args.seeds is not None else DEFAULT_SEEDS[name]
        seeds = list(range(args.seed, args.seed + n_seeds))
        text = " ".join(
            [f"--seeds {n_seeds}", f"--seed {args.seed}", f"--plant {plant}"]
            + [f"--set {o}" for o in overrides]
        )
        out = root / name if args.name == "all" else root
        tic = time.perf_counter()
        kw: dict[str, Any] = dict(
            plant=plant, overrides=overrides, plot=not args.no_plot, video=video, args_text=text
        )
        if scen:
            kw["scenario"] = scen[0]
        if name == "table2":
            result = run_table2(seeds, out, **kw)
        elif name == "table3":
            result = run_table3(seeds, out, **kw)
        else:
            result = run_table4(seeds, out, disturbance=args.disturbance, **kw)
        dt = time.perf_counter() - tic
        print((out / f"{name}.md").read_text())
        print(f"wrote {out / (name + '.md')}, {name}.json and the figures in {dt:.1f} s")
        del result
    return 0


__all__ = [
    "NAMES",
    "PAPER_TABLE2",
    "PAPER_TABLE3",
    "PAPER_TABLE4",
    "main",
    "prediction_rows",
    "run_table2",
    "run_table3",
    "run_table4",
]
