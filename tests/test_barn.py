"""BARN's worlds: the importer of its Gazebo files, its score, and ``mjnav experiment barn``."""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

import numpy as np
import pytest

from mjnav.cli import main
from mjnav.config import load_config
from mjnav.experiments.barn import ROWS, run_barn, world_files
from mjnav.scenarios.barn import cell_to_world, optimal_length, score

DATA = Path(__file__).parent / "data" / "barn"


def _cylinders(toml: Path) -> np.ndarray:
    cfg = load_config(str(toml))
    return np.array([o.center for o in cfg.world.obstacles])


def _gazebo_world(centres: np.ndarray, moved: tuple[int, float, float]) -> str:
    """A world file in the layout of BARN's: ``unit_cylinder`` models with their own pose, and
    a ``<state>`` block whose pose (as Gazebo saves it) wins; one model is moved there."""
    models = "".join(
        f"<model name='unit_cylinder_{i}'><pose frame=''>{x} {y} 0.5 0 -0 0</pose>"
        "<link name='link'><collision name='collision'><geometry><cylinder>"
        "<radius>0.075</radius><length>1</length></cylinder></geometry></collision></link>"
        "</model>"
        for i, (x, y) in enumerate(centres)
    )
    i, mx, my = moved
    state = f"<state world_name='default'><model name='unit_cylinder_{i}'><pose frame=''>{mx} {my} 0.5 0 0 0</pose></model></state>"  # noqa: E501
    ground = "<model name='ground_plane'><pose>0 0 0 0 0 0</pose></model>"
    return f"<?xml version='1.0'?><sdf version='1.6'><world name='default'>{ground}{models}{state}</world></sdf>"  # noqa: E501


def test_import_barn_converts_worlds_and_path_files(tmp_path):
    centres = _cylinders(DATA / "barn-001.toml")
    worlds = tmp_path / "checkout" / "jackal_helper" / "worlds" / "BARN"
    (worlds / "path_files").mkdir(parents=True)
    (worlds / "world_1.world").write_text(_gazebo_world(centres, (3, -1.234, 7.5)))
    cells = np.array([[13, 0], [13, 1], [14, 2], [14, 3]])
    np.save(worlds / "path_files" / "path_1.npy", cells)
    out = tmp_path / "out"
    assert main(["scenarios", "import-barn", str(tmp_path / "checkout"), "--out", str(out)]) == 0
    got = _cylinders(out / "barn-001.toml")
    want = centres.copy()
    want[3] = (-1.234, 7.5)  # the <state> pose
    assert got.shape == want.shape and np.allclose(got, want, atol=1e-4)
    cfg = load_config(str(out / "barn-001.toml"))
    assert cfg.world.start == (-2.0, 3.0, 1.5707963) and cfg.world.target.position == (-2.0, 13.0)
    index = json.loads((out / "index.json").read_text())
    # BARN's conversion: x = r 0.15 - 0.075 - 4.5, y = c 0.15 + 5.075, start and goal added
    pts = [(-2.0, 3.0)] + [(r * 0.15 - 4.575, c * 0.15 + 5.075) for r, c in cells] + [(-2, 13)]
    length = sum(np.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(pts))
    assert index["1"]["optimal_length_m"] == pytest.approx(length, abs=1e-4)
    assert index["1"]["cylinders"] == len(centres)
    assert optimal_length(cells) == pytest.approx(length)
    assert np.allclose(cell_to_world(cells[:1]), [[13 * 0.15 - 4.575, 5.075]])


