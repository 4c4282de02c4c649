"""M12: each bad input a user reported gives one line on stderr naming the source, the key, the
value (shortened when huge) and what is allowed, exit 2, and runs nothing (issue #15's list)."""

from __future__ import annotations

import pytest
from helpers import TINY

from mjnav.cli import main

FAST = ["--plant", "kinematic", "--planner", "astar", "--tracker", "pid", "--no-video", "--no-plot"]


def _run(capsys, *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err


def _one_line(code: int, err: str) -> str:
    assert code == 2, err
    assert err.startswith("mjnav: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err[len("mjnav: error: ") : -1]


def test_a_file_that_is_not_utf8(capsys, tmp_path):
    path = tmp_path / "g.toml"
    path.write_bytes(b"\xff\xfe")
    msg = _one_line(*_run(capsys, "run", str(path), *FAST, "--out", str(tmp_path / "o")))
    assert (
        msg == f"{path}: not UTF-8 text (byte 0xff at offset 0); a scenario file is TOML, in UTF-8"
    )
    assert not (tmp_path / "o").exists()


REQUIRED = (
    "a scenario must give world.start = [x, y, theta] and world.target (position = [x, y], or a "
    "path); every other key is optional"
)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("", "world"),
        ("[world]\nstart = [0.0, 0.0, 0.0]\n", "world.target"),
        ("[world]\ntarget = { position = [3.0, 0.5] }\n", "world.start"),
    ],
)
def test_the_start_and_target_are_required(capsys, tmp_path, text, key):
    path = tmp_path / "s.toml"
    path.write_text(text)
    msg = _one_line(*_run(capsys, "run", str(path), *FAST, "--out", str(tmp_path / "o")))
    assert msg == f"{path}: {key}: missing; {REQUIRED}"


def test_a_target_given_by_set_counts(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[world]\nstart = [0.0, 0.0, 0.0]\nbounds = [-1.0, 4.0, -1.0, 2.0]\n")
    argv = ["run", str(path), *FAST, "--out", str(tmp_path / "o")]
    code = main([*argv, "--set", "world.target.position=[3.0, 0.5]"])
    capsys.readouterr()
    assert code == 0 and (tmp_path / "o" / "seed-0" / "COMPLETE").exists()


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        (
            "world.bounds=[-1e6,1e6,-1e6,1e6]",
            "<built-in paper-static>: world.bounds = [-1000000.0, 1000000.0, -1000000.0, "
            "1000000.0]: the arena is 2e+06 m x 2e+06 m, 1.6e+15 cells at "
            "world.field_resolution = 0.05 m; allowed: at most 4004001 cells per grid (a 100 m "
            "square at 0.05 m)",
        ),
        (
            "world.bounds=[-1e300,1e300,-1e300,1e300]",
            "<built-in paper-static>: world.bounds = [-1e+300, 1e+300, -1e+300, 1e+300]: the "
            "arena is 2e+300 m x 2e+300 m, inf cells at world.field_resolution = 0.05 m; "
            "allowed: at most 4004001 cells per grid (a 100 m square at 0.05 m)",
        ),
        (
            'world.obstacles=[{shape="circle", center=[0.0, 0.0], radius=1e300}]',
            "<built-in paper-static>: world.obstacles[0].radius = 1e+300: allowed: at most the "
            "arena's diagonal (14.14 m)",
        ),
        (
            "world.start=[100.0, 0.0, 0.5]",
            "<built-in paper-static>: world.start = [100.0, 0.0, 0.5]: the start must lie inside "
            "world.bounds [-1.0, 9.0, -1.0, 9.0]",
        ),
        (
            "scenario.time_limit=1e9",
            "<built-in paper-static>: scenario.time_limit = 1000000000.0: allowed: > 0 and <= "
            "86400",
        ),
        (
            "robot.radius=1" + "0" * 300,
            "<built-in paper-static>: robot.radius = 1e+300: expected a number of at most 2**63 "
            "in magnitude",
        ),
        (
            "tracker.nmpc.horizon=1" + "0" * 400,
            "<built-in paper-static>: tracker.nmpc.horizon = 1e+400: expected a number of at "
            "most 2**63 in magnitude",
        ),
        (
            "robot.radius=1e300",
            "<built-in paper-static>: world.start = [0.0, 0.0, 0.0]: the start is inside the arena "
            "wall (clearance 1 m < robot radius 1e+300 m)",
        ),
    ],
)
def test_values_that_size_an_allocation_or_print_huge(capsys, tmp_path, override, expected):
    out = tmp_path / "o"
    msg = _one_line(*_run(capsys, "run", *FAST, "--set", override, "--out", str(out)))
    assert msg == expected
    assert not out.exists()


@pytest.mark.parametrize("plant", ["kinematic", "mujoco"])
def test_a_huge_arena_never_reaches_the_planner_or_the_renderer(capsys, tmp_path, plant):
    argv = ["run", "--plant", plant, "--no-plot", "--out", str(tmp_path / "o")]
    msg = _one_line(*_run(capsys, *argv, "--set", "world.bounds=[-1e300,1e300,-1e300,1e300]"))
    assert "world.bounds" in msg and "allowed: at most 4004001 cells per grid" in msg


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--seed", "-1"], "--seed -1: allowed: an integer from 0 to 4294967295"),
        (
            ["--seed", "99999999999999999999"],
            "--seed 9.99999e+19: allowed: an integer from 0 to 4294967295",
        ),
        (["--seeds", "0"], "--seeds 0: allowed: an integer from 1 to 100000"),
        (
            ["--seed", "4294967295", "--seeds", "2"],
            "--seed 4294967295 --seeds 2: the last seed 4294967296 is above 4294967295",
        ),
    ],
)
def test_seeds_out_of_range(capsys, tmp_path, argv, expected):
    out = tmp_path / "o"
    assert _one_line(*_run(capsys, "run", *FAST, *argv, "--out", str(out))) == expected
    assert not out.exists()


