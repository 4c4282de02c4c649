"""The 2D world of a scenario: arena, obstacles (static or moving), target, as functions of time.

Geometry is exact: signed distances to circles and rotated boxes are analytic. Moving obstacles
and the target follow their waypoint paths at constant speed (`PathConfig`); positions at time
``t`` are computed from arc length, so every consumer (plant, sensing, plot, MuJoCo mocap)
sees the same motion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the world is built from its configuration; the loader checks it with it
    from mjnav.config.schema import ObstacleConfig, PathConfig, WorldConfig


def path_position(path: PathConfig, t: float) -> np.ndarray:
    """[m] position on a waypoint path at time ``t`` [s] (constant speed along arc length)."""
    pts = np.asarray(path.waypoints, dtype=float)
    if len(pts) == 1 or path.speed == 0.0:
        return pts[0].copy()
    if path.mode == "loop":
        pts = np.vstack([pts, pts[:1]])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    total = float(seg.sum())
    if total == 0.0:
        return pts[0].copy()
    s = path.speed * max(t, 0.0)
    if path.mode == "stop":
        s = min(s, total)
    elif path.mode == "loop":
        s = s % total
    else:  # pingpong
        s = s % (2 * total)
        if s > total:
            s = 2 * total - s
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
    frac = 0.0 if seg[i] == 0 else (s - cum[i]) / seg[i]
    return pts[i] + frac * (pts[i + 1] - pts[i])


@dataclass(frozen=True)
class Shape:
    """An obstacle at one instant: circle (radius) or box (half extents, yaw)."""

    kind: str
    cx: float
    cy: float
    radius: float = 0.0
    hx: float = 0.0
    hy: float = 0.0
    yaw: float = 0.0

    def signed_distance(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """[m] signed distance from points to the surface (negative inside), vectorised."""
        if type(x) is float and type(y) is float and self.kind == "circle":
            # one point (a NumPy float, as below): the same operations without the arrays
            return np.hypot(x - self.cx, y - self.cy) - self.radius
        dx, dy = np.asarray(x, float) - self.cx, np.asarray(y, float) - self.cy
        if self.kind == "circle":
            return np.hypot(dx, dy) - self.radius
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        qx, qy = np.abs(lx) - self.hx, np.abs(ly) - self.hy
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        inside = np.minimum(np.maximum(qx, qy), 0.0)
        return outside + inside

    def surface(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d, n): the signed distance [m] from points to the surface and its unit outward
        normal (..., 2) there (surface -> point; inside a box, the nearest face's), vectorised:
        the gradient of `signed_distance`, as the RFNN kernel computes it."""
        dx, dy = np.asarray(x, float) - self.cx, np.asarray(y, float) - self.cy
        if self.kind == "circle":
            dist = np.hypot(dx, dy)
            safe = np.maximum(dist, 1e-12)
            return dist - self.radius, np.stack([dx / safe, dy / safe], axis=-1)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        qx, qy = np.abs(lx) - self.hx, np.abs(ly) - self.hy
        ox, oy = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
        out = np.hypot(ox, oy)
        d = out + np.minimum(np.maximum(qx, qy), 0.0)
        sx, sy = np.where(lx >= 0, 1.0, -1.0), np.where(ly >= 0, 1.0, -1.0)
        inside = out <= 1e-12
        so = np.maximum(out, 1e-12)
        nlx = np.where(inside, np.where(qx >= qy, sx, 0.0), sx * ox / so)
        nly = np.where(inside, np.where(qx >= qy, 0.0, sy), sy * oy / so)
        return d, np.stack([c * nlx - s * nly, s * nlx + c * nly], axis=-1)

    def closest_point(self, px: float, py: float) -> np.ndarray:
        """[m] the point of the surface closest to (px, py)."""
        dx, dy = px - self.cx, py - self.cy
        if self.kind == "circle":
            n = np.hypot(dx, dy)
            if n == 0.0:
                return np.array([self.cx + self.radius, self.cy])
            return np.array([self.cx + dx / n * self.radius, self.cy + dy / n * self.radius])
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        if abs(lx) <= self.hx and abs(ly) <= self.hy:  # inside: project to the nearest face
            if self.hx - abs(lx) < self.hy - abs(ly):
                lx = np.copysign(self.hx, lx)
            else:
                ly = np.copysign(self.hy, ly)
        else:
            lx, ly = np.clip(lx, -self.hx, self.hx), np.clip(ly, -self.hy, self.hy)
        return np.array([self.cx + c * lx - s * ly, self.cy + s * lx + c * ly])