def test_import_barn_errors_name_the_file(tmp_path, capsys):
    assert main(["scenarios", "import-barn", str(tmp_path / "nowhere")]) == 2
    assert capsys.readouterr().err == f"mjnav: error: {tmp_path / 'nowhere'}: no such directory\n"
    bad = tmp_path / "c" / "world_4.world"
    bad.parent.mkdir()
    bad.write_text("<sdf><world name='w'><model name='unit_cylinder_0'/></world></sdf>")
    assert main(["scenarios", "import-barn", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert err == f"mjnav: error: {bad}: model 'unit_cylinder_0' has no <pose>\n"


def test_score_is_barns():
    ot = 12.0 / 2.0
    assert score(True, 30.0, 12.0) == pytest.approx(ot / 30.0)
    assert score(True, 5.0, 12.0) == pytest.approx(0.5)  # AT clipped up to 2 OT
    assert score(True, 100.0, 12.0) == pytest.approx(1 / 8)  # clipped down to 8 OT
    assert score(False, 20.0, 12.0) == 0.0


def test_world_files_sorted_by_index_and_bad_names(tmp_path):
    files = world_files([DATA / "barn-250.toml", DATA])
    assert [f.name for f in files] == ["barn-001.toml", "barn-100.toml", "barn-250.toml"]
    assert main(["experiment", "barn", "--worlds", str(tmp_path / "x")]) == 2
    assert main(["experiment", "barn", "--worlds", str(DATA), "--rows", "dwa"]) == 2


def test_each_row_is_the_navigator_it_names():
    got = {}
    for row, sets in ROWS.items():
        cfg = load_config(str(DATA / "barn-001.toml"), list(sets))
        got[row] = (cfg.planner.kind, cfg.tracker.kind, cfg.planner.rfnn.route)
        got[row] += (cfg.planner.rfnn.readings, cfg.planner.rfnn.firing)
    assert got == {
        "rfnn-route": ("rfnn", "nmpc", "grid", "mjnav", "normalised"),
        "rfnn-single": ("rfnn", "nmpc", "none", "paper", "product"),  # the paper's planner
        "rfnn-local": ("rfnn", "nmpc", "none", "mjnav", "normalised"),
        "astar-pid": ("astar", "pid", "grid", "mjnav", "normalised"),  # (RFNN unused)
    }


def test_experiment_barn_writes_its_table(tmp_path):
    out = tmp_path / "barn"
    result = run_barn(
        world_files([DATA / "barn-001.toml"]), out, rows=("astar-pid",), workers=1, plot=True
    )
    run = result["rows"]["astar-pid"]["runs"][0]
    assert run["world"] == 1 and run["optimal_length_m"] == 12.3125
    # AT: when it first came within the goal radius, before it braked to a stop there
    assert 0 < run["arrival_time_s"] < run["sim_time_s"]
    assert run["score"] == pytest.approx(score(run["success"], run["arrival_time_s"], 12.3125))
    assert run["plans_by"] == {"astar": run["plans"]}
    md = (out / "barn.md").read_text()
    assert re.search(r"\| astar-pid \| 1 \| 1\.000 \| 0\.000 \| reached 1 \|", md), md
    assert (out / "barn.png").stat().st_size > 10_000
    assert json.loads((out / "barn.json").read_text())["worlds"] == [1]


def test_experiment_barn_says_which_files_it_wrote(tmp_path, capsys):
    out = tmp_path / "barn"
    args = ["experiment", "barn", "--worlds", str(DATA / "barn-001.toml"), "--rows", "astar-pid"]
    assert main([*args, "--workers", "1", "--out", str(out), "--no-plot"]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert re.fullmatch(rf"wrote {re.escape(str(out / 'barn.md'))}, barn\.json in [0-9.]+ s", last)
    assert sorted(f.name for f in out.glob("barn.*")) == ["barn.json", "barn.md"]


def test_a_success_within_the_goal_radius_only_while_braking_is_timed_at_its_end(tmp_path):
    """BARN 237 with the online map ended 0.4915 m from the target: its recorded poses stay
    outside beta (0.5 m) and it came within it while braking: AT is the run's end, not None
    (which ended the whole experiment in a TypeError)."""
    import json

    from mjnav.experiments.barn import success_time

    (tmp_path / "config.json").write_text(
        json.dumps({"world": {"target": {"position": [5.0, 0.0]}}, "loop": {"beta": 0.5}})
    )
    (tmp_path / "steps.jsonl").write_text(
        "\n".join(
            json.dumps({"t": 0.1 * k, "pose": [4.4 - 0.5 / (k + 1), 0.0, 0.0]}) for k in range(5)
        )
    )
    run = {"success": True, "sim_time_s": 23.4}
    assert success_time(run, tmp_path) == 23.4
    assert success_time({"success": False, "sim_time_s": 9.0}, tmp_path) is None
    (tmp_path / "steps.jsonl").write_text(json.dumps({"t": 0.7, "pose": [4.6, 0.0, 0.0]}))
    assert success_time(run, tmp_path) == pytest.approx(0.7)
