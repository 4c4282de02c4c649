"""Truth sensing: the pose and the world as they are, with optional noise on y."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mjnav.config import SensingConfig
from mjnav.measurement import measure
from mjnav.types import Perception, PlantState, Scene, wrap_angle
from mjnav.world import World

if TYPE_CHECKING:
    from mjnav.maps.field import DistanceField


def scene_at(world: World, t: float, field: DistanceField | None = None) -> Scene:
    """The world as it is at time ``t``: what truth sensing gives the navigator; ``field`` (of
    the world's static obstacles) covers those that do not move."""
    static = None
    if field is not None:
        static = np.array([not world.is_moving(i) for i in range(world.n_obstacles)], bool)
    return Scene(
        t,
        world.target_position(t),
        tuple(world.obstacles_at(t)),
        world.bounds,
        world.obstacle_velocities(t),
        field,
        static,
    )


class TruthSensing:
    """Ground-truth pose and scene; y of eq. 53 with Gaussian noise if configured."""

    def __init__(
        self,
        cfg: SensingConfig,
        world: World,
        rng: np.random.Generator,
        field: DistanceField | None = None,
    ) -> None:
        self.cfg = cfg
        self.world = world
        self.rng = rng
        self.field = field

    def sense(self, state: PlantState) -> Perception:
        t = state.t
        scene = scene_at(self.world, t, self.field)
        y = measure(state.pose, scene.target, scene.obstacles, self.cfg.max_range)
        noise = self.rng.standard_normal(4) * np.array(
            [self.cfg.noise_distance, self.cfg.noise_bearing] * 2
        )
        y = y + noise
        y[0], y[2] = max(y[0], 0.0), float(np.clip(y[2], 0.0, self.cfg.max_range))
        y[1], y[3] = wrap_angle(y[1]), wrap_angle(y[3])
        return Perception(state.pose.copy(), y, scene)
