"""The tracker interface: one verb, ``track``."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from mjnav.types import Control, Plan


class Tracker(Protocol):
    """Turns the pose estimate and the current plan into a command for one control period.

    ``reset`` is called whenever a new plan starts. A tracker never raises in the loop: a
    solver failure becomes a fallback command and an entry in ``Control.info``.
    """

    name: str

    def reset(self, plan: Plan) -> None: ...

    def track(self, pose: np.ndarray, t: float, plan: Plan) -> Control: ...
