"""Batched geometry for the RFNN rollout: nearest obstacle surface, its gradient, walls.

For points ``p`` (S, 2) against the scene's obstacles (circles and rotated boxes), optionally
moved along their velocities by a time offset ``tau`` (moving obstacles extrapolated in the
rollout). Gives the surface distance ``d``, the unit normal ``n`` (surface -> point, so
``d d / d p = n``) and the *anchor* of the bearing: the bearing to the nearest surface point
is ``atan2(-n)``, whose gradient with respect to ``p`` is that of the bearing to a fixed
point (the circle's centre, or the box's corner) or zero on a box face.
"""

from __future__ import annotations

import numpy as np

from mjnav.types import Scene


class SceneGeometry:
    def __init__(self, scene: Scene, predict_horizon: float) -> None:
        circles = [(i, o) for i, o in enumerate(scene.obstacles) if o.kind == "circle"]
        boxes = [(i, o) for i, o in enumerate(scene.obstacles) if o.kind == "box"]
        vel = (
            scene.velocities
            if scene.velocities is not None
            else np.zeros((len(scene.obstacles), 2))
        )
        self.horizon = predict_horizon
        self.cc = np.array([[o.cx, o.cy] for _, o in circles]).reshape(-1, 2)
        self.cr = np.array([o.radius for _, o in circles])
        self.cv = np.array([vel[i] for i, _ in circles]).reshape(-1, 2)
        self.bc = np.array([[o.cx, o.cy] for _, o in boxes]).reshape(-1, 2)
        self.bh = np.array([[o.hx, o.hy] for _, o in boxes]).reshape(-1, 2)
        self.byaw = np.array([o.yaw for _, o in boxes])
        self.bv = np.array([vel[i] for i, _ in boxes]).reshape(-1, 2)
        self.bounds = scene.bounds
        self.empty = len(scene.obstacles) == 0

    def _shift(self, tau: float) -> float:
        return min(max(tau, 0.0), self.horizon)

    def nearest(
        self, p: np.ndarray, tau: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(d (S,), n (S, 2), anchor (S, 2), anchored (S,) bool) of the nearest obstacle.

        With no obstacle, ``d`` is +inf.
        """
        S = p.shape[0]
        best = np.full(S, np.inf)
        normal = np.zeros((S, 2))
        normal[:, 0] = 1.0
        anchor = np.zeros((S, 2))
        anchored = np.zeros(S, dtype=bool)
        s = self._shift(tau)
        if len(self.cr):
            c = self.cc + s * self.cv  # (Nc, 2)
            diff = p[:, None, :] - c[None]  # (S, Nc, 2)
            dist = np.hypot(diff[..., 0], diff[..., 1])
            d = dist - self.cr[None]
            j = np.argmin(d, axis=1)
            rows = np.arange(S)
            dj = d[rows, j]
            take = dj < best
            best = np.where(take, dj, best)
            nj = diff[rows, j] / np.maximum(dist[rows, j], 1e-12)[:, None]
            normal = np.where(take[:, None], nj, normal)
            anchor = np.where(take[:, None], c[j], anchor)
            anchored = np.where(take, True, anchored)
        if len(self.byaw):
            c = self.bc + s * self.bv
            cos, sin = np.cos(self.byaw), np.sin(self.byaw)
            dx = p[:, None, 0] - c[None, :, 0]
            dy = p[:, None, 1] - c[None, :, 1]
            lx, ly = cos * dx + sin * dy, -sin * dx + cos * dy  # (S, Nb)
            qx, qy = np.abs(lx) - self.bh[:, 0], np.abs(ly) - self.bh[:, 1]
            ox, oy = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
            outside = np.hypot(ox, oy)
            d = outside + np.minimum(np.maximum(qx, qy), 0.0)
            j = np.argmin(d, axis=1)
            rows = np.arange(S)
            dj = d[rows, j]
            take = dj < best
            best = np.where(take, dj, best)
            # normal in the box frame, then rotated to the world
            sx, sy = np.sign(lx[rows, j]), np.sign(ly[rows, j])
            oxj, oyj, outj = ox[rows, j], oy[rows, j], outside[rows, j]
            inside = outj <= 1e-12
            face_x = qx[rows, j] >= qy[rows, j]
            nlx = np.where(inside, np.where(face_x, sx, 0.0), sx * oxj / np.maximum(outj, 1e-12))
            nly = np.where(inside, np.where(face_x, 0.0, sy), sy * oyj / np.maximum(outj, 1e-12))
            cj, sj = cos[j], sin[j]
            nj = np.stack([cj * nlx - sj * nly, sj * nlx + cj * nly], axis=1)
            corner = (oxj > 0) & (oyj > 0)
            hx, hy = self.bh[j, 0], self.bh[j, 1]
            ax_l, ay_l = sx * hx, sy * hy
            anc = np.stack([c[j, 0] + cj * ax_l - sj * ay_l, c[j, 1] + sj * ax_l + cj * ay_l], 1)
            normal = np.where(take[:, None], nj, normal)
            anchor = np.where(take[:, None], anc, anchor)
            anchored = np.where(take, corner, anchored)
        return best, normal, anchor, anchored

    def clearance(self, p: np.ndarray, tau: float = 0.0) -> np.ndarray:
        """[m] distance from the points to the nearest obstacle surface or arena wall."""
        d = self.nearest(p, tau)[0]
        xmin, xmax, ymin, ymax = self.bounds
        wall = np.minimum.reduce([p[:, 0] - xmin, xmax - p[:, 0], p[:, 1] - ymin, ymax - p[:, 1]])
        return np.minimum(d, wall)
