"""Every valid plant x planner x tracker x sensing: the same seed gives identical step records
(dm_control's suite-wide determinism test), and another seed does not.

The serial plant is left out: it runs against a real-time clock (a vehicle emulator on a pty),
so when a frame arrives within a control period is the machine's, not the seed's; two runs of
the same seed there agree in outcome, not bit for bit (tests/test_link_serial.py).
"""

from __future__ import annotations

import itertools
import json

import pytest
from helpers import TINY

from mjnav.build import build_navigator
from mjnav.config import PARTS, load_config
from mjnav.loop import run_episode
from mjnav.record import RunRecord

# fields that hold wall-clock times: they measure the machine, not the run
WALL_FIELDS = ("control_ms", "tracker_solve_ms", "sensing_scan_ms", "sensing_filter_ms")
SIMULATED = ("kinematic", "mujoco")


def _valid(plant: str, sensing: str) -> bool:
    return sensing == "truth" or plant != "kinematic"  # LIDAR needs rays and wheel encoders


COMBOS = [
    (plant, planner, tracker, sensing)
    for plant, planner, tracker, sensing in itertools.product(
        SIMULATED, PARTS["planner"].choices, PARTS["tracker"].choices, PARTS["sensing"].choices
    )
    if _valid(plant, sensing)
]


def _steps(write_toml, tmp_path, combo, seed: int, tag: str) -> list[dict]:
    plant, planner, tracker, sensing = combo
    cfg = load_config(
        str(write_toml(TINY)),
        [
            f'plant.kind="{plant}"',
            f'planner.kind="{planner}"',
            f'tracker.kind="{tracker}"',
            f'sensing.kind="{sensing}"',
            'disturbance.model="d1"',
            "scenario.time_limit=3.0",
            "planner.rfnn.time_budget=60",  # a plan's outcome must not depend on the load
        ],
    )
    record = RunRecord(tmp_path / tag, cfg, seed)
    nav = build_navigator(cfg, seed)
    try:
        run_episode(cfg, nav, record)
    finally:
        nav.plant.close()
        record.close()
    steps = [json.loads(line) for line in (tmp_path / tag / "steps.jsonl").read_text().split("\n")
             if line]  # fmt: skip
    for s in steps:
        for key in WALL_FIELDS:
            s.pop(key, None)
    return steps


def test_every_valid_combination_is_covered():
    assert len(COMBOS) == 18  # 2 x 3 x 2 x 1 with truth, 1 x 3 x 2 x 1 more with lidar
    assert ("kinematic", "rfnn", "nmpc", "lidar") not in COMBOS


@pytest.mark.slow
@pytest.mark.parametrize("combo", COMBOS, ids=["-".join(c) for c in COMBOS])
def test_same_seed_same_step_records(combo, write_toml, tmp_path):
    a = _steps(write_toml, tmp_path, combo, 7, "a")
    b = _steps(write_toml, tmp_path, combo, 7, "b")
    assert len(a) >= 20  # it drove (3 s at 0.1 s)
    assert a == b
    other = _steps(write_toml, tmp_path, combo, 8, "c")
    assert [s["pose"] for s in other] != [s["pose"] for s in a]  # the seed is what decides
