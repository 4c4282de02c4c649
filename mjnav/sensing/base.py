"""The sensing interface: one verb, ``sense``; and what a plant carries for localisation."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from mjnav.types import Perception, PlantState

if TYPE_CHECKING:
    from mjnav.config import LidarConfig
    from mjnav.sensing.lidar import Scan


class Sensing(Protocol):
    """Turns the plant's output into what the navigator may know: pose estimate, y, scene.

    Truth sensing reads the world model; the LIDAR and particle filter (M5) sit behind the
    same verb, and then nothing downstream reads ground truth.
    """

    def sense(self, state: PlantState) -> Perception: ...


class LidarSource(Protocol):
    """A planar LIDAR: the latest scan at loop time ``t``. ``delayed``: its scans were taken
    before they are read (over a link) and carry the encoder reading they were taken at."""

    cfg: LidarConfig
    delayed: bool

    def scan(self, t: float) -> Scan: ...

    def reset(self) -> None: ...


class GoalSource(Protocol):
    """Where the target is, seen from a pose estimate: (target [m], d_g [m], theta_g [rad])."""

    def locate(self, pose: np.ndarray, t: float) -> tuple[np.ndarray, float, float]: ...


@dataclass(frozen=True)
class Sensors:
    """What a plant carries for localisation (`Plant.sensors`): its LIDAR, its view of the
    target, and the wheel geometry that turns its encoders (``PlantState.wheel_angle``) into
    odometry (eqs. 49-50)."""

    lidar: LidarSource
    goal: GoalSource
    wheel_radius: float  # [m]
    half_track: float  # [m] b
