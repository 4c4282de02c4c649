"""The kinematic unicycle of eqs. 49-52 with wheel-speed limits and injected disturbance."""

from __future__ import annotations

import numpy as np

from mjnav.config import RobotConfig
from mjnav.disturbance import Disturbance
from mjnav.plants.base import Plant
from mjnav.types import PlantState, clip_float, wrap_angle
from mjnav.world import World


def wheel_limited(u: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """Apply the body and wheel limits to a command [v, omega].

    Body limits clip each component; wheel rim speeds ``v_r, v_l = v +- b omega`` (eqs. 49-50)
    above ``wheel_speed_max`` are scaled down together, which keeps the turning radius of
    eq. 51 (a motor driver that saturates one wheel alone would bend the path).
    """
    vm, wm = float(robot.v_max), float(robot.omega_max)
    v = clip_float(float(u[0]), -vm, vm)  # (np.clip's values)
    w = clip_float(float(u[1]), -wm, wm)
    b = robot.half_track
    peak = max(abs(v + b * w), abs(v - b * w))
    if peak > robot.wheel_speed_max:
        s = robot.wheel_speed_max / peak
        v, w = v * s, w * s
    return np.array([v, w])


def applied_command(
    u: np.ndarray, brake: bool, robot: RobotConfig, noise: np.ndarray, enters: str
) -> np.ndarray:
    """The body velocity [v, omega] a plant applies for the command ``u``: zero under a brake,
    else ``u`` within the limits (`wheel_limited`) plus the disturbance draw when it enters the
    velocity (``disturbance.enters = "velocity"``)."""
    if brake:
        return np.zeros(2)
    body = wheel_limited(np.asarray(u, dtype=float), robot)
    return body + noise if enters == "velocity" else body


def wheel_setpoints(body: np.ndarray, half_track: float, wheel_radius: float) -> np.ndarray:
    """(left, right) wheel speeds [rad/s] of a body velocity [v, omega] (eqs. 49-50 inverted)."""
    v, w = body
    return np.array([v - half_track * w, v + half_track * w]) / wheel_radius


class KinematicPlant(Plant):
    """Explicit-Euler unicycle (eq. 52) stepped at the control period ``dt`` [s]; it has no
    wheels to encode (``wheel_angle`` None) and no sensors for localisation."""

    name = "kinematic"

    def __init__(
        self, robot: RobotConfig, world: World, disturbance: Disturbance, dt: float
    ) -> None:
        self.robot = robot
        self.world = world
        self.disturbance = disturbance
        self.dt = dt
        self._t = 0.0
        self._pose = np.zeros(3)

    def reset(self, pose: np.ndarray) -> PlantState:
        self._t = 0.0
        self._pose = np.asarray(pose, dtype=float).copy()
        return PlantState(0.0, self._pose.copy(), np.zeros(2), self._collided())

    def _collided(self) -> bool:
        clearance, _ = self.world.clearance(self._pose[:2], self._t)
        return clearance < self.robot.radius

    def step(self, u: np.ndarray, brake: bool = False) -> PlantState:
        noise = self.disturbance.sample()  # drawn every step: same stream whatever happens
        enters = self.disturbance.enters
        vel = applied_command(u, brake, self.robot, noise, enters)
        dx = noise * self.dt if not brake and enters != "velocity" else np.zeros(2)
        x, y, th = self._pose
        self._pose = np.array(
            [
                x + self.dt * vel[0] * np.cos(th) + dx[0],
                y + self.dt * vel[0] * np.sin(th) + dx[1],
                wrap_angle(th + self.dt * vel[1]),
            ]
        )
        self._t = round(self._t + self.dt, 9)
        return PlantState(
            self._t, self._pose.copy(), vel, self._collided(), info={"disturbance": noise.tolist()}
        )

    def close(self) -> None:
        pass
