"""``mjnav experiment plants``: both plants, same seeds; a table and an overlay plot."""

import json

from helpers import TINY

from mjnav.cli import main


def test_experiment_plants_writes_table_json_and_overlay(capsys, write_toml, tmp_path):
    path = write_toml(TINY)
    out = tmp_path / "plants"
    code = main(
        ["experiment", "plants", "--scenario", str(path), "--seeds", "2", "--out", str(out)]
    )
    stdout = capsys.readouterr().out
    assert code == 0
    result = json.loads((out / "plants.json").read_text())
    rows = {r["plant"]: r for r in result["rows"]}
    assert set(rows) == {"kinematic", "mujoco"} and result["seeds"] == [0, 1]
    for r in rows.values():
        assert r["scenario"] == "tiny" and r["runs"] == 2 and r["success_rate"] == 1.0
        assert 0 < r["tracking_error_m_mean"] < 0.1
    assert rows["kinematic"]["wheel_slip_m_s_mean"] == 0.0
    assert rows["mujoco"]["wheel_slip_m_s_mean"] > 0.0
    # the two plants differ, but not by much on an easy scenario
    assert rows["kinematic"]["path_length_m_mean"] != rows["mujoco"]["path_length_m_mean"]
    assert abs(rows["kinematic"]["path_length_m_mean"] - rows["mujoco"]["path_length_m_mean"]) < 0.2
    table = (out / "plants.md").read_text()
    assert table.splitlines()[0].startswith("| scenario | plant | runs | success | track[m]")
    assert "| tiny | kinematic | 2 | 1.00 |" in table and "| tiny | mujoco | 2 | 1.00 |" in table
    assert table.strip() in stdout
    assert (out / "overlay-tiny.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for plant in ("kinematic", "mujoco"):
        assert (out / "tiny" / plant / "seed-1" / "COMPLETE").exists()


def test_experiment_plants_rejects_zero_seeds(capsys):
    assert main(["experiment", "plants", "--seeds", "0"]) == 2
    assert capsys.readouterr().err == (
        "mjnav: error: --seeds 0: allowed: an integer from 1 to 100000\n"
    )
