"""The paper's numbers (Zhu et al. 2018, Tables 2-5) as one data table.

Every value is a `PaperValue`: the table it is printed in, the row and the column as the
paper labels them, mjnav's key for that column, and the value in SI units (the paper's own
units: metres, seconds, steps). The experiments take their side-by-side columns from here
(`row`, `series`), so a number is written once, next to where it comes from. The paper's runs
were Matlab on a 2.3 GHz i5 (section 5.6); its figures are not in the text we have.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperValue:
    table: str  # "table2" .. "table5"
    row: str  # mjnav's key of the row (e.g. "d1", "astar_pid_d2", "simulation")
    paper_row: str  # the row as the paper labels it
    key: str  # mjnav's key of the column
    paper_column: str  # the column as the paper labels it
    value: float


def _rows(table: str, columns: tuple[tuple[str, str], ...], rows: tuple) -> list[PaperValue]:
    return [
        PaperValue(table, key, label, col_key, col_label, value)
        for key, label, *values in rows
        for (col_key, col_label), value in zip(columns, values, strict=True)
    ]


_T2_COLUMNS = (
    ("prediction_cost_s", "Prediction cost (s)"),
    ("plan_steps", "Step"),
    ("distance_m", "Average distance (m)"),
    ("terminal_error_m", "Average terminal error (m)"),
    ("bias_m", "Average bias (m)"),
)
_T3_COLUMNS = (
    ("distance_m", "Distance (m)"),
    ("steps", "Step"),
    ("cost_s", "Computation cost (s)"),
    ("terminal_error_m", "Terminal error (m)"),
    ("tracking_error_m", "Tracking error (m)"),
)
_T4_COLUMNS = (
    ("cost_s", "Cost of prediction (s)"),
    ("predicted_steps", "Predicted step"),
    ("actual_steps", "Actual step"),
    ("predicted_distance_m", "Predicted distance (m)"),
    ("actual_distance_m", "Actual distance (m)"),
    ("predicted_terminal_error_m", "Predicted terminal error (m)"),
    ("actual_terminal_error_m", "Actual terminal error (m)"),
)
_T5_COLUMNS = (
    ("predicted_distance_m", "Predicted distance (m)"),
    ("path_length_m", "Actual distance (m)"),
    ("plan_steps", "Predicted step"),
    ("prediction_cost_s", "Total prediction cost (times) (s)"),
    ("plans", "Total prediction cost (times) (s): the count in brackets"),
    ("computation_s", "Average computation cost (s)"),
    ("sim_time_s", "Total time taken (s)"),
    ("tracking_error_m", "Average tracking error (m)"),
)
# Table 4's columns are the paper's trajectories 1-6 (one row each here).
_T4 = (
    (4.13, 63, 9, 9.72, 2.16, 0.36, 7.45),
    (1.47, 49, 8, 5.11, 1.87, 0.41, 5.40),
    (1.25, 42, 37, 4.93, 5.27, 0.38, 1.87),
    (0.38, 51, 42, 2.08, 2.37, 0.41, 2.55),
    (0.02, 29, 29, 2.06, 2.30, 0.42, 1.92),
    (0.003, 27, 27, 1.54, 1.59, 0.37, 0.37),
)

PAPER: tuple[PaperValue, ...] = tuple(
    _rows(
        "table2",
        _T2_COLUMNS,
        (
            ("d1", "Trajectories under disturbance 1", 4.13, 63, 9.82, 0.36, 0.061),
            ("d2", "Trajectories under disturbance 2", 4.13, 63, 9.86, 0.35, 0.067),
        ),
    )
    + _rows(
        "table3",
        _T3_COLUMNS,
        (
            ("opti_pid_d1", "OPTI & PID", 10.132, 60, 37.891, 0.289, 0.048),
            ("astar_pid_d1", "A* & PID 1", 10.389, 62, 0.512, 0.402, 0.059),
            ("astar_pid_d2", "A* & PID 2", 6.209, 37, 0.512, 3.889, 0.231),
            ("ours_d1", "OURS", 10.090, 62, 3.142, 0.251, 0.040),
        ),
    )
    + _rows(
        "table4",
        _T4_COLUMNS,
        tuple((str(i + 1), f"Trajectory {i + 1}", *v) for i, v in enumerate(_T4)),
    )
    + _rows(
        "table5",
        _T5_COLUMNS,
        (
            ("simulation", "Simulation", 15.186, 15.606, 153, 7.253, 6, 0.551, 102, 0.230),
            ("link", "Hardware", 7.361, 7.577, 47, 0.727, 2, 0.539, 65, 0.156),
        ),
    )
)


def row(table: str, row_key: str, keys: tuple[str, ...] | None = None) -> dict[str, float]:
    """One row of a paper table as ``{column key: value}`` (only ``keys`` if given)."""
    out = {v.key: v.value for v in PAPER if v.table == table and v.row == row_key}
    if not out:
        raise KeyError(f"the paper has no row {row_key!r} in {table}")
    return out if keys is None else {k: out[k] for k in keys}


def rows(table: str) -> dict[str, dict[str, float]]:
    """Every row of a paper table, ``{row key: {column key: value}}``, in the paper's order."""
    out: dict[str, dict[str, float]] = {}
    for v in PAPER:
        if v.table == table:
            out.setdefault(v.row, {})[v.key] = v.value
    return out


def series(table: str, key: str) -> tuple[float, ...]:
    """One column of a paper table down its rows (Table 4: trajectories 1-6)."""
    return tuple(v.value for v in PAPER if v.table == table and v.key == key)