class ShapeDistances:
    """Shapes as arrays: the signed distances from one point to all of them in one pass
    (`distances`), each as `Shape.signed_distance` computes it (the same operations, element
    by element: NumPy's hypot, libm's cos and sin). Its own columns (contiguous centres, the
    circles' and the boxes' masks made once), not the numba kernels' `mjnav.maps.field.
    ShapeArrays`: read from those, a call costs 1.5-3 us more, twice a control step."""

    def __init__(self, shapes: list[Shape] | tuple[Shape, ...]) -> None:
        self.shapes = tuple(shapes)
        self.n = len(self.shapes)
        col = [np.array([getattr(sh, k) for sh in self.shapes], dtype=float)
               for k in ("cx", "cy", "radius", "hx", "hy", "yaw")]  # fmt: skip
        self.cx, self.cy, self.radius, self.hx, self.hy, yaw = col
        self.circle = np.array([sh.kind == "circle" for sh in self.shapes], dtype=bool)
        self.all_circles = bool(self.circle.all())
        self.box = ~self.circle
        self.cos, self.sin = np.cos(yaw[self.box]), np.sin(yaw[self.box])

    def distances(self, px: float, py: float) -> np.ndarray:
        """[m] (n,) `Shape.signed_distance` of the point (px, py) to each shape, in order."""
        dx, dy = px - self.cx, py - self.cy
        if self.all_circles:
            return np.hypot(dx, dy) - self.radius
        d = np.empty(self.n)
        c, b = self.circle, self.box
        d[c] = np.hypot(dx[c], dy[c]) - self.radius[c]
        bx, by, co, si = dx[b], dy[b], self.cos, self.sin
        lx, ly = co * bx + si * by, -si * bx + co * by
        qx, qy = np.abs(lx) - self.hx[b], np.abs(ly) - self.hy[b]
        outside = np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0))
        d[b] = outside + np.minimum(np.maximum(qx, qy), 0.0)
        return d


def _shape(ob: ObstacleConfig, center: np.ndarray) -> Shape:
    if ob.shape == "circle":
        return Shape("circle", float(center[0]), float(center[1]), radius=ob.radius)
    return Shape(
        "box", float(center[0]), float(center[1]), hx=ob.size[0] / 2, hy=ob.size[1] / 2, yaw=ob.yaw
    )


