"""Off-screen video of a run: the scenario's MuJoCo world, the robot, the plans, the trail.

Frames are rendered after the run from snapshots taken at every ``1 / fps`` of simulated time:
the MuJoCo plant keeps them while it steps (`MujocoPlant.record_frames`), and a kinematic run
is replayed through the same MuJoCo world from its logged poses (`frames_from_episode`), so both
plants give the same kind of video. Shadows and reflections are off (software rendering is
~5x faster without them). The active plan (blue), the tube around it when the tracker logs a
``tube_radius`` [m] (M3), and the robot's trail (red) are drawn as scene lines, so they are
right for any camera. Written with OpenCV: ``mp4v`` in .mp4, else MJPG in .avi.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjnav.config import Config
from mjnav.errors import UserError
from mjnav.plants.mujoco import FrameLog, MujocoPlant
from mjnav.sim import mujoco  # sets MUJOCO_GL before MuJoCo loads
from mjnav.sim.world_model import WorldModel, build_world, robot_name

LINE_Z = 0.012  # [m] overlays float just above the floor
RAY_RGBA = (1.0, 0.85, 0.1, 0.6)  # LIDAR rays
PARTICLE_RGBA = (0.6, 0.1, 0.8, 1.0)  # particle filter
PARTICLE_SIZE = 0.03  # [m] half-width of a particle's cross
PLAN_RGBA = (0.1, 0.35, 0.95, 1.0)
TUBE_RGBA = (0.1, 0.35, 0.95, 0.5)
TRAIL_RGBA = (0.9, 0.1, 0.1, 1.0)


class VideoUnavailable(UserError):
    """Off-screen rendering or video encoding is not possible here (message says why)."""


def gl_problem() -> str | None:
    """None when off-screen rendering works, else a one-line reason with what to install."""
    backend = os.environ.get("MUJOCO_GL", "")
    try:
        model = mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><geom size='1' type='sphere'/></worldbody></mujoco>"
        )
        renderer = mujoco.Renderer(model, 16, 16)
        renderer.update_scene(mujoco.MjData(model))
        renderer.render()
        renderer.close()
    except Exception as exc:  # any GL failure: missing library, no device, bad MUJOCO_GL
        reason = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        return (
            f"no usable OpenGL for off-screen video (MUJOCO_GL={backend or 'unset'}: {reason}); "
            "install Mesa's EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) "
            "or run with --no-video"
        )
    return None


@dataclass(frozen=True)
class Polyline:
    """Points [m] (n, 2) in the world, drawn as a line ``width`` px wide."""

    points: np.ndarray
    rgba: tuple[float, float, float, float]
    width: float = 3.0


def _add_polyline(scene: mujoco.MjvScene, line: Polyline) -> None:
    pts = np.asarray(line.points, dtype=float)
    if len(pts) < 2:
        return
    rgba = np.asarray(line.rgba, dtype=np.float32)
    for a, b in itertools.pairwise(pts):
        if scene.ngeom >= scene.maxgeom:
            return
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(
            g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba
        )
        mujoco.mjv_connector(
            g,
            mujoco.mjtGeom.mjGEOM_LINE,
            line.width,
            np.array([a[0], a[1], LINE_Z]),
            np.array([b[0], b[1], LINE_Z]),
        )
        scene.ngeom += 1


def _thin(points: np.ndarray, n_max: int) -> np.ndarray:
    if len(points) <= n_max:
        return points
    idx = np.unique(np.linspace(0, len(points) - 1, n_max).round().astype(int))
    return points[idx]


def tube_lines(path: np.ndarray, radius: float) -> list[np.ndarray]:
    """The two edges of a band ``radius`` [m] either side of a path (n, 2)."""
    if len(path) < 2 or radius <= 0:
        return []
    d = np.gradient(path, axis=0)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    normal = np.c_[-d[:, 1], d[:, 0]] / np.where(n > 0, n, 1.0)
    return [path + radius * normal, path - radius * normal]


class VideoWriter:
    """OpenCV writer: ``mp4v`` .mp4, falling back to MJPG .avi when mp4v cannot be opened."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]) -> None:
        import cv2

        self._cv2 = cv2
        path = Path(path)
        self.path = path.with_suffix(".mp4")
        self._w = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
        if not self._w.isOpened():
            self.path = path.with_suffix(".avi")
            self._w = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
        if not self._w.isOpened():
            raise VideoUnavailable(
                f"{path}: OpenCV can write neither mp4v nor MJPG video here "
                "(reinstall opencv-python-headless)"
            )
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        self._w.write(self._cv2.cvtColor(rgb, self._cv2.COLOR_RGB2BGR))
        self.frames += 1

    def close(self) -> None:
        self._w.release()


