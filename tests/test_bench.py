"""M8 ``mjnav bench``: the shared measuring code (mjnav/study/measure.py, mjnav/study/bench.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav.study.bench import bench_row, format_bench
from mjnav.study.measure import nmpc_solve_times, sensing_times


@pytest.mark.slow
def test_opti_baseline_solves_the_trackers_problem():
    r = nmpc_solve_times("paper-dynamic", overrides=("scenario.time_limit=1.0",))
    n = len(r["ms"]["nmpc"])
    assert n >= 9
    assert len(r["ms"]["opti"]) == len(r["ms"]["ipopt"]) == len(r["ms"]["reach"]) == n
    assert len(r["ms"]["sqp"]) == n
    assert r["failures"] == {"nmpc": 0, "opti": 0, "ipopt": 0, "dompc": 0, "reach": 0, "sqp": 0}
    assert not r["dompc"] and r["ms"]["dompc"] == []  # peers only when asked for
    # the same OCP (moving obstacles extrapolated alike): the same first input
    assert max(r["ms"]["du_opti"]) < 1e-3
    assert max(r["ms"]["du_ipopt"]) < 1e-3
    # paper-dynamic's movers, within reach or left out: the same optimum as every slot stated
    assert max(r["ms"]["du_reach"]) < 1e-4
    # the SQP on the movers' problems: fatrop's optimum, each step its own (none handed over)
    assert max(r["ms"]["du_sqp"]) < 1e-4 and r["handed_over"] == 0
    # replayed alone, in order, to fresh solvers: the same problems, so the same SQP solves
    for name in ("sqp", "nmpc"):
        assert len(r["ms"][f"alone_{name}"]) == len(r["ms"][f"alone_cpu_{name}"]) == n
    assert r["ms"]["alone_dompc"] == []
    assert len(r["ms"]["alone_du_sqp"]) == n and max(r["ms"]["alone_du_sqp"]) == 0.0


@pytest.mark.slow
def test_sensing_times_shapes():
    s = sensing_times(particles=200, beams=30, repeats=3)
    assert len(s["scan_ms"]) == len(s["filter_ms"]) == 3
    assert len(s["ray_loop_ms"]) == 3
    assert s["rays"] > 0 and all(np.isfinite(s["scan_ms"]))


def test_format_bench_prints_every_row_with_its_goal():
    rows = [
        bench_row(
            "NMPC solve",
            "ms",
            1.5,
            "plain Opti + ipopt",
            9.0,
            6.0,
            "0.551 s/step",
            "nmpc",
            cpu=1.25,
            base_cpu=8.5,
        ),
        bench_row("PF update", "ms", 2.5, "control period", 100.0, 40.0, goal="filter"),
        bench_row("LIDAR", "ms", 0.1, "mj_ray loop", 0.5, 5.0),
    ]
    assert rows[0]["goal_met"] is True and rows[1]["goal_met"] is False
    assert rows[2]["goal"] is None
    assert rows[0]["cpu_median"] == 1.25 and rows[0]["baseline_cpu_median"] == 8.5
    assert rows[1]["cpu_median"] is None
    text = format_bench(
        {
            "machine": {"cpu": "X", "cores": 2, "load_average": [1.0, 0.5, 0.25], "python": "3"},
            "repeats": {"plans": 5},
            "seconds": 12.3,
            "rows": rows,
        }
    )
    assert (
        "| NMPC solve | 1.500 ms | 1.250 ms | plain Opti + ipopt | 9.000 ms | 8.500 ms | 6.0x | "
        "0.551 s/step | <= 2 ms (a tenth of the 50 Hz control period): met |" in text
    )
    pf = "| PF update | 2.500 ms | - | control period | 100.000 ms | - | 40.0x |  | <= 2 ms"
    assert pf in text
    assert text.count("MISSED") == 1
    assert "| LIDAR | 0.100 ms | - | mj_ray loop | 0.500 ms | - | 5.0x |  | - |" in text
    assert "load average 1.00 0.50 0.25" in text and "took 12 s" in text


def test_bench_table_prints_a_saved_json_and_names_a_bad_file(tmp_path, capsys):
    """`mjnav bench --table FILE`: the table of a saved ``--json`` output, nothing run; a file
    that is not one, or is missing, is one line on stderr and exit 2."""
    import json

    from mjnav.cli import main

    result = {
        "machine": {"cpu": "X", "cores": 2, "load_average": [0.5, 0.5, 0.5], "python": "3"},
        "repeats": {"plans": 5},
        "seconds": 4.0,
        "notes": ["a note"],
        "rows": [bench_row("RFNN plan, x", "ms", 4.0, "A*", 2.0, 0.5, goal="plan_m14")],
    }
    saved = tmp_path / "bench.json"
    saved.write_text(json.dumps(result))
    assert main(["bench", "--table", str(saved)]) == 0
    out = capsys.readouterr().out
    assert "| RFNN plan, x | 4.000 ms | - | A* | 2.000 ms | - | 0.5x |  | <= 5 ms (M14: the" in out
    assert "- a note" in out and "took 4 s" in out
    bad = tmp_path / "other.json"
    bad.write_text(json.dumps({"rows": []}))
    assert main(["bench", "--table", str(bad)]) == 2
    err = capsys.readouterr().err
    assert (
        err == f"mjnav bench: {bad}: not the output of `mjnav bench --json` (no field 'machine')\n"
    )
    assert main(["bench", "--table", str(tmp_path / "none.json")]) == 2
    assert capsys.readouterr().err.endswith("none.json: No such file or directory\n")


def test_timed_plant_counts_the_steps_cpu_time_apart_from_its_wall_time():
    """A plant step that waits (a serial link, say) takes wall time but hardly any CPU: the
    bench's plant rows report both."""
    import time
    from types import SimpleNamespace

    from mjnav.study.measure import TimedPlant

    plant = SimpleNamespace(dt=0.1, step=lambda u, brake=False: time.sleep(0.02) or "state")
    timed = TimedPlant(plant)
    assert timed.step(None) == "state" and timed.step(None, brake=True) == "state"
    assert timed.steps == 2 and timed.seconds >= 0.04
    assert 0.0 <= timed.cpu_seconds < 0.01
