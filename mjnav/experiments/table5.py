"""``mjnav experiment table5``: simulation vs over the link (the paper's "hardware" column).

The paper's Table 5 compares the run of its section 5.5 (the indoor world of Fig. 18, two
tracked robots crossing, in simulation) with the same world on its vehicle. Here the same
scenario (default ``paper-indoor``, our reconstruction of Fig. 18), planner (RFNN) and tracker
(NMPC) run twice per seed: on the MuJoCo plant (simulated time, as fast as it computes) and on
the MuJoCo vehicle behind the 50 Hz serial link (`mjnav vehicle-sim` on a pty, real time), the
paper's 14 values beside them: predicted and actual distance, predicted steps, the total
prediction cost in seconds with the number of predictions in brackets, the average
computation cost per step, the total time, the average tracking error (Matlab on a 2.3 GHz
i5; ours on this machine). Predicted distance and steps are the first plan's, as in Table 2.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjnav.experiments import paper
from mjnav.experiments.common import finish, header, markdown_table, mean, row_config, run_set

DEFAULT_SEEDS = 1
PAPER_TABLE5 = {k: paper.row("table5", k) for k in ("simulation", "link")}  # all 8 values

KEYS = (
    "predicted_distance_m",
    "path_length_m",
    "plan_steps",
    "plans",
    "computation_s",
    "sim_time_s",
    "tracking_error_m",
    "terminal_error_m",
)
LINK_KEYS = (
    "host_period_mean_ms",
    "host_period_p99_jitter_ms",
    "vehicle_period_mean_ms",
    "vehicle_period_p99_jitter_ms",
    "rtt_mean_ms",
    "crc_rejects",
    "framing_rejects",
    "faults",
)
COLUMNS = (
    ("row", "column", "{}"),
    ("source", "source", "{}"),
    ("runs", "runs", "{}"),
    ("success_rate", "success", "{:.2f}"),
    ("predicted_distance_m", "predicted distance [m]", "{:.3f}"),
    ("path_length_m", "actual distance [m]", "{:.3f}"),
    ("plan_steps", "predicted steps", "{:.1f}"),
    ("prediction_cost", "total prediction cost [s] (count)", "{}"),
    ("computation_s", "average computation cost [s/step]", "{:.4f}"),
    ("sim_time_s", "total time [s]", "{:.2f}"),
    ("tracking_error_m", "average tracking error [m]", "{:.3f}"),
    ("host_period_mean_ms", "host period [ms]", "{:.3f}"),
    ("host_period_p99_jitter_ms", "host p99 jitter [ms]", "{:.3f}"),
    ("vehicle_period_mean_ms", "vehicle period [ms]", "{:.3f}"),
    ("vehicle_period_p99_jitter_ms", "vehicle p99 jitter [ms]", "{:.3f}"),
    ("rtt_mean_ms", "round trip [ms]", "{:.2f}"),
    ("rejects", "CRC+framing rejects", "{:.1f}"),
    ("faults", "link faults", "{:.1f}"),
)


def _computation_s(run: dict[str, Any], ep) -> float | None:
    """[s] planning plus tracking wall time per control step."""
    if not ep.control_ms:
        return None
    return (run.get("plan_time_s_total", 0.0) + 1e-3 * float(np.sum(ep.control_ms))) / len(
        ep.control_ms
    )


def _cost_cell(total_s: float | None, count: float | None) -> str:
    """The paper's "7.253(6)": total prediction cost [s] and, in brackets, how many."""
    if total_s is None or count is None:
        return "-"
    n = f"{count:.0f}" if float(count).is_integer() else f"{count:.1f}"
    return f"{total_s:.3f} ({n})"


def run_table5(
    seeds: list[int],
    out: Path,
    *,
    scenario: str = "paper-indoor",
    overrides: list[str] | None = None,
    args_text: str = "",
) -> dict[str, Any]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = list(overrides or [])
    cfgs = {
        "simulation": row_config(scenario, base, plant="mujoco", planner="rfnn", tracker="nmpc"),
        "link": row_config(scenario, base, plant="serial", planner="rfnn", tracker="nmpc"),
    }
    labels = {"simulation": "simulation (MuJoCo)", "link": "over the serial link"}
    rows, sets = [], {}
    for key, cfg in cfgs.items():
        summary, eps = run_set(cfg, seeds, out / key, False)
        runs = summary["runs"]
        for run, ep in zip(runs, eps, strict=True):
            run["computation_s"] = _computation_s(run, ep)
            for k in LINK_KEYS:
                if "link" in run:
                    run[k] = run["link"].get(k)
            if "link" in run:
                run["rejects"] = run["link"]["crc_rejects"] + run["link"]["framing_rejects"]
        row: dict[str, Any] = {"row": labels[key], "source": "mjnav", "runs": len(runs)}
        row["success_rate"] = float(np.mean([r["success"] for r in runs]))
        for k in (*KEYS, *LINK_KEYS, "rejects", "plan_time_s_total"):
            row[k] = mean(runs, k)
        row["prediction_cost_s"] = row.pop("plan_time_s_total")
        row["prediction_cost"] = _cost_cell(row["prediction_cost_s"], row["plans"])
        rows.append(row)
        ref = PAPER_TABLE5[key]
        rows.append(
            {
                "row": labels[key],
                "source": "paper",
                **ref,
                "prediction_cost": _cost_cell(ref["prediction_cost_s"], ref["plans"]),
            }
        )
        sets[key] = runs
    md = header("table5", cfgs["link"], seeds, args_text)
    md += [markdown_table(rows, COLUMNS), ""]
    md += [
        "- total prediction cost is the planners' wall time summed over the run's predictions, "
        "their number in brackets (the paper's 7.253(6)); computation cost is planning plus "
        "tracking wall time per control step; total time is the run's "
        "time (simulated for the MuJoCo column, the host's clock stepped by the control "
        "period over the link).",
        "- predicted distance and steps are the first plan's: with the route layer "
        '(`planner.rfnn.route = "grid"`, the default) a plan reaches a sub-goal at most '
        "`planner.rfnn.lookahead` ahead, so they are a stretch of the way; the paper's single "
        "layer (`--set 'planner.rfnn.route=\"none\"'`) predicts the whole way, as its Table 5 "
        "does.",
        "- the link column runs in real time: on a busy machine the 50 Hz link misses "
        "deadlines (its host period and p99 jitter are in the row) and the run suffers; the "
        "simulation column does not.",
        "- the link column's vehicle is the MuJoCo diffbot in `mjnav vehicle-sim` on a pty, run "
        "in real time; its pose in the record is the emulator's simulation-only SimTruth "
        "(docs/protocol.md), the navigator's sensing is the same as in the other column.",
        "",
    ]
    return finish(out, "table5", md, [], {"rows": rows, "runs": sets})
