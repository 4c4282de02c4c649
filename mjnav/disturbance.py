"""Disturbance models of the paper's section 5.2-5.3, drawn from a passed-in Generator."""

from __future__ import annotations

import numpy as np

from mjnav.config import DisturbanceConfig

# (mean, variance) on the body velocities [v, omega]; "variance" is a variance (method notes)
PRESETS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "none": ((0.0, 0.0), (0.0, 0.0)),
    "d1": ((0.0, 0.0), (0.03, 0.03)),
    "d2": ((0.1, 0.1), (0.03, 0.03)),
}


class Disturbance:
    """Additive Gaussian disturbance, one draw per control step."""

    def __init__(self, cfg: DisturbanceConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        if cfg.model == "custom":
            mean, var = cfg.mean, cfg.variance
        else:
            mean, var = PRESETS[cfg.model]
        self.mean = np.asarray(mean, dtype=float)
        self.std = np.sqrt(np.asarray(var, dtype=float))
        self.enters = cfg.enters

    @property
    def active(self) -> bool:
        return bool(np.any(self.mean != 0) or np.any(self.std != 0))

    def sample(self) -> np.ndarray:
        """One draw [2]. Always consumes the generator, so runs stay aligned across models."""
        return self.mean + self.std * self.rng.standard_normal(2)
