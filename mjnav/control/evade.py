"""The evasive rung: out of the way of a moving obstacle, rather than stopped in its path.

When the tracker can no longer follow its plan (no feasible solution, the last one used up),
stopping is safe only if nothing is coming. `threatened` extrapolates the moving obstacles
along their measured velocities over the horizon and asks whether one would reach a robot that
stood still; if so, `escape` rolls out a fan of constant commands (eq. 52, within the body and
wheel limits, reached from the present command within the rate limits) and takes the one whose
predicted footprint clearance, against the moving obstacles where they will be and the static
world's distance field, stays largest over the horizon (to the centimetre; ties: the smaller
command change). Pure functions of arrays; every candidate is scored, nothing random.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjnav.config import RobotConfig
from mjnav.world import Shape

SPEEDS = 9  # [-] linear speeds in the fan, -v_max .. v_max
TURNS = 9  # [-] turn rates in the fan, -omega_max .. omega_max


def _moving_clearance(
    pts: np.ndarray, shapes: Sequence[Shape], velocities: np.ndarray, times: np.ndarray
) -> np.ndarray:
    """[m] distance from points (..., K, 2) at times (K,) to every obstacle moved along its
    velocity to that time; +inf without obstacles."""
    d = np.full(pts.shape[:-1], np.inf)
    for sh, (vx, vy) in zip(shapes, velocities, strict=True):
        cx, cy = sh.cx + vx * times, sh.cy + vy * times  # (K,)
        d = np.minimum(d, sh.signed_distance(pts[..., 0] - cx + sh.cx, pts[..., 1] - cy + sh.cy))
    return d


def threatened(
    pose: np.ndarray,
    shapes: Sequence[Shape],
    velocities: np.ndarray | None,
    *,
    radius: float,
    keep: float,
    dt: float,
    steps: int,
) -> bool:
    """Would a moving obstacle come closer than ``keep`` [m] to the footprint of a robot that
    stays at ``pose`` over ``steps`` steps of ``dt`` [s]? Only obstacles that move count."""
    if velocities is None or not len(shapes):
        return False
    vel = np.asarray(velocities, dtype=float).reshape(-1, 2)
    moving = np.hypot(vel[:, 0], vel[:, 1]) > 1e-3
    if not moving.any():
        return False
    times = dt * np.arange(steps + 1)
    pts = np.broadcast_to(np.asarray(pose, float)[:2], (len(times), 2))
    movers = [sh for sh, m in zip(shapes, moving, strict=True) if m]
    gap = _moving_clearance(pts, movers, vel[moving], times) - radius
    return bool(gap.min() < keep)


def escape(
    pose: np.ndarray,
    u_prev: np.ndarray,
    shapes: Sequence[Shape],
    velocities: np.ndarray,
    robot: RobotConfig,
    *,
    dt: float,
    steps: int,
    field=None,
    accel: tuple[float, float] | None = None,
) -> tuple[np.ndarray, float]:
    """(command [m/s, rad/s], its predicted least footprint clearance [m]) of the fan of
    constant commands rolled out over ``steps`` steps of ``dt``: the one that keeps farthest
    from the moving obstacles (moved along ``velocities``) and the static world (``field``, a
    `mjnav.maps.DistanceField`, walls included; without it the obstacles' shapes only).
    With ``accel`` = (linear [m/s^2], angular [rad/s^2]) rate limits the rollout's speeds
    start at ``u_prev`` and reach each command within them (a robot moving fast cannot
    reverse at once); without it they take the command at once."""
    vs = np.linspace(-robot.v_max, robot.v_max, SPEEDS)
    ws = np.linspace(-robot.omega_max, robot.omega_max, TURNS)
    v, w = (a.ravel() for a in np.meshgrid(vs, ws))
    ok = np.maximum(np.abs(v + robot.half_track * w), np.abs(v - robot.half_track * w))
    v, w = v[ok <= robot.wheel_speed_max + 1e-12], w[ok <= robot.wheel_speed_max + 1e-12]
    x, y, th = (np.full(len(v), float(c)) for c in pose[:3])
    path = np.empty((len(v), steps + 1, 2))
    path[:, 0] = np.column_stack([x, y])
    vk, wk = np.full(len(v), float(u_prev[0])), np.full(len(v), float(u_prev[1]))
    for k in range(steps):  # eq. 52, the speeds reaching the command within the rate limits
        if accel is None:
            vk, wk = v, w
        else:
            vk = vk + np.clip(v - vk, -accel[0] * dt, accel[0] * dt)
            wk = wk + np.clip(w - wk, -accel[1] * dt, accel[1] * dt)
        x, y, th = x + dt * vk * np.cos(th), y + dt * vk * np.sin(th), th + dt * wk
        path[:, k + 1] = np.column_stack([x, y])
    times = dt * np.arange(steps + 1)
    vel = np.asarray(velocities, dtype=float).reshape(-1, 2)
    clear = _moving_clearance(path, shapes, vel, times)
    if field is not None:
        clear = np.minimum(clear, field.distance(path[..., 0], path[..., 1]))
    least = clear.min(axis=1) - robot.radius
    change = np.hypot(v - u_prev[0], w - u_prev[1])
    # largest clearance (to the centimetre), then the least change of command
    best = np.lexsort((change, -np.round(least, 2)))[0]
    return np.array([v[best], w[best]]), float(least[best])
