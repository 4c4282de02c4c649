"""LIDAR sensing: wheel odometry + LIDAR scan -> particle filter -> pose estimate, scene, y.

Behind the `Sensing` verb: from the plant's state it reads only the time and the wheel
encoders (``PlantState.wheel_angle``); the scan and the target come from the plant's sensors
(`Plant.sensors`: the raycast LIDAR and the beacon of `mjnav.sensing.lidar`, or the vehicle's
scans over the link, with the target where the map puts it, `mjnav.sensing.remote`). The
scene is the map's static obstacles (known in advance, as the map is) plus the circles
detected in the scan; the target is where the beacon's range and bearing put it from the
estimated pose; y of eq. 53 is measured from the estimate against that scene. Nothing here
reads the simulator's pose or its moving obstacles.

``info`` (logged as ``sensing_*`` in every step record) carries the filter's health: effective
sample size, particle count, mean beam likelihood, the "lost" flag, and the time taken.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mjnav.config import SensingConfig
from mjnav.errors import LocalizationLost
from mjnav.maps.online import OnlineMap
from mjnav.measurement import measure, measure_along
from mjnav.sensing.base import Sensors
from mjnav.sensing.lidar import Scan
from mjnav.sensing.obstacles import CircleTracker, detect_circles
from mjnav.sensing.occupancy import build_occupancy
from mjnav.sensing.particle_filter import ParticleFilter
from mjnav.sensing.remote import MapGoal
from mjnav.types import Perception, PlantState, Scene
from mjnav.world import Shape, ShapeDistances, World

if TYPE_CHECKING:
    from mjnav.maps.field import DistanceField


@dataclass(frozen=True)
class SensingTrace:
    """One scan as the video draws it: thinned beams (sensor frame) and particle positions."""

    t: float  # [s]
    angles: np.ndarray  # [rad]
    ranges: np.ndarray  # [m]
    valid: np.ndarray
    offset: tuple[float, float]  # [m] sensor in the robot's base frame
    particles: np.ndarray  # [m] (n, 2) world positions


def rounded_ranges(ranges: np.ndarray, valid: np.ndarray, digits: int = 4) -> list:
    """``[round(float(r), digits) if ok and np.isfinite(r) else None ...]`` of the beams, at
    NumPy's speed. ``rint(r 10^d) / 10^d`` is Python's correctly rounded ``round`` wherever
    the scaled value lies farther than 1e-6 from a half and below 2^30 (its rounding error,
    under 2^-23, then cannot carry it across the half: the decimal rounding is that
    integer, and the quotient the double nearest to it, as ``round`` returns); the rest go
    through ``round`` itself (tested against it)."""
    r = np.asarray(ranges, dtype=float)
    ok = np.asarray(valid, dtype=bool) & np.isfinite(r)
    scale = 10.0**digits
    y = np.where(ok, r, 0.0) * scale  # (no return: not rounded, and no inf to warn of)
    near = ~(np.abs(np.abs(y - np.floor(y)) - 0.5) > 1e-6) | ~(np.abs(y) < 2.0**30)
    out = (np.rint(y) / scale).tolist()
    for i in np.flatnonzero(near & ok).tolist():
        out[i] = round(float(r[i]), digits)
    return [v if m else None for v, m in zip(out, ok.tolist(), strict=True)]


def _spread(cov: np.ndarray) -> float:
    """[m] sqrt of the trace of the position block of a pose covariance (as NumPy's
    ``sqrt(max(trace(cov[:2, :2]), 0))``: the trace of two is their sum)."""
    return math.sqrt(max(float(cov[0, 0]) + float(cov[1, 1]), 0.0))


class LidarSensing:
    """Particle-filter localisation and scan obstacles; see the module docstring."""

    def __init__(
        self,
        sensing: SensingConfig,
        world: World,
        sensors: Sensors,
        rng: np.random.Generator,
        *,
        robot_radius: float,
        start: tuple[float, float, float],
        field: DistanceField | None = None,
        online: OnlineMap | None = None,
    ) -> None:
        """``sensors``: the plant's (`Plant.sensors`); without a target sensor the target is
        where the map (``world``) puts it. ``start``: the user's guess of the initial pose,
        known to +- ``localization.initial_xy`` / ``initial_theta``. ``field``: the map's
        distance field (of ``world``'s static obstacles), handed on in every scene.
        ``online``: the map built from the scans instead (``sensing.map = "online"``, see
        `sense_online`): no static obstacle is known in advance."""
        loc = sensing.localization
        lidar = sensors.lidar
        self.loc, self.lidar, self.rng = loc, lidar, rng
        self.beacon = sensors.goal if sensors.goal is not None else MapGoal(world)
        self.start = np.asarray(start, dtype=float)
        self.field = field
        self.max_range = sensing.max_range
        self.r, self.b = sensors.wheel_radius, sensors.half_track
        # the map (an online map knows none of it in advance)
        self.static: tuple[Shape, ...] = () if online else tuple(world.static_obstacles())
        self._static_arrays = ShapeDistances(self.static)  # (eq. 53's nearest, every step)
        self.bounds = world.bounds
        self.grid = build_occupancy(self.bounds, self.static, loc.resolution)
        self.pf = ParticleFilter(
            loc, self.grid, rng, max_range=lidar.cfg.max_range, free_clearance=robot_radius
        )
        self.full_circle = lidar.cfg.fov >= 2 * np.pi - 1e-9
        self.tracker = CircleTracker()
        self.detected: list[Shape] = []
        self.velocities = np.zeros((0, 2))
        self.scan: Scan | None = None
        self._enc: np.ndarray | None = None
        self._lost_since: float | None = None
        self._scan_t = -np.inf
        self._t_start: float | None = None
        self.trace: list[SensingTrace] = []  # thinned scans and particles, for the video
        self.online = online
        self._odo = self.start.copy()  # the dead-reckoned pose (online map)
        self._map_logged = -np.inf  # [s] when the online map last went into the record
        self._parts: tuple | None = None  # `_scene_parts`: (its key, what it made of it)

    # ------------------------------------------------------------------ the verb

    def sense(self, state: PlantState) -> Perception:
        if self.online is not None:
            return self.sense_online(state)
        t = state.t
        if self._enc is None:  # first call (after reset): the prior, the encoders' zero
            self._start()
        enc = self._encoders(state)
        late = self.lidar.delayed  # its scans were taken before they are read (over a link)
        if not late:  # a scan taken now: the filter moves to now first
            self.pf.predict(*self._odometry(enc))
        info: dict[str, Any] = {}
        tic = time.perf_counter()
        scan = self.lidar.scan(t)
        info["scan_ms"] = 1e3 * (time.perf_counter() - tic)
        fresh = scan.t > self._scan_t
        # a late scan carries the encoder reading it was taken at: the filter moves to where
        # it was taken, weighs it there, then moves on to now
        stamped = late and fresh and scan.wheel_angle is not None
        if late:
            self.pf.predict(*self._odometry(scan.wheel_angle if stamped else enc))
        if fresh:
            self._scan_t = scan.t
            self.scan = scan
            tic = time.perf_counter()
            self.pf.update(scan)
            info["filter_ms"] = 1e3 * (time.perf_counter() - tic)
            est = self.pf.estimate()
            self._detect(scan, est, t)  # seen from where it was taken
            info.update(self._remember(scan, est))
        if stamped:
            self.pf.predict(*self._odometry(enc))
        # the estimate (the filter unchanged since `est` was taken: the same value)
        pose = est.copy() if fresh and not stamped else self.pf.estimate()
        target, dg, thg = self.beacon.locate(pose, t)
        obstacles, vel, static = self._scene_parts()
        scene = Scene(t, target, obstacles, self.bounds, vel, self.field, static)
        # (d_g, theta_g: the beacon's own reading; the geometry gives the same up to round-off)
        y = measure(pose, target, obstacles, self.max_range, self._static_arrays, (dg, thg))
        h = self.pf.health
        self._check_scans(t)
        self._check_lost(h.lost, t)
        info.update(
            ess=h.ess,
            particles=h.particles,
            likelihood=h.likelihood,
            w_fast=h.w_fast,
            w_slow=h.w_slow,
            lost=h.lost,
            resampled=h.resampled,
            injected=h.injected,
            beams=h.beams,
            obstacles=len(self.detected),
            spread_m=_spread(self.pf.covariance(pose)),
        )
        return Perception(pose, y, scene, info)

    def sense_online(self, state: PlantState) -> Perception:
        """``sensing.map = "online"``: the pose by wheel odometry from the start (the map's
        frame is the one the robot starts in; a particle filter needs a map to weigh scans
        against, and scan matching against the map being built is SLAM, which this does not
        do), every fresh scan integrated into the `OnlineMap` from that pose; the scene's
        static world is the map's field and nothing else (no obstacle is known in advance)."""
        assert self.online is not None
        t = state.t
        if self._enc is None:
            self._odo = self.start.copy()
            self.lidar.reset()
            self._scan_t = -np.inf
            self._t_start = None
            self._map_logged = -np.inf
        ds, dth = self._odometry(self._encoders(state))
        th = self._odo[2] + 0.5 * dth  # the midpoint heading of the arc
        self._odo = np.array(
            [self._odo[0] + ds * np.cos(th), self._odo[1] + ds * np.sin(th),
             float(np.arctan2(np.sin(self._odo[2] + dth), np.cos(self._odo[2] + dth)))]
        )  # fmt: skip
        pose = self._odo.copy()
        info: dict[str, Any] = {}
        tic = time.perf_counter()
        scan = self.lidar.scan(t)
        info["scan_ms"] = 1e3 * (time.perf_counter() - tic)
        if scan.t > self._scan_t:
            self._scan_t = scan.t
            self.scan = scan
            c, s_ = np.cos(pose[2]), np.sin(pose[2])
            ox, oy = scan.offset
            sensor = pose[:2] + np.array([c * ox - s_ * oy, s_ * ox + c * oy])
            tic = time.perf_counter()
            info["map_changed"] = self.online.integrate(
                sensor, pose[2] + scan.angles, scan.ranges, scan.valid, scan.max_range
            )
            info["map_ms"] = 1e3 * (time.perf_counter() - tic)
        field = self.online.field
        target, dg, thg = self.beacon.locate(pose, t)
        scene = Scene(t, target, (), self.bounds, np.zeros((0, 2)), field, np.zeros(0, bool))
        y = measure_along(pose[None], scene, self.max_range)[0]
        y[0], y[1] = dg, thg
        self._check_scans(t)
        info.update(map_scans=self.online.scans, map_rebuilds=self.online.rebuilds)
        if info.get("map_changed") and t >= self._map_logged + self.MAP_RECORD_PERIOD - 1e-9:
            self._map_logged = t  # the record's copy of the map (viewers), at most 1 per period
            info["map"] = self.online.snapshot(t)
        return Perception(pose, y, scene, info)

    MAP_RECORD_PERIOD = 1.0  # [s] the online map goes into the record at most this often
    TRACE_RAYS = 4  # every 4th beam is kept for the video
    TRACE_PARTICLES = 150  # at most this many particles are kept for the video
    TRACE_MAX = 20000  # scans kept (about 33 min at 10 Hz)

    def _remember(self, scan: Scan, pose: np.ndarray | None = None) -> dict[str, Any]:
        """One thinning of a fresh scan and of the particles, every ``TRACE_RAYS``-th beam and
        at most ``TRACE_PARTICLES`` particles, kept twice: in the trace for the run's video
        (while it has room), and returned as the run record keeps it (``sensing_scan``,
        ``sensing_particle_poses`` of that step: the beams from the sensor's pose in the
        estimate, no return as None; the particles' x, y, theta), for viewers and `mjnav
        export`. ``pose``: the filter's estimate, when at hand."""
        k = self.TRACE_RAYS
        angles, ranges, valid = scan.angles[::k], scan.ranges[::k], scan.valid[::k]
        parts = self.pf.particles
        if len(parts) > self.TRACE_PARTICLES:
            parts = parts[:: int(np.ceil(len(parts) / self.TRACE_PARTICLES))]
        if len(self.trace) < self.TRACE_MAX:
            self.trace.append(
                SensingTrace(
                    scan.t,
                    angles.copy(),
                    ranges.copy(),
                    valid.copy(),
                    scan.offset,
                    parts[:, :2].copy(),
                )
            )
        pose = self.pf.estimate() if pose is None else pose
        c, s_ = np.cos(pose[2]), np.sin(pose[2])
        ox, oy = scan.offset
        return {
            "scan": {
                "t": scan.t,
                "sensor": [pose[0] + c * ox - s_ * oy, pose[1] + s_ * ox + c * oy, pose[2]],
                "start_angle": float(angles[0]),
                "end_angle": float(angles[-1]),
                "ranges": rounded_ranges(ranges, valid),
                "max_range": scan.max_range,
            },
            "particle_poses": np.round(parts[:, :3], 4),
        }

    def _scene_parts(self) -> tuple[tuple[Shape, ...], np.ndarray | None, np.ndarray | None]:
        """The scene's obstacles (the map's, then the detected), their velocities (with
        ``track_velocities``) and which the field covers: made anew when a scan changed the
        detected ones, shared by the scenes until then (consumers read them; not read-only:
        numba compiles read-only arrays as a type of their own, a first call in the run)."""
        key = (self.detected, self.velocities)
        last = self._parts
        if last is not None and last[0][0] is key[0] and last[0][1] is key[1]:
            return last[1]
        obstacles = self.static + tuple(self.detected)
        vel = None
        if self.loc.track_velocities:
            vel = np.vstack([np.zeros((len(self.static), 2)), self.velocities])
        static = None
        if self.field is not None:  # the map's obstacles are the field's, the detected not
            static = np.arange(len(obstacles)) < len(self.static)
        self._parts = (key, (obstacles, vel, static))
        return obstacles, vel, static

    def obstacles_at(self, t: float) -> list[Shape]:
        """The scene's obstacles as last sensed (the tracker's constraints), moved along their
        estimated velocities to time ``t`` [s]."""
        return [*self.static, *self.detected_at(t)]

    def detected_at(self, t: float) -> list[Shape]:
        """The obstacles detected in the scan (not on the map), moved along their estimated
        velocities to time ``t`` [s]."""
        dt = t - self._scan_t if np.isfinite(self._scan_t) else 0.0  # also back in time
        return [
            Shape("circle", sh.cx + v[0] * dt, sh.cy + v[1] * dt, radius=sh.radius)
            for sh, v in zip(self.detected, self.velocities, strict=True)
        ]

    # ------------------------------------------------------------------ internals

    def _start(self) -> None:
        loc = self.loc
        err = np.array([loc.initial_xy, loc.initial_xy, loc.initial_theta])
        prior = self.start + self.rng.uniform(-1.0, 1.0, 3) * err  # the user's imprecise guess
        self.pf.init_gaussian(prior, tuple(np.maximum(err, 1e-3)))
        self.lidar.reset()
        self._scan_t = -np.inf
        self._t_start: float | None = None

    def _encoders(self, state: PlantState) -> np.ndarray:
        if state.wheel_angle is None:  # a plant whose sensors() promised encoders it lacks
            raise TypeError("LidarSensing: the plant's state has no wheel_angle (encoders)")
        return np.asarray(state.wheel_angle, dtype=float)  # (left, right) [rad]

    def _odometry(self, enc: np.ndarray) -> tuple[float, float]:
        """Arc length [m] and turn [rad] from the last encoder reading to ``enc`` [rad] (left,
        right), eqs. 49-50: v = r (w_r + w_l) / 2, omega = r (w_r - w_l) / (2 b)."""
        e = np.asarray(enc, dtype=float).tolist()  # (in Python floats: the same arithmetic)
        finite = all(map(math.isfinite, e))
        if self._enc is None or not finite:
            self._enc = enc if finite else np.zeros(2)
            return 0.0, 0.0
        prev = np.asarray(self._enc, dtype=float).tolist()
        dl, dr = ((a - b) * self.r for a, b in zip(e, prev, strict=True))
        self._enc = enc
        return float((dr + dl) / 2), float((dr - dl) / (2 * self.b))

    def _detect(self, scan: Scan, pose: np.ndarray, t: float) -> None:
        ok = scan.valid & np.isfinite(scan.ranges)
        # the returns as world points and the map's field there (`Scan.points`, `distance_at`)
        pts, dist = self.grid.returns_at(pose, scan, ok)
        c, s = np.cos(pose[2]), np.sin(pose[2])
        sensor = pose[:2] + np.array([c * scan.offset[0] - s * scan.offset[1],
                                      s * scan.offset[0] + c * scan.offset[1]])  # fmt: skip
        loc = self.loc
        self.detected = detect_circles(
            pts,
            dist,
            sensor,
            obstacle_gap=loc.obstacle_gap,
            cluster_gap=loc.cluster_gap,
            min_points=loc.min_points,
            wrap=self.full_circle,
            margin=loc.detect_margin,
        )
        # tracked velocities always move the tracker's obstacles (obstacles_at); the planner's
        # scene gets them only with track_velocities
        self.velocities = self.tracker.update(self.detected, t).reshape(-1, 2)

    def _check_scans(self, t: float) -> None:
        if self._t_start is None:
            self._t_start = t
        since = max(self._scan_t, self._t_start)
        if t - since > self.loc.scan_timeout + 1e-9:
            raise LocalizationLost(
                f"no new LIDAR scan for {t - since:.2f} s (sensing.localization.scan_timeout = "
                f"{self.loc.scan_timeout} s): the robot would drive on odometry alone"
            )

    def _check_lost(self, lost: bool, t: float) -> None:
        if not lost:
            self._lost_since = None
            return
        if self._lost_since is None:
            self._lost_since = t
        elif t - self._lost_since >= self.loc.lost_timeout:
            raise LocalizationLost(
                f"the particle filter has been lost since t = {self._lost_since:.2f} s "
                f"(fast mean beam likelihood {self.pf.w_fast:.3g} 1/m, slow {self.pf.w_slow:.3g}"
                f" 1/m: below sensing.localization.lost_likelihood = {self.loc.lost_likelihood}"
                f" or lost_ratio = {self.loc.lost_ratio} of the slow one)"
            )
