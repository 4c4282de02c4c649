"""Off-screen video: ``mjnav run --video`` writes a video OpenCV reads back with one frame per
1/fps of simulated time and frames that change; no usable GL is one line, not a traceback."""

import json

import numpy as np
import pytest

from mjnav.cli import main
from mjnav.sim import mujoco
from mjnav.study import video as video_mod

GL = video_mod.gl_problem() if hasattr(mujoco, "GLContext") else "mujoco has no GLContext"
needs_gl = pytest.mark.skipif(GL is not None, reason=f"no off-screen rendering here: {GL}")

SHORT = """
[scenario]
name = "short"
time_limit = 15.0
[world]
bounds = [-0.8, 2.6, -0.8, 1.4]
start = [0.0, 0.0, 0.0]
target = { position = [1.9, 0.4] }
[[world.obstacles]]
shape = "circle"
center = [1.0, 0.9]
radius = 0.2
path = { waypoints = [[1.0, 0.9], [1.6, 0.9]], speed = 0.3 }
"""


def read_video(path):
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    fps = cap.get(cv2.CAP_PROP_FPS)
    cap.release()
    return np.array(frames), fps


def run_cli(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def check_video(run_dir, fps=30.0, size=(640, 480)):
    result = json.loads((run_dir / "result.json").read_text())
    frames, got_fps = read_video(run_dir / "video.mp4")
    expected = int(np.floor(result["sim_time_s"] * fps + 1e-9)) + 1  # t = 0, 1/fps, ...
    assert len(frames) == expected
    assert got_fps == pytest.approx(fps)
    assert frames.shape[1:] == (size[1], size[0], 3)  # height first
    diffs = np.abs(np.diff(frames.astype(np.int16), axis=0)).mean(axis=(1, 2, 3))
    assert np.mean(diffs > 0) > 0.5  # most consecutive frames change (the robot moves)
    assert np.abs(frames[-1].astype(int) - frames[0]).mean() > 0.5
    return frames, result


@needs_gl
@pytest.mark.slow
def test_mujoco_run_with_video_writes_the_expected_frames(capsys, write_toml, tmp_path):
    path = write_toml(SHORT)
    out = tmp_path / "out"
    code, stdout, err = run_cli(capsys, "run", str(path), "--plant", "mujoco", "--out", str(out))
    assert code == 0, err
    assert "with video" in stdout  # video is on by default with the MuJoCo plant
    frames, result = check_video(out / "seed-0")
    assert result["success"] is True
    # the plan is drawn: blue overlay pixels (the scene itself has no saturated blue line)
    bgr = frames[len(frames) // 3].astype(int)
    blue = (bgr[..., 0] > 180) & (bgr[..., 1] < 120) & (bgr[..., 2] < 80)
    assert blue.sum() > 50


@needs_gl
@pytest.mark.slow
def test_kinematic_run_is_replayed_through_the_mujoco_world(capsys, write_toml, tmp_path):
    path = write_toml(SHORT)
    out = tmp_path / "out"
    code, _, err = run_cli(
        capsys,
        "run",
        str(path),
        "--video",
        "--set",
        'plant.mujoco.video_camera="chase"',
        "--set",
        "plant.mujoco.video_fps=10",
        "--set",
        "plant.mujoco.video_width=320",
        "--set",
        "plant.mujoco.video_height=240",
        "--out",
        str(out),
    )
    assert code == 0, err
    check_video(out / "seed-0", fps=10.0, size=(320, 240))


def test_no_gl_asked_for_video_is_one_line_exit_2(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(video_mod, "gl_problem", lambda: "no usable OpenGL (test); install X")
    code, _, err = run_cli(capsys, "run", "--plant", "mujoco", "--video", "--out", str(tmp_path))
    assert code == 2
    assert err == "mjnav: error: --video: no usable OpenGL (test); install X\n"


def test_no_gl_default_video_warns_and_runs_on(capsys, monkeypatch, write_toml, tmp_path):
    monkeypatch.setattr(video_mod, "gl_problem", lambda: "no usable OpenGL (test); install X")
    out = tmp_path / "out"
    path = write_toml(SHORT)
    code, stdout, err = run_cli(
        capsys, "run", str(path), "--plant", "mujoco", "--no-plot", "--out", str(out)
    )
    assert code == 0
    assert err == "mjnav: warning: no video: no usable OpenGL (test); install X\n"
    assert (out / "seed-0" / "COMPLETE").exists()
    assert not (out / "seed-0" / "video.mp4").exists()
    assert "with video" not in stdout


def test_gl_problem_reports_a_broken_backend_in_one_line(monkeypatch):
    def broken(*args, **kwargs):
        raise mujoco.FatalError("gladLoadGL error\nsecond line")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    msg = video_mod.gl_problem()
    assert msg is not None and "\n" not in msg
    assert "gladLoadGL error" in msg and "apt-get install libegl1" in msg


def test_tube_edges_are_radius_either_side():
    path = np.c_[np.linspace(0, 2, 21), np.zeros(21)]
    left, right = video_mod.tube_lines(path, 0.1)
    np.testing.assert_allclose(left[:, 1], 0.1)
    np.testing.assert_allclose(right[:, 1], -0.1)
    assert video_mod.tube_lines(path, 0.0) == []


def test_sensing_lines_draw_valid_rays_from_the_pose_and_particle_crosses():
    import numpy as np

    from mjnav.sensing.lidar_sensing import SensingTrace
    from mjnav.study.video import PARTICLE_SIZE, sensing_lines

    trace = [
        SensingTrace(
            0.0,
            np.array([0.0, 1.0]),
            np.array([9.0, 9.0]),
            np.array([True, True]),
            (0.0, 0.0),
            np.zeros((0, 2)),
        ),
        SensingTrace(
            0.5,
            np.array([0.0, np.pi / 2, np.pi]),
            np.array([2.0, 1.0, 3.0]),
            np.array([True, False, True]),
            (0.1, 0.0),
            np.array([[3.0, 4.0], [5.0, 6.0]]),
        ),
    ]
    assert sensing_lines(trace, -0.1, np.zeros(3)) == []
    lines = sensing_lines(trace, 0.7, np.array([1.0, 1.0, np.pi / 2]))  # the scan at t = 0.5
    rays, crosses = lines[:2], lines[2:]
    assert len(rays) == 2 and len(crosses) == 4
    origin = np.array([1.0, 1.1])  # the sensor 0.1 m ahead of the base, facing +y
    np.testing.assert_allclose(rays[0].points, [origin, origin + np.array([0.0, 2.0])], atol=1e-12)
    np.testing.assert_allclose(rays[1].points, [origin, origin + np.array([0.0, -3.0])], atol=1e-12)
    np.testing.assert_allclose(
        crosses[0].points, [[3.0 - PARTICLE_SIZE, 4.0], [3.0 + PARTICLE_SIZE, 4.0]], atol=1e-12
    )
