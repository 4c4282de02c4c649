"""Tube NMPC (section 3.2.1, eqs. 20-25; section 4.2, eqs. 43-48) with the learned disturbance
of `mjnav.control.ilc` in its prediction model: the optimal control problem built once
(`problem`) and the tracker that re-solves it every control step and walks the failure ladder
(`tracker`)."""

from mjnav.control.nmpc.problem import NMPCProblem, Solution, SolveStatus, terminal_matrix
from mjnav.control.nmpc.tracker import NMPCTracker, Rung, obstacle_rows

__all__ = [
    "NMPCProblem",
    "NMPCTracker",
    "Rung",
    "Solution",
    "SolveStatus",
    "obstacle_rows",
    "terminal_matrix",
]
