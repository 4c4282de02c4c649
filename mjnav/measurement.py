"""The measurement of eq. 53: distance and bearing to the target and to the nearest obstacle."""

from __future__ import annotations

import numpy as np

from mjnav.types import Scene, wrap_angle
from mjnav.world import Shape, ShapeDistances


def measure(
    pose: np.ndarray,
    target: np.ndarray,
    obstacles: tuple[Shape, ...] | list[Shape],
    max_range: float,
    leading: ShapeDistances | None = None,
    goal: tuple[float, float] | None = None,
) -> np.ndarray:
    """``y = [d_g, theta_g, d_o, theta_o]`` from a pose [x, y, theta] and a scene.

    ``d_o`` is the distance from the robot centre to the obstacle *surface* (method notes);
    bearings are relative to the heading, wrapped to (-pi, pi]. With no obstacle within
    ``max_range``, ``d_o = max_range`` and ``theta_o = 0``. ``leading``: the first
    ``leading.n`` of ``obstacles`` as arrays (a map's static shapes), their distances in one
    pass; the same answer as `measure_reference`, which takes every shape in turn. ``goal``:
    (d_g, theta_g) as read (a beacon's), in place of those of the geometry.
    """
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    if goal is not None:
        dg, thg = goal
    else:
        dg = float(np.hypot(target[0] - x, target[1] - y))
        thg = wrap_angle(np.arctan2(target[1] - y, target[0] - x) - th) if dg > 0 else 0.0
    do, hit = max_range, None
    start = 0
    if leading is not None and leading.n:
        start = leading.n
        d = leading.distances(x, y)
        # the shape the loop below would end on: a nearest one within range (the first), or,
        # once the robot is inside one (d_o clamps to 0, and every later d < 0 is "nearer"),
        # the last it is inside
        k = int(d.argmin())
        if d[k] < 0.0:
            k = int(np.flatnonzero(d < 0.0)[-1])
        if d[k] < do:
            do, hit = max(float(d[k]), 0.0), leading.shapes[k]
    for sh in obstacles[start:]:
        d = float(sh.signed_distance(x, y))
        if d < do:
            do, hit = max(d, 0.0), sh
    tho = 0.0
    if hit is not None:
        p = hit.closest_point(x, y)
        tho = wrap_angle(np.arctan2(p[1] - y, p[0] - x) - th)
    return np.array([dg, thg, do, tho])


def measure_reference(
    pose: np.ndarray,
    target: np.ndarray,
    obstacles: tuple[Shape, ...] | list[Shape],
    max_range: float,
) -> np.ndarray:
    """`measure`, every shape in turn (the reference of its arrays)."""
    x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
    dg = float(np.hypot(target[0] - x, target[1] - y))
    thg = wrap_angle(np.arctan2(target[1] - y, target[0] - x) - th) if dg > 0 else 0.0
    do, tho = max_range, 0.0
    for sh in obstacles:
        d = float(sh.signed_distance(x, y))
        if d < do:
            p = sh.closest_point(x, y)
            do = max(d, 0.0)
            tho = wrap_angle(np.arctan2(p[1] - y, p[0] - x) - th)
    return np.array([dg, thg, do, tho])


def measure_along(states: np.ndarray, scene: Scene, max_range: float) -> np.ndarray:
    """eq. 53 at every row of ``states`` (N, 3) against one scene: (N, 4). With a distance
    field the nearest static obstacle is the field's (its label), its d_o and theta_o that
    shape's exact surface (`DistanceField.obstacle_surface`), vectorised over the states; the
    other obstacles' analytic; without a field, every obstacle's analytic (`measure`)."""
    states = np.asarray(states, dtype=float).reshape(-1, 3)
    field = scene.field
    if field is None:
        return np.array([measure(s, scene.target, scene.obstacles, max_range) for s in states])
    x, y, th = states[:, 0], states[:, 1], states[:, 2]
    gx, gy = scene.target[0] - x, scene.target[1] - y
    dg = np.hypot(gx, gy)
    thg = np.where(dg > 0, wrap_angle(np.arctan2(gy, gx) - th), 0.0)
    d, n = field.obstacle_surface(x, y)  # the nearest static obstacle, its surface exact
    bearing = np.arctan2(-n[:, 1], -n[:, 0])  # toward the nearest static surface
    for sh in scene.dynamic():
        ds = sh.signed_distance(x, y)
        closer = ds < d
        if closer.any():
            p = np.array(
                [sh.closest_point(a, b) for a, b in zip(x[closer], y[closer], strict=True)]
            )
            bearing[closer] = np.arctan2(p[:, 1] - y[closer], p[:, 0] - x[closer])
            d = np.where(closer, ds, d)
    far = ~(d < max_range)
    do = np.where(far, max_range, np.maximum(d, 0.0))
    tho = np.where(far, 0.0, wrap_angle(bearing - th))
    return np.column_stack([dg, thg, do, tho])
