"""The planner interface and helpers shared by planners."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from mjnav.measurement import measure_along
from mjnav.types import Plan, Scene, wrap_angle


class Planner(Protocol):
    """Plans from a pose estimate and a scene; raises a `PlanningFailure` subclass on failure."""

    name: str

    def plan(self, pose: np.ndarray, t: float, scene: Scene) -> Plan: ...


def time_path(
    points: np.ndarray,
    pose: np.ndarray,
    t0: float,
    speed: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time a geometric path at constant ``speed``: samples every ``dt``.

    Returns (times (N+1,), states (N+1, 3), commands (N, 2)). The first state is ``pose``;
    each later heading points along the path; commands are the finite differences (eq. 52).
    """
    pts = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(cum[-1])
    n = max(1, int(np.ceil(total / (speed * dt) - 1e-9)))
    s = np.minimum(np.arange(n + 1) * speed * dt, total)
    xs = np.interp(s, cum, pts[:, 0])
    ys = np.interp(s, cum, pts[:, 1])
    heading = np.empty(n + 1)
    heading[0] = pose[2]
    d = np.arctan2(np.diff(ys), np.diff(xs))
    heading[1:] = d
    states = np.column_stack([xs, ys, heading])
    states[0, :2] = pose[:2]
    step = np.linalg.norm(np.diff(states[:, :2], axis=0), axis=1)
    omega = wrap_angle(np.diff(states[:, 2])) / dt
    commands = np.column_stack([step / dt, np.atleast_1d(omega)])
    times = t0 + dt * np.arange(n + 1)
    return times, states, commands


def make_plan(
    planner: str,
    times: np.ndarray,
    states: np.ndarray,
    commands: np.ndarray,
    scene: Scene,
    max_range: float,
    wall_time_s: float,
    **info: object,
) -> Plan:
    """Assemble a `Plan` with its predicted measurements and the Table 2/4 figures."""
    y = measure_along(states, scene.target, scene.obstacles, max_range)
    length = float(np.linalg.norm(np.diff(states[:, :2], axis=0), axis=1).sum())
    terminal = float(np.hypot(*(states[-1, :2] - scene.target)))
    return Plan(
        times,
        states,
        commands,
        y,
        planner,
        wall_time_s,
        {"predicted_distance_m": length, "predicted_terminal_error_m": terminal, **info},
    )
