"""Sensing and localisation: the source of the pose estimate and the measurement y (eq. 53)."""

from mjnav.sensing.base import Sensing
from mjnav.sensing.truth import TruthSensing

__all__ = ["Sensing", "TruthSensing"]
