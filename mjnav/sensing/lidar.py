"""A planar LIDAR cast with ``mj_multiRay`` from the diffbot's ``lidar`` site, and the beacon.

The sensors simulate physics: rays are cast through the simulation (so they see the moving
obstacles where they are), and the beacon measures range and bearing to the target from the
sensor's place. What leaves this module is only what a real sensor gives: ranges, angles, a
no-return flag, a noisy range and bearing. The estimator (`mjnav.sensing.particle_filter`)
never reads the simulator.

Rays read geom group 0 only (obstacles and walls, `mjnav.sim.world_model`): the floor and the
target marker (group 1) and the robot's own geoms (groups 2 and 3) are masked out, so the
robot never sees itself. Ray distances are in units of ``|vec|``: the directions are unit
vectors (field notes), -1 means no hit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjnav.config import LidarConfig
from mjnav.sim import mujoco
from mjnav.sim.world_model import GROUP_OBSTACLE, robot_name

SITE = "lidar"  # the diffbot's LIDAR site (models/diffbot/diffbot.xml)


def geom_mask(*groups: int) -> np.ndarray:
    """The ``geomgroup`` argument of ``mj_ray``: 1 for the groups rays may hit."""
    mask = np.zeros(6, dtype=np.uint8)
    mask[list(groups)] = 1
    return mask


@dataclass(frozen=True)
class Scan:
    """One LIDAR scan in the sensor frame (x forward, the robot's heading).

    ``ranges[i]`` [m] along ``angles[i]`` [rad]; where ``valid`` is False (no return: nothing
    within range, dropout, or below the minimum range) the range reads ``max_range``.
    ``offset`` [m] is the sensor's (x, y) in the robot's base frame. ``wheel_angle`` is the
    encoder reading at the moment the scan was taken when that is not the moment it is used
    (scans over the serial link), so the filter weighs it where the robot was.
    """

    t: float
    angles: np.ndarray
    ranges: np.ndarray
    valid: np.ndarray
    max_range: float
    offset: tuple[float, float] = (0.0, 0.0)
    wheel_angle: np.ndarray | None = None  # [rad] (left, right) encoders when taken, if known

    def points(self, pose: np.ndarray) -> np.ndarray:
        """[m] (n_valid, 2) world points of the returns, seen from ``pose`` [x, y, theta]."""
        x, y, th = (float(p) for p in pose)
        c, s = np.cos(th), np.sin(th)
        a, r = self.angles[self.valid], self.ranges[self.valid]
        bx, by = self.offset[0] + r * np.cos(a), self.offset[1] + r * np.sin(a)
        return np.column_stack([x + c * bx - s * by, y + s * bx + c * by])


def beam_angles(cfg: LidarConfig) -> np.ndarray:
    """[rad] beam angles relative to the heading: a full circle has no duplicate beam."""
    n = cfg.beams
    if cfg.fov >= 2 * np.pi - 1e-12:
        return -np.pi + 2 * np.pi * np.arange(n) / n
    if n == 1:
        return np.zeros(1)
    return np.linspace(-cfg.fov / 2, cfg.fov / 2, n)


class Lidar:
    """Casts one scan per ``1 / rate`` [s] of simulated time; noise from the passed Generator."""

    delayed = False  # a scan is taken at the time it is asked for

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        cfg: LidarConfig,
        rng: np.random.Generator,
        *,
        site: str = robot_name(SITE),
        base: str = robot_name("base"),
    ) -> None:
        if cfg.min_range >= cfg.max_range:
            raise ValueError(
                f"sensing.lidar.min_range = {cfg.min_range} must be below max_range "
                f"= {cfg.max_range}"
            )
        self.model, self.data, self.cfg, self.rng = model, data, cfg, rng
        self.site = model.site(site).id
        self.angles = beam_angles(cfg)
        self.mask = geom_mask(GROUP_OBSTACLE)
        self.period = 1.0 / cfg.rate  # [s]
        body = model.body(base).id
        self.offset = tuple(float(v) for v in model.site_pos[self.site][:2])
        if int(model.site_bodyid[self.site]) != body:
            raise ValueError(f"site {site!r} is not on body {base!r}")
        n = cfg.beams
        self._geom = np.zeros(n, dtype=np.int32)
        self._dist = np.zeros(n)
        self._last: Scan | None = None

    def directions(self) -> np.ndarray:
        """(n, 3) unit ray directions in the world frame, in the plane of the site's heading."""
        xmat = self.data.site_xmat[self.site].reshape(3, 3)
        heading = np.arctan2(xmat[1, 0], xmat[0, 0])
        a = heading + self.angles
        return np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])

    def cast(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact ray distances [m] (-1: no hit within ``max_range``) and hit geom ids (-1).

        Simulation-side (tests and video): the estimator gets `scan`'s output only.
        """
        vec = self.directions()
        mujoco.mj_multiRay(
            m=self.model,
            d=self.data,
            pnt=self.data.site_xpos[self.site].copy(),
            vec=vec.reshape(-1),
            geomgroup=self.mask,
            flg_static=1,
            bodyexclude=-1,
            geomid=self._geom,
            dist=self._dist,
            normal=None,
            nray=len(self.angles),
            cutoff=self.cfg.max_range,
        )
        return self._dist.copy(), self._geom.copy()

    def scan(self, t: float) -> Scan:
        """The scan at simulated time ``t`` [s]: a new one when one is due, else the last."""
        if self._last is not None and t < self._last.t + self.period - 1e-9:
            return self._last
        dist, _ = self.cast()
        cfg = self.cfg
        hit = (dist >= 0) & (dist <= cfg.max_range)
        ranges = np.where(hit, dist, cfg.max_range)
        if cfg.noise > 0:
            ranges = ranges + cfg.noise * self.rng.standard_normal(len(ranges))
        if cfg.dropout > 0:
            hit &= self.rng.random(len(ranges)) >= cfg.dropout
        valid = hit & (ranges >= cfg.min_range) & (ranges < cfg.max_range)
        ranges = np.where(valid, ranges, cfg.max_range)
        self._last = Scan(float(t), self.angles, ranges, valid, cfg.max_range, self.offset)
        return self._last

    def reset(self) -> None:
        self._last = None


class Beacon:
    """Range [m] and bearing [rad] from the robot's base to the target, with Gaussian noise.

    Bearing is relative to the heading (eq. 53's theta_g).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        noise: tuple[float, float],
        rng: np.random.Generator,
        *,
        target: str = "target",
        base: str = robot_name("base"),
    ) -> None:
        self.data, self.noise, self.rng = data, noise, rng
        self.target = model.body(target).id
        self.base = model.body(base).id

    def measure(self) -> tuple[float, float]:
        # in Python floats (libm's atan2, as NumPy's on this build; NumPy's hypot, which is
        # not Python's): the same arithmetic as NumPy's elementwise form
        d = self.data
        xt, yt = d.xpos[self.target, :2].tolist()
        xb, yb = d.xpos[self.base, :2].tolist()
        rx, ry = xt - xb, yt - yb
        xmat = d.xmat[self.base]
        heading = math.atan2(float(xmat[3]), float(xmat[0]))  # (row-major 3 x 3: [1, 0], [0, 0])
        rng_m = float(np.hypot(rx, ry)) + self.noise[0] * float(self.rng.standard_normal())
        bearing = math.atan2(ry, rx) - heading
        bearing += self.noise[1] * float(self.rng.standard_normal())
        # (Python's float % is NumPy's float remainder: the same wrap)
        return max(rng_m, 0.0), math.pi - (math.pi - bearing) % (2 * math.pi)

    def locate(self, pose: np.ndarray, t: float) -> tuple[np.ndarray, float, float]:
        """The target where the reading puts it seen from ``pose`` (the estimate), and the
        reading (range [m], bearing [rad])."""
        dg, thg = self.measure()
        x, y, th = np.asarray(pose, dtype=float)[:3].tolist()
        heading = th + thg
        return np.array([x + dg * math.cos(heading), y + dg * math.sin(heading)]), dg, thg
