"""The paper's numbers (`mjnav.experiments.paper`) against a transcription of the paper's
Tables 2-5 made by hand, independently of the module (Zhu et al. 2018, section 5)."""

from __future__ import annotations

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
