"""The command line: bad input exits 2 with one line naming the problem; runs write records."""

import json
import subprocess
import sys

import pytest
from helpers import TINY as VALID

from mjnav.cli import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("[world\nstart = [0, 0, 0]", ["malformed TOML"]),
        (VALID + "\n[robot]\nwheels = 3\n", ["robot.wheels = 3", "unknown key"]),
        (VALID + "\n[loop]\nbeta = 'wide'\n", ["loop.beta = 'wide'", "expected a number"]),
        (VALID + "\n[robot]\nradius = -0.2\n", ["robot.radius = -0.2", "allowed: > 0"]),
        (
            VALID.replace("start = [0.0, 0.0, 0.0]", "start = [1.5, 0.2, 0.0]"),
            ["world.start", "the start is inside obstacle world.obstacles[0]"],
        ),
        (
            VALID.replace("position = [3.0, 0.5]", "position = [1.5, 0.0]"),
            ["world.target.position", "the target is inside obstacle world.obstacles[0]"],
        ),
        (
            VALID.replace("start = [0.0, 0.0, 0.0]", "start = [0.0, 0.0]"),
            ["world.start", "expected an array of 3 numbers"],
        ),
    ],
)
def test_bad_scenario_file_exits_2_with_one_line(capsys, write_toml, tmp_path, text, fragments):
    path = write_toml(text)
    code, _out, err = run_cli(capsys, "run", str(path), "--out", str(tmp_path / "o"))
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("mjnav: error: ")
    assert str(path) in err or "malformed" in err
    for frag in fragments:
        assert frag in err
    assert not (tmp_path / "o").exists()  # nothing was run


def test_missing_file(capsys, tmp_path):
    code, _, err = run_cli(capsys, "run", str(tmp_path / "nope.toml"))
    assert code == 2
    assert err == f"mjnav: error: {tmp_path / 'nope.toml'}: no such scenario file\n"


def test_unknown_builtin(capsys):
    code, _, err = run_cli(capsys, "run", "paper-nowhere")
    assert code == 2
    assert (
        "paper-nowhere: no such built-in scenario; built-in: crossing-traffic, doorway, "
        "paper-dynamic" in err
    )


def test_set_override_is_validated(capsys):
    code, _, err = run_cli(capsys, "run", "--set", "robot.radius=-1")
    assert code == 2
    assert "robot.radius = -1: allowed: > 0" in err
    code, _, err = run_cli(capsys, "run", "--set", "robot")
    assert code == 2
    assert "expected key.path=value" in err


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["--plant", "serial", "--port", "/dev/mjnav-no-such-port"],
            "--port /dev/mjnav-no-such-port: cannot open:",
        ),
        (["--plant", "serial", "--port", "bogus://x"], "--port bogus://x: cannot open:"),
        (
            ["--plant", "kinematic", "--sensing", "lidar"],
            "--sensing lidar: needs --plant mujoco or serial (rays and wheel encoders); got "
            "--plant kinematic",
        ),
        (["--disturbance", "d9"], "disturbance.model = 'd9': allowed: none, d1, d2, custom"),
    ],
)
def test_choices_not_built_yet(capsys, tmp_path, argv, message):
    code, _, err = run_cli(capsys, "run", "--out", str(tmp_path / "o"), *argv)
    assert code == 2
    assert message in err


def test_scenarios_lists_one_line_each(capsys):
    code, out, _ = run_cli(capsys, "scenarios")
    assert code == 0
    lines = out.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == [
        "crossing-traffic",
        "doorway",
        "paper-dynamic",
        "paper-indoor",
        "paper-static",
    ]


def test_run_writes_summary_with_schema(capsys, write_toml, tmp_path):
    path = write_toml(VALID)
    out_dir = tmp_path / "out"
    code, out, _ = run_cli(
        capsys,
        "run",
        str(path),
        "--seeds",
        "2",
        "--seed",
        "7",
        "--disturbance",
        "d1",
        "--out",
        str(out_dir),
        "--plant",
        "kinematic",
        "--planner",
        "astar",
        "--tracker",
        "pid",
    )
    assert code == 0
    summary = json.loads((out_dir / "summary.json").read_text())
    assert {
        k: summary[k] for k in ("scenario", "plant", "planner", "tracker", "sensing", "disturbance")
    } == {
        "scenario": "tiny",
        "plant": "kinematic",
        "planner": "astar",
        "tracker": "pid",
        "sensing": "truth",
        "disturbance": "d1",
    }
    assert [r["seed"] for r in summary["runs"]] == [7, 8]
    keys = {
        "seed",
        "success",
        "collided",
        "steps",
        "sim_time_s",
        "wall_time_s",
        "path_length_m",
        "terminal_error_m",
        "tracking_error_m",
        "min_clearance_m",
        "plans",
        "plan_time_s_total",
        "control_time_ms_p50",
        "control_time_ms_p99",
    }
    for run in summary["runs"]:
        assert keys <= set(run)
        assert run["success"] is True
        assert run["terminal_error_m"] <= 0.5
    agg = summary["aggregate"]
    assert agg["success_rate"] == 1.0
    assert agg["steps_mean"] == pytest.approx(sum(r["steps"] for r in summary["runs"]) / 2)
    for seed in (7, 8):
        run_dir = out_dir / f"seed-{seed}"
        assert (run_dir / "COMPLETE").exists()
        assert (run_dir / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        meta = json.loads((run_dir / "meta.json").read_text())
        assert meta["seed"] == seed
        assert set(meta["versions"]) == {"mjnav", "python", "numpy", "mujoco", "casadi"}
        events = [json.loads(x) for x in (run_dir / "events.jsonl").read_text().splitlines()]
        assert events[0]["event"] == "plan" and events[-1]["event"] == "brake"
    assert "mean" in out and "1.00" in out


def test_python_dash_m_entry_point(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "mjnav", "scenarios"], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0
    assert "paper-static" in proc.stdout
    proc = subprocess.run(
        [sys.executable, "-m", "mjnav", "run", "--set", "loop.beta=0"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert proc.stderr == ("mjnav: error: <built-in paper-static>: loop.beta = 0: allowed: > 0\n")
    assert "Traceback" not in proc.stderr
