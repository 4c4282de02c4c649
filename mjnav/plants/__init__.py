"""Plants: the thing being driven. Kinematic unicycle (eq. 52); MuJoCo and serial vehicle later."""

from mjnav.plants.base import Plant
from mjnav.plants.kinematic import KinematicPlant, wheel_limited

__all__ = ["KinematicPlant", "Plant", "wheel_limited"]
