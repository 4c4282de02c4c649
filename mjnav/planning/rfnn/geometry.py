"""Batched geometry for the RFNN rollout: obstacle surfaces, their gradients, walls.

For points ``p`` (S, 2) against the scene's obstacles (circles and rotated boxes), optionally
moved along their velocities by a time offset ``tau`` (moving obstacles extrapolated in the
rollout). `surfaces` gives, for every obstacle, the surface distance ``d``, the unit normal
``n`` (surface -> point, so ``d d / d p = n``) and the *anchor* of the bearing: the bearing to
the nearest surface point is ``atan2(-n)``, whose gradient with respect to ``p`` is that of
the bearing to a fixed point (a circle's centre, a box's corner), or zero on a box's face.

With the scene's distance field (`mjnav.maps.DistanceField`), the queries over *all*
obstacles (`nearest`, `clearance`, `first_blocking`) take the static ones from the field, so
they cost the same whatever their number: the nearest static obstacle's distance and normal
are the field's (eq. 53's d_o and theta_o), its identity the field's label of the nearest node;
the other obstacles (moving, detected) stay analytic. A query about one given obstacle
(`surface_rows`: the one the rollout avoids) is analytic either way.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from mjnav.types import Scene

# field -> (the scene indices of its static obstacles, as bytes; the labels mapped onto them):
# a run plans many times on the same static field, and mapping every node's label (tens of
# thousands) took a third of a plan's Python time. The field is immutable and compared by
# identity (`DistanceField` is frozen, eq=False); the entry goes with it.
_SCENE_LABELS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def scene_labels(field, static_index: np.ndarray) -> np.ndarray:
    """``static_index[field.labels]``: each node's nearest static obstacle as a scene index
    (the last entry of ``static_index``, -1, for a node without one); the same array again
    for the same field and static obstacles. Never written to by its users."""
    key = static_index.tobytes()
    hit = _SCENE_LABELS.get(field)
    if hit is not None and hit[0] == key:
        return hit[1]
    labels = static_index[field.labels]
    _SCENE_LABELS[field] = (key, labels)
    return labels


@dataclass(frozen=True)
class Surface:
    """One obstacle's surface seen from each point (arrays over the leading axes)."""

    d: np.ndarray  # [m] signed surface distance
    n: np.ndarray  # unit normal, surface -> point (..., 2)
    anchor: np.ndarray  # point whose bearing has the same gradient (..., 2)
    anchored: np.ndarray  # False where the bearing's gradient is zero (a box face)


