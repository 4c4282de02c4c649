"""mjnav.metrics: clearance per step, the safety margin's violations, the aggregate."""

from __future__ import annotations

import numpy as np
import pytest

from mjnav.config import config_from_dict
from mjnav.loop import Episode
from mjnav.metrics import aggregate, run_metrics
from mjnav.types import Outcome

CFG = config_from_dict(
    {
        "world": {
            "bounds": [-5.0, 5.0, -5.0, 5.0],
            "start": [-2.0, 0.0, 0.0],
            "target": {"position": [2.0, 0.0]},
            "obstacles": [{"shape": "box", "center": [0.0, 1.0], "size": [1.0, 1.0]}],
        },
        "robot": {"radius": 0.25, "safety_margin": 0.05},
    }
)


def _episode(ys: list[float]) -> Episode:
    """A straight pass under the box (its lower face at y = 0.5) at the given offsets."""
    xs = np.linspace(-0.4, 0.4, len(ys))  # under the face (x from -0.5 to 0.5)
    ep = Episode(outcome=Outcome.REACHED)
    ep.times = list(0.1 * np.arange(1, len(ys) + 1))
    ep.poses = [np.array([x, y, 0.0]) for x, y in zip(xs, ys, strict=True)]
    ep.references = list(ep.poses)
    ep.final_pose, ep.final_t = np.array([2.0, 0.0, 0.0]), ep.times[-1]
    return ep


def test_clearance_violations_count_the_steps_inside_the_margin():
    # footprint gaps under the box's face: 0.5 - y - 0.25
    ys = [0.0, 0.15, 0.19, 0.21, 0.24, 0.1]  # gaps 0.25, 0.10, 0.06, 0.04, 0.01, 0.15
    m = run_metrics(CFG, _episode(ys), 0)
    assert m["clearance_violations"] == 2  # 0.04 and 0.01 m are inside the 0.05 m margin
    assert m["min_clearance_m"] == pytest.approx(0.01, abs=1e-12)
    start_gap = np.hypot(1.5, 0.5) - 0.25  # (-2, 0) to the box's corner (-0.5, 0.5)
    gaps = [start_gap] + [0.25 - y for y in ys]
    assert m["clearance_p05_m"] == pytest.approx(np.percentile(gaps, 5), abs=1e-12)


def test_aggregate_has_the_mean_violations_and_the_worst_runs_clearance():
    runs = [run_metrics(CFG, _episode([0.0] * 5 + [y]), s) for s, y in enumerate([0.0, 0.22])]
    agg = aggregate(runs)
    assert [r["clearance_violations"] for r in runs] == [0, 1]
    assert agg["clearance_violations_mean"] == 0.5
    assert agg["min_clearance_m_p05"] == pytest.approx(
        np.percentile([r["min_clearance_m"] for r in runs], 5)
    )