class World:
    """Arena, obstacles and target of a scenario, evaluated at a time ``t`` [s]."""

    def __init__(self, cfg: WorldConfig) -> None:
        self.cfg = cfg
        self.bounds = cfg.bounds
        self._static = [
            _shape(ob, np.asarray(ob.center, float)) for ob in cfg.obstacles if ob.path is None
        ]
        self._moving_index = [i for i, ob in enumerate(cfg.obstacles) if ob.path is not None]
        # per obstacle: its shape as `obstacles_at` builds it when it does not move, else None
        self._all_static = [
            _shape(ob, np.asarray(ob.center)) if ob.path is None else None for ob in cfg.obstacles
        ]
        # every obstacle at once, when none moves (`clearance` at every step of a run)
        self._arrays = None if self._moving_index else ShapeDistances(self._all_static)

    @property
    def moving_indices(self) -> list[int]:
        """Indices (into ``cfg.obstacles``) of the obstacles that move."""
        return list(self._moving_index)

    @property
    def n_obstacles(self) -> int:
        return len(self.cfg.obstacles)

    @property
    def has_moving(self) -> bool:
        return bool(self._moving_index) or self.cfg.target.path is not None

    def is_moving(self, i: int) -> bool:
        return self.cfg.obstacles[i].path is not None

    def obstacles_at(self, t: float) -> list[Shape]:
        out = []
        for ob in self.cfg.obstacles:
            center = path_position(ob.path, t) if ob.path is not None else np.asarray(ob.center)
            out.append(_shape(ob, center))
        return out

    def moving_obstacles_at(self, t: float) -> list[Shape]:
        """The obstacles that move, where they are at ``t`` (those a static field misses)."""
        return [
            _shape(self.cfg.obstacles[i], path_position(self.cfg.obstacles[i].path, t))
            for i in self._moving_index
        ]

    def obstacle_velocities(self, t: float, h: float = 1e-3) -> np.ndarray:
        """[m/s] (n, 2) velocity of each obstacle centre at ``t`` (central difference)."""
        a, b = self.obstacles_at(max(t - h, 0.0)), self.obstacles_at(t + h)
        span = t + h - max(t - h, 0.0)
        return np.array(
            [[(q.cx - p.cx) / span, (q.cy - p.cy) / span] for p, q in zip(a, b, strict=True)]
        ).reshape(-1, 2)

    def static_obstacles(self) -> list[Shape]:
        return list(self._static)

    def target_position(self, t: float) -> np.ndarray:
        tgt = self.cfg.target
        return (
            path_position(tgt.path, t) if tgt.path is not None else np.asarray(tgt.position, float)
        )

    def wall_distance(self, px: float, py: float) -> float:
        """[m] distance from a point inside the arena to its edge (negative outside)."""
        xmin, xmax, ymin, ymax = self.bounds
        return float(min(px - xmin, xmax - px, py - ymin, ymax - py))

    def clearance(self, p: tuple[float, float] | np.ndarray, t: float) -> tuple[float, int]:
        """[m] distance from a point to the nearest obstacle surface or arena wall.

        Returns (distance, index of the obstacle, -1 for the wall). Negative inside.
        """
        px, py = float(p[0]), float(p[1])
        best, idx = self.wall_distance(px, py), -1
        if self._arrays is not None:  # the loop's answer: the first nearest, if nearer
            if self._arrays.n:
                d = self._arrays.distances(px, py)
                i = int(d.argmin())
                if d[i] < best:
                    best, idx = float(d[i]), i
            return best, idx
        for i, sh in enumerate(self._shapes_at(t)):
            d = float(sh.signed_distance(px, py))
            if d < best:
                best, idx = d, i
        return best, idx

    def _shapes_at(self, t: float) -> list[Shape]:
        """`obstacles_at`, the static shapes built once (the same shapes: frozen)."""
        if self._moving_index:
            return [
                _shape(ob, path_position(ob.path, t)) if ob.path is not None else sh
                for ob, sh in zip(self.cfg.obstacles, self._all_static, strict=True)
            ]
        return self._all_static

    def clearance_along(self, points: np.ndarray, times: np.ndarray) -> np.ndarray:
        """[m] `clearance` of each point (N, 2) at its own time (N,), vectorised: exact, as
        `clearance` (walls included, negative inside)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        times = np.asarray(times, dtype=float).reshape(-1)
        x, y = pts[:, 0], pts[:, 1]
        xmin, xmax, ymin, ymax = self.bounds
        d = np.minimum(np.minimum(x - xmin, xmax - x), np.minimum(y - ymin, ymax - y))
        for sh in self._static:
            d = np.minimum(d, sh.signed_distance(x, y))
        for i in self._moving_index:
            ob = self.cfg.obstacles[i]
            centres = np.array([path_position(ob.path, t) for t in times]).reshape(-1, 2)
            moved = _shape(ob, np.zeros(2))
            d = np.minimum(d, moved.signed_distance(x - centres[:, 0], y - centres[:, 1]))
        return d

    def nearest_obstacle(self, p: np.ndarray, t: float) -> tuple[float, np.ndarray | None, int]:
        """Nearest obstacle surface (walls of the arena excluded): (distance, point, index)."""
        px, py = float(p[0]), float(p[1])
        best, point, idx = np.inf, None, -1
        for i, sh in enumerate(self.obstacles_at(t)):
            d = float(sh.signed_distance(px, py))
            if d < best:
                best, point, idx = d, sh.closest_point(px, py), i
        return best, point, idx

    def signed_distance_grid(
        self, xs: np.ndarray, ys: np.ndarray, t: float, static_only: bool = False
    ) -> np.ndarray:
        """[m] clearance on the grid ``xs`` (columns) x ``ys`` (rows), walls included."""
        shapes = self.static_obstacles() if static_only else self.obstacles_at(t)
        return clearance_grid(xs, ys, self.bounds, shapes)


def clearance_grid(
    xs: np.ndarray,
    ys: np.ndarray,
    bounds: tuple[float, float, float, float],
    shapes: list[Shape] | tuple[Shape, ...],
) -> np.ndarray:
    """[m] distance to the nearest obstacle surface or arena wall at each grid point (rows = ys)."""
    gx, gy = np.meshgrid(xs, ys)
    xmin, xmax, ymin, ymax = bounds
    d = np.minimum.reduce([gx - xmin, xmax - gx, gy - ymin, ymax - gy])
    for sh in shapes:
        d = np.minimum(d, sh.signed_distance(gx, gy))
    return d