class SceneGeometry:
    def __init__(
        self, scene: Scene, predict_horizon: float, lead: float = 1.0, sweep: bool = True
    ) -> None:
        obs = scene.obstacles
        vel = scene.velocities if scene.velocities is not None else np.zeros((len(obs), 2))
        self.n = len(obs)
        self.horizon = predict_horizon
        self.lead = lead
        self.sweep = sweep  # False: moving obstacles are only extrapolated, never swept
        self.c = np.array([[o.cx, o.cy] for o in obs]).reshape(-1, 2)
        self.v = np.asarray(vel, dtype=float).reshape(-1, 2)
        self.is_box = np.array([o.kind == "box" for o in obs], dtype=bool)
        self.r = np.array([o.radius if o.kind == "circle" else 0.0 for o in obs])
        self.h = np.array([[o.hx, o.hy] for o in obs]).reshape(-1, 2)
        yaw = np.array([o.yaw if o.kind == "box" else 0.0 for o in obs])
        self.cos, self.sin = np.cos(yaw), np.sin(yaw)
        self.bounds = scene.bounds
        # the static world from the field; `dyn`: the obstacles queried one by one
        self.field = scene.field if scene.static is not None else None
        self.static = np.zeros(self.n, dtype=bool)
        self.dyn = np.arange(self.n)
        self.labels = None  # field node -> scene index of its nearest static obstacle
        if self.field is not None:
            self.static = np.asarray(scene.static, dtype=bool).reshape(self.n)
            self.dyn = np.flatnonzero(~self.static)
            static_index = np.append(np.flatnonzero(self.static), -1)  # label -1: none
            self.labels = scene_labels(self.field, static_index)

    def centers(self, tau: float) -> np.ndarray:
        return self.c + min(max(tau, 0.0), self.horizon) * self.v

    def surfaces(self, p: np.ndarray, tau: float = 0.0, swept: bool = True) -> Surface:
        """Every obstacle seen from points ``p`` (S, 2): arrays (S, N[, 2]).

        ``swept``: a moving circle at rollout time ``tau`` is the capsule it sweeps along its
        velocity from where it is now until ``tau + lead`` (at most the prediction horizon): it
        may be anywhere on it, and come back along it (a path that turns round), so the planner
        keeps clear of all of it, while a robot just ahead of it at ``tau = 0`` can still get
        out of its way. Otherwise it is the circle at its position extrapolated to ``tau``
        (the predicted measurement). A moving box is extrapolated either way.
        """
        S = p.shape[0]
        if self.n == 0:
            z = np.zeros((S, 0))
            return Surface(z, np.zeros((S, 0, 2)), np.zeros((S, 0, 2)), z.astype(bool))
        c = np.broadcast_to(self.centers(tau), (S, self.n, 2)).copy()
        capsule = np.zeros((S, self.n), dtype=bool)
        if swept and self.sweep:
            seg = self.v * min(max(tau, 0.0) + self.lead, self.horizon)  # (N, 2)
            L2 = np.sum(seg * seg, axis=1)
            moving = (L2 > 1e-12) & ~self.is_box
            if moving.any():
                rel = p[:, None, :] - self.c[None]
                t = np.clip(np.sum(rel * seg[None], axis=2) / np.maximum(L2, 1e-12), 0.0, 1.0)
                q = self.c[None] + t[..., None] * seg[None]
                c = np.where(moving[None, :, None], q, c)
                capsule = moving[None] & (t > 0.0) & (t < 1.0)
        dx = p[:, None, 0] - c[..., 0]
        dy = p[:, None, 1] - c[..., 1]
        # circles
        dist = np.hypot(dx, dy)
        safe = np.maximum(dist, 1e-12)
        d_c, nx_c, ny_c = dist - self.r, dx / safe, dy / safe
        # boxes, in their own frame
        lx, ly = self.cos * dx + self.sin * dy, -self.sin * dx + self.cos * dy
        qx, qy = np.abs(lx) - self.h[:, 0], np.abs(ly) - self.h[:, 1]
        ox, oy = np.maximum(qx, 0.0), np.maximum(qy, 0.0)
        out = np.hypot(ox, oy)
        d_b = out + np.minimum(np.maximum(qx, qy), 0.0)
        sx, sy = np.where(lx >= 0, 1.0, -1.0), np.where(ly >= 0, 1.0, -1.0)
        inside = out <= 1e-12
        face_x = qx >= qy
        so = np.maximum(out, 1e-12)
        nlx = np.where(inside, np.where(face_x, sx, 0.0), sx * ox / so)
        nly = np.where(inside, np.where(face_x, 0.0, sy), sy * oy / so)
        nx_b, ny_b = self.cos * nlx - self.sin * nly, self.sin * nlx + self.cos * nly
        ax_l, ay_l = sx * self.h[:, 0], sy * self.h[:, 1]
        anc_bx = c[..., 0] + self.cos * ax_l - self.sin * ay_l
        anc_by = c[..., 1] + self.sin * ax_l + self.cos * ay_l
        box = self.is_box[None]
        d = np.where(box, d_b, d_c)
        n = np.stack([np.where(box, nx_b, nx_c), np.where(box, ny_b, ny_c)], axis=-1)
        anchor = np.stack(
            [np.where(box, anc_bx, c[..., 0]), np.where(box, anc_by, c[..., 1])], axis=-1
        )
        # a capsule's side is like a box face: the bearing to it does not turn as p slides
        anchored = np.where(box, (ox > 0) & (oy > 0), ~capsule)
        return Surface(d, n, anchor, anchored)

    def surface_rows(self, p: np.ndarray, index: np.ndarray, tau: float = 0.0) -> Surface:
        """Obstacle ``index[s]`` seen from point s (swept as in `surfaces`); -1: d = +inf."""
        if self.field is None:
            return self.pick(self.surfaces(p, tau), index)
        S = p.shape[0]
        out = self.pick(Surface(np.zeros((S, 0)), np.zeros((S, 0, 2)), np.zeros((S, 0, 2)),
                                np.zeros((S, 0), bool)), np.full(S, -1))  # fmt: skip
        d, n, anchor, anchored = out.d.copy(), out.n.copy(), out.anchor.copy(), out.anchored
        anchored = anchored.copy()
        for j in np.unique(index[index >= 0]):
            rows = np.flatnonzero(index == j)
            one = self._subset([j]).surfaces(p[rows], tau)
            d[rows], n[rows] = one.d[:, 0], one.n[:, 0]
            anchor[rows], anchored[rows] = one.anchor[:, 0], one.anchored[:, 0]
        return Surface(d, n, anchor, anchored)

    def _subset(self, cols) -> SceneGeometry:
        """The same geometry with only the obstacles ``cols`` (no field): analytic queries."""
        sub = object.__new__(SceneGeometry)
        cols = np.asarray(cols, dtype=int)
        sub.n, sub.horizon, sub.lead, sub.sweep = len(cols), self.horizon, self.lead, self.sweep
        sub.c, sub.v, sub.is_box = self.c[cols], self.v[cols], self.is_box[cols]
        sub.r, sub.h, sub.cos, sub.sin = self.r[cols], self.h[cols], self.cos[cols], self.sin[cols]
        sub.bounds, sub.field, sub.labels = self.bounds, None, None
        sub.static, sub.dyn = np.zeros(len(cols), bool), np.arange(len(cols))
        return sub

    def _static_near(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(d, n, index) of the nearest static obstacle: the field's label of the nearest
        node says which it is, its surface is exact (on a ridge between two obstacles the
        field's gradient points at neither); without a label, the field's value and normal."""
        x, y = p[..., 0], p[..., 1]
        ny, nx = self.field.values.shape
        j = np.clip(np.floor((x - self.field.x0) / self.field.res + 0.5), 0, nx - 1).astype(int)
        i = np.clip(np.floor((y - self.field.y0) / self.field.res + 0.5), 0, ny - 1).astype(int)
        index = self.labels[i, j]
        d = np.array(self.field.obstacle_distance(x, y), dtype=float)
        n = np.array(self.field.obstacle_normal(x, y), dtype=float)
        flat, fi = p.reshape(-1, 2), index.reshape(-1)
        known = fi >= 0
        if known.any():
            exact = self.surface_rows(flat[known], fi[known])
            d.reshape(-1)[known] = exact.d
            n.reshape(-1, 2)[known] = exact.n
        return d, n, index

    @staticmethod
    def pick(surf: Surface, index: np.ndarray) -> Surface:
        """Obstacle ``index[s]`` for each point s; index -1 gives d = +inf."""
        S = surf.d.shape[0]
        if surf.d.shape[1] == 0:
            return Surface(
                np.full(S, np.inf),
                np.tile([1.0, 0.0], (S, 1)),
                np.zeros((S, 2)),
                np.zeros(S, dtype=bool),
            )
        rows = np.arange(S)
        j = np.maximum(index, 0)
        none = index < 0
        return Surface(
            np.where(none, np.inf, surf.d[rows, j]),
            surf.n[rows, j],
            surf.anchor[rows, j],
            surf.anchored[rows, j] & ~none,
        )

    def nearest(
        self, p: np.ndarray, tau: float = 0.0, swept: bool = True
    ) -> tuple[Surface, np.ndarray]:
        """The nearest obstacle's surface and its index (-1 with no obstacle). With a field
        the anchor is not given (the rollout uses the nearest one's distance and normal)."""
        if self.field is not None:
            d, n, index = self._static_near(p)
            S = p.shape[0]
            if len(self.dyn):
                dyn = self._subset(self.dyn).surfaces(p, tau, swept)
                k = np.argmin(dyn.d, axis=1)
                rows = np.arange(S)
                closer = dyn.d[rows, k] < d
                d = np.where(closer, dyn.d[rows, k], d)
                n = np.where(closer[:, None], dyn.n[rows, k], n)
                index = np.where(closer, self.dyn[k], index)
            none = np.zeros(S, dtype=bool)
            return Surface(d, n, np.zeros((S, 2)), none), index
        surf = self.surfaces(p, tau, swept)
        if self.n == 0:
            return self.pick(surf, np.full(p.shape[0], -1)), np.full(p.shape[0], -1)
        index = np.argmin(surf.d, axis=1)
        return self.pick(surf, index), index

    def clearance(self, p: np.ndarray, tau: float = 0.0) -> np.ndarray:
        """[m] distance from the points to the nearest obstacle surface or arena wall."""
        if self.field is not None:
            d = self.field.distance(p[:, 0], p[:, 1])
            if len(self.dyn):
                d = np.minimum(d, self._subset(self.dyn).surfaces(p, tau).d.min(axis=1))
            return d
        xmin, xmax, ymin, ymax = self.bounds
        wall = np.minimum.reduce([p[:, 0] - xmin, xmax - p[:, 0], p[:, 1] - ymin, ymax - p[:, 1]])
        if self.n == 0:
            return wall
        return np.minimum(self.surfaces(p, tau).d.min(axis=1), wall)

    def first_blocking(
        self,
        p: np.ndarray,
        goal: np.ndarray,
        reach: np.ndarray,
        R: float,
        tau: float = 0.0,
        samples: int = 16,
        exclude: np.ndarray | None = None,
    ) -> np.ndarray:
        """Index of the first obstacle that the straight segment from ``p`` toward ``goal``
        (up to ``reach`` [m]) passes closer than ``R`` to; -1 if none. (S,)
        ``exclude[s]`` (an index or -1) is ignored for point s."""
        S = p.shape[0]
        if self.n == 0:
            return np.full(S, -1)
        goal = np.broadcast_to(goal, p.shape)
        g = goal - p
        L = np.maximum(np.hypot(g[:, 0], g[:, 1]), 1e-9)
        u = g / L[:, None]
        fr = np.linspace(0.0, 1.0, samples)[1:]
        pts = p[None] + (fr[:, None, None] * np.minimum(reach, L)[None, :, None]) * u[None]
        if self.field is not None:
            return self._first_blocking_field(pts, R, tau, exclude)
        d = self.surfaces(pts.reshape(-1, 2), tau).d.reshape(len(fr), S, self.n)
        hit = d < R  # (K, S, N)
        if exclude is not None:
            hit &= np.arange(self.n)[None, None, :] != exclude[None, :, None]
        any_hit = hit.any(axis=2)  # (K, S)
        first_k = np.argmax(any_hit, axis=0)  # first sample that hits
        blocked = any_hit.any(axis=0)
        rows = np.arange(S)
        # among obstacles hit at the first hitting sample, the one deepest in
        dk = np.where(hit[first_k, rows], d[first_k, rows], np.inf)
        return np.where(blocked, np.argmin(dk, axis=1), -1)

    def _first_blocking_field(
        self, pts: np.ndarray, R: float, tau: float, exclude: np.ndarray | None
    ) -> np.ndarray:
        """`first_blocking` at the sample points ``pts`` (K, S, 2) with the static world from
        the field: at a sample, the nearest static obstacle blocks if it is within R (and not
        the excluded one); the analytic others as without a field; the deepest in wins."""
        K, S = pts.shape[:2]
        excl = np.full(S, -2) if exclude is None else np.asarray(exclude)
        d_s, _, lab = self._static_near(pts)  # (K, S)
        best = np.where((d_s < R) & (lab >= 0) & (lab != excl[None, :]), d_s, np.inf)
        idx = np.where(np.isfinite(best), lab, -1)
        if len(self.dyn):
            d = self._subset(self.dyn).surfaces(pts.reshape(-1, 2), tau).d.reshape(K, S, -1)
            ok = (d < R) & (self.dyn[None, None, :] != excl[None, :, None])
            dk = np.where(ok, d, np.inf)
            k = np.argmin(dk, axis=2)
            dmin = np.take_along_axis(dk, k[..., None], axis=2)[..., 0]
            closer = dmin < best
            best = np.where(closer, dmin, best)
            idx = np.where(closer, self.dyn[k], idx)
        any_hit = idx >= 0
        first_k = np.argmax(any_hit, axis=0)
        return np.where(any_hit.any(axis=0), idx[first_k, np.arange(S)], -1)
