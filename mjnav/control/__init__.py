"""Trackers: PID (baseline, the paper's ref. [35]); tube NMPC + iterative learning (M3)."""

from mjnav.control.base import Tracker
from mjnav.control.ilc import IterativeLearner
from mjnav.control.nmpc import NMPCProblem, NMPCTracker
from mjnav.control.pid import PIDTracker

__all__ = ["IterativeLearner", "NMPCProblem", "NMPCTracker", "PIDTracker", "Tracker"]
