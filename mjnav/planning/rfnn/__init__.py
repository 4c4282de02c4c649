"""The RFNN planner of the paper: network (eqs. 6-11), EKF training (12-16, 41), rollout."""

from mjnav.planning.rfnn.planner import RFNNPlanFailed, RFNNPlanner

__all__ = ["RFNNPlanFailed", "RFNNPlanner"]
