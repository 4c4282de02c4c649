"""The measurement of eq. 53: distance and bearing to the target and to the nearest obstacle."""

from __future__ import annotations

import numpy as np

from mjnav.types import wrap_angle
from mjnav.world import Shape


def measure(
    pose: np.ndarray,
    target: np.ndarray,
    obstacles: tuple[Shape, ...] | list[Shape],
    max_range: float,
) -> np.ndarray:
    """``y = [d_g, theta_g, d_o, theta_o]`` from a pose [x, y, theta] and a scene.

    ``d_o`` is the distance from the robot centre to the obstacle *surface* (method notes);
    bearings are relative to the heading, wrapped to (-pi, pi]. With no obstacle within
    ``max_range``, ``d_o = max_range`` and ``theta_o = 0``.
    """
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


def measure_along(
    states: np.ndarray, target: np.ndarray, obstacles: tuple[Shape, ...], max_range: float
) -> np.ndarray:
    """eq. 53 at every row of ``states`` (N, 3) against one scene: (N, 4)."""
    return np.array([measure(s, target, obstacles, max_range) for s in states])
