"""The plant interface: one verb, ``step``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from mjnav.errors import NotAvailableError
from mjnav.types import PlantState

if TYPE_CHECKING:
    from mjnav.config import LidarConfig
    from mjnav.sensing.base import Sensors


class Plant(Protocol):
    """A vehicle driven by body-velocity commands at the control period.

    ``reset`` places it at a pose and returns the first state; ``step`` applies ``u`` for one
    control period (``brake=True`` stops the wheels, as the paper's brake inside beta) and
    returns the true state after it. Ground truth is for logging and collision checks only.

    A plant that subclasses this protocol inherits the defaults below: no sensors for
    localisation (``--sensing lidar`` is refused when the navigator is built) and no link.
    """

    name: str
    dt: float

    def reset(self, pose: np.ndarray) -> PlantState: ...

    def step(self, u: np.ndarray, brake: bool = False) -> PlantState: ...

    def close(self) -> None: ...

    def sensors(
        self, lidar: LidarConfig, beacon_noise: tuple[float, float], rng: np.random.Generator
    ) -> Sensors:
        """The LIDAR, the target sensing and the wheel geometry for odometry."""
        raise NotAvailableError(
            f"--sensing lidar: the {self.name} plant has no LIDAR or wheel encoders; use "
            "--plant mujoco or serial"
        )

    def link_summary(self) -> dict[str, Any]:
        """After the episode: the statistics of the plant's link to the vehicle (both ends'
        timing, counters) for the run record; ``{}`` for a plant without a link."""
        return {}