def render_frames(
    wm: WorldModel,
    frames: FrameLog,
    path: Path,
    *,
    camera: str = "top",
    size: tuple[int, int] = (640, 480),
    overlays=None,
) -> tuple[Path, int]:
    """Render each snapshot of ``frames`` to a video at ``frames.fps``; returns (path, frames).

    ``overlays(t, pose) -> list[Polyline]`` adds lines to the frame at time ``t`` [s].
    ``camera``: ``top`` (the world's orthographic camera) or ``chase`` (the robot's).
    """
    model = wm.model
    data = mujoco.MjData(model)
    cam = "top" if camera == "top" else robot_name("chase")
    width, height = size
    base = model.body(robot_name("base")).id
    renderer = mujoco.Renderer(model, height, width)  # height first
    writer = VideoWriter(path, frames.fps, (width, height))
    try:
        for t, qpos, mocap in zip(frames.times, frames.qpos, frames.mocap_pos, strict=True):
            data.qpos[:] = qpos
            data.mocap_pos[:] = mocap
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=cam)
            scene = renderer.scene
            scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
            scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
            if overlays is not None:
                q = data.xquat[base]
                yaw = np.arctan2(2 * (q[0] * q[3] + q[1] * q[2]), 1 - 2 * (q[2] ** 2 + q[3] ** 2))
                pose = np.array([*data.xpos[base, :2], yaw])
                for line in overlays(t, pose):
                    _add_polyline(scene, line)
            writer.write(renderer.render())
    finally:
        writer.close()
        renderer.close()
    return writer.path, writer.frames


def frames_from_episode(wm: WorldModel, cfg: Config, ep, fps: float) -> FrameLog:
    """Snapshots of a logged run (any plant) at every ``1 / fps`` [s]: poses interpolated,
    wheels turned by the distance each rolled (eqs. 49-50), obstacles where `World` puts them."""
    model = wm.model
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(robot_name("home")).id)
    times = np.array([0.0, *ep.times, ep.final_t])
    poses = np.array([np.asarray(cfg.world.start, float), *ep.poses, ep.final_pose])
    keep = np.r_[True, np.diff(times) > 1e-12]
    times, poses = times[keep], poses[keep]
    th = np.unwrap(poses[:, 2])
    step = np.diff(poses[:, :2], axis=0)
    heading = np.c_[np.cos(th[:-1]), np.sin(th[:-1])]
    ds = np.r_[0.0, np.cumsum((step * heading).sum(axis=1))]  # signed distance rolled
    dth = np.r_[0.0, np.cumsum(np.diff(th))]
    b, r = wm.half_track, wm.wheel_radius
    root = model.joint(robot_name("root")).qposadr[0]
    wheel_q = [model.joint(robot_name(w)).qposadr[0] for w in ("left_wheel", "right_wheel")]
    z0 = float(data.qpos[root + 2])
    log = FrameLog(fps, [], [], [])
    t_end = float(times[-1])
    for k in range(int(np.floor(t_end * fps + 1e-9)) + 1):
        t = k / fps
        x, y, a = (np.interp(t, times, v) for v in (poses[:, 0], poses[:, 1], th))
        s, turn = np.interp(t, times, ds), np.interp(t, times, dth)
        data.qpos[root : root + 3] = (x, y, z0)
        data.qpos[root + 3 : root + 7] = (np.cos(a / 2), 0.0, 0.0, np.sin(a / 2))
        data.qpos[wheel_q[0]] = (s - b * turn) / r
        data.qpos[wheel_q[1]] = (s + b * turn) / r
        wm.set_mocap(data, t)
        log.times.append(t)
        log.qpos.append(data.qpos.copy())
        log.mocap_pos.append(data.mocap_pos.copy())
    return log


