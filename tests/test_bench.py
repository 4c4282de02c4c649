"""M8 ``mjnav bench``: the shared measuring code (mjnav/bench.py)."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav.study.bench import format_bench, nmpc_solve_times, sensing_times


@pytest.mark.slow
def test_opti_baseline_solves_the_trackers_problem():
    r = nmpc_solve_times("paper-dynamic", overrides=("scenario.time_limit=1.0",))
    n = len(r["ms"]["nmpc"])
    assert n >= 9
    assert len(r["ms"]["opti"]) == len(r["ms"]["ipopt"]) == n
    assert r["failures"] == {"nmpc": 0, "opti": 0, "ipopt": 0}
    # the same OCP (moving obstacles extrapolated alike): the same first input
    assert max(r["ms"]["du_opti"]) < 1e-3
    assert max(r["ms"]["du_ipopt"]) < 1e-3


@pytest.mark.slow
def test_sensing_times_shapes():
    s = sensing_times(particles=200, beams=30, repeats=3)
    assert len(s["scan_ms"]) == len(s["filter_ms"]) == 3
    assert len(s["ray_loop_ms"]) == 3
    assert s["rays"] > 0 and all(np.isfinite(s["scan_ms"]))


def test_format_bench_prints_every_row():
    rows = [
        {
            "row": "NMPC solve",
            "unit": "ms",
            "median": 1.5,
            "baseline": "plain Opti + ipopt",
            "baseline_median": 9.0,
            "ratio": 6.0,
            "paper": "0.551 s/step",
        }
    ]
    text = format_bench(
        {
            "machine": {"cpu": "X", "cores": 2, "load_average": [1.0, 0.5, 0.25], "python": "3"},
            "repeats": {"plans": 5},
            "seconds": 12.3,
            "rows": rows,
        }
    )
    assert "| NMPC solve | 1.500 ms | plain Opti + ipopt | 9.000 ms | 6.0x | 0.551 s/step |" in text
    assert "load average 1.00 0.50 0.25" in text and "took 12 s" in text
