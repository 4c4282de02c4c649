"""``mjnav experiment table2|table3|table4``: each writes its table (mjnav beside the paper),
its JSON, its figures and the run records, on a reduced setting. Numbers asserted are read
back from the runs, never hard-coded (only the paper's own values are)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mjnav.cli import main
from mjnav.experiments import paper

PAPER_TABLE2 = paper.rows("table2")
PAPER_TABLE3 = paper.rows("table3")
PAPER_TABLE4_COST = paper.series("table4", "cost_s")

# a shorter static world: start (0, 0), target 4 m away, one obstacle near the line
SHORT = """
[scenario]
name = "short"
time_limit = 30.0
[world]
bounds = [-1.0, 5.0, -1.0, 5.0]
start = [0.0, 0.0, 0.0]
target = { position = [3.0, 2.6] }
[[world.obstacles]]
shape = "circle"
center = [1.6, 1.2]
radius = 0.35
"""


def _read(out, name):
    md = (out / f"{name}.md").read_text()
    result = json.loads((out / f"{name}.json").read_text())
    return md, result


def _mine(result, label):
    return next(r for r in result["rows"] if r["row"] == label and r["source"] == "mjnav")


def _run_json(out, subset):
    runs = sorted((out / subset).glob("seed-*/result.json"))
    return [json.loads(p.read_text()) for p in runs]


@pytest.mark.slow
def test_table3_writes_table_with_paper_rows(tmp_path, write_toml, capsys):
    path = write_toml(SHORT)
    out = tmp_path / "t3"
    argv = ["experiment", "table3", "--scenario", str(path), "--seeds", "2", "--out", str(out)]
    assert main(argv) == 0
    md, result = _read(out, "table3")
    for header in (
        "distance [m]",
        "control steps",
        "computation cost [s]",
        "terminal error [m]",
        "tracking error [m]",
        "success",
        "min clearance [m]",
    ):
        assert header in md
    assert "plant **kinematic**" in md and "sensing **truth**" in md
    # the paper's rows, with its values
    for key, vals in PAPER_TABLE3.items():
        assert f"{vals['cost_s']:.4f}" in md
        paper = [r for r in result["rows"] if r["source"] == "paper"]
        assert any(r["path_length_m"] == vals["distance_m"] for r in paper), key
    # every method ran, and its row is the mean of its run records
    for key in ("opti_pid_d1", "astar_pid_d1", "astar_pid_d2", "ours_d1", "ours_d2"):
        runs = _run_json(out, key)
        assert len(runs) == 2 and all(
            (out / key / f"seed-{s}" / "COMPLETE").exists() for s in (0, 1)
        )
        row = result["sets"][key]["row"]
        assert row["path_length_m"] == pytest.approx(np.mean([r["path_length_m"] for r in runs]))
        assert row["tracking_error_m"] == pytest.approx(
            np.mean([r["tracking_error_m"] for r in runs])
        )
    opti = result["sets"]["opti_pid_d1"]
    assert all(r["plans"] >= 1 for r in opti["runs"])
    assert opti["config"]["planner"]["kind"] == "opti"
    assert (out / "fig13-paths.png").stat().st_size > 0
    assert any("OPTI / ours" in n for n in result["notes"])
    assert "table3.md" in capsys.readouterr().out


@pytest.mark.slow
def test_table2_rows_and_figures(tmp_path, write_toml):
    path = write_toml(SHORT)
    out = tmp_path / "t2"
    argv = ["experiment", "table2", "--scenario", str(path), "--seeds", "2", "--out", str(out)]
    assert main(argv) == 0
    md, result = _read(out, "table2")
    for header in ("prediction cost [s]", "plan steps", "average distance [m]", "bias [m]"):
        assert header in md
    for key in ("d1", "d2"):
        assert f"{PAPER_TABLE2[key]['bias_m']:.3f}" in md
    labels = {"d1": "disturbance 1", "d2": "disturbance 2", "d2_no_learning": "d2, no learning"}
    for key, label in labels.items():
        row = _mine(result, label)
        runs = _run_json(out, key)
        assert row["runs"] == len(runs) == 2
        assert row["terminal_error_m"] == pytest.approx(
            np.mean([r["terminal_error_m"] for r in runs])
        )
        # bias is the tracking error of the run (same definition, see the module docstring)
        assert row["bias_m"] == pytest.approx(np.mean([r["tracking_error_m"] for r in runs]))
    cfg_nl = result["sets"]["d2_no_learning"]["config"]
    assert cfg_nl["tracker"]["learning"]["enabled"] is False
    assert result["sets"]["d2"]["config"]["tracker"]["learning"]["enabled"] is True
    for fig in (
        "fig7-10-trajectories.png",
        "fig8-11-tracking-d1.png",
        "fig8-9-velocities-cost.png",
        "fig12-largest-bias.png",
    ):
        assert (out / fig).stat().st_size > 0


@pytest.mark.slow
def test_table4_one_row_per_prediction(tmp_path):
    out = tmp_path / "t4"
    argv = ["experiment", "table4", "--seeds", "1", "--out", str(out)]
    assert main(argv) == 0
    md, result = _read(out, "table4")
    assert "pred. steps" in md and "actual term [m]" in md
    assert len(result["paper_rows"]) == len(PAPER_TABLE4_COST) == 6
    assert f"{paper.series('table4', 'actual_terminal_error_m')[0]:.2f}" in md
    run = _run_json(out, "ours")[0]
    assert len(result["rows"]) == run["plans"]
    events = [
        json.loads(line)
        for line in (out / "ours" / "seed-0" / "events.jsonl").read_text().splitlines()
    ]
    plans = [e for e in events if e["event"] == "plan"]
    for row, ev in zip(result["rows"], plans, strict=True):
        assert row["cost_s"] == pytest.approx(ev["wall_time_s"])
        assert row["predicted_steps"] == ev["steps"]
    # the actual distances of the predictions add up to the run's path
    assert sum(r["actual_distance_m"] for r in result["rows"]) == pytest.approx(
        run["path_length_m"]
    )
    for fig in ("fig14-snapshots.png", "fig15-16-delta-weights.png", "fig17-error-velocities.png"):
        assert (out / fig).stat().st_size > 0


def test_experiment_table_rejects_zero_seeds(capsys):
    assert main(["experiment", "table3", "--seeds", "0"]) == 2
    assert "--seeds 0" in capsys.readouterr().err


def test_video_needs_mujoco(capsys, tmp_path):
    argv = ["experiment", "table4", "--seeds", "1", "--video", "--out", str(tmp_path)]
    assert main(argv) == 2
    assert "--plant mujoco" in capsys.readouterr().err


@pytest.mark.slow
def test_table2_on_the_mujoco_plant_with_lidar_names_them(tmp_path, write_toml):
    path = write_toml(SHORT)
    out = tmp_path / "t2"
    argv = ["experiment", "table2", "--scenario", str(path), "--seeds", "1", "--out", str(out)]
    assert main([*argv, "--plant", "mujoco", "--sensing", "lidar"]) == 0
    md, result = _read(out, "table2")
    assert "plant **mujoco**, sensing **lidar**" in md
    runs = _run_json(out, "d1")
    assert runs and all("localization_rmse_m" in r for r in runs)  # the filter ran
    assert _mine(result, "disturbance 1")["runs"] == 1
