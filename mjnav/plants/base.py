"""The plant interface: one verb, ``step``."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from mjnav.types import PlantState


class Plant(Protocol):
    """A vehicle driven by body-velocity commands at the control period.

    ``reset`` places it at a pose and returns the first state; ``step`` applies ``u`` for one
    control period (``brake=True`` stops the wheels, as the paper's brake inside beta) and
    returns the true state after it. Ground truth is for logging and collision checks only.
    """

    dt: float

    def reset(self, pose: np.ndarray) -> PlantState: ...

    def step(self, u: np.ndarray, brake: bool = False) -> PlantState: ...

    def close(self) -> None: ...
