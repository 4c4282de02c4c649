"""The README's scenario example (a moving circle crossing the way) runs as the README shows it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from mjnav.build import build_navigator
from mjnav.config import load_config
from mjnav.loop import run_episode
from mjnav.types import Outcome

README = Path(__file__).resolve().parent.parent / "README.md"


def _example(tmp_path: Path) -> Path:
    text = README.read_text()
    section = text[text.index("## Scenario format") :]
    toml = re.search(r"```toml\n(.*?)```", section, re.S)
    assert toml is not None, "README: no ```toml block under ## Scenario format"
    path = tmp_path / "example.toml"
    path.write_text(toml.group(1))
    return path


def _outcomes(path: Path, plant: str, seeds: range, nav: list[str]) -> list[Outcome]:
    out = []
    for seed in seeds:
        cfg = load_config(str(path), [f'plant.kind="{plant}"', *nav])
        navigator = build_navigator(cfg, seed)
        try:
            out.append(run_episode(cfg, navigator).outcome)
        finally:
            navigator.plant.close()
    return out


def test_example_is_a_moving_crossing_with_a_d1_disturbance(tmp_path):
    cfg = load_config(str(_example(tmp_path)))
    moving = [o for o in cfg.world.obstacles if o.path is not None]
    assert len(moving) == 1 and cfg.disturbance.model == "d1"
    assert (cfg.planner.kind, cfg.tracker.kind) == ("astar", "pid")


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["kinematic", "mujoco"])
@pytest.mark.parametrize(
    "nav", [[], ['planner.kind="rfnn"', 'tracker.kind="nmpc"']], ids=["as-written", "rfnn-nmpc"]
)
def test_example_reaches_the_target_without_collision(tmp_path, plant, nav):
    """Seeds 0-1 here; `mjnav run` of the example over 20 seeds on both plants, as written and
    with RFNN + NMPC, is in the README's results."""
    outcomes = _outcomes(_example(tmp_path), plant, range(2), nav)
    assert outcomes == [Outcome.REACHED] * 2
