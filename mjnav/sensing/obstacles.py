"""Obstacles from the scan: the points the static map does not explain, clustered into circles.

Scan points (world frame, from the estimated pose) farther than ``obstacle_gap`` from every
mapped surface (the likelihood field) belong to something the map does not hold: a moving
obstacle. Neighbouring beams' points closer than ``cluster_gap`` form one cluster (the last
and the first beam of a full circle are neighbours); each cluster of at least ``min_points``
becomes a circle by an algebraic least-squares fit (Kasa 1976) refined by a few Gauss-Newton
steps on the geometric distances, or, when the arc is too flat for that, by the points'
centroid pushed away from the sensor by half the cluster's width.
`CircleTracker` gives each circle a velocity from the previous scan's nearest circle.
"""

from __future__ import annotations

import numpy as np

from mjnav.world import Shape

MIN_RADIUS = 0.05  # [m] smallest circle reported
MAX_RADIUS = 1.5  # [m] a fit larger than this is a flat arc: fall back to the centroid


def cluster(points: np.ndarray, gap: float, wrap: bool) -> list[np.ndarray]:
    """Runs of consecutive points with neighbours closer than ``gap`` [m] (index arrays)."""
    n = len(points)
    if n == 0:
        return []
    step = np.hypot(*np.diff(points, axis=0).T) if n > 1 else np.zeros(0)
    cuts = np.flatnonzero(step > gap) + 1
    runs = np.split(np.arange(n), cuts)
    if wrap and len(runs) > 1 and np.hypot(*(points[0] - points[-1])) <= gap:
        runs[0] = np.concatenate([runs[-1], runs[0]])
        runs.pop()
    return runs


def fit_circle(points: np.ndarray, sensor: np.ndarray) -> Shape:
    """A circle through an arc of surface points seen from ``sensor`` [m] (x, y)."""
    centroid = points.mean(axis=0)
    width = float(np.hypot(*(points.max(axis=0) - points.min(axis=0))))
    if len(points) >= 3:
        x, y = points[:, 0], points[:, 1]
        a = np.column_stack([x, y, np.ones_like(x)])
        sol, *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
        cx, cy = sol[0] / 2, sol[1] / 2
        r2 = sol[2] + cx * cx + cy * cy
        if r2 > 0:
            cx, cy, r = _refine(points, float(cx), float(cy), float(np.sqrt(r2)))
            behind = np.hypot(cx - sensor[0], cy - sensor[1]) > np.hypot(*(centroid - sensor))
            if MIN_RADIUS <= r <= MAX_RADIUS and behind:
                return Shape("circle", float(cx), float(cy), radius=r)
    r = max(width / 2, MIN_RADIUS)
    away = centroid - sensor
    away = away / max(float(np.hypot(*away)), 1e-9)
    c = centroid + away * r
    return Shape("circle", float(c[0]), float(c[1]), radius=r)


def _refine(points: np.ndarray, cx: float, cy: float, r: float, iters: int = 5):
    """Gauss-Newton on the geometric residuals ``|p - c| - r`` from the algebraic fit: the
    algebraic fit shrinks circles seen along a short arc (Chernov 2010, ch. 5)."""
    for _ in range(iters):
        dx, dy = points[:, 0] - cx, points[:, 1] - cy
        d = np.maximum(np.hypot(dx, dy), 1e-9)
        res = d - r
        jac = np.column_stack([-dx / d, -dy / d, -np.ones_like(d)])
        step, *_ = np.linalg.lstsq(jac, -res, rcond=None)
        if not np.all(np.isfinite(step)):
            break
        cx, cy, r = cx + step[0], cy + step[1], r + step[2]
        if np.abs(step).max() < 1e-6:
            break
    return float(cx), float(cy), float(r)


def detect_circles(
    points: np.ndarray,
    map_distance: np.ndarray,
    sensor: np.ndarray,
    *,
    obstacle_gap: float,
    cluster_gap: float,
    min_points: int,
    wrap: bool,
    margin: float = 0.0,
) -> list[Shape]:
    """Circles of the unexplained points (``map_distance > obstacle_gap``), in scan order,
    each grown by ``margin`` [m]."""
    keep = map_distance > obstacle_gap
    pts = points[keep]
    out = []
    for run in cluster(pts, cluster_gap, wrap):
        if len(run) >= min_points:
            sh = fit_circle(pts[run], sensor)
            out.append(Shape("circle", sh.cx, sh.cy, radius=sh.radius + margin))
    return out


class CircleTracker:
    """Velocities [m/s] of detected circles: each circle joins the nearest track of the last
    scan within ``gate`` [m]; a track's velocity is the least-squares slope of its centres over
    the last ``window`` [s] (a difference of two scans would carry their fit noise / 0.1 s)."""

    def __init__(self, gate: float = 0.3, window: float = 1.0) -> None:
        self.gate, self.window = gate, window
        self._tracks: list[list[tuple[float, np.ndarray]]] = []

    def update(self, circles: list[Shape], t: float) -> np.ndarray:
        out = np.zeros((len(circles), 2))
        prev, now, used = self._tracks, [], set()
        for k, sh in enumerate(circles):
            c = np.array([sh.cx, sh.cy])
            track: list[tuple[float, np.ndarray]] = []
            if prev:
                d = [np.hypot(*(c - tr[-1][1])) if j not in used else np.inf
                     for j, tr in enumerate(prev)]  # fmt: skip
                j = int(np.argmin(d))
                if d[j] <= self.gate:
                    used.add(j)
                    track = [(tt, cc) for tt, cc in prev[j] if t - tt <= self.window + 1e-9]
            track.append((t, c))
            if len(track) >= 3:
                ts = np.array([tt for tt, _ in track])
                cs = np.array([cc for _, cc in track])
                ts = ts - ts.mean()
                out[k] = ts @ (cs - cs.mean(axis=0)) / (ts @ ts)
            now.append(track)
        self._tracks = now
        return out
