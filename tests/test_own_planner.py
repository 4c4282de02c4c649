"""M13: a success the fallback carried is not the planner's. With the RFNN's EKF disabled (no
initial covariance, no process noise: the random weights of eq. 42 never learn) the RFNN cannot
plan; with the A* fallback the run still reaches, and says A* did it; with `loop.fallback =
none` it ends as plan_failed."""

from __future__ import annotations

import itertools
import json

import pytest

from mjnav.cli import main

NO_EKF = ["--set", "planner.rfnn.p0=1e-12", "--set", "planner.rfnn.q_ekf=0"]
BASE = ["run", "paper-static", "--plant", "kinematic", "--no-plot", *NO_EKF]


def _summary(out) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_without_the_ekf_the_fallback_carries_the_run_and_says_so(capsys, tmp_path):
    assert main([*BASE, "--out", str(tmp_path / "o")]) == 0
    printed = capsys.readouterr().out
    assert "success 1.00; with every plan by rfnn: 0.00 (1 of 1 run(s) needed the fallback)" in (
        printed
    )
    s = _summary(tmp_path / "o")
    run, agg = s["runs"][0], s["aggregate"]
    assert run["success"] and run["plans_by"] == {"astar": run["plans"]}
    assert run["fallback_plans"] == run["plans"] >= 1
    assert agg["success_rate"] == 1.0
    assert agg["success_rate_own_planner"] == 0.0 and agg["runs_with_fallback"] == 1


def test_with_no_fallback_the_planner_alone_fails(capsys, tmp_path):
    argv = [*BASE, "--set", 'loop.fallback="none"', "--out", str(tmp_path / "o")]
    assert main(argv) == 0
    capsys.readouterr()
    s = _summary(tmp_path / "o")
    run = s["runs"][0]
    assert run["outcome"] == "plan_failed" and not run["success"]
    assert run["plans"] == 0 and run["fallback_plans"] == 0
    events = [json.loads(line) for line in (tmp_path / "o" / "seed-0" / "events.jsonl").open()]
    kinds = [e["event"] for e in events]
    assert "fallback" not in kinds and kinds.count("plan_failure") == 20  # max_plan_failures
    assert s["aggregate"]["success_rate_own_planner"] == 0.0


def _events(out) -> list[dict]:
    return [json.loads(line) for line in (out / "seed-0" / "events.jsonl").open()]


def test_the_fallbacks_plan_is_renewed_so_that_the_planner_is_asked_again(capsys, tmp_path):
    """loop.fallback_renew: the first A* plan is renewed 1.0 s after it starts, each next one
    twice as long after (the RFNN keeps failing: 1, 2, 4, 8 s), and the RFNN is asked (and
    fails) before every one of them; with 0 the first A* plan carries the run."""
    assert main([*BASE, "--out", str(tmp_path / "o")]) == 0
    argv = [*BASE, "--set", "loop.fallback_renew=0", "--out", str(tmp_path / "k")]
    assert main(argv) == 0
    capsys.readouterr()
    events = _events(tmp_path / "o")
    plans = [e for e in events if e["event"] == "plan"]
    assert len(plans) >= 4 and {p["planner"] for p in plans} == {"astar"}
    renewed = [b["t"] - a["t"] for a, b in itertools.pairwise(plans) if b["reason"] == "renew"]
    assert len(renewed) >= 3
    assert renewed[:3] == pytest.approx([1.0, 2.0, 4.0], abs=1e-6)
    for p in plans:  # the RFNN failed at the same time, just before
        i = events.index(p)
        assert events[i - 2]["event"] == "plan_failure" and events[i - 2]["planner"] == "rfnn"
        assert events[i - 2]["t"] == p["t"]
    kept = [e for e in _events(tmp_path / "k") if e["event"] == "plan"]
    assert not any(p["reason"] == "renew" for p in kept)
    assert len(kept) < len(plans)
