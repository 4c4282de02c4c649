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
    omega_max: float = np.inf,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time a geometric path at constant ``speed``, one sample every ``dt``, consistent with
    eq. 52: ``z_{k+1} = z_k + dt [v_k cos th_k, v_k sin th_k, omega_k]`` holds exactly.

    State k heads along the chord to sample k+1, so the robot first turns in place from the
    pose's heading (at most ``omega_max``) and then drives. Returns (times (N+1,),
    states (N+1, 3), commands (N, 2)); the first state is ``pose``.
    """
    pts = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(cum[-1])
    n = max(1, int(np.ceil(total / (speed * dt) - 1e-9)))
    s = np.minimum(np.arange(n + 1) * speed * dt, total)
    xs = np.interp(s, cum, pts[:, 0])
    ys = np.interp(s, cum, pts[:, 1])
    xs[0], ys[0] = pose[0], pose[1]
    chord = np.diff(np.column_stack([xs, ys]), axis=0)
    length = np.hypot(chord[:, 0], chord[:, 1])
    heading = np.empty(n + 1)
    heading[0] = pose[2]
    heading[1:] = pose[2]
    for k in range(n):  # a zero-length chord keeps the heading it had
        prev = heading[k - 1] if k > 0 else pose[2]
        heading[k] = np.arctan2(chord[k, 1], chord[k, 0]) if length[k] > 1e-12 else prev
    heading[n] = heading[n - 1]
    # turn in place from the pose's heading to the first chord's
    turn = float(wrap_angle(heading[0] - pose[2]))
    n_turn = (
        int(np.ceil(abs(turn) / (omega_max * dt) - 1e-9))
        if np.isfinite(omega_max)
        else (1 if abs(turn) > 1e-12 else 0)
    )
    pre = [
        np.array([pose[0], pose[1], wrap_angle(pose[2] + turn * i / n_turn)]) for i in range(n_turn)
    ]
    states = (
        np.vstack([*pre, np.column_stack([xs, ys, heading])])
        if pre
        else np.column_stack([xs, ys, heading])
    )
    step = np.hypot(*np.diff(states[:, :2], axis=0).T)
    omega = np.atleast_1d(wrap_angle(np.diff(states[:, 2]))) / dt
    commands = np.column_stack([step / dt, omega])
    times = t0 + dt * np.arange(len(states))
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
    y = measure_along(states, scene, max_range)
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
