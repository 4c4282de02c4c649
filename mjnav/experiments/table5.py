"""``mjnav experiment table5``: simulation vs over the link (the paper's "hardware" column).

The same scenario, planner (RFNN) and tracker (NMPC) run twice per seed: on the MuJoCo plant
(simulated time, as fast as it computes) and on the MuJoCo vehicle behind the 50 Hz serial
link (`mjnav vehicle-sim` on a pty, real time). The paper reports only the average
computation cost per step for both columns (0.551 s and 0.539 s, Matlab on a 2.3 GHz i5);
its other Table 5 values are not in our notes and show as "-".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mjnav.experiments import paper
from mjnav.experiments.common import finish, header, markdown_table, mean, row_config, run_set

DEFAULT_SEEDS = 1
# the paper's average computation cost per step, beside ours (the rest of its Table 5: M13)
PAPER_TABLE5 = {k: paper.row("table5", k, ("computation_s",)) for k in ("simulation", "link")}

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
    ("plans", "total prediction cost [count]", "{:.1f}"),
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


def run_table5(
    seeds: list[int],
    out: Path,
    *,
    scenario: str = "paper-static",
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
        for k in (*KEYS, *LINK_KEYS, "rejects"):
            row[k] = mean(runs, k)
        rows.append(row)
        rows.append({"row": labels[key], "source": "paper", **PAPER_TABLE5[key]})
        sets[key] = runs
    md = header("table5", cfgs["link"], seeds, args_text)
    md += [markdown_table(rows, COLUMNS), ""]
    md += [
        "- total prediction cost is the number of predictions (plans) in the run; computation "
        "cost is planning plus tracking wall time per control step; total time is the run's "
        "time (simulated for the MuJoCo column, the host's clock stepped by the control "
        "period over the link).",
        "- the link column's vehicle is the MuJoCo diffbot in `mjnav vehicle-sim` on a pty, run "
        "in real time; its pose in the record is the emulator's simulation-only SimTruth "
        "(docs/protocol.md), the navigator's sensing is the same as in the other column.",
        "",
    ]
    return finish(out, "table5", md, [], {"rows": rows, "runs": sets})