def sensing_lines(trace, t: float, pose: np.ndarray) -> list[Polyline]:
    """The LIDAR rays of the last scan at or before ``t`` [s], drawn from the robot's pose,
    and the particles of the filter then (small crosses). ``trace``: `SensingTrace` items."""
    times = [tr.t for tr in trace]
    i = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
    if i < 0:
        return []
    tr = trace[i]
    x, y, th = (float(v) for v in pose)
    c, s = np.cos(th), np.sin(th)
    ox, oy = x + c * tr.offset[0] - s * tr.offset[1], y + s * tr.offset[0] + c * tr.offset[1]
    out = []
    for a, r, ok in zip(tr.angles, tr.ranges, tr.valid, strict=True):
        if ok:
            end = (ox + r * np.cos(th + a), oy + r * np.sin(th + a))
            out.append(Polyline(np.array([(ox, oy), end]), RAY_RGBA, 1.0))
    h = PARTICLE_SIZE
    for px, py in tr.particles:
        out.append(Polyline(np.array([(px - h, py), (px + h, py)]), PARTICLE_RGBA, 2.0))
        out.append(Polyline(np.array([(px, py - h), (px, py + h)]), PARTICLE_RGBA, 2.0))
    return out


def episode_overlays(ep, *, trail: bool = True, tube_radius: float | None = None, trace=None):
    """``overlays(t, pose)`` for `render_frames`: the plan active at ``t``, the tube around it
    (the ``tube_radius`` [m] the tracker logged at that step, else ``tube_radius``), the
    trail of poses up to ``t``, and with a sensing ``trace`` (LIDAR) the rays and particles."""
    starts = np.array([p.times[0] for p in ep.plans]) if ep.plans else np.zeros(0)
    times = np.asarray(ep.times, dtype=float)
    poses = np.array(ep.poses)[:, :2] if ep.poses else np.zeros((0, 2))
    tubes = [info.get("tube_radius", tube_radius) for info in ep.tracker_info]

    def overlays(t: float, pose: np.ndarray) -> Sequence[Polyline]:
        out: list[Polyline] = []
        i = int(np.searchsorted(starts, t + 1e-9, side="right")) - 1
        if i >= 0:
            plan_xy = _thin(ep.plans[i].states[:, :2], 400)
            out.append(Polyline(plan_xy, PLAN_RGBA, 3.0))
            k = int(np.searchsorted(times, t + 1e-9, side="right")) - 1
            radius = tubes[k] if 0 <= k < len(tubes) else None
            if radius:
                out += [Polyline(e, TUBE_RGBA, 2.0) for e in tube_lines(plan_xy, float(radius))]
        if trail:
            n = int(np.searchsorted(times, t + 1e-9, side="right"))
            if n:
                out.append(Polyline(_thin(np.vstack([poses[:n], pose[:2]]), 600), TRAIL_RGBA, 2.0))
        if trace:
            out += sensing_lines(trace, t, pose)
        return out

    return overlays


def write_episode_video(cfg: Config, ep, plant, path: Path, sensing=None) -> tuple[Path, int]:
    """The video of one run: the MuJoCo plant's own snapshots, or a replay of a kinematic run
    through the scenario's MuJoCo world. Returns (the file written, its number of frames)."""
    mj = cfg.plant.mujoco
    size = (mj.video_width, mj.video_height)
    if isinstance(plant, MujocoPlant) and plant.frames is not None:
        wm, frames = plant.wm, plant.frames
    else:
        wm = build_world(cfg, offscreen=size)
        frames = frames_from_episode(wm, cfg, ep, mj.video_fps)
    tube = cfg.tracker.nmpc.tube_radius if cfg.tracker.kind == "nmpc" else None
    overlays = episode_overlays(ep, tube_radius=tube, trace=getattr(sensing, "trace", None))
    return render_frames(wm, frames, path, camera=mj.video_camera, size=size, overlays=overlays)