def test_out_that_cannot_be_a_run_directory(capsys, tmp_path):
    afile = tmp_path / "README.md"
    afile.write_text("mine\n")
    msg = _one_line(*_run(capsys, "run", *FAST, "--out", str(afile)))
    assert msg == f"--out {afile}: exists and is not a directory"
    assert afile.read_text() == "mine\n"
    msg = _one_line(*_run(capsys, "run", *FAST, "--out", "/proc/x"))
    assert msg == "--out /proc/x: cannot write there: No such file or directory"
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    for extra in ([], ["--overwrite"]):
        msg = _one_line(*_run(capsys, "run", *FAST, "--out", str(other), *extra))
        assert (
            msg
            == f"--out {other}: is not empty and holds no mjnav run; give a new or empty directory"
        )
    assert (other / "notes.txt").read_text() == "keep"


def test_a_rerun_into_the_same_out_asks_for_overwrite(capsys, tmp_path, write_toml):
    path = write_toml(TINY)
    out = tmp_path / "o"
    base = ["run", str(path), "--plant", "kinematic", "--planner", "astar", "--tracker", "pid"]
    assert main([*base, "--out", str(out)]) == 0
    capsys.readouterr()
    plots = sorted(p.name for p in out.rglob("*.png"))
    assert plots  # the first run drew its plots
    before = (out / "seed-0" / "steps.jsonl").read_bytes()
    msg = _one_line(*_run(capsys, *base, "--no-plot", "--out", str(out)))
    assert msg == (
        f"--out {out}: holds an earlier run (1 seed record(s)); give --overwrite to replace it, "
        "or another --out"
    )
    assert (out / "seed-0" / "steps.jsonl").read_bytes() == before  # untouched
    assert main([*base, "--no-plot", "--seed", "5", "--out", str(out), "--overwrite"]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in out.iterdir()) == ["seed-5", "summary.json"]  # no stale PNGs
    assert not list(out.rglob("*.png"))


def test_a_directory_is_not_a_scenario(capsys, tmp_path):
    msg = _one_line(*_run(capsys, "run", str(tmp_path), *FAST))
    assert msg == f"{tmp_path}: is a directory; a scenario is a built-in name or a .toml file"


def test_a_plant_check_names_the_scenario(capsys, tmp_path):
    argv = ["run", "--set", "loop.control_period=0.03", "--no-video", "--no-plot"]
    msg = _one_line(*_run(capsys, *argv, "--out", str(tmp_path / "o")))
    assert msg == (
        "<built-in paper-static> (plant.kind = mujoco): loop.control_period = 0.03: the MuJoCo "
        "vehicle needs a whole multiple of its wheel-loop period "
        "plant.mujoco.wheel_loop_period = 0.02 s"
    )


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["--plant", "kinematic", "--port", "/dev/null"],
            "--port /dev/null: applies to --plant serial only (the plant is kinematic)",
        ),
        (
            ["--plant", "mujoco", "--port", "/dev/null"],
            "--port /dev/null: applies to --plant serial only (the plant is mujoco)",
        ),
        (
            ["--plant", "kinematic", "--video"],
            "--video: needs --plant mujoco (the kinematic plant has no scene to render)",
        ),
    ],
)
def test_an_option_for_another_plant_is_an_error(capsys, tmp_path, argv, expected):
    out = tmp_path / "o"
    assert _one_line(*_run(capsys, "run", *argv, "--no-plot", "--out", str(out))) == expected
    assert not out.exists()


def test_an_unknown_experiment_lists_the_experiments(capsys):
    msg = _one_line(*_run(capsys, "experiment", "nosuch"))
    assert msg == (
        "experiment nosuch: no such experiment; available: table2, table3, table4, all, plants, "
        "table5, barn"
    )


@pytest.mark.parametrize("argv", [["run", "--no-plot"], ["vehicle-sim", "--pty"]])
def test_an_environment_variable_mujoco_cannot_use(tmp_path, argv):
    """MUJOCO_GL is read when MuJoCo is imported: a value MuJoCo refuses is one line, exit 2."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "MUJOCO_GL": "bogus"}
    cmd = [sys.executable, "-m", "mjnav", *argv]
    if argv[0] == "run":
        cmd += ["--out", str(tmp_path / "o")]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr == (
        "mjnav: error: environment variable MUJOCO_GL = 'bogus': allowed: egl (mjnav's default "
        "when unset), osmesa, glfw, glx, or disable\n"
    )


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["--out", "README.md"], "--out README.md: exists and is not a directory"),
        (["--out", "/proc/x"], "--out /proc/x: cannot write there: No such file or directory"),
        (["--seed", "-5"], "--seed -5: allowed: an integer from 0 to 4294967295"),
        (["--seeds", "0"], "--seeds 0: allowed: an integer from 1 to 100000"),
    ],
)
def test_experiment_options_out_of_range(capsys, tmp_path, monkeypatch, argv, expected):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "README.md").write_text("mine\n")
    assert _one_line(*_run(capsys, "experiment", "table2", *argv)) == expected
    assert (tmp_path / "README.md").read_text() == "mine\n"
