"""M14: the NMPC's problem in do-mpc (`mjnav.study.peers`) is the same problem: the same first
input as mjnav's own solver on the steps of a closed-loop run."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("do_mpc")

from mjnav.study.measure import nmpc_solve_times
from mjnav.study.peers import acados_status


@pytest.mark.slow
def test_do_mpc_solves_the_trackers_problem_to_the_same_first_input():
    r = nmpc_solve_times("paper-static", overrides=("scenario.time_limit=2.0",), peers=True)
    assert r["dompc"]
    n = len(r["ms"]["nmpc"])
    assert n >= 19 and len(r["ms"]["dompc"]) == n
    assert r["failures"]["dompc"] == 0 and r["failures"]["nmpc"] == 0
    du = np.array(r["ms"]["du_dompc"])
    assert len(du) == n
    # the same OCP: the first inputs agree to the solvers' tolerance (1e-5 here)
    assert np.median(du) < 1e-5 and du.max() < 1e-3


def test_acados_status_says_why_when_it_does_not_import():
    status = acados_status()
    assert status == "available" or status.startswith("not available here (")
