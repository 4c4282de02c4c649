"""The sensing interface: one verb, ``sense``."""

from __future__ import annotations

from typing import Protocol

from mjnav.types import Perception, PlantState


class Sensing(Protocol):
    """Turns the plant's output into what the navigator may know: pose estimate, y, scene.

    Truth sensing reads the world model; the LIDAR and particle filter (M5) sit behind the
    same verb, and then nothing downstream reads ground truth.
    """

    def sense(self, state: PlantState) -> Perception: ...
