"""The paper's numbers (`mjnav.experiments.paper`) against a transcription of the paper's
Tables 2-5 made by hand, independently of the module (Zhu et al. 2018, section 5)."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest

from mjnav.experiments import paper

# (table, row, column key): value, as printed in the paper
PRINTED = {
    ("table2", "d1", "prediction_cost_s"): 4.13,
    ("table2", "d2", "distance_m"): 9.86,
    ("table2", "d2", "bias_m"): 0.067,
    ("table3", "opti_pid_d1", "cost_s"): 37.891,
    ("table3", "astar_pid_d2", "terminal_error_m"): 3.889,
    ("table3", "ours_d1", "tracking_error_m"): 0.040,
    ("table3", "astar_pid_d1", "steps"): 62,
    ("table4", "3", "actual_steps"): 37,
    ("table4", "6", "cost_s"): 0.003,
    ("table4", "1", "actual_terminal_error_m"): 7.45,
    ("table5", "simulation", "prediction_cost_s"): 7.253,
    ("table5", "simulation", "plans"): 6,
    ("table5", "link", "computation_s"): 0.539,
    ("table5", "link", "tracking_error_m"): 0.156,
}


@pytest.mark.parametrize(("where", "value"), PRINTED.items())
def test_value_as_printed(where, value):
    table, row, key = where
    assert paper.row(table, row)[key] == value


def test_every_table_has_the_papers_shape():
    assert list(paper.rows("table2")) == ["d1", "d2"]
    assert list(paper.rows("table3")) == ["opti_pid_d1", "astar_pid_d1", "astar_pid_d2", "ours_d1"]
    assert list(paper.rows("table4")) == ["1", "2", "3", "4", "5", "6"]
    assert list(paper.rows("table5")) == ["simulation", "link"]
    assert paper.series("table4", "predicted_steps") == (63, 49, 42, 51, 29, 27)
    assert all(len(r) == 5 for r in paper.rows("table3").values())
    assert all(len(r) == 8 for r in paper.rows("table5").values())


def test_unknown_row_is_a_key_error_naming_it():
    with pytest.raises(KeyError, match="the paper has no row 'd3' in table2"):
        paper.row("table2", "d3")


# --------------------------------------------------------------------------- against the text
PAPER_MD = Path(os.environ.get("MJNAV_PAPER", Path(__file__).parents[2] / "shared/paper/paper.md"))


def parse_paper_tables(text: str) -> dict[str, dict[tuple[str, str], str]]:
    """Tables 2-5 of the paper's text: {table: {(row label, column label): cell}} from the
    tab-separated lines under each "TABLE N:" caption (Table 4 is printed transposed: its rows
    are the columns, its columns the trajectories)."""
    out: dict[str, dict[tuple[str, str], str]] = {}
    lines = text.splitlines()
    for n in (2, 3, 4, 5):
        start = next(i for i, ln in enumerate(lines) if ln.startswith(f"TABLE {n}:"))
        body = []
        for ln in lines[start + 1 :]:
            if "\t" in ln:
                body.append(ln.split("\t"))
            elif body:
                break
        header, rows = body[0], body[1:]
        cells = {}
        for r in rows:
            for col, cell in zip(header[1:], r[1:], strict=True):
                if n == 4:  # transposed: (trajectory, quantity)
                    cells[(f"{header[0]} {col}", r[0])] = cell
                else:
                    cells[(r[0], col)] = cell
        out[f"table{n}"] = cells
    return out


def mismatches(values, tables) -> list[tuple[object, str]]:
    """The values whose labels name no cell of the paper's text, or a cell that differs."""
    bad = []
    for v in values:
        column = v.paper_column.split(": the count in brackets")[0]
        cell = tables[v.table].get((v.paper_row, column))
        if cell is None:
            bad.append((v, "no such cell"))
            continue
        if "(" in cell:  # "7.253(6)": the total cost and, in brackets, the count
            cost, count = cell.rstrip(")").split("(")
            cell = count if v.paper_column.endswith("the count in brackets") else cost
        if v.value != pytest.approx(float(cell), rel=1e-9, abs=0):
            bad.append((v, cell))
    return bad


needs_paper = pytest.mark.skipif(
    not PAPER_MD.exists(), reason=f"the paper's text is not at {PAPER_MD}"
)


@needs_paper
def test_every_paper_value_is_the_papers_text():
    """Every number of `mjnav.experiments.paper` against the table cell of the paper's text
    that its labels name: all 88 cells of Tables 2-5."""
    tables = parse_paper_tables(PAPER_MD.read_text())
    assert mismatches(paper.PAPER, tables) == []
    assert len(paper.PAPER) == 10 + 20 + 42 + 16


@needs_paper
@pytest.mark.parametrize("index", [0, 17, 40, 80, 87])
def test_a_value_changed_by_one_percent_is_caught(index):
    tables = parse_paper_tables(PAPER_MD.read_text())
    values = list(paper.PAPER)
    v = values[index]
    values[index] = dataclasses.replace(v, value=v.value * 1.01)
    assert [b[0] for b in mismatches(values, tables)] == [values[index]]
